"""A small BVH reader and batched forward kinematics (`read_bvh`, `BvhMotion.joint_positions`).

Why not a library: on PyPI, `pybvh` (0.9) refuses position channels on non-root joints, which every joint of the
Bandai-Namco files has (6 channels each); `bvhio` (1.5) reads them, but pins `pyglm==2.8.2` and
`spatial-transform==1.3.3` exactly and evaluates poses frame by frame in Python (about 0.4 s a clip here, against a
few milliseconds for the vectorised FK below); `bvh` (0.3, 2017) is unmaintained and has no FK; `bvhtools` pulls in a
graphics stack (raylib). The format itself is small: a joint tree with offsets and channel lists, then one row of
floats per frame.

Conventions (the common reading of the format, and what bvhio does): a joint's local rotation is the product of its
rotation channels in the order they are listed (`Zrotation Xrotation Yrotation` -> Rz @ Rx @ Ry, degrees); a joint's
local translation is its OFFSET, replaced by its position channels where it has them; a child sits at
`p_parent + R_parent @ t_child`. Positions are in the file's units and axes; `motiongen.data.mocap` detects those.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from motiongen.core.errors import MotionGenError

_AXES = {"x": 0, "y": 1, "z": 2}


@dataclass
class BvhMotion:
    """One BVH file: the joint tree (no end sites), channel layout and the motion rows."""

    path: str
    names: list[str]
    parents: np.ndarray  # (J,) parent index, -1 for the root
    offsets: np.ndarray  # (J, 3)
    channels: list[list[str]]  # per joint, e.g. ["Xposition", ..., "Zrotation", "Xrotation", "Yrotation"]
    channel_start: np.ndarray  # (J,) first column of each joint in `motion`
    frame_time: float  # seconds
    motion: np.ndarray  # (T, C) float64

    @property
    def fps(self) -> float:
        return 1.0 / self.frame_time

    @property
    def num_frames(self) -> int:
        return int(self.motion.shape[0])

    def index(self, name: str) -> int:
        return self.names.index(name)

    def joint_positions(self) -> np.ndarray:
        """World positions of every joint, (T, J, 3), in the file's units and axes."""
        T, J = self.num_frames, len(self.names)
        pos = np.zeros((T, J, 3))
        rot = [None] * J
        for j in range(J):
            chans = self.channels[j]
            cols = self.motion[:, self.channel_start[j]:self.channel_start[j] + len(chans)]
            trans = np.broadcast_to(self.offsets[j], (T, 3)).copy()
            pos_ch = [(k, c) for k, c in enumerate(chans) if c.lower().endswith("position")]
            for k, c in pos_ch:
                trans[:, _AXES[c[0].lower()]] = cols[:, k]
            rot_ch = [(k, c) for k, c in enumerate(chans) if c.lower().endswith("rotation")]
            if rot_ch:
                order = "".join(c[0].upper() for _, c in rot_ch)  # upper case = intrinsic, i.e. R = R1 @ R2 @ R3
                local = Rotation.from_euler(order, cols[:, [k for k, _ in rot_ch]], degrees=True)
            else:
                local = Rotation.identity(T)
            p = self.parents[j]
            if p < 0:
                pos[:, j] = trans
                rot[j] = local
            else:
                pos[:, j] = pos[:, p] + rot[p].apply(trans)
                rot[j] = rot[p] * local
        return pos


def _fail(path, msg: str):
    raise MotionGenError(f"{path}: {msg}")


def parse_bvh(text: str, path: str = "<bvh>") -> BvhMotion:
    """Parse BVH text. Raises MotionGenError naming the file and the problem."""
    head, sep, tail = text.partition("MOTION")
    if not sep:
        _fail(path, "not a BVH file (no MOTION section)")
    tokens = head.replace("{", " { ").replace("}", " } ").split()
    if not tokens or tokens[0] != "HIERARCHY":
        _fail(path, "not a BVH file (does not start with HIERARCHY)")
    names, parents, offsets, channels = [], [], [], []
    stack: list[int] = []  # joint index per open brace (-2 for an end site)
    i, n = 1, len(tokens)
    pending: int | None = None
    try:
        while i < n:
            tok = tokens[i]
            if tok in ("ROOT", "JOINT"):
                if tok == "ROOT" and names:
                    _fail(path, "more than one ROOT (only one skeleton per file is supported)")
                names.append(tokens[i + 1])
                parents.append(next((s for s in reversed(stack) if s >= 0), -1) if tok == "JOINT" else -1)
                offsets.append(np.zeros(3))
                channels.append([])
                pending = len(names) - 1
                i += 2
            elif tok == "End":
                pending = -2
                i += 2  # "End Site"
            elif tok == "{":
                if pending is None:
                    _fail(path, "unexpected '{' in HIERARCHY")
                stack.append(pending)
                pending = None
                i += 1
            elif tok == "}":
                if not stack:
                    _fail(path, "unbalanced '}' in HIERARCHY")
                stack.pop()
                i += 1
            elif tok == "OFFSET":
                vals = [float(v) for v in tokens[i + 1:i + 4]]
                if stack and stack[-1] >= 0:
                    offsets[stack[-1]] = np.array(vals)
                i += 4
            elif tok == "CHANNELS":
                k = int(tokens[i + 1])
                chans = tokens[i + 2:i + 2 + k]
                bad = [c for c in chans if c.lower() not in {a + b for a in "xyz" for b in ("position", "rotation")}]
                if len(chans) != k or bad:
                    _fail(path, f"joint {names[stack[-1]]!r}: bad CHANNELS {' '.join(chans) or '(none)'}")
                channels[stack[-1]] = chans
                i += 2 + k
            else:
                _fail(path, f"unexpected token {tok!r} in HIERARCHY")
    except (IndexError, ValueError):
        _fail(path, "HIERARCHY is truncated or has a non-numeric OFFSET/CHANNELS")
    if stack:
        _fail(path, "HIERARCHY is truncated (unclosed '{')")
    if not names:
        _fail(path, "HIERARCHY has no joints")
    lines = tail.strip().splitlines()
    try:
        if not lines[0].strip().lower().startswith("frames:"):
            raise ValueError
        n_frames = int(lines[0].split(":", 1)[1])
        if not lines[1].strip().lower().startswith("frame time:"):
            raise ValueError
        frame_time = float(lines[1].split(":", 1)[1])
    except (IndexError, ValueError):
        _fail(path, "MOTION header must be 'Frames: N' then 'Frame Time: dt'")
    if n_frames <= 0:
        _fail(path, "zero-length motion (Frames: 0)")
    if not (np.isfinite(frame_time) and frame_time > 0):
        _fail(path, f"Frame Time must be positive, got {frame_time}")
    n_ch = sum(len(c) for c in channels)
    try:
        values = np.array(" ".join(lines[2:]).split(), dtype=np.float64)
    except ValueError:
        _fail(path, "MOTION rows contain a non-numeric value")
    if values.size < n_frames * n_ch:
        _fail(path, f"truncated: {values.size // max(n_ch, 1)} complete frame(s) of the {n_frames} declared")
    if values.size > n_frames * n_ch:
        _fail(path, f"MOTION has {values.size} values, expected {n_frames} frames x {n_ch} channels")
    motion = values.reshape(n_frames, n_ch)
    if not np.isfinite(motion).all():
        bad = int((~np.isfinite(motion)).any(axis=1).sum())
        _fail(path, f"NaN or inf channel values in {bad} frame(s)")
    starts = np.cumsum([0] + [len(c) for c in channels[:-1]]).astype(np.int64)
    return BvhMotion(str(path), names, np.array(parents, dtype=np.int64), np.array(offsets), channels, starts,
                     frame_time, motion)


def read_bvh(path) -> BvhMotion:
    path = Path(path)
    if not path.is_file():
        _fail(path, "BVH file not found")
    try:
        text = path.read_text(encoding="utf-8", errors="strict")
    except (OSError, UnicodeDecodeError) as exc:
        _fail(path, f"cannot read ({type(exc).__name__}: {exc})")
    return parse_bvh(text, str(path))
