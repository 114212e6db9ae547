"""Weights and hyperparameters of the total reward (paper eq. 10), as one small dataclass."""
from __future__ import annotations

from dataclasses import asdict, dataclass, fields

from motiongen.errors import MotionGenError

SMOOTH_VARIANTS = ("plain", "normalized")

# Paper appendix D, Table 3: mu is a chosen target smoothness, sigma the std measured on AMASS.
DEFAULT_MU = 0.08
DEFAULT_SIGMA = 0.104177
# Decay rate of the skeleton reward outside the valid band, per metre: 1 cm outside gives e^-1 ~ 0.37.
# The paper does not print k; 100/m makes a centimetre-scale error clearly visible without being a cliff.
DEFAULT_SKELETON_K = 100.0


@dataclass
class RewardConfig:
    """R = w_smooth * (R_smooth or R+_smooth) + w_skeleton * R_skeleton + w_consistency * R_cons
    + w_sft * R_SFT.

    The paper fixes the three task weights at 1 and ablates w_SFT, finding 0.8 the balanced choice
    (Table 2), hence the defaults.
    """

    smooth_variant: str = "plain"  # "plain": -s (eq. 5); "normalized": exp(-|s - mu| / sigma) (eq. 6)
    mu: float = DEFAULT_MU
    sigma: float = DEFAULT_SIGMA
    skeleton_profile: str = "g1"
    k: float = DEFAULT_SKELETON_K
    w_smooth: float = 1.0
    w_skeleton: float = 1.0
    w_consistency: float = 1.0
    w_sft: float = 0.8

    def __post_init__(self):
        if self.smooth_variant not in SMOOTH_VARIANTS:
            raise MotionGenError(
                f"reward config: smooth_variant must be one of {', '.join(SMOOTH_VARIANTS)}, "
                f"got {self.smooth_variant!r}"
            )
        if not self.sigma > 0:
            raise MotionGenError(f"reward config: sigma must be > 0, got {self.sigma}")
        if not self.k >= 0:
            raise MotionGenError(f"reward config: k must be >= 0, got {self.k}")

    @classmethod
    def from_dict(cls, d: dict | None) -> "RewardConfig":
        """Build from a YAML mapping; unknown keys are an error (a typo would silently do nothing)."""
        d = dict(d or {})
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise MotionGenError(
                f"reward config: unknown key(s) {', '.join(unknown)}; known: {', '.join(sorted(known))}"
            )
        return cls(**d)

    def to_dict(self) -> dict:
        return asdict(self)
