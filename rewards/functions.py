"""Motion rewards of Humanoid-R0 (paper section 3.2, eqs. 5-10) as pure functions of decoded keypoints.

Every function takes keypoints P of shape (T, 15, 3) in metres (the layout of `motiongen.core.skeleton`) and
returns one Python float; the `*_batch` variants of the table metrics take lists (motions differ in length)
and return lists of floats. Inputs are validated by `check_keypoints` (bad shape, NaN/inf -> MotionGenError)
and computed in float64, vectorised over frames. The terms reach GRPO through `rewards.trl_adapters`;
`advantages` is how TRL's GRPOTrainer turns them into the objective it trains (eq. 10's weights included).

Sign conventions (the tables and the rewards differ):
- `smoothness(P)` is the *metric* s >= 0 ("Smooth" column, lower is better); `smooth_reward(P) = -s` is
  the reward of eq. 5.
- `skeleton(P)` is both the reward and the "Skeleton" metric (in (0, 1], higher is better).
- `consistency(P, target)` is the reward of eq. 8 (<= 0; the paper prints it without the minus sign, but a
  reward has to fall as the start drifts from the target); `consistency_error_mm` is the table metric.
- `sft(P, gt)` is the reward of eq. 9 (<= 0).
"""
from __future__ import annotations

from typing import Sequence

import numpy as np

from motiongen.core.errors import MotionGenError
from motiongen.core.profiles import SkeletonProfile, skeleton_profile
from motiongen.core.skeleton import NUM_KEYPOINTS, check_keypoints, segment_lengths
from rewards.config import DEFAULT_MU, DEFAULT_SIGMA, DEFAULT_SKELETON_K

# Eq. 8 looks at the first four frames (one VQ token's worth at temporal downsampling 4).
NUM_CONSISTENCY_FRAMES = 4


def _kp(P, what: str, min_frames: int = 1) -> np.ndarray:
    check_keypoints(P, what, min_frames=min_frames)  # raises MotionGenError on bad shape / NaN
    # Compute in float64 from the caller's values (check_keypoints hands back float32).
    return np.asarray(P, dtype=np.float64)


# --------------------------------------------------------------------------------------------------
# Smoothness (eqs. 5 and 6)


def _smoothness(P: np.ndarray) -> float:
    steps = (P[1:] - P[:-1]).reshape(len(P) - 1, -1)  # (T-1, 45)
    return float(np.linalg.norm(steps, axis=1).mean())


def smoothness(P) -> float:
    """The smoothness *metric* s = 1/(T-1) * sum_t ||P_{t+1} - P_t||_2 over flattened 45-vectors
    (metres per frame at 20 fps; lower is smoother). Needs T >= 2. The reward of eq. 5 is
    `smooth_reward(P) = -s`."""
    return _smoothness(_kp(P, "smoothness: keypoints", min_frames=2))


def smooth_reward(P) -> float:
    """R_smooth = -s (paper eq. 5): larger for smoother motion, maximal (0) for a motionless one."""
    return -smoothness(P)


def _normalized(s: float, mu: float, sigma: float) -> float:
    return float(np.exp(-abs(s - mu) / sigma))


def normalized_smoothness(P, mu: float = DEFAULT_MU, sigma: float = DEFAULT_SIGMA) -> float:
    """R+_smooth = exp(-|s - mu| / sigma), in (0, 1], peaking at s = mu.

    The paper prints e^{|(R_smooth - mu)/sigma|}, whose exponent is positive; taken literally it would
    be maximised by moving as far from mu as possible. The text says maximising it drives s toward mu
    and prevents motionless output (s = 0 scores exp(-mu/sigma) ~ 0.46 < 1), which is what this sign
    does. Defaults mu = 0.08, sigma = 0.104177 (paper appendix D, Table 3)."""
    if not sigma > 0:
        raise MotionGenError(f"normalized_smoothness: sigma must be > 0, got {sigma}")
    return _normalized(smoothness(P), mu, sigma)


# --------------------------------------------------------------------------------------------------
# Skeleton plausibility (eq. 7)


def _profile(profile) -> SkeletonProfile:
    return profile if isinstance(profile, SkeletonProfile) else skeleton_profile(profile)


def _skeleton(P: np.ndarray, prof: SkeletonProfile, k: float) -> float:
    d = segment_lengths(P)  # (T, 6)
    # Distance to the nearer bound when outside [lo, hi]; 0 inside (and exactly at the bounds).
    outside = np.maximum(np.maximum(prof.lo - d, d - prof.hi), 0.0)
    return float(np.exp(-k * outside).mean())


def skeleton(P, profile="g1", k: float = DEFAULT_SKELETON_K) -> float:
    """R_skeleton: for each of the six BONE_SEGMENTS and each frame, r = 1 if the segment length is in
    the profile's [lo, hi], else exp(-k * distance to the nearer bound); mean over segments and frames.

    `profile`: a name for `skeleton_profile` ("g1" default, "humanml3d") or a SkeletonProfile.
    `k`: decay per metre (default 100: 1 cm outside the band gives e^-1)."""
    if not k >= 0:
        raise MotionGenError(f"skeleton: k must be >= 0, got {k}")
    return _skeleton(_kp(P, "skeleton: keypoints"), _profile(profile), k)


# --------------------------------------------------------------------------------------------------
# Keyframe consistency (eq. 8)


def _target4(target) -> np.ndarray:
    """Accept a (15, 3) pose (broadcast to four frames) or (T', 15, 3) with T' >= 4 (first four used)."""
    try:
        arr = np.asarray(target, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise MotionGenError(f"consistency target: not a numeric array ({exc})") from None
    if arr.ndim == 2:
        if arr.shape != (NUM_KEYPOINTS, 3):
            raise MotionGenError(
                f"consistency target: expected shape ({NUM_KEYPOINTS}, 3) or (4, {NUM_KEYPOINTS}, 3), "
                f"got {tuple(arr.shape)}"
            )
        arr = _kp(arr[None], "consistency target")[0]
        return np.broadcast_to(arr, (NUM_CONSISTENCY_FRAMES, NUM_KEYPOINTS, 3))
    return _kp(arr, "consistency target", min_frames=NUM_CONSISTENCY_FRAMES)[:NUM_CONSISTENCY_FRAMES]


def _first4(P) -> np.ndarray:
    return _kp(P, "consistency: keypoints", min_frames=NUM_CONSISTENCY_FRAMES)[:NUM_CONSISTENCY_FRAMES]


def _consistency(P4: np.ndarray, T4: np.ndarray) -> float:
    return -float(np.linalg.norm((T4 - P4).reshape(NUM_CONSISTENCY_FRAMES, -1), axis=1).mean())


def consistency(P, target) -> float:
    """R_cons = -(1/4) * sum_{t=0..3} ||P_target_t - P_t||_2 over flattened 45-vectors (eq. 8).

    `target` is the pose in the prompt's pose slot: (15, 3), used for all four frames, or
    (T', 15, 3) with T' >= 4, whose first four frames are used. P needs at least four frames."""
    return _consistency(_first4(P), _target4(target))


def consistency_error_mm(P, target) -> float:
    """Table metric "keyframe-consistency error": mean over the first four frames of the mean
    per-keypoint Euclidean distance to the target, in millimetres (lower is better)."""
    P4, T4 = _first4(P), _target4(target)
    return float(np.linalg.norm(T4 - P4, axis=-1).mean() * 1000.0)


# --------------------------------------------------------------------------------------------------
# SFT reward (eq. 9)


def _sft(P: np.ndarray, G: np.ndarray) -> float:
    n = min(len(P), len(G))
    return -float(np.square(P[:n] - G[:n]).sum(axis=(1, 2)).mean())


def sft(P, gt) -> float:
    """R_SFT = -(1/T) * sum_t ||P_t - G_t||_2^2 (squared norm of the 45-vector per frame, eq. 9) against
    the ground-truth clip G.

    Lengths are aligned by truncation: only the first n = min(T_generated, T_gt) frames are compared and
    the sum is divided by n. So a generated clip is neither rewarded nor penalised for its length here;
    length is left to the other terms (and the LM's end-of-motion token)."""
    return _sft(_kp(P, "sft: keypoints"), _kp(gt, "sft: ground truth"))


# --------------------------------------------------------------------------------------------------
# The GRPO objective: how the terms of eq. 10 become each completion's advantage

AGGREGATIONS = ("normalize_then_sum", "sum_then_normalize")
_STD_EPS = 1e-4  # TRL's guard against a zero standard deviation


def advantages(rewards, weights, group_size: int, aggregation: str = "normalize_then_sum",
               scale_rewards: str = "group") -> np.ndarray:
    """Each completion's GRPO advantage from its reward terms, as TRL's GRPOTrainer computes it (the loss
    weights each completion's token log-probs by it). tests/test_grpo_rewards.py checks this against TRL itself.

    `rewards`: (N, K) terms of N completions (K = 4: smooth, skeleton, consistency, sft), in consecutive groups
    of `group_size` completions of one prompt, N covering every process's completions of one generation step;
    `weights`: the K weights (TRL's `reward_weights`, `GRPORewardConfig`'s w_*). Standard deviations are sample ones
    (Bessel's correction), each plus 1e-4.
    - "normalize_then_sum" (configs/grpo.yaml): each term standardised within its group, so no term wins the
      ranking by its spread alone, weighted and summed; the sums are then standardised over the batch
      (`scale_rewards` is not used).
    - "sum_then_normalize" (TRL's default): R = the weighted sum of eq. 10, minus its group mean, divided by
      the std of R within the group ("group"), over the batch ("batch"), or by nothing ("none")."""
    r, w = np.asarray(rewards, dtype=np.float64), np.asarray(weights, dtype=np.float64)
    if r.ndim != 2 or r.shape[1] != len(w) or group_size < 2 or len(r) % group_size:
        raise MotionGenError(f"advantages: need (N, {len(w)}) rewards in groups of >= 2, got shape {r.shape} "
                             f"and group_size {group_size}")
    if aggregation == "normalize_then_sum":
        g = r.reshape(-1, group_size, r.shape[1])
        z = (g - g.mean(axis=1, keepdims=True)) / (g.std(axis=1, ddof=1, keepdims=True) + _STD_EPS)
        total = z.reshape(r.shape) @ w
        return (total - total.mean()) / (total.std(ddof=1) + _STD_EPS)
    if aggregation != "sum_then_normalize":
        raise MotionGenError(f"advantages: aggregation must be one of {', '.join(AGGREGATIONS)}, got {aggregation!r}")
    total = r @ w
    g = total.reshape(-1, group_size)
    adv = (g - g.mean(axis=1, keepdims=True)).reshape(-1)
    if scale_rewards == "group":
        return adv / (np.repeat(g.std(axis=1, ddof=1), group_size) + _STD_EPS)
    if scale_rewards == "batch":
        return adv / (total.std(ddof=1) + _STD_EPS)
    if scale_rewards == "none":
        return adv
    raise MotionGenError(f"advantages: scale_rewards must be group, batch or none, got {scale_rewards!r}")


# --------------------------------------------------------------------------------------------------
# Batched variants over lists of motions (lengths may differ)


def _per_item(values, n: int, what: str) -> list:
    """A list/tuple gives one value per motion; anything else (an array, None) is shared by all."""
    if isinstance(values, (list, tuple)):
        if len(values) != n:
            raise MotionGenError(f"{what}: got {len(values)} for {n} motion(s)")
        return list(values)
    return [values] * n


def smoothness_batch(Ps: Sequence) -> list[float]:
    return [smoothness(P) for P in Ps]


def skeleton_batch(Ps: Sequence, profile="g1", k: float = DEFAULT_SKELETON_K) -> list[float]:
    prof = _profile(profile)
    return [skeleton(P, prof, k) for P in Ps]


def consistency_error_mm_batch(Ps: Sequence, targets) -> list[float]:
    return [consistency_error_mm(P, t) for P, t in zip(Ps, _per_item(targets, len(Ps), "consistency targets"))]
