"""The 15-keypoint G1 skeleton: the single source of truth for keypoint names, indices,
body parts, bone segments and skeleton profiles. Every other module imports from here.

Units are metres, z up, x forward, 20 fps.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from motiongen.errors import MotionGenError

FPS = 20

KEYPOINT_NAMES: tuple[str, ...] = (
    "pelvis",
    "left_hip", "left_knee", "left_ankle", "left_toe",
    "right_hip", "right_knee", "right_ankle", "right_toe",
    "left_shoulder", "left_elbow", "left_hand",
    "right_shoulder", "right_elbow", "right_hand",
)
NUM_KEYPOINTS = len(KEYPOINT_NAMES)
KP = {name: i for i, name in enumerate(KEYPOINT_NAMES)}

# Five body parts, in the order used by the tokenizer's token streams.
PARTS: dict[str, tuple[int, ...]] = {
    "torso": (0,),
    "left_leg": (1, 2, 3, 4),
    "right_leg": (5, 6, 7, 8),
    "left_arm": (9, 10, 11),
    "right_arm": (12, 13, 14),
}
PART_NAMES: tuple[str, ...] = tuple(PARTS)
NUM_PARTS = len(PARTS)
# Short prefixes for the LM's motion-token strings, e.g. "<ll_137>".
PART_PREFIX = {"torso": "to", "left_leg": "ll", "right_leg": "rl", "left_arm": "la", "right_arm": "ra"}

# The six bone segments checked by the skeleton reward (paper eq. 7), as (name, i, j).
BONE_SEGMENTS: tuple[tuple[str, int, int], ...] = (
    ("left_elbow_hand", 10, 11),
    ("right_elbow_hand", 13, 14),
    ("left_toe_ankle", 3, 4),
    ("right_toe_ankle", 7, 8),
    ("left_knee_ankle", 2, 3),
    ("right_knee_ankle", 6, 7),
)
SEGMENT_NAMES = tuple(s[0] for s in BONE_SEGMENTS)
SEGMENT_INDEX = np.array([(i, j) for _, i, j in BONE_SEGMENTS], dtype=np.int64)

# Edges for drawing a stick figure (the kinematic tree of the 15 keypoints).
SKELETON_EDGES: tuple[tuple[int, int], ...] = (
    (0, 1), (1, 2), (2, 3), (3, 4),
    (0, 5), (5, 6), (6, 7), (7, 8),
    (0, 9), (9, 10), (10, 11),
    (0, 12), (12, 13), (13, 14),
    (9, 12),
)

# Human-scale ranges printed in the Humanoid-R0 paper (appendix D, Table 4), metres.
_HUMANML3D_RANGES = {
    "elbow_hand": (0.26, 0.27),
    "toe_ankle": (0.14, 0.15),
    "knee_ankle": (0.42, 0.44),
}
# Half-width of the valid band around each measured G1 length (same 1 cm width as the paper's ranges).
G1_RANGE_HALF_WIDTH = 0.005
PROFILE_NAMES = ("g1", "humanml3d")


@dataclass(frozen=True)
class SkeletonProfile:
    """Valid length range [lo, hi] per bone segment, in BONE_SEGMENTS order."""

    name: str
    lo: np.ndarray  # (6,)
    hi: np.ndarray  # (6,)
    nominal: np.ndarray  # (6,)


@lru_cache(maxsize=None)
def skeleton_profile(name: str = "g1") -> SkeletonProfile:
    """`g1`: lengths measured on the G1 MJCF by forward kinematics (±5 mm band);
    `humanml3d`: the paper's human-scale ranges."""
    if name == "g1":
        from motiongen.robot import g1_segment_lengths  # lazy: loads the MJCF

        nominal = g1_segment_lengths()
        return SkeletonProfile("g1", nominal - G1_RANGE_HALF_WIDTH, nominal + G1_RANGE_HALF_WIDTH, nominal)
    if name == "humanml3d":
        ranges = [_HUMANML3D_RANGES[seg.split("_", 1)[1]] for seg in SEGMENT_NAMES]
        lo = np.array([r[0] for r in ranges])
        hi = np.array([r[1] for r in ranges])
        return SkeletonProfile("humanml3d", lo, hi, (lo + hi) / 2)
    raise MotionGenError(f"unknown skeleton profile {name!r}; choose one of {', '.join(PROFILE_NAMES)}")


def segment_lengths(keypoints: np.ndarray) -> np.ndarray:
    """(..., 15, 3) -> (..., 6) lengths of the six bone segments."""
    kp = np.asarray(keypoints)
    return np.linalg.norm(kp[..., SEGMENT_INDEX[:, 0], :] - kp[..., SEGMENT_INDEX[:, 1], :], axis=-1)


def check_keypoints(keypoints, what: str = "keypoints", min_frames: int = 1) -> np.ndarray:
    """Validate a motion array: shape (T, 15, 3), finite, at least `min_frames` frames.
    Returns it as float32; raises MotionGenError with one line naming the problem."""
    try:
        arr = np.asarray(keypoints, dtype=np.float32)
    except (TypeError, ValueError) as exc:
        raise MotionGenError(f"{what}: not a numeric array ({exc})") from None
    if arr.ndim != 3 or arr.shape[1:] != (NUM_KEYPOINTS, 3):
        raise MotionGenError(f"{what}: expected shape (T, {NUM_KEYPOINTS}, 3), got {tuple(arr.shape)}")
    if arr.shape[0] < min_frames:
        raise MotionGenError(f"{what}: needs at least {min_frames} frame(s), got {arr.shape[0]}")
    if not np.isfinite(arr).all():
        bad = int((~np.isfinite(arr)).any(axis=(1, 2)).sum())
        raise MotionGenError(f"{what}: contains NaN or inf in {bad} frame(s)")
    return arr
