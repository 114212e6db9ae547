import mujoco
import numpy as np
import pytest

from motiongen.core.errors import MotionGenError
from motiongen.core.robot import (
    LegIK, NUM_JOINTS, SITE_PREFIX, g1_kinematics, g1_segment_lengths, load_g1_model, menagerie_scene_path, stand_keypoints,
)
from motiongen.core.profiles import skeleton_profile
from motiongen.core.skeleton import (
    BONE_SEGMENTS, KEYPOINT_NAMES, PARTS, check_keypoints, check_plausible_keypoints, segment_lengths,
)


def test_keypoint_order_parts_and_segments():
    assert KEYPOINT_NAMES == (
        "pelvis", "left_hip", "left_knee", "left_ankle", "left_toe", "right_hip", "right_knee", "right_ankle",
        "right_toe", "left_shoulder", "left_elbow", "left_hand", "right_shoulder", "right_elbow", "right_hand")
    assert list(PARTS) == ["torso", "left_leg", "right_leg", "left_arm", "right_arm"]
    assert sorted(i for p in PARTS.values() for i in p) == list(range(15))
    assert [(i, j) for _, i, j in BONE_SEGMENTS] == [(10, 11), (13, 14), (3, 4), (7, 8), (2, 3), (6, 7)]


def test_profiles():
    g1 = skeleton_profile("g1")
    # Oracle independent of our FK: MuJoCo's own site positions in the stand keyframe.
    m = load_g1_model()
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, "stand"))
    mujoco.mj_kinematics(m, d)
    x = d.site_xpos[[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, SITE_PREFIX + n) for n in KEYPOINT_NAMES]]
    np.testing.assert_allclose(g1.nominal, [np.linalg.norm(x[i] - x[j]) for _, i, j in BONE_SEGMENTS], atol=1e-6)
    # ... and the G1's published geometry: the forearm-to-hand, ankle-to-toe and knee-to-ankle-pitch spans.
    np.testing.assert_allclose(g1.nominal, [0.2542, 0.2542, 0.1356, 0.1356, 0.3000, 0.3000], atol=2e-4)
    np.testing.assert_allclose(segment_lengths(stand_keypoints()), g1_segment_lengths(), atol=1e-6)
    assert np.all(g1.hi - g1.lo > 0)
    h = skeleton_profile("humanml3d")
    np.testing.assert_allclose(h.lo[:2], 0.26)
    np.testing.assert_allclose(h.hi[4:], 0.44)
    with pytest.raises(MotionGenError, match="unknown skeleton profile"):
        skeleton_profile("smpl")


def test_check_keypoints_rejects_bad_input():
    with pytest.raises(MotionGenError, match="shape"):
        check_keypoints(np.zeros((10, 14, 3)))
    bad = np.zeros((5, 15, 3))
    bad[2, 3, 1] = np.nan
    with pytest.raises(MotionGenError, match="NaN"):
        check_keypoints(bad)
    assert check_keypoints(np.zeros((3, 15, 3))).dtype == np.float32


def test_implausible_keypoints_are_one_line_errors():
    stand = np.repeat(stand_keypoints()[None], 4, axis=0)
    assert np.array_equal(check_plausible_keypoints(stand), stand.astype(np.float32))
    for scale, match in ((1e6, "from the origin"), (1e-3, "bone is"), (10.0, "bone is")):
        with pytest.raises(MotionGenError, match=match) as err:
            check_plausible_keypoints(stand * scale, "m.npz keypoints")
        assert "\n" not in str(err.value) and str(err.value).startswith("m.npz keypoints")
    far = stand + np.array([600.0, 0.0, 0.0])  # a body, but far beyond any room or field
    with pytest.raises(MotionGenError, match="from the origin"):
        check_plausible_keypoints(far)


def test_model_has_sites_added_programmatically():
    m = load_g1_model()
    for name in KEYPOINT_NAMES:
        assert mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, SITE_PREFIX + name) >= 0
    assert SITE_PREFIX not in menagerie_scene_path().with_name("g1.xml").read_text()  # package XML untouched
    sim = load_g1_model(sim=True)
    assert sim.nu == NUM_JOINTS
    assert mujoco.mj_name2id(sim, mujoco.mjtObj.mjOBJ_SITE, SITE_PREFIX + "left_toe") >= 0


def test_batched_fk_matches_mujoco():
    kin = g1_kinematics()
    m = kin.model
    d = mujoco.MjData(m)
    rng = np.random.default_rng(0)
    n = 20
    q = rng.uniform(kin.lower, kin.upper, (n, NUM_JOINTS))
    rp = rng.normal(size=(n, 3))
    rq = rng.normal(size=(n, 4))
    rq /= np.linalg.norm(rq, axis=1, keepdims=True)
    kp = kin.keypoints(q, rp, rq)
    assert kp.shape == (n, 15, 3) and kp.dtype == np.float32
    for i in range(n):
        d.qpos[:] = kin.qpos(q[i], rp[i], rq[i])[0]
        mujoco.mj_kinematics(m, d)
        np.testing.assert_allclose(d.site_xpos[kin.site_ids], kp[i], atol=1e-5)


def test_joint_order_limits_and_stand():
    kin = g1_kinematics()
    assert len(kin.joint_names) == 29 and kin.joint_names[0] == "left_hip_pitch_joint"
    assert kin.joint_names[-1] == "right_wrist_yaw_joint"
    assert np.all(kin.lower < kin.upper)
    assert kin.within_limits(kin.stand_joint_pos[None]).all()
    # stand_keypoints puts the soles on the floor
    kp = stand_keypoints()
    assert abs(kp[4, 2]) < 1e-6 and abs(kp[8, 2]) < 1e-6


def test_leg_ik_recovers_joint_angles():
    kin = g1_kinematics()
    ik = LegIK(kin, "right")
    rng = np.random.default_rng(1)
    q = np.stack([rng.uniform(-0.8, 0.2, 50), rng.uniform(-0.3, 0.1, 50), rng.uniform(-0.3, 0.3, 50),
                  rng.uniform(0.2, 1.5, 50), rng.uniform(-0.6, 0.3, 50), rng.uniform(-0.2, 0.2, 50)], 1)
    p, R, _, _ = ik.fk(q)
    q2, pos_res, rot_res = ik.solve(p, R)
    # The reported residual is the real one: forward kinematics of the answer, against the target.
    p2, _, _, _ = ik.fk(q2)
    np.testing.assert_allclose(pos_res, np.linalg.norm(p2 - p, axis=-1), atol=1e-9)
    ok = (pos_res < 1e-6) & (rot_res < 1e-6)
    assert ok.mean() >= 0.95  # from a cold start, a rare target ends in a local minimum, and says so
    assert (pos_res[~ok] > 1e-3).all() or (rot_res[~ok] > 1e-3).all()
    # The leg has one solution within its limits for a reachable pose: the joint angles themselves come back.
    np.testing.assert_allclose(q2[ok], q[ok], atol=1e-5)
