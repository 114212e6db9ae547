"""Tracker: motion library, environment shapes, reward terms, terminations, IK round trip, tiny PPO run, CLI."""
import copy
import json
from pathlib import Path

import numpy as np
import pytest
import torch

from motiongen.core.errors import MotionGenError

torch.set_num_threads(1)

REPO = Path(__file__).resolve().parents[1]
TINY = REPO / "configs" / "tracker_tiny.yaml"


@pytest.fixture(scope="module")
def env(tiny_cfg):
    from tracker.train import build_env

    e = build_env(tiny_cfg)
    yield e
    e.close()


def test_motion_library_resamples_to_control_rate(env):
    ml = env.motions
    assert ml.rate == 50.0
    for c in range(ml.num_clips):
        src = len(ml.source_keypoints[c])
        assert ml.length[c] == int(np.floor((src - 1) / 20 * 50 + 1e-9)) + 1
    assert np.allclose(np.linalg.norm(ml.root_quat, axis=1), 1.0, atol=1e-9)
    # First 50 Hz frame equals the first source frame; FK keypoints match the corpus keypoints (mm level).
    kp0 = ml.keypoints[ml.start[0]]
    assert np.abs(kp0 - ml.source_keypoints[0][0]).max() < 0.01


def test_env_reset_step_shapes(env):
    obs = env.reset()
    n = env.num_envs
    assert set(obs) == {"actor", "critic"}
    assert obs["actor"].shape[0] == n and obs["critic"].shape[0] == n
    assert obs["critic"].shape[1] > obs["actor"].shape[1]
    assert obs["actor"].dtype == np.float32 and np.isfinite(obs["actor"]).all()
    # Reference-state initialisation: the simulated pose starts on the reference.
    obs, rew, done, info = env.step(np.zeros((n, 29)))
    assert rew.shape == (n,) and done.shape == (n,) and np.isfinite(rew).all()
    assert set(info["terms"]) == set(k for k, w in env.cfg["reward"]["weights"].items() if w)
    for v in info["terms"].values():
        assert v.shape == (n,)
    assert info["keypoint_error"].max() < 0.1


def test_observation_goal_is_each_future_frame_in_the_pelvis_frame(env):
    """The batched goal (all future frames in one gather) equals the per-frame formula, bit for bit in float32,
    the actor's observation is the critic's prefix, and a non-finite state still gives finite observations."""
    from motiongen.core.robot import quat_to_mat
    from tracker.motion_lib import yaw_of

    env.reset()
    rng = np.random.default_rng(3)
    for _ in range(3):
        obs, *_ = env.step(rng.uniform(-0.5, 0.5, size=(env.num_envs, 29)))
    ml, st, n = env.motions, env.state, env.num_envs
    Rm = quat_to_mat(st[:, 4:8])
    steps = env.t0 + env.episode_length_buf
    stand = env.kin.stand_joint_pos
    goal = []
    for f in env.future:
        idx = ml.index(env.clip, steps + f)
        kp = np.einsum("nij,nkj->nki", Rm.transpose(0, 2, 1), ml.keypoints[idx] - st[:, None, 1:4]).reshape(n, -1)
        dyaw = yaw_of(ml.root_quat[idx]) - yaw_of(st[:, 4:8])
        goal += [ml.joint_pos[idx] - stand, kp, ml.root_pos[idx, 2:3], np.sin(dyaw)[:, None], np.cos(dyaw)[:, None]]
    goal = np.concatenate(goal, axis=1).astype(np.float32)
    actor = obs["actor"]
    assert actor.flags.c_contiguous and np.array_equal(actor, obs["critic"][:, :actor.shape[1]])
    assert np.array_equal(actor[:, -goal.shape[1]:], goal)
    saved = env.state.copy()
    env.state[0, 8] = np.nan
    try:
        bad = env.observations()
        assert np.isfinite(bad["actor"]).all() and np.isfinite(bad["critic"]).all()
        assert np.array_equal(bad["actor"][1:], env.observations()["actor"][1:])
    finally:
        env.state[:] = saved


def _state(n=2):
    z = np.zeros((n, 29))
    kp = np.tile(np.linspace(0, 1, 45).reshape(1, 15, 3), (n, 1, 1))
    return {"joint_pos": z.copy(), "ref_joint_pos": z.copy(), "joint_vel": z.copy(), "ref_joint_vel": z.copy(),
            "keypoints": kp.copy(), "ref_keypoints": kp.copy(), "root_pos": np.zeros((n, 3)), "ref_root_pos": np.zeros((n, 3)),
            "root_quat": np.tile([1.0, 0, 0, 0], (n, 1)), "ref_root_quat": np.tile([1.0, 0, 0, 0], (n, 1)),
            "foot_force": np.tile([0.0, 0.0, 150.0], (n, 2, 1)), "foot_vel": np.zeros((n, 2, 3)),
            "foot_up_z": np.ones((n, 2)), "action": z.copy(), "last_action": z.copy(), "torque": z.copy()}


def test_imitation_kernels_are_one_on_the_reference_and_drop_with_error():
    from tracker import rewards as R

    s = _state()
    for name in ("joint_pos", "joint_vel", "keypoints", "root_pos", "root_ori"):
        assert np.allclose(R.TERMS[name](s), 1.0)
    s["joint_pos"][1] += 0.3
    s["keypoints"][1, 5] += 0.1
    s["root_quat"][1] = [np.cos(0.2), 0, 0, np.sin(0.2)]  # 0.4 rad about z
    assert R.joint_pos(s)[1] < R.joint_pos(s)[0]
    assert R.keypoints(s)[1] < 1.0 and R.keypoints(s)[0] == 1.0
    assert np.isclose(R.root_ori(s, sigma=0.4)[1], np.exp(-1.0))


def test_slipping_foot_is_penalised_flat_foot_is_not():
    from tracker import rewards as R

    s = _state()
    # env 0: both feet planted, still, flat. env 1: left foot sliding at 0.5 m/s in contact and tilted 30 deg.
    s["foot_vel"][1, 0] = [0.5, 0.0, 0.0]
    s["foot_up_z"][1, 0] = np.cos(np.deg2rad(30))
    slip, orient = R.slip(s), R.foot_orientation(s)
    assert slip[0] == 0.0 and np.isclose(slip[1], 0.25)
    assert orient[0] == 0.0 and np.isclose(orient[1], 0.5)
    # A foot moving in the air (no contact force) is not slipping.
    s["foot_force"][1, 0] = 0.0
    assert R.slip(s)[1] == 0.0
    # Stumble: a large horizontal force on one foot.
    s["foot_force"][0, 1] = [150.0, 0.0, 100.0]
    assert R.stumble(s, force=100.0).tolist() == [1.0, 0.0]


def test_terminations(env):
    env.reset()
    s = env.physics_state()
    fell, kp_fail = env._terminations(s)
    assert not fell.any() and not kp_fail.any()
    bad = {k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in s.items()}
    bad["root_pos"][0, 2] = 0.2  # pelvis on the floor
    bad["torso_up_z"][1] = np.cos(np.deg2rad(80)) if bad["ref_torso_up_z"][1] > 0.95 else -1.0
    bad["keypoints"][2, 11, 2] = 0.01  # a hand on the floor
    bad["keypoint_error"][3] = 0.5
    fell, kp_fail = env._terminations(bad)
    assert fell[:3].all() and not fell[3:].any()
    assert kp_fail[3] and not kp_fail[4:].any()


def test_failure_frequency_sampling_moves_weights(env):
    env.rho[:] = 0
    w0 = env.sampling_weights()
    assert np.allclose(w0, 1 / env.motions.num_clips)
    env._round_tries[:] = 1
    env._round_fail[:] = 0
    env._round_fail[0] = 1
    env.end_round()
    w1 = env.sampling_weights()
    assert w1[0] > w0[0] and np.isclose(w1.sum(), 1)
    assert np.isclose(env.rho[0], 1.0) and env.rho[1:].max() == 0
    env.end_round()  # no new episodes: decay only
    assert np.isclose(env.rho[0], env.cfg["sampling"]["eta"])
    env.rho[:] = 0


def test_time_bin_sampling_starts_episodes_before_the_falls(tiny_cfg):
    """A fall in bin b of clip 0 makes starts in bins b and b-1 more likely, and a start always lands in its bin;
    a run saved before the bins existed resumes with their statistics at zero."""
    import copy

    from tracker.train import build_env

    cfg = copy.deepcopy(tiny_cfg)
    cfg["env"]["sampling"]["bin_s"] = 0.2
    env = build_env(cfg, num_envs=8, randomize=False)
    try:
        c, nb = 0, int(env.bin_count[0])
        assert env.bin_steps == 10 and nb >= 3 and env.rho_bin.shape == (env.bin_count.sum(),)
        assert np.allclose(env.start_bin_weights(c), 1 / nb)
        b = nb - 1
        env._round_tries[c] = 2
        env._round_bin_fail[env.bin_start[c] + b] = 1  # one of two episodes fell in the last bin
        env.end_round()
        w = env.start_bin_weights(c)
        assert np.isclose(w.sum(), 1) and w.argmax() == b and w[b - 1] > w[0]
        assert np.isclose(env.rho_bin[env.bin_start[c] + b], 0.5) and env.rho_bin[env.bin_start[1]:].max() == 0
        starts = env._sample_starts(np.zeros(2000, dtype=np.int64))
        hi = env.motions.length[c] - 10
        assert starts.min() >= 0 and starts.max() < hi
        share = np.mean(starts // env.bin_steps == min(b, (hi - 1) // env.bin_steps))
        assert share > 1.5 / nb  # the fallen-in bin (or the last one a start may use) is preferred
        arrays, meta = env.get_run_state()
        env.rho_bin[:] = 1.0
        env.set_run_state({k: v for k, v in arrays.items() if k not in ("rho_bin", "_round_bin_fail")}, meta)
        assert env.rho_bin.max() == 0
    finally:
        env.close()


def test_ik_round_trip(tiny_corpus):
    from motiongen.data.schema import load_corpus
    from tracker.motion_lib import clips_from_split
    from tracker.retarget import retarget

    clip = clips_from_split(load_corpus(tiny_corpus)["test"], max_clips=1)[0]
    kp = clip.keypoints[:30]
    r = retarget(kp, fps=clip.fps)
    assert r.joint_pos.shape == (30, 29) and r.root_quat.shape == (30, 4) and r.residual.shape == (30, 15)
    assert r.mean_error <= 0.01
    from motiongen.core.robot import g1_kinematics

    back = g1_kinematics().keypoints(r.joint_pos, r.root_pos, r.root_quat)
    assert np.linalg.norm(back - kp, axis=-1).mean() <= 0.01
    assert g1_kinematics().within_limits(r.joint_pos, tol=1e-3).all()


def _tiny_run_cmd(tiny_cfg, tmp_path, run, iterations):
    import yaml

    cfg_file = tmp_path / "tracker.yaml"
    cfg_file.write_text(yaml.safe_dump({**tiny_cfg, "max_steps": iterations}))
    return ["motiongen", "train-tracker", "--config", str(cfg_file), "--output-dir", str(run)]


def _final_weights(run):
    from safetensors.torch import load_file

    from tracker.policy import list_checkpoints

    last = list_checkpoints(run)[-1]
    return last.name, load_file(str(last / "model.safetensors")), load_file(str(last / "optimizer.safetensors"))


def test_tiny_ppo_run_logs_and_killed_runs_resume_bit_for_bit(tiny_cfg, tmp_path):
    """SIGKILL right after a checkpoint and in the middle of writing one; the re-run ends with the same weights,
    optimiser state and SMILE state as an uninterrupted run."""
    import subprocess
    import sys

    from tracker.policy import list_checkpoints

    iters = 4
    ref = tmp_path / "ref"
    cmd = _tiny_run_cmd({**tiny_cfg, "eval_interval": 2, "eval_clips": 3}, tmp_path, ref, iters)
    driver = [sys.executable, str(REPO / "tests" / "kill_driver.py")]
    env = {**__import__("os").environ, "OMP_NUM_THREADS": "1"}
    assert subprocess.run(driver + ["--at", "999", "--when", "after", "--"] + cmd, env=env,
                          capture_output=True).returncode == 0
    cks = list_checkpoints(ref)
    assert [int(c.name.split("_")[1]) for c in cks] == [iters - 2, iters - 1]  # keep_checkpoints: 2
    assert list(ref.glob("events.out.tfevents.*"))
    prog = [json.loads(x) for x in (ref / "progress.jsonl").read_text().splitlines()]
    assert [p["iteration"] for p in prog] == list(range(iters)) + [iters - 1]
    assert any(k.startswith("Sampling/") for k in prog[-1])
    # validation success on the fixed val clips every eval_interval iterations and at the end
    assert [p["iteration"] for p in prog if "val/success_all" in p] == [0, 2, 3, 3]
    assert all(0.0 <= p["val/success_all"] <= 1.0 for p in prog if "val/success_all" in p)
    name, w_ref, o_ref = _final_weights(ref)
    for when in ("after", "during"):
        run = tmp_path / f"killed_{when}"
        rcmd = cmd[:-1] + [str(run)]
        r = subprocess.run(driver + ["--at", "2", "--when", when, "--"] + rcmd, env=env, capture_output=True)
        assert r.returncode == -9, r.stderr.decode()[-2000:]
        done = [int(c.name.split("_")[1]) for c in list_checkpoints(run)]
        assert done == ([0, 1] if when == "after" else [0])
        if when == "during":  # the half-written checkpoint sits in a hidden temporary folder
            assert list((run / "checkpoints").glob(".ckpt_000001.tmp-*"))
        r = subprocess.run(driver + ["--at", "999", "--when", "after", "--"] + rcmd, env=env, capture_output=True)
        assert r.returncode == 0, r.stderr.decode()[-2000:]
        assert b"resuming from iteration" in r.stdout
        assert not list((run / "checkpoints").glob(".ckpt_*"))  # stale temporary folders are cleaned up
        name2, w, o = _final_weights(run)
        assert name2 == name and w.keys() == w_ref.keys() and o.keys() == o_ref.keys()
        assert all(torch.equal(w[k], w_ref[k]) for k in w) and all(torch.equal(o[k], o_ref[k]) for k in o)
        st = [json.loads((p / "trainer_state.json").read_text()) for p in (list_checkpoints(ref)[-1],
                                                                           list_checkpoints(run)[-1])]
        assert st[0]["env"] == st[1]["env"] and st[0]["vec_steps"] == st[1]["vec_steps"]
        assert [json.loads(x)["iteration"] for x in (run / "progress.jsonl").read_text().splitlines()] == \
            [p["iteration"] for p in prog]


def test_policy_from_checkpoint_acts_like_the_trained_actor_and_replay_falls(tiny_cfg, tiny_corpus, tmp_path):
    from motiongen.data.schema import load_corpus
    from tracker.policy import TrackerPolicy, build_models, load_tensors, resolve_checkpoint, sub_state
    from tracker.track import track_motion
    from tracker.train import train

    run = tmp_path / "run"
    train({**tiny_cfg, "max_steps": 2}, run)
    ck = resolve_checkpoint(run)
    pol = TrackerPolicy.from_pretrained(run)
    # The loaded policy is the deterministic mean of the trained actor, normaliser included.
    actor, _ = build_models(pol.config, pol.config["obs_sizes"], 29)
    actor.load_state_dict(sub_state(load_tensors(ck), "actor"))
    obs = np.random.default_rng(0).normal(size=(5, pol.config["obs_sizes"]["actor"])).astype(np.float32)
    with torch.no_grad():
        mean = actor.mlp(actor.obs_normalizer(torch.from_numpy(obs))).numpy()
    assert np.allclose(pol({"actor": obs}), mean, atol=1e-6)
    assert not np.allclose(mean, 0.0)
    # Replay (PD on the reference joints alone) with the model's soft ankle gains cannot hold a stand: the G1
    # topples within about a second and a half (issue 13), and until then follows the reference closely.
    split = load_corpus(tiny_corpus)["train"]
    row = next(r for r in split if r["category"] == "stand")
    motion = {k: np.asarray(row[k]) for k in ("joint_pos", "root_pos", "root_quat")}
    motion.update(keypoints=np.asarray(row["keypoints"], dtype=np.float32), fps=20.0)
    rep, extras = track_motion(motion, replay=True, progress=False)
    assert rep["mode"] == "replay" and rep["fell"] and 0.3 < rep["fall_time_s"] < 2.5
    per_frame = [x for x in rep["mpjpe_per_frame_m"] if x is not None]
    assert per_frame[0] < 0.01 and per_frame[1] < 0.03 and len(per_frame) < len(motion["keypoints"])
    # The reported joint error is the mean |q - q_ref| over the simulated steps (recomputed from the trajectory).
    from motiongen.core.robot import g1_kinematics
    from tracker.motion_lib import Clip, resample_clip

    ref = resample_clip(Clip(joint_pos=motion["joint_pos"], root_pos=motion["root_pos"],
                             root_quat=motion["root_quat"], fps=20.0), 50.0)["joint_pos"]
    q = extras["sim_qpos"][:, g1_kinematics().qpos_adr]
    n = len(q)
    assert np.isclose(rep["joint_error_mean_rad"], np.abs(q - ref[1:n + 1]).mean(), rtol=1e-6)


def test_track_cli_replay_with_retargeting_and_bad_input(tiny_corpus, tmp_path, capsys):
    from motiongen.apps.cli import main
    from motiongen.data.schema import load_corpus

    row = load_corpus(tiny_corpus)["test"][0]
    path = tmp_path / "m.npz"
    np.savez(path, keypoints=np.asarray(row["keypoints"])[:20], fps=20)
    out = tmp_path / "r.json"
    assert main(["track", str(path), "--replay", "--json", str(out)]) == 0
    res = json.loads(out.read_text())
    assert res["retargeted"] and res["retarget_error_mean_m"] < 0.01
    assert {"fell", "fall_time_s", "mpjpe_mean_m", "mpjpe_per_frame_m", "joint_error_mean_rad"} <= set(res)
    bad = tmp_path / "bad.npz"
    np.savez(bad, keypoints=np.zeros((10, 14, 3)), fps=20)
    assert main(["track", str(bad), "--replay"]) == 2
    assert "bad.npz" in capsys.readouterr().err
    assert main(["track", str(path), "--policy", str(tmp_path / "nope")]) == 2


def test_export_and_video(tiny_cfg, tiny_corpus, tmp_path):
    from motiongen.data.schema import load_corpus
    from tracker.policy import TrackerPolicy, export_policy
    from tracker.track import render_video, track_motion
    from tracker.train import train

    run = tmp_path / "run"
    train({**tiny_cfg, "max_steps": 1}, run)
    out = export_policy(run, tmp_path / "release", {"note": "test"})
    man = json.loads((out / "MANIFEST.json").read_text())
    assert man["metrics"] == {"note": "test"} and "config" in man
    pol = TrackerPolicy.from_pretrained(out)
    row = load_corpus(tiny_corpus)["test"][0]
    motion = {"keypoints": np.asarray(row["keypoints"], dtype=np.float32)[:12], "fps": 20.0}
    res, extras = track_motion(motion, policy_dir=out, progress=False)
    assert res["retargeted"] and res["policy"] == str(pol.path)
    gif = render_video(tmp_path / "v.gif", motion, extras, fps_out=4, size=(96, 64), progress=False)
    import imageio.v2 as iio

    frames = iio.mimread(gif)
    dur = min(len(extras["sim_qpos"]) / extras["rate"], (len(motion["keypoints"]) - 1) / motion["fps"])
    assert len(frames) == len(np.arange(0, dur, 1 / 4)) and frames[0].shape[1] == 2 * 96
    mp4 = render_video(tmp_path / "v.mp4", motion, extras, fps_out=4, size=(96, 64), progress=False)
    assert iio.get_reader(mp4, format="FFMPEG").count_frames() == len(frames)
    with pytest.raises(MotionGenError):
        render_video(tmp_path / "v.avi", motion, extras, progress=False)


def test_track_cli_checks_outputs_first_and_keeps_the_json_when_the_video_fails(tiny_corpus, tmp_path, capsys,
                                                                             monkeypatch):
    from motiongen.apps.cli import main
    from motiongen.data.schema import load_corpus

    row = load_corpus(tiny_corpus)["test"][0]
    path = tmp_path / "m.npz"
    np.savez(path, keypoints=np.asarray(row["keypoints"])[:10], fps=20)
    import tracker.track as track

    calls = []
    monkeypatch.setattr(track, "track_motion", lambda *a, **k: calls.append(1) or ({}, {}))
    # Bad output paths fail at once, before any simulation.
    for bad in (["--video", str(tmp_path / "v.avi")], ["--json", str(tmp_path / "r.txt")],
                ["--json", str(tmp_path)], ["--video", str(path / "v.mp4")]):  # under a file, not a folder
        assert main(["track", str(path), "--replay", *bad]) == 2
    assert not calls and "error" in capsys.readouterr().err
    # Keypoints in the wrong unit stop before the IK with one line.
    np.savez(tmp_path / "big.npz", keypoints=np.asarray(row["keypoints"])[:10] * 1e6, fps=20)
    assert main(["track", str(tmp_path / "big.npz"), "--replay"]) == 2
    err = capsys.readouterr().err
    assert not calls and err.count("\n") == 1 and "are the keypoints in metres?" in err
    monkeypatch.undo()
    # A video in a folder that does not exist yet is written there (the folder is made), not refused at the end.
    out = tmp_path / "new" / "dir" / "v.gif"
    assert main(["track", str(path), "--replay", "--video", str(out), "--video-fps", "4"]) == 0
    assert out.is_file() and not list(out.parent.glob(".*"))

    def broken(*a, **k):
        raise OSError("disk full")

    monkeypatch.setattr(track, "render_video", broken)
    out = tmp_path / "r.json"
    assert main(["track", str(path), "--replay", "--json", str(out), "--video", str(tmp_path / "v.mp4")]) == 2
    res = json.loads(out.read_text())
    assert res["video_error"] == "disk full" and "mpjpe_mean_m" in res
    assert "video not written: disk full" in capsys.readouterr().err


def test_diverged_simulation_counts_as_fall(env):
    env.reset()
    v0 = 1 + env.model.nq
    env.state[0, v0 + 6:] = 1e6  # absurd joint velocities: the step diverges or stays huge
    obs, rew, done, info = env.step(np.zeros((env.num_envs, 29)))
    assert info["diverged"][0] and info["fell"][0] and done[0]
    assert np.isfinite(rew).all() and np.isfinite(obs["actor"]).all() and np.isfinite(obs["critic"]).all()
    assert not info["diverged"][1:].any()


def test_saved_run_state_resumes_exactly_in_a_new_run_folder(tiny_cfg, tmp_path):
    """--save-state / --resume-from: the run state committed at the end of a session continues bit for bit."""
    import yaml

    from motiongen.apps.cli import main
    from tracker.policy import list_checkpoints
    from tracker.train import train

    train({**tiny_cfg, "max_steps": 3}, tmp_path / "ref")
    train({**tiny_cfg, "max_steps": 2}, tmp_path / "first")
    cfg_file = tmp_path / "t.yaml"
    cfg_file.write_text(yaml.safe_dump({**tiny_cfg, "max_steps": 3}))
    base = ["train-tracker", "--config", str(cfg_file)]
    assert main(base + ["--output-dir", str(tmp_path / "first"), "--save-state", str(tmp_path / "state")]) == 0
    assert [c.name for c in list_checkpoints(tmp_path / "state")] == ["ckpt_000001"]
    assert (tmp_path / "state" / "progress.jsonl").exists()
    assert main(base + ["--output-dir", str(tmp_path / "next"), "--resume-from", str(tmp_path / "state")]) == 0
    _, w_ref, o_ref = _final_weights(tmp_path / "ref")
    name, w, o = _final_weights(tmp_path / "next")
    assert name == "ckpt_000002" and all(torch.equal(w[k], w_ref[k]) for k in w_ref)
    assert all(torch.equal(o[k], o_ref[k]) for k in o_ref)
    # a release folder (no run state) cannot seed a run
    from tracker.policy import export_policy

    rel = export_policy(tmp_path / "ref", tmp_path / "release", {})
    assert main(base + ["--output-dir", str(tmp_path / "other"), "--resume-from", str(rel)]) == 2


def test_config_keys_are_checked_and_overrides_merge_key_by_key(tiny_cfg, tiny_corpus, tmp_path):
    from tracker.env import merge_config
    from tracker.train import load_config, train

    cfg = load_config(TINY, ["env.reward.weights.slip=-0.2", "ppo.algorithm.learning_rate=5e-4",
                             f"corpus={tiny_corpus}"])
    assert cfg["env"]["reward"]["weights"]["slip"] == -0.2 and cfg["env"]["reward"]["weights"]["joint_pos"] == 0.3
    assert cfg["ppo"]["algorithm"]["learning_rate"] == 5e-4 and cfg["ppo"]["algorithm"]["num_learning_epochs"] == 1
    assert cfg["env"]["randomization"]["pool_size"] == 3 and cfg["env"]["randomization"]["friction"] == [0.8, 1.2]
    for over, key in ((["env.num_env=3"], "num_env"), (["ppo.algorithm.learnin_rate=1"], "learnin_rate"),
                      (["ppo.actor.hidden=[3]"], "hidden"), (["env.termination.max_tilt=3"], "max_tilt"),
                      (["iteration=3"], "iteration")):
        with pytest.raises(MotionGenError, match=f"unknown keys {key} "):
            load_config(TINY, over)
    bad = tmp_path / "t.yaml"
    bad.write_text("env:\n  reward:\n    weight: {slip: 1}\n")
    with pytest.raises(MotionGenError, match="env.reward: unknown keys weight "):
        load_config(bad)
    with pytest.raises(MotionGenError, match="unknown keys rewards "):
        merge_config(cfg["env"], {"rewards": {}})
    # the resume rule: a run folder whose checkpoint has other networks is an error naming the checkpoint
    train({**tiny_cfg, "max_steps": 1}, tmp_path / "run")
    other = load_config(None, {**tiny_cfg, "max_steps": 2, "ppo": {"actor": {"hidden_dims": [16, 16]}}})
    with pytest.raises(MotionGenError, match="ckpt_000000: checkpoint was trained with a different model config"):
        train(other, tmp_path / "run")
    # ...but a tighter std bound (exploration, not weights) resumes, and the next rollouts sample within it
    from tensordict import TensorDict

    from tracker.policy import TrackerPolicy

    tight = copy.deepcopy({**tiny_cfg, "max_steps": 2})
    tight["ppo"]["actor"]["distribution_cfg"]["std_range"] = [1e-6, 0.05]
    tight = load_config(None, tight)
    train(tight, tmp_path / "run")
    pol = TrackerPolicy.from_pretrained(tmp_path / "run")
    assert json.loads((pol.path / "trainer_state.json").read_text())["iteration"] == 1
    assert float(pol.actor.distribution.std_param.detach().max()) > 0.05  # the raw parameter is left alone ...
    n = pol.config["obs_sizes"]["actor"]
    pol.actor(TensorDict({"actor": torch.zeros(1, n)}, batch_size=[1]), stochastic_output=True)
    assert float(pol.actor.output_std.detach().max()) <= 0.05 + 1e-9  # ... the distribution is bounded
    np.testing.assert_allclose(pol.action_std(), pol.actor.output_std[0].detach().numpy(), rtol=1e-6)
    # the diagnostic sampling policy: the mean plus noise at that std, seeded
    obs = {"actor": np.random.default_rng(0).standard_normal((4000, n)).astype(np.float32)}
    noise = pol.sampling(seed=1)(obs) - pol(obs)
    np.testing.assert_allclose(noise.std(axis=0), pol.action_std(), rtol=0.1)
    np.testing.assert_array_equal(pol.sampling(seed=1)(obs), pol.sampling(seed=1)(obs))
    # std_schedule: the bound applies from its iteration on, and each checkpoint records the bound it resumes with
    sched = load_config(None, {**tiny_cfg, "max_steps": 3, "std_schedule": [[2, 0.05]],
                               "save_every": 1, "keep_checkpoints": 5})
    train(sched, tmp_path / "sched")
    bounds = {int(c.name[-6:]): json.loads((c / "config.json").read_text())["ppo"]["actor"]["distribution_cfg"]
              ["std_range"][1] for c in sorted((tmp_path / "sched" / "checkpoints").iterdir())}
    assert bounds[1] == 0.05 and bounds[2] == 0.05 and bounds[0] > 1.0
    assert float(TrackerPolicy.from_pretrained(tmp_path / "sched").action_std().max()) <= 0.05 + 1e-6


def test_references_are_ik_retargeted_and_extend_a_saved_run(tiny_cfg, tiny_corpus, tmp_path):
    """`motiongen references`: a corpus of the same schema whose joints come from mink IK of the keypoints (the
    `ik` source keeps the keypoints, so only the joint columns differ); extra_corpora appends its clips to the
    training library, and a run saved on the smaller library resumes on the larger one."""
    from motiongen.apps.cli import main
    from motiongen.data.schema import load_corpus
    from tracker.train import build_motions, train

    out = tmp_path / "refs"
    assert main(["references", "--corpus", str(tiny_corpus), "--out", str(out), "--sources", "ik",
                 "--max-train", "2", "--max-val", "1", "--max-test", "1", "--workers", "1"]) == 0
    src, refs = load_corpus(tiny_corpus), load_corpus(out)
    assert [len(refs[s]) for s in ("train", "val", "test")] == [2, 1, 1]
    row = refs["train"][0]
    orig = src["train"][[r["id"] for r in src["train"]].index(row["id"].removesuffix("#ik"))]
    assert row["id"].endswith("#ik") and row["category"] == orig["category"]
    np.testing.assert_array_equal(np.asarray(row["keypoints"]), np.asarray(orig["keypoints"]))
    jp, jp0 = np.asarray(row["joint_pos"]), np.asarray(orig["joint_pos"])
    assert jp.shape == jp0.shape and not np.allclose(jp, jp0, atol=1e-3)  # IK fills the free joints its own way
    assert json.loads((out / "MANIFEST.json").read_text())["summary"]["train"]["ik"]["mean_retarget_error_m"] < 0.01
    assert main(["references", "--corpus", str(tiny_corpus), "--out", str(out)]) == 2  # never overwrites
    assert main(["references", "--corpus", str(tiny_corpus), "--out", str(tmp_path / "x"), "--sources", "foo"]) == 2

    base = build_motions(tiny_cfg)
    grown = build_motions({**tiny_cfg, "extra_corpora": [str(out)]})
    assert grown.num_clips == base.num_clips + 2 and grown.ids[:base.num_clips] == base.ids
    train({**tiny_cfg, "max_steps": 2}, tmp_path / "run")
    train({**tiny_cfg, "max_steps": 3, "extra_corpora": [str(out)]}, tmp_path / "run")  # resumes, 1 more iteration
    assert [json.loads(line)["iteration"] for line in (tmp_path / "run" / "progress.jsonl").read_text().splitlines()][-1] == 2


def _stepper_cfg(tiny_cfg, stepper, **env):
    return {**tiny_cfg, "env": {**tiny_cfg["env"], "stepper": stepper, **env}}


def test_batch_stepper_steps_like_rollout_through_resets_pushes_and_set_physics_state(tiny_cfg):
    """stepper batch (a mujoco.batch.Batch holding the state rows) against mujoco.rollout on a short replay with
    pushes, automatic resets, a reset of a subset, set_physics_state and a direct write of self.state. Tolerance:
    none. The batch clears its solver warm start before every control step, as mujoco.rollout starts from a
    state, so both run the same mj_step calls on the same inputs and agree bit for bit."""
    from tracker.train import build_env

    envs = [build_env(_stepper_cfg(tiny_cfg, s, randomization={"push_interval_s": [0.1, 0.3]}))
            for s in ("rollout", "batch")]
    try:
        a, b = envs
        assert b._batch is not None and np.shares_memory(b.state, b._batch.state)
        np.testing.assert_array_equal(a.state, b.state)
        zeros = np.zeros((a.num_envs, 29))
        dones, pushes, push = 0, [], a._push
        a._push = lambda: (pushes.append(int((a.episode_length_buf >= a.next_push).sum())), push())
        for t in range(40):
            if t == 15:  # a reset of a subset (new clips, start phases and pool models) ...
                for e in envs:
                    e._reset_envs(np.array([1, 3]))
            if t == 25:  # ... an environment started where another one is, and a push written into the state
                for e in envs:
                    e.set_physics_state([2], e.state[0].copy(), actions=np.full(29, 0.1))
                    e.state[5, 1 + e.model.nq:1 + e.model.nq + 2] += 0.3
            ra, rb = a.step(zeros), b.step(zeros)
            for x, y in zip((ra[0]["actor"], ra[0]["critic"], ra[1], ra[2]), (rb[0]["actor"], rb[0]["critic"], rb[1], rb[2])):
                np.testing.assert_array_equal(x, y)
            for k in ("state", "sensordata", "foot_force", "model_idx", "clip", "t0", "next_push"):
                np.testing.assert_array_equal(getattr(a, k), getattr(b, k), err_msg=f"{k} at step {t}")
            dones += int(ra[2].sum())
        assert dones > 0 and sum(pushes) > 0
        # every simulation runs on its environment's pool model
        assert all(m is b.pool[i] for m, i in zip(b._batch.models, b.model_idx))
        # a saved run state loads into the batch (self.state is the batch's state)
        arrays, meta = b.get_run_state()
        after = b.step(zeros)
        b.set_run_state(arrays, meta)
        again = b.step(zeros)
        np.testing.assert_array_equal(after[0]["critic"], again[0]["critic"])
        np.testing.assert_array_equal(after[1], again[1])
    finally:
        for e in envs:
            e.close()
    with pytest.raises(MotionGenError, match="unknown stepper"):
        build_env(_stepper_cfg(tiny_cfg, "loop"))


def test_batch_stepper_diverged_simulation_counts_as_fall_and_restarts(tiny_cfg):
    from tracker.train import build_env

    env = build_env(_stepper_cfg(tiny_cfg, "batch"))
    try:
        v0 = 1 + env.model.nq
        env.state[0, v0 + 6:] = 1e6
        obs, rew, done, info = env.step(np.zeros((env.num_envs, 29)))
        assert info["diverged"][0] and info["fell"][0] and done[0] and not info["diverged"][1:].any()
        assert np.isfinite(rew).all() and np.isfinite(obs["critic"]).all()
        t = env.state[:, 0].copy()
        obs, rew, done, info = env.step(np.zeros((env.num_envs, 29)))  # the reset environment steps again
        assert not info["diverged"].any() and np.allclose(env.state[:, 0], t + env.ctrl_dt)
    finally:
        env.close()


def test_tiny_ppo_run_with_batch_stepper_resumes_bit_for_bit(tiny_cfg, tmp_path):
    """A run stepped by the batch, stopped after 2 of 3 iterations and re-run, ends with the weights, optimiser
    state and env state of an uninterrupted one; so does a run stopped under stepper rollout and resumed under
    batch (the saved run state is the same either way)."""
    from tracker.policy import list_checkpoints
    from tracker.train import train

    def final(run):
        last = list_checkpoints(run)[-1]
        return _final_weights(run), json.loads((last / "trainer_state.json").read_text())

    batch, roll = _stepper_cfg(tiny_cfg, "batch"), _stepper_cfg(tiny_cfg, "rollout")
    train({**batch, "max_steps": 3}, tmp_path / "ref")
    for name, first in (("stopped", batch), ("switched", roll)):
        train({**first, "max_steps": 2}, tmp_path / name)
        train({**batch, "max_steps": 3}, tmp_path / name)
        ((n_ref, w_ref, o_ref), s_ref), ((n, w, o), s) = final(tmp_path / "ref"), final(tmp_path / name)
        assert n == n_ref == "ckpt_000002" and w.keys() == w_ref.keys() and o.keys() == o_ref.keys()
        assert all(torch.equal(w[k], w_ref[k]) for k in w) and all(torch.equal(o[k], o_ref[k]) for k in o), name
        assert s["env"] == s_ref["env"] and s["vec_steps"] == s_ref["vec_steps"]


def test_stiff_gain_set_sets_kp_kd_and_implicitfast():
    import mujoco

    from tracker.env import STIFF_GAINS, apply_gains, build_sim_spec

    m = build_sim_spec(0.004).compile()
    kp0 = m.actuator_gainprm[:, 0].copy()
    apply_gains(m, "model")
    assert np.array_equal(m.actuator_gainprm[:, 0], kp0)
    apply_gains(m, "stiff")
    names = [m.joint(int(j)).name for j in m.actuator_trnid[:, 0]]
    for i, n in enumerate(names):
        kp, kd = STIFF_GAINS["support" if any(k in n for k in ("hip", "knee", "ankle", "waist")) else "other"]
        assert m.actuator_gainprm[i, 0] == kp and m.actuator_biasprm[i, 1] == -kp and m.actuator_biasprm[i, 2] == -kd
    assert sum("knee" in n for n in names) == 2 and m.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    with pytest.raises(MotionGenError, match="unknown gains"):
        apply_gains(m, "soft")


def test_armature_gains_are_beyondmimics_and_set_the_action_scale(tiny_cfg):
    import mujoco

    from tracker.env import TrackingEnv, apply_gains, build_sim_spec, merge_config
    from tracker.train import build_motions

    m = build_sim_spec(0.004).compile()
    apply_gains(m, "armature")
    kp = {m.joint(int(j)).name: (m.actuator_gainprm[i, 0], -m.actuator_biasprm[i, 2])
          for i, j in enumerate(m.actuator_trnid[:, 0])}
    # the shared field facts' table: 7520-14 40.2 / 2.56, 7520-22 99.1 / 6.31, 2x5020 28.5 / 1.81, 5020 14.3 / 0.91
    for joint, (p, d) in {"left_hip_pitch_joint": (40.2, 2.56), "right_knee_joint": (99.1, 6.31),
                          "left_ankle_roll_joint": (28.5, 1.81), "waist_pitch_joint": (28.5, 1.81),
                          "right_elbow_joint": (14.3, 0.91), "left_wrist_yaw_joint": (16.8, 1.07)}.items():
        assert kp[joint][0] == pytest.approx(p, abs=0.05) and kp[joint][1] == pytest.approx(d, abs=0.005)
        assert -m.actuator_biasprm[list(kp).index(joint), 1] == kp[joint][0]
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    env = TrackingEnv(merge_config(tiny_cfg["env"], {"gains": "armature", "action_scale_mode": "effort"}),
                      build_motions(tiny_cfg), num_envs=1, randomize=False)
    assert np.allclose(env.action_scale, np.minimum(0.25 * env.effort / env.kp_gain, 1.0))
    assert env.kp_gain[list(kp).index("left_ankle_roll_joint")] == pytest.approx(28.5, abs=0.05)
    env.close()
    # "ankles": the armature gains on the four ankle joints, the MJCF's everywhere else
    plain, ank = build_sim_spec(0.004).compile(), build_sim_spec(0.004).compile()
    apply_gains(ank, "ankles")
    for i, j in enumerate(ank.actuator_trnid[:, 0]):
        name = ank.joint(int(j)).name
        src = m if "ankle" in name else plain
        assert ank.actuator_gainprm[i, 0] == src.actuator_gainprm[i, 0]
        assert ank.actuator_biasprm[i, 1] == -ank.actuator_gainprm[i, 0]
        assert ank.actuator_biasprm[i, 2] == src.actuator_biasprm[i, 2]
    assert ank.actuator_gainprm[list(kp).index("left_ankle_roll_joint"), 0] == pytest.approx(28.5, abs=0.05)
    assert ank.actuator_gainprm[list(kp).index("left_knee_joint"), 0] == 75.0
    assert ank.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST


def test_observation_terms_have_names_and_the_checkpoint_records_them(env, tiny_cfg, tmp_path):
    from tracker.env import OBSERVATION_TERMS
    from tracker.policy import TrackerPolicy
    from tracker.train import train

    obs = env.observations()
    layout = env.observation_layout()
    assert [d["name"] for d in layout] == [t.name for t in OBSERVATION_TERMS]
    actor = [d for d in layout if d["group"] == "actor"]
    assert layout[:len(actor)] == actor  # the actor's parts are the critic's prefix
    assert sum(d["size"] for d in actor) == obs["actor"].shape[1]
    assert sum(d["size"] for d in layout) == obs["critic"].shape[1]
    gravity = next(d for d in layout if d["name"] == "gravity")
    assert gravity["size"] == 3 and np.allclose(np.linalg.norm(obs["actor"][:, :3], axis=1), 1.0, atol=1e-5)
    run = tmp_path / "run"
    train({**tiny_cfg, "max_steps": 1}, run)
    ckpt = sorted((run / "checkpoints").iterdir())[-1]
    assert json.loads((ckpt / "config.json").read_text())["obs_layout"] == layout
    pol = TrackerPolicy.from_pretrained(ckpt)
    pol.check_layout(layout)
    with pytest.raises(MotionGenError, match="another observation layout"):
        pol.check_layout(layout[:-1] + [{**layout[-1], "name": "renamed"}])
    TrackerPolicy.from_pretrained(REPO / "checkpoints" / "tracker").check_layout(layout)  # shipped: not recorded


def test_assistive_force_holds_the_replay_up_and_its_schedule_anneals(tiny_cfg):
    """The assist (env.assist, scale set by the trainer's assist_schedule) pulls the pelvis to its reference: PD
    replay with zero actions of a walk is cut short (fall or tracking error) within ~1.5 s without it and tracks 3 s
    with it; the schedule is linear and held."""
    from tracker.train import assist_scale_at, build_env

    falls = {}
    for scale in (0.0, 1.0):
        e = build_env(tiny_cfg, randomize=False)
        e.set_fixed_clips(np.zeros(e.num_envs, dtype=np.int64))
        e.reset()
        e.assist_scale = scale
        fell = np.zeros(e.num_envs, dtype=bool)
        for _ in range(150):  # 3 s of a 7 s walk
            _, _, done, info = e.step(np.zeros((e.num_envs, 29)))
            fell |= done & ~info["time_out"]
            if fell.all():
                break
        falls[scale] = int(fell.sum())
        e.close()
    assert falls[0.0] == e.num_envs and falls[1.0] == 0, falls
    assert assist_scale_at([], 10) == 0.0
    sched = [[0, 1.0], [100, 0.0]]
    assert assist_scale_at(sched, 0) == 1.0 and assist_scale_at(sched, 50) == 0.5 and assist_scale_at(sched, 500) == 0.0
    with pytest.raises(MotionGenError, match="assist_schedule"):
        assist_scale_at([[0, -1.0]], 0)
    with pytest.raises(MotionGenError, match="assist_schedule"):
        assist_scale_at([0.5], 0)
