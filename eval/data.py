"""Data helpers shared by the evaluator's training (eval.train_evaluator) and the tables (eval.t2m_table,
eval.fid_floor): a corpus split as the evaluator's inputs."""
from __future__ import annotations

import numpy as np
from tqdm import tqdm

from eval.evaluator import motion_features


def load_split(split, max_clips: int | None = None, progress: bool = True, what: str = "") -> dict:
    """A corpus split -> {"features": [(T, F)], "keypoints": [(T, 15, 3)], "texts": [[str]], "category": [str]}."""
    n = len(split) if max_clips is None else min(len(split), int(max_clips))
    kps = split["keypoints"][:n] if n == len(split) else split.select(range(n))["keypoints"]
    texts = split["texts"][:n]
    cats = split["category"][:n]
    kps = [np.asarray(k, dtype=np.float32) for k in kps]
    feats = [motion_features(k) for k in tqdm(kps, desc=f"features {what}", disable=not progress, leave=False)]
    return {"features": feats, "keypoints": kps, "texts": [[str(t) for t in ts] for ts in texts],
            "category": [str(c) for c in cats]}
