"""Motion rewards (Humanoid-R0 eqs. 5-10) as pure functions of decoded keypoints (T, 15, 3), and the GRPO
objective they make (`advantages`).

`smoothness` is the table metric s (lower is better); `smooth_reward` = -s is the eq. 5 reward.
See rewards/functions.py for the conventions of each term.
"""
from rewards.config import DEFAULT_MU, DEFAULT_SIGMA, DEFAULT_SKELETON_K, SMOOTH_VARIANTS, GRPORewardConfig
from rewards.functions import (
    AGGREGATIONS,
    NUM_CONSISTENCY_FRAMES,
    advantages,
    consistency,
    consistency_error_mm,
    consistency_error_mm_batch,
    normalized_smoothness,
    sft,
    skeleton,
    skeleton_batch,
    smooth_reward,
    smoothness,
    smoothness_batch,
)

__all__ = [
    "DEFAULT_MU", "DEFAULT_SIGMA", "DEFAULT_SKELETON_K", "SMOOTH_VARIANTS", "GRPORewardConfig",
    "AGGREGATIONS", "NUM_CONSISTENCY_FRAMES", "advantages", "consistency", "consistency_error_mm",
    "consistency_error_mm_batch", "normalized_smoothness", "sft", "skeleton", "skeleton_batch", "smooth_reward",
    "smoothness", "smoothness_batch",
]
