"""The 15-keypoint G1 skeleton: the single source of truth for keypoint names, indices,
body parts and bone segments. Every other module imports from here (the valid bone-length bands, which need
the G1 model, are in motiongen/core/profiles.py, so this module imports nothing but errors).

Units are metres, z up, x forward, 20 fps.
"""
from __future__ import annotations

import re

import numpy as np

from motiongen.core.errors import MotionGenError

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



def mirror_name(name: str) -> str:
    """left_* <-> right_* (and a `left`/`right` word inside a category name); other names unchanged."""
    return re.sub(r"left|right", lambda m: "right" if m.group(0) == "left" else "left", name)


# Keypoint index of the other side's keypoint (the pelvis is its own): a left-right mirror swaps them.
MIRROR_INDEX = np.array([KP[mirror_name(n)] for n in KEYPOINT_NAMES], dtype=np.int64)


def mirror_keypoints(keypoints: np.ndarray) -> np.ndarray:
    """(..., 15, 3) keypoints mirrored through the x-z plane (y -> -y, left and right swapped)."""
    out = np.asarray(keypoints)[..., MIRROR_INDEX, :].copy()
    out[..., 1] *= -1
    return out


# What a body in metres looks like, for rejecting input in other units (or garbage) before IK or physics. The G1's
# length of each bone of SKELETON_EDGES (metres, forward kinematics of its stand keyframe; tests/test_skeleton_robot.py
# checks them against the MJCF). The median bone lengths of every clip of the scripted corpus and of the Bandai-Namco
# import are 0.87-1.13x these, of generated motions 0.92-1.05x, of human (not retargeted) HumanML3D keypoints
# 0.7-1.8x, so a bone whose median length is outside BONE_RATIO_RANGE times the G1's is not a body in metres
# (centimetres give 100x, millimetres 1000x).
G1_BONE_LENGTHS_M: tuple[float, ...] = (
    0.1212, 0.3409, 0.3000, 0.1356,
    0.1212, 0.3409, 0.3000, 0.1356,
    0.3085, 0.2003, 0.2542,
    0.3085, 0.2003, 0.2542,
    0.2004,
)
BONE_RATIO_RANGE = (0.3, 3.0)
MAX_ABS_POSITION_M = 500.0  # no motion leaves a few hundred metres around the origin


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


def check_plausible_keypoints(keypoints, what: str = "keypoints") -> np.ndarray:
    """`check_keypoints`, then a one-line MotionGenError for a motion that cannot be a G1 or human body in metres:
    a position beyond MAX_ABS_POSITION_M, or a bone whose median length over the frames is outside BONE_RATIO_RANGE
    times the G1's (e.g. keypoints in millimetres). The message names the bone, its length and the range."""
    arr = check_keypoints(keypoints, what)
    far = float(np.abs(arr).max())
    if far > MAX_ABS_POSITION_M:
        raise MotionGenError(f"{what}: a position {far:.3g} m from the origin (at most {MAX_ABS_POSITION_M:.0f} m); "
                             "are the keypoints in metres?")
    edges = np.array(SKELETON_EDGES)
    lengths = np.median(np.linalg.norm(arr[:, edges[:, 0]] - arr[:, edges[:, 1]], axis=-1), axis=0)
    g1 = np.array(G1_BONE_LENGTHS_M)
    lo, hi = BONE_RATIO_RANGE
    bad = np.flatnonzero((lengths < lo * g1) | (lengths > hi * g1))
    if len(bad):
        k = int(bad[0])
        a, b = (KEYPOINT_NAMES[i] for i in SKELETON_EDGES[k])
        raise MotionGenError(f"{what}: the {a}-{b} bone is {lengths[k]:.3g} m long, outside {lo * g1[k]:.3g}-"
                             f"{hi * g1[k]:.3g} m ({lo:g}-{hi:g}x the G1's {g1[k]:.3g} m; {len(bad)} of {len(lengths)} "
                             "bones outside); are the keypoints in metres?")
    return arr
