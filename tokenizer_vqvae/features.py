"""Motion <-> tokenizer features, and back.

A (T, 15, 3) keypoint motion (already canonicalised: first-frame pelvis at x = y = 0, heading +x) becomes
(T, 46) per-frame features, split into the five part streams of `motiongen.core.skeleton.PARTS`:

- torso (4): pelvis height, planar pelvis velocity in the frame's own heading frame (2), heading change.
- each limb (3 per keypoint): keypoint position relative to the pelvis, rotated into the frame's heading
  frame (x forward, y left, z up).

Everything but frame 0 is invariant to where the motion is on the floor and which way it faces, so the
features of any window are those of the clip with frame 0's velocity and heading change zeroed. The inverse
(`features_to_keypoints`) integrates heading and velocity from frame 0 at the origin facing +x; it is
differentiable, so the training loss can be put on the integrated positions (no drift goes unpunished).
"""
from __future__ import annotations

import math

import torch

from motiongen.core.skeleton import KP, NUM_KEYPOINTS, PART_NAMES, PARTS

PELVIS = KP["pelvis"]
LIMB_KEYPOINTS = tuple(k for name in PART_NAMES[1:] for k in PARTS[name])  # 14 keypoints, part order
# The streams are laid out for this skeleton: torso = pelvis, limbs = keypoints 1..14 in order.
assert PARTS["torso"] == (PELVIS,) == (0,) and LIMB_KEYPOINTS == tuple(range(1, NUM_KEYPOINTS))
TORSO_DIM = 4
PART_DIMS: tuple[int, ...] = (TORSO_DIM,) + tuple(3 * len(PARTS[n]) for n in PART_NAMES[1:])
FEATURE_DIM = sum(PART_DIMS)  # 46
# Column slices of each part's stream in the feature vector.
PART_SLICES: tuple[slice, ...] = tuple(
    slice(sum(PART_DIMS[:i]), sum(PART_DIMS[: i + 1])) for i in range(len(PART_DIMS))
)


def _heading(kp: torch.Tensor) -> torch.Tensor:
    """Same convention as motiongen.core.geometry.heading (forward = hip axis turned -90 degrees)."""
    lateral = kp[..., KP["left_hip"], :2] - kp[..., KP["right_hip"], :2]
    return torch.atan2(-lateral[..., 0], lateral[..., 1])


def _rotate_xy(xy: torch.Tensor, yaw: torch.Tensor) -> torch.Tensor:
    """Rotate (..., 2) vectors by yaw (...) about z."""
    c, s = torch.cos(yaw), torch.sin(yaw)
    return torch.stack([c * xy[..., 0] - s * xy[..., 1], s * xy[..., 0] + c * xy[..., 1]], -1)


def _wrap(a: torch.Tensor) -> torch.Tensor:
    return torch.remainder(a + math.pi, 2 * math.pi) - math.pi


def keypoints_to_features(kp: torch.Tensor) -> torch.Tensor:
    """(..., T, 15, 3) canonical keypoints -> (..., T, 46) features. Use float64 for exact invariance."""
    yaw = _heading(kp)  # (..., T)
    pelvis = kp[..., PELVIS, :]  # (..., T, 3)
    dyaw = _wrap(yaw[..., 1:] - yaw[..., :-1])
    dyaw = torch.cat([torch.zeros_like(yaw[..., :1]), dyaw], -1)
    dp = pelvis[..., 1:, :2] - pelvis[..., :-1, :2]
    dp = torch.cat([torch.zeros_like(dp[..., :1, :]), dp], -2)
    vel = _rotate_xy(dp, -yaw)  # planar velocity in the frame's heading frame
    torso = torch.cat([pelvis[..., 2:3], vel, dyaw[..., None]], -1)
    rel = kp[..., LIMB_KEYPOINTS, :] - pelvis[..., None, :]
    local = torch.cat([_rotate_xy(rel[..., :2], -yaw[..., None]), rel[..., 2:3]], -1)
    return torch.cat([torso, local.flatten(-2)], -1)


def features_to_keypoints(feat: torch.Tensor) -> torch.Tensor:
    """(..., T, 46) features -> (..., T, 15, 3) canonical keypoints. Frame 0 sits at the origin facing +x
    whatever its velocity/heading-change entries say."""
    height, vel, dyaw = feat[..., 0], feat[..., 1:3], feat[..., 3]
    first = torch.zeros_like(dyaw)
    first[..., 0] = 1.0
    keep = 1.0 - first  # frame 0's velocity and heading change are not motion (nothing precedes it)
    yaw = torch.cumsum(dyaw * keep, -1)
    xy = torch.cumsum(_rotate_xy(vel, yaw) * keep[..., None], -2)
    pelvis = torch.cat([xy, height[..., None]], -1)  # (..., T, 3)
    local = feat[..., TORSO_DIM:].unflatten(-1, (len(LIMB_KEYPOINTS), 3))
    limbs_xy = _rotate_xy(local[..., :2], yaw[..., None]) + xy[..., None, :]
    limbs = torch.cat([limbs_xy, local[..., 2:3] + height[..., None, None]], -1)
    return torch.cat([pelvis[..., None, :], limbs], -2)
