"""Skeleton profiles: the valid length band of each bone segment (paper eq. 7), for the G1 (measured on its MJCF)
and for human-scale data (the paper's HumanML3D ranges). Apart from skeleton.py because the G1 profile needs the
robot model, and robot.py needs skeleton.py."""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from motiongen.core.errors import MotionGenError
from motiongen.core.skeleton import SEGMENT_NAMES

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
        from motiongen.core.robot import g1_segment_lengths  # loads the MJCF, so only when asked for

        nominal = g1_segment_lengths()
        return SkeletonProfile("g1", nominal - G1_RANGE_HALF_WIDTH, nominal + G1_RANGE_HALF_WIDTH, nominal)
    if name == "humanml3d":
        ranges = [_HUMANML3D_RANGES[seg.split("_", 1)[1]] for seg in SEGMENT_NAMES]
        lo = np.array([r[0] for r in ranges])
        hi = np.array([r[1] for r in ranges])
        return SkeletonProfile("humanml3d", lo, hi, (lo + hi) / 2)
    raise MotionGenError(f"unknown skeleton profile {name!r}; choose one of {', '.join(PROFILE_NAMES)}")
