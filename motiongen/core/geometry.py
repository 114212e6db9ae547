"""Placement of a motion on the floor: heading, canonicalisation and its inverse.

A motion's *placement* is the planar offset and heading (yaw) of its first frame. Canonicalising moves the
first frame's pelvis to x = y = 0 and turns its heading to +x; `apply_placement` undoes it. Shared by the
tokenizer, the evaluator and `generate`, so every stage agrees on what "the same motion elsewhere" means.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from motiongen.core.skeleton import KP


@dataclass(frozen=True)
class Placement:
    """Planar translation (x, y) and heading yaw (rad) of a motion's first frame."""

    x: float = 0.0
    y: float = 0.0
    yaw: float = 0.0


def heading(keypoints: np.ndarray) -> np.ndarray:
    """Yaw (rad) of the body's forward direction per frame, from the hip axis: (..., 15, 3) -> (...)."""
    lateral = keypoints[..., KP["left_hip"], :2] - keypoints[..., KP["right_hip"], :2]
    # forward = lateral rotated by -90 degrees about z
    return np.arctan2(-lateral[..., 0], lateral[..., 1])


def rot_z(yaw) -> np.ndarray:
    """(...,) -> (..., 3, 3) rotation about z."""
    yaw = np.asarray(yaw, dtype=np.float64)
    c, s = np.cos(yaw), np.sin(yaw)
    z, o = np.zeros_like(c), np.ones_like(c)
    return np.stack([np.stack([c, -s, z], -1), np.stack([s, c, z], -1), np.stack([z, z, o], -1)], -2)


def placement_of(keypoints: np.ndarray, frame: int = 0) -> Placement:
    kp = np.asarray(keypoints, dtype=np.float64)
    p = kp[frame, KP["pelvis"]]
    return Placement(float(p[0]), float(p[1]), float(heading(kp[frame])))


def canonicalize(keypoints: np.ndarray, frame: int = 0) -> tuple[np.ndarray, Placement]:
    """Move frame `frame` to pelvis x = y = 0, heading +x. Returns (canonical keypoints, placement)."""
    kp = np.asarray(keypoints, dtype=np.float64)
    pl = placement_of(kp, frame)
    return remove_placement(kp, pl), pl


def remove_placement(keypoints: np.ndarray, placement: Placement) -> np.ndarray:
    kp = np.asarray(keypoints, dtype=np.float64)
    shifted = kp - np.array([placement.x, placement.y, 0.0])
    return (shifted @ rot_z(placement.yaw)).astype(np.float32)  # row vectors: v @ R == R^T v


def apply_placement(keypoints: np.ndarray, placement: Placement) -> np.ndarray:
    """Inverse of `remove_placement`: rotate by yaw about z, then translate by (x, y)."""
    kp = np.asarray(keypoints, dtype=np.float64)
    out = kp @ rot_z(placement.yaw).T + np.array([placement.x, placement.y, 0.0])
    return out.astype(np.float32)
