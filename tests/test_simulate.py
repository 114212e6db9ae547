"""Closed loop (`motiongen generate --simulate`): each command starts from the robot's simulated pose."""
import json

import numpy as np
import pytest

from motiongen.apps.cli import main


class RecordingGenerator:
    """Stands in for MotionGenerator: a fixed 30-frame motion placed at the given pose; records its calls."""

    def __init__(self):
        from motiongen.core.robot import stand_keypoints

        self.calls = []
        self.stand = stand_keypoints()

    def generate(self, text, start_pose=None, seed=0, **kw):
        from motiongen.apps.generate import GenerationResult

        self.calls.append({"text": text, "start_pose": None if start_pose is None else np.array(start_pose),
                           "seed": seed})
        base = self.stand if start_pose is None else np.asarray(start_pose, np.float32)
        kp = np.repeat(base[None], 30, axis=0) + np.float32(0.003)  # 3 mm off the pose in every coordinate
        return GenerationResult(kp.astype(np.float32), [text], np.array([[0, 30]]), np.zeros((0, 5), np.int64))


def _hand_made_state():
    """The stand pose, moved to (0.7, -0.2) and turned 90 degrees, left knee bent: a state no motion ended in."""
    from motiongen.core.robot import g1_kinematics
    from tracker.env import build_sim_spec

    m = build_sim_spec(0.004).compile()
    kin = g1_kinematics()
    q = kin.stand_joint_pos.copy()
    q[kin.joint_index("left_knee")] += 0.4
    qpos = np.zeros(m.nq)
    qpos[0:3] = [0.7, -0.2, 0.76]
    qpos[3:7] = [np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)]
    qpos[kin.qpos_adr] = q
    state = np.zeros(1 + m.nq + m.nv + m.na)
    state[1:1 + m.nq] = qpos
    return state, q, qpos


def test_simulated_pose_reaches_the_next_pose_slot(monkeypatch):
    import tracker.track as track
    from motiongen.core.robot import g1_kinematics
    from motiongen.apps.simulate import simulate_command
    from rewards import consistency_error_mm

    state, q, qpos = _hand_made_state()
    calls = []

    def fake_track(motion, init_state=None, init_action=None, **kw):
        calls.append(init_state)
        return ({"mode": "policy", "policy": "fake", "fell": False, "fall_time_s": None, "mpjpe_mean_m": 0.02},
                {"sim_qpos": np.zeros((10, len(qpos))), "final_state": state, "final_action": np.full(29, 0.1),
                 "rate": 50.0})

    monkeypatch.setattr(track, "track_motion", fake_track)
    gen = RecordingGenerator()
    res, extras = simulate_command(gen, "wave then squat", seed=5)
    assert [c["text"] for c in gen.calls] == ["wave", "squat"]
    assert gen.calls[0]["start_pose"] is None  # the robot starts standing
    # The second command's pose slot holds the keypoints of the simulated state (MuJoCo's own site positions).
    import mujoco

    kin = g1_kinematics()
    d = mujoco.MjData(kin.model)
    d.qpos[:] = qpos
    mujoco.mj_kinematics(kin.model, d)
    np.testing.assert_allclose(gen.calls[1]["start_pose"], d.site_xpos[kin.site_ids], atol=1e-5)
    # ... the second tracking starts from that state, and the seeds are those of a kinematic generate.
    assert calls[0] is None and calls[1] is state
    assert [c["seed"] for c in gen.calls] == [5, 5 + 1000003]
    # Transition error: first-four-frame error of the new motion to the robot's pose (3 mm per axis here).
    assert res["steps"][0]["transition_error_mm"] is None
    assert res["steps"][1]["transition_error_mm"] == pytest.approx(np.sqrt(3) * 3.0, rel=1e-3)
    assert res["steps"][1]["transition_error_mm"] == pytest.approx(
        consistency_error_mm(RecordingGenerator().generate("x", gen.calls[1]["start_pose"]).keypoints,
                             gen.calls[1]["start_pose"]))
    assert not res["fell"] and res["steps_executed"] == 2 and len(extras["captions"]) == 60


def test_a_fall_ends_the_sequence_and_is_reported(monkeypatch):
    import tracker.track as track
    from motiongen.apps.simulate import simulate_command, summary_line

    state, _, qpos = _hand_made_state()

    def falls_second(motion, init_state=None, **kw):
        fell = init_state is not None
        return ({"mode": "replay", "policy": None, "fell": fell, "fall_time_s": 0.6 if fell else None,
                 "mpjpe_mean_m": 0.3 if fell else 0.02},
                {"sim_qpos": np.zeros((5, len(qpos))), "final_state": state, "final_action": np.zeros(29), "rate": 50.0})

    monkeypatch.setattr(track, "track_motion", falls_second)
    gen = RecordingGenerator()
    res, _ = simulate_command(gen, "wave, squat and then bow", replay=True)
    assert len(gen.calls) == 2  # the third step is never generated
    assert res["fell"] and res["fell_at"]["step"] == 1 and res["fell_at"]["time_s"] == pytest.approx(29 / 20 + 0.6)
    assert res["steps"][1]["fell_at_transition"] and res["steps_executed"] == 1
    assert summary_line(res).startswith("the robot fell in step 2/3 ('squat'), 0.60 s into it")


def test_two_command_simulate_cli_on_tiny_models(tiny_corpus, tmp_path_factory, tmp_path, capsys):
    from lm_testing import train_tiny

    _, lm = train_tiny(tmp_path_factory.mktemp("sim"), tiny_corpus, lm_steps=10)
    out, js = tmp_path / "m.npz", tmp_path / "r.json"
    rc = main(["generate", "wave then squat", "--model", str(lm), "--simulate", "--replay", "--out", str(out),
               "--json", str(js)])
    printed = capsys.readouterr().out
    assert rc == 0
    res = json.loads(js.read_text())
    assert res["steps_planned"] == ["wave", "squat"] and res["mode"] == "replay"
    assert 1 <= len(res["steps"]) <= 2 and res["fell"] == any(s["fell"] for s in res["steps"])
    for s in res["steps"]:
        assert set(s) >= {"text", "fell", "fall_time_s", "tracking_error_m", "transition_error_mm", "frames"}
        assert isinstance(s["fell"], bool) and (s["fall_time_s"] is None) == (not s["fell"])
        assert s["tracking_error_m"] is None or s["tracking_error_m"] >= 0
    if len(res["steps"]) == 2:
        assert res["steps"][1]["transition_error_mm"] > 0
    z = np.load(out)
    assert z["keypoints"].shape == (sum(s["frames"] for s in res["steps"]), 15, 3)
    assert ("fell in step" in printed) == res["fell"] and printed.strip().splitlines()[-1].startswith("the robot")
    # the closed-loop flags need --simulate
    assert main(["generate", "wave", "--model", str(lm), "--video", str(tmp_path / "v.mp4")]) == 2
