"""Motion rewards (Humanoid-R0 eqs. 5-10) as pure functions of decoded keypoints (T, 15, 3).

`smoothness` is the table metric s (lower is better); `smooth_reward` = -s is the eq. 5 reward.
See rewards/functions.py for the conventions of each term.
"""
from rewards.config import DEFAULT_MU, DEFAULT_SIGMA, DEFAULT_SKELETON_K, SMOOTH_VARIANTS, RewardConfig
from rewards.functions import (
    NUM_CONSISTENCY_FRAMES,
    components,
    consistency,
    consistency_batch,
    consistency_error_mm,
    consistency_error_mm_batch,
    normalized_smoothness,
    normalized_smoothness_batch,
    sft,
    sft_batch,
    skeleton,
    skeleton_batch,
    smooth_reward,
    smooth_reward_batch,
    smoothness,
    smoothness_batch,
    total,
    total_batch,
)

__all__ = [
    "DEFAULT_MU", "DEFAULT_SIGMA", "DEFAULT_SKELETON_K", "SMOOTH_VARIANTS", "RewardConfig",
    "NUM_CONSISTENCY_FRAMES", "components", "consistency", "consistency_batch", "consistency_error_mm",
    "consistency_error_mm_batch", "normalized_smoothness", "normalized_smoothness_batch", "sft", "sft_batch",
    "skeleton", "skeleton_batch", "smooth_reward", "smooth_reward_batch", "smoothness", "smoothness_batch",
    "total", "total_batch",
]
