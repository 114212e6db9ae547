"""Left-right mirrored corpus clips: the motion reflected through the x-z plane, its texts and category with the
sides swapped.

A mirrored clip and its source differ only in the side their texts name, so a model trained on both has to read the
side word to tell them apart (the LM gave it little weight: eval/side_cause.py). Used by `motiongen data combine
--mirror-train`, on the training split only: evaluation stays on the motions as captured.
"""
from __future__ import annotations

import re

import numpy as np

from motiongen.core.robot import joint_mirror, load_g1_model, mirror_root
from motiongen.core.skeleton import mirror_keypoints, mirror_name

# Phrases where "right" is not a side; they keep their word.
_NOT_A_SIDE = ("all right", "right away", "right now")
_SIDE_WORDS = re.compile(r"\b(left|right|counterclockwise|counter-clockwise|anticlockwise|clockwise)\b", re.IGNORECASE)
_SWAP = {"left": "right", "right": "left", "clockwise": "counterclockwise", "counterclockwise": "clockwise",
         "counter-clockwise": "clockwise", "anticlockwise": "clockwise"}


def _not_a_side(text: str):
    """-> is_protected(match): whether a side-word match lies in a phrase where it is not a side ("all right")."""
    protected = [(m.start(), m.end()) for p in _NOT_A_SIDE for m in re.finditer(rf"\b{p}\b", text, re.IGNORECASE)]
    return lambda m: any(a <= m.start() < b for a, b in protected)


def mirror_text(text: str) -> str:
    """`text` with its sides swapped: left <-> right, clockwise <-> counterclockwise, the case kept."""
    is_protected = _not_a_side(text)

    def swap(m: re.Match) -> str:
        if is_protected(m):
            return m.group(0)
        word = m.group(0)
        new = _SWAP[word.lower()]
        return new.upper() if word.isupper() and len(word) > 1 else new.capitalize() if word[0].isupper() else new

    return _SIDE_WORDS.sub(swap, text)


_SIDE_OF = {"left": "left", "right": "right", "counterclockwise": "left", "counter-clockwise": "left",
            "anticlockwise": "left", "clockwise": "right"}


def text_sides(text: str) -> frozenset[str]:
    """The sides `text` names ("left", "right"; a counterclockwise turn is a left one), as `mirror_text` reads them
    ("all right" and the like are not a side)."""
    is_protected = _not_a_side(text)
    return frozenset(_SIDE_OF[m.group(0).lower()] for m in _SIDE_WORDS.finditer(text) if not is_protected(m))


class Mirror:
    """Mirrors corpus rows (dicts of the corpus columns) for the G1 the corpus's joint angles belong to."""

    def __init__(self):
        self.perm, self.sign = joint_mirror(load_g1_model())

    def row(self, row: dict) -> dict:
        """The mirrored copy of corpus row `row` (id suffixed `~mirror`; fps, length, source and style kept)."""
        out = dict(row)
        out["keypoints"] = mirror_keypoints(np.asarray(row["keypoints"], dtype=np.float32)).astype(np.float32)
        out["joint_pos"] = (np.asarray(row["joint_pos"])[:, self.perm] * self.sign).astype(np.float32)
        pos, quat = mirror_root(np.asarray(row["root_pos"]), np.asarray(row["root_quat"]))
        out["root_pos"], out["root_quat"] = pos.astype(np.float32), quat.astype(np.float32)
        out["texts"] = [mirror_text(str(t)) for t in row["texts"]]
        out["category"] = mirror_name(str(row["category"]))
        out["id"] = f"{row['id']}~mirror"
        return out
