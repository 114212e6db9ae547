"""Weights and hyperparameters of GRPO's motion reward terms (paper eq. 10), as one small dataclass
(`GRPORewardConfig`; the tracker's PPO reward is tracker.env.TrackingRewardConfig).

Its fields are config keys of grpo_finetune.py (parsed with TRL's GRPOConfig from the same YAML), so the help
texts below are what `python grpo_finetune.py --help` prints for them."""
from __future__ import annotations

from dataclasses import dataclass

from motiongen.core.errors import MotionGenError
from motiongen.core.training import option

SMOOTH_VARIANTS = ("plain", "normalized")
SMOOTH_TARGETS = ("corpus", "ground_truth")

# Paper appendix D, Table 3: mu is a chosen target smoothness, sigma the std measured on AMASS.
DEFAULT_MU = 0.08
DEFAULT_SIGMA = 0.104177
# Decay rate of the skeleton reward outside the valid band, per metre: 1 cm outside gives e^-1 ~ 0.37.
# The paper does not print k; 100/m makes a centimetre-scale error clearly visible without being a cliff.
DEFAULT_SKELETON_K = 100.0


@dataclass
class GRPORewardConfig:
    """R = w_smooth * (R_smooth or R+_smooth) + w_skeleton * R_skeleton + w_consistency * R_cons
    + w_sft * R_SFT; GRPO gets the weights as TRL's `reward_weights` (`rewards.functions.advantages` is how it
    combines the terms).

    The paper fixes the three task weights at 1 and ablates w_SFT, finding 0.8 the balanced choice
    (Table 2), hence the defaults.
    """

    smooth_variant: str = option("plain", "plain: R_smooth = -s (eq. 5); normalized: R+ = exp(-|s - mu| / sigma) "
                                          "(eq. 6)")
    mu: float = option(DEFAULT_MU, "target smoothness s of R+ (normalized variant), metres per frame")
    sigma: float = option(DEFAULT_SIGMA, "width of R+ (normalized variant), > 0")
    # One mu for a corpus that mixes sources and styles pulls every motion to the corpus mean: on data/combined3
    # (scripted s ~ 0.05, real s ~ 0.14 m/frame) R0 with mu = 0.083 slowed the real test motions 0.117 -> 0.103
    # against the Real row's 0.142 (issue 27). ground_truth: each prompt's mu is its own ground-truth clip's s.
    smooth_target: str = option("corpus", "mu of R+ (normalized variant): corpus (the one mu above) or "
                                          "ground_truth (the smoothness s of each prompt's ground-truth clip)")
    skeleton_profile: str = option("g1", "bone-length band of R_skeleton: g1 or humanml3d")
    k: float = option(DEFAULT_SKELETON_K, "decay of R_skeleton outside the band, per metre (>= 0)")
    w_smooth: float = option(1.0, "weight of the smoothness reward")
    w_skeleton: float = option(1.0, "weight of the skeleton reward")
    w_consistency: float = option(1.0, "weight of the keyframe-consistency reward (eq. 8)")
    w_sft: float = option(0.8, "weight of the SFT reward (eq. 9), the paper's ablated w_SFT")

    def __post_init__(self):
        if self.smooth_variant not in SMOOTH_VARIANTS:
            raise MotionGenError(
                f"reward config: smooth_variant must be one of {', '.join(SMOOTH_VARIANTS)}, "
                f"got {self.smooth_variant!r}"
            )
        if self.smooth_target not in SMOOTH_TARGETS:
            raise MotionGenError(
                f"reward config: smooth_target must be one of {', '.join(SMOOTH_TARGETS)}, got {self.smooth_target!r}"
            )
        if not self.sigma > 0:
            raise MotionGenError(f"reward config: sigma must be > 0, got {self.sigma}")
        if not self.k >= 0:
            raise MotionGenError(f"reward config: k must be >= 0, got {self.k}")
