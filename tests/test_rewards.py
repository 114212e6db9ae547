"""Reward functions (paper eqs. 5-10) against values computed by hand on small arrays."""
import math

import numpy as np
import pytest

import rewards
from motiongen.core.errors import MotionGenError
from motiongen.core.profiles import SkeletonProfile, skeleton_profile
from motiongen.core.skeleton import BONE_SEGMENTS, segment_lengths
from rewards import GRPORewardConfig


def pose_with_lengths(lengths):
    """One (15, 3) pose whose six BONE_SEGMENTS have exactly the given lengths (other keypoints at 0).
    Each segment lies along one axis so its length is exact in floating point."""
    L = list(lengths)
    kp = np.zeros((15, 3))
    kp[10], kp[11] = (0, 0, 0), (L[0], 0, 0)  # left elbow-hand
    kp[13], kp[14] = (0, 1, 0), (L[1], 1, 0)  # right elbow-hand
    kp[3], kp[4] = (0, 2, 0), (L[2], 2, 0)  # left ankle-toe
    kp[7], kp[8] = (0, 3, 0), (L[3], 3, 0)  # right ankle-toe
    kp[2] = (0, 2, L[4])  # left knee above left ankle
    kp[6] = (0, 3, L[5])  # right knee above right ankle
    return kp


def test_pose_helper_matches_segment_order():
    lengths = [0.1, 0.2, 0.3, 0.4, 0.5, 0.6]
    np.testing.assert_allclose(segment_lengths(pose_with_lengths(lengths)), lengths)
    assert [s[0] for s in BONE_SEGMENTS][0] == "left_elbow_hand"


# ----------------------------------------------------------------------------- smoothness


def test_smoothness_hand_values():
    P = np.zeros((3, 15, 3))
    P[1, 0, 0] = 1.0  # step 0->1 has norm 1
    P[2, 0, 0] = 1.0
    P[2, 5, 2] = 3.0  # step 1->2 has norm 3
    assert rewards.smoothness(P) == pytest.approx(2.0)
    assert rewards.smooth_reward(P) == pytest.approx(-2.0)


def test_smoothness_constant_velocity():
    rng = np.random.default_rng(0)
    p0, v = rng.normal(size=(15, 3)), rng.normal(size=(15, 3)) * 0.01
    P = p0 + np.arange(10)[:, None, None] * v
    assert rewards.smoothness(P) == pytest.approx(np.linalg.norm(v.ravel()), rel=1e-9)
    assert rewards.smoothness(np.repeat(p0[None], 5, axis=0)) == 0.0


def constant_speed(speed, T=8):
    v = np.zeros((15, 3))
    v[0, 0] = speed  # flattened step norm == speed
    return np.arange(T)[:, None, None] * v


def test_normalized_smoothness_peaks_at_mu():
    mu, sigma = 0.08, 0.104177
    assert rewards.normalized_smoothness(constant_speed(mu)) == pytest.approx(1.0)
    for delta in (0.02, -0.02):
        assert rewards.normalized_smoothness(constant_speed(mu + delta)) == pytest.approx(math.exp(-0.02 / sigma))
    # Motionless output is not the optimum: that is the point of the normalized variant.
    still = rewards.normalized_smoothness(np.zeros((6, 15, 3)))
    assert still == pytest.approx(math.exp(-mu / sigma))
    assert still < 1.0
    assert rewards.normalized_smoothness(constant_speed(0.3), mu=0.3, sigma=0.5) == pytest.approx(1.0)


# ----------------------------------------------------------------------------- skeleton

BAND = SkeletonProfile("test", lo=np.full(6, 0.2), hi=np.full(6, 0.3), nominal=np.full(6, 0.25))


def test_skeleton_at_inside_outside_bounds():
    # at lo, at hi, inside, 1 cm below, 3 cm above, at hi
    P = pose_with_lengths([0.2, 0.3, 0.25, 0.19, 0.33, 0.3])[None]
    expected = (1 + 1 + 1 + math.exp(-100 * 0.01) + math.exp(-100 * 0.03) + 1) / 6
    assert rewards.skeleton(P, profile=BAND, k=100.0) == pytest.approx(expected, rel=1e-9)
    assert rewards.skeleton(P, profile=BAND, k=10.0) == pytest.approx(
        (4 + math.exp(-0.1) + math.exp(-0.3)) / 6, rel=1e-9
    )
    assert rewards.skeleton(pose_with_lengths([0.2] * 6)[None], profile=BAND) == 1.0


def test_skeleton_mean_over_frames_and_g1_profile():
    P = np.stack([pose_with_lengths([0.25] * 6), pose_with_lengths([0.35] * 6)])
    assert rewards.skeleton(P, profile=BAND, k=100.0) == pytest.approx((1 + math.exp(-5)) / 2, rel=1e-9)
    g1 = skeleton_profile("g1")
    assert rewards.skeleton(pose_with_lengths(g1.nominal)[None]) == 1.0
    assert rewards.skeleton(pose_with_lengths(g1.hi)[None]) == 1.0
    off = pose_with_lengths(g1.hi + 0.02)[None]
    assert rewards.skeleton(off) == pytest.approx(math.exp(-100 * 0.02), rel=1e-6)
    # The humanml3d profile is human-scale: G1 lengths fall outside it.
    assert rewards.skeleton(pose_with_lengths(g1.nominal)[None], profile="humanml3d") < 0.5


# ----------------------------------------------------------------------------- consistency


def test_consistency_with_single_pose_target():
    rng = np.random.default_rng(1)
    target = rng.normal(size=(15, 3))
    P = np.repeat(target[None], 6, axis=0)
    for t in range(4):
        P[t, 3, 1] += t  # frame t is off by t along one coordinate
    P[4:] += 100.0  # frames after the first four do not count
    assert rewards.consistency(P, target) == pytest.approx(-(0 + 1 + 2 + 3) / 4)


def test_consistency_with_four_frame_target_and_error_mm():
    rng = np.random.default_rng(2)
    target = rng.normal(size=(4, 15, 3))
    P = target.copy()
    P[:, :, 0] += 0.001 * np.arange(4)[:, None]  # every keypoint t mm off at frame t
    # Per-frame 45-vector error: sqrt(15) * t mm.
    assert rewards.consistency(P, target) == pytest.approx(-math.sqrt(15) * 0.0015, rel=1e-9)
    assert rewards.consistency_error_mm(P, target) == pytest.approx(1.5, rel=1e-9)
    assert rewards.consistency_error_mm(P, target[0]) == pytest.approx(
        np.mean([np.linalg.norm(P[t] - target[0], axis=-1).mean() for t in range(4)]) * 1000
    )
    # A longer target motion: only its first four frames are used.
    longer = np.concatenate([target, target[:2] + 5.0])
    assert rewards.consistency(P, longer) == pytest.approx(rewards.consistency(P, target))


# ----------------------------------------------------------------------------- SFT


def test_sft_hand_values_and_length_alignment():
    gt = np.zeros((3, 15, 3))
    P = np.zeros((5, 15, 3))
    P[0, 0, 0] = 1.0  # squared error 1
    P[1, 2, 1] = 2.0  # squared error 4
    P[3:] = 50.0  # beyond the ground truth's length: ignored
    assert rewards.sft(P, gt) == pytest.approx(-5 / 3)
    # Symmetric in which clip is longer.
    assert rewards.sft(gt, P) == pytest.approx(-5 / 3)
    assert rewards.sft(gt, gt) == 0.0


# ----------------------------------------------------------------------------- GRPO objective / config / batch


def test_advantages_by_hand():
    """Two groups of two completions (a sample std of two values is |a - b| / sqrt(2)); TRL's own computation is
    checked against `advantages` in tests/test_grpo_rewards.py."""
    r = np.array([[1.0, 10.0], [3.0, 10.0], [0.0, 0.0], [0.0, 4.0]])
    s2, eps = math.sqrt(2), 1e-4
    # sum_then_normalize: R = r @ w = [11, 13, 0, 4]; group means 12 and 2; group stds sqrt(2) and 2 sqrt(2)
    group = rewards.advantages(r, [1.0, 1.0], 2, "sum_then_normalize", "group")
    np.testing.assert_allclose(group, [-1 / (s2 + eps), 1 / (s2 + eps), -2 / (2 * s2 + eps), 2 / (2 * s2 + eps)])
    np.testing.assert_allclose(rewards.advantages(r, [1.0, 1.0], 2, "sum_then_normalize", "none"), [-1, 1, -2, 2])
    # normalize_then_sum: each term standardised in its group first, so a constant term adds nothing and the
    # spread of a term does not set its influence: both groups come out the same
    z1, z2 = 1 / (s2 + eps), 2 / (2 * s2 + eps)  # deviations +-1 and +-2 over their group's std
    total = np.array([-z1, z1, -z2, z2])  # term 1 in group 1, term 2 in group 2; the constant terms give 0
    expected = (total - total.mean()) / (total.std(ddof=1) + eps)
    np.testing.assert_allclose(rewards.advantages(r, [1.0, 1.0], 2), expected)
    scaled = r * [100.0, 0.1]  # rescaling a term leaves normalize_then_sum unchanged (up to the 1e-4 guard)
    np.testing.assert_allclose(rewards.advantages(scaled, [1.0, 1.0], 2), expected, rtol=1e-3)
    with pytest.raises(MotionGenError, match="groups"):
        rewards.advantages(r, [1.0, 1.0], 3)
    with pytest.raises(MotionGenError, match="aggregation"):
        rewards.advantages(r, [1.0, 1.0], 2, "sum")
    with pytest.raises(MotionGenError, match="scale_rewards"):
        rewards.advantages(r, [1.0, 1.0], 2, "sum_then_normalize", "std")


def test_batch_variants_match_singles():
    rng = np.random.default_rng(4)
    Ps = [rng.normal(size=(T, 15, 3)) * 0.05 for T in (4, 7, 12)]
    target = rng.normal(size=(15, 3)) * 0.05
    assert rewards.smoothness_batch(Ps) == [rewards.smoothness(P) for P in Ps]
    assert rewards.skeleton_batch(Ps) == [rewards.skeleton(P) for P in Ps]
    assert rewards.consistency_error_mm_batch(Ps, target) == [rewards.consistency_error_mm(P, target) for P in Ps]
    per_item = [P[:4] for P in Ps]
    assert rewards.consistency_error_mm_batch(Ps, per_item) == [0.0, 0.0, 0.0]
    assert all(isinstance(v, float) for v in rewards.skeleton_batch(Ps))
    with pytest.raises(MotionGenError, match="2 for 3"):
        rewards.consistency_error_mm_batch(Ps, [target, target])


def test_reward_config_validation():
    assert GRPORewardConfig(w_sft=0.5).w_sft == 0.5
    with pytest.raises(MotionGenError, match="smooth_variant"):
        GRPORewardConfig(smooth_variant="fancy")
    with pytest.raises(MotionGenError, match="sigma"):
        GRPORewardConfig(sigma=0.0)
    with pytest.raises(MotionGenError, match="k must be"):
        GRPORewardConfig(k=-1.0)


# ----------------------------------------------------------------------------- bad inputs


@pytest.mark.parametrize("fn", [rewards.smoothness, rewards.smooth_reward, rewards.normalized_smoothness,
                                rewards.skeleton])
def test_bad_motions_rejected(fn):
    good = np.zeros((5, 15, 3))
    nan = good.copy()
    nan[2, 3, 1] = np.nan
    for bad, msg in [(nan, "NaN"), (np.zeros((5, 14, 3)), "shape"), (np.zeros((15, 3)), "shape"),
                     ([["a"]], "numeric")]:
        with pytest.raises(MotionGenError, match=msg):
            fn(bad)


def test_bad_inputs_rejected_per_term():
    good = np.zeros((5, 15, 3))
    with pytest.raises(MotionGenError, match="at least 2"):
        rewards.smoothness(np.zeros((1, 15, 3)))
    with pytest.raises(MotionGenError, match="at least 4"):
        rewards.consistency(np.zeros((3, 15, 3)), np.zeros((15, 3)))
    with pytest.raises(MotionGenError, match="consistency target"):
        rewards.consistency(good, np.zeros((14, 3)))
    with pytest.raises(MotionGenError, match="at least 4"):
        rewards.consistency(good, np.zeros((2, 15, 3)))
    with pytest.raises(MotionGenError, match="NaN"):
        rewards.consistency(good, np.full((15, 3), np.nan))
    with pytest.raises(MotionGenError, match="ground truth"):
        rewards.sft(good, np.zeros((5, 15, 2)))
    with pytest.raises(MotionGenError, match="inf"):
        rewards.sft(good, np.full((5, 15, 3), np.inf))
    with pytest.raises(MotionGenError, match="unknown skeleton profile"):
        rewards.skeleton(good, profile="h1")
    with pytest.raises(MotionGenError, match="k must be"):
        rewards.skeleton(good, k=-1.0)
