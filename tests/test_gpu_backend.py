"""GPU backend (issue 26): motion export, the MuJoCo Warp stepper on Warp's CPU device, a two-iteration training
run through it, and the policy it trains evaluated on the CPU env and run by `motiongen track` without the extra.

The Warp tests need the gpu extra (`pip install -e ".[gpu]"`) and are skipped without it; the export tests do not.
"""
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from motiongen.core.errors import MotionGenError

torch.set_num_threads(1)

REPO = Path(__file__).resolve().parents[1]
# mjlab's G1 (src/mjlab/asset_zoo/robots/unitree_g1/xmls/g1.xml, mujocolab/mjlab@0eda4e7): its bodies and hinge
# joints in MuJoCo order, which its motion files index
_SIDE = ("hip_pitch", "hip_roll", "hip_yaw", "knee", "ankle_pitch", "ankle_roll")
_ARM = ("shoulder_pitch", "shoulder_roll", "shoulder_yaw", "elbow", "wrist_roll", "wrist_pitch", "wrist_yaw")
MJLAB_G1_BODIES = (["pelvis"] + [f"{s}_{j}_link" for s in ("left", "right") for j in _SIDE]
                   + ["waist_yaw_link", "waist_roll_link", "torso_link"]
                   + [f"{s}_{j}_link" for s in ("left", "right") for j in _ARM])
MJLAB_G1_JOINTS = ([f"{s}_{j}_joint" for s in ("left", "right") for j in _SIDE]
                   + ["waist_yaw_joint", "waist_roll_joint", "waist_pitch_joint"]
                   + [f"{s}_{j}_joint" for s in ("left", "right") for j in _ARM])
NO_EXTRA = "the gpu extra is not installed (pip install -e \".[gpu]\": mujoco-warp, warp-lang)"


def _has_warp() -> bool:
    try:
        import mujoco_warp  # noqa: F401
        import warp  # noqa: F401
    except ImportError:
        return False
    return True


needs_warp = pytest.mark.skipif(not _has_warp(), reason=NO_EXTRA)


def _warp_cfg(cfg, **env):
    return {**cfg, "env": {**cfg["env"], "stepper": "warp", "warp_device": "cpu", **env}}


def _cli(*args, block_warp=False, timeout=900):
    """`motiongen ...` of this checkout in a subprocess; block_warp: as on a machine without the gpu extra."""
    pre = "import sys; sys.modules['warp'] = sys.modules['mujoco_warp'] = None; " if block_warp else "import sys; "
    code = pre + "from motiongen.apps.cli import main; sys.exit(main(sys.argv[1:]))"
    return subprocess.run([sys.executable, "-c", code, *map(str, args)], cwd=REPO, capture_output=True, text=True,
                          timeout=timeout, env={**__import__("os").environ, "OMP_NUM_THREADS": "1"})


# ------------------------------------------------------------------------------------------ export-motions
def test_exported_motions_reproduce_our_fk_keypoints(tiny_corpus, tmp_path):
    """Each exported file, put back into MuJoCo (root from body 0, joints from joint_pos, mj_kinematics), gives the
    exported body poses and, at the keypoint sites, the corpus' own keypoints at the frames where 50 Hz meets
    20 fps; velocities are the finite differences of the poses (the pelvis' angular velocity the world-frame form
    of the motion library's body-frame one)."""
    import mujoco

    from motiongen.data.schema import load_corpus
    from motiongen.core.robot import G1Kinematics, keypoint_site_ids
    from motiongen.core.skeleton import NUM_KEYPOINTS
    from tracker.env import build_sim_spec
    from tracker.export_motions import MOTION_KEYS
    from tracker.motion_lib import MotionLibrary, clips_from_split

    out = tmp_path / "motions"
    r = _cli("export-motions", tiny_corpus, "--split", "val", "--max-clips", "4", "--out", out)
    assert r.returncode == 0, r.stderr[-2000:]
    index = json.loads((out / "index.json").read_text())
    assert len(index["files"]) == 4 and index["fps"] == 50.0
    m = build_sim_spec(0.004).compile()
    d = mujoco.MjData(m)
    sites = keypoint_site_ids(m)
    rows = {row["id"]: row for row in load_corpus(tiny_corpus)["val"]}
    lib = MotionLibrary.from_clips(clips_from_split(load_corpus(tiny_corpus)["val"], max_clips=4, seed=0), 50.0,
                                   G1Kinematics(m))
    worst = {"body": 0.0, "site": 0.0, "corpus": 0.0}
    for i, f in enumerate(index["files"]):
        z = np.load(out / f["file"], allow_pickle=False)
        assert set(MOTION_KEYS) <= set(z.files) and float(z["fps"]) == 50.0
        T = len(z["joint_pos"])
        assert T == f["frames"] == lib.length[i] and z["joint_pos"].shape == z["joint_vel"].shape == (T, 29)
        for k in ("body_pos_w", "body_lin_vel_w", "body_ang_vel_w"):
            assert z[k].shape == (T, m.nbody - 1, 3) and z[k].dtype == np.float32
        # bodies in MuJoCo's depth-first order: the model's own body names, every parent before its children
        assert list(z["body_names"]) == [m.body(b).name for b in range(1, m.nbody)] == MJLAB_G1_BODIES
        assert list(z["joint_names"]) == MJLAB_G1_JOINTS
        assert all(m.body_parentid[b] < b for b in range(1, m.nbody))
        assert np.allclose(np.linalg.norm(z["body_quat_w"], axis=-1), 1.0, atol=1e-5)
        for t in range(T):
            d.qpos[:3], d.qpos[3:7], d.qpos[7:] = z["body_pos_w"][t, 0], z["body_quat_w"][t, 0], z["joint_pos"][t]
            mujoco.mj_kinematics(m, d)
            worst["body"] = max(worst["body"], np.abs(d.xpos[1:] - z["body_pos_w"][t]).max())
            q = d.xquat[1:] * np.where(d.xquat[1:, :1] < 0, -1, 1)
            assert np.abs(q - z["body_quat_w"][t]).max() < 1e-4
            worst["site"] = max(worst["site"], np.abs(d.site_xpos[sites] - z["keypoints"][t]).max())
        src = np.asarray(rows[f["id"]]["keypoints"])
        k = np.arange(0, len(src), 2)
        k = k[k * 5 // 2 < T]  # frame k at 20 fps is frame 2.5 k at 50 Hz
        assert z["keypoints"].shape == (T, NUM_KEYPOINTS, 3)
        worst["corpus"] = max(worst["corpus"], np.abs(z["keypoints"][k * 5 // 2] - src[k]).max())
        np.testing.assert_allclose(z["body_lin_vel_w"][:-1], np.diff(z["body_pos_w"], axis=0) * 50.0, atol=2e-3)
        R = mujoco_quat_mats(z["body_quat_w"][:, 0])
        pelvis_w = np.einsum("tij,tj->ti", R, lib.root_ang_vel[lib.start[i]:lib.start[i] + T])
        np.testing.assert_allclose(z["body_ang_vel_w"][:, 0], pelvis_w, atol=1e-3)
    print("export FK check, worst abs error (m):", worst)
    assert worst["body"] < 1e-5 and worst["site"] < 1e-5 and worst["corpus"] < 1e-5
    # bad input: one line naming the problem
    r = _cli("export-motions", tmp_path / "nope", "--out", tmp_path / "m2")
    assert r.returncode == 2 and "nope not found" in r.stderr


def mujoco_quat_mats(q):
    from motiongen.core.robot import quat_to_mat

    return quat_to_mat(np.asarray(q, dtype=np.float64))


def test_warp_stepper_without_the_extra_is_a_one_line_error(tiny_cfg, monkeypatch):
    from tracker.train import build_env

    monkeypatch.setitem(sys.modules, "mujoco_warp", None)  # import fails, as without the extra
    with pytest.raises(MotionGenError, match=r"needs the gpu extra .*pip install -e \"\.\[gpu\]\""):
        build_env(_warp_cfg(tiny_cfg))


@pytest.mark.skipif(torch.cuda.is_available(), reason="a CUDA GPU is present: the error is for machines without one")
def test_cuda_devices_without_a_gpu_are_one_line_errors(tiny_cfg, tmp_path):
    from tracker.train import train

    with pytest.raises(MotionGenError, match=r"device cuda: this torch .* sees no CUDA GPU"):
        train({**tiny_cfg, "device": "cuda", "max_steps": 1}, tmp_path / "run")
    if _has_warp():
        from tracker.train import build_env

        with pytest.raises(MotionGenError, match=r"env.warp_device 'cuda'"):
            build_env(_warp_cfg(tiny_cfg, warp_device="cuda"))


# ------------------------------------------------------------------------------------------ Warp (the extra)
@needs_warp
def test_warp_stepper_steps_like_rollout(tiny_cfg):
    """The same starts, pool models and zero actions on the CPU env (float64 MuJoCo) and on MuJoCo Warp
    (float32, its own solver kernels): keypoints agree to a millimetre after one control step and to a few
    centimetres after 20 (contacts make the two drift apart slowly), and episodes end on the same steps. The
    randomised model fields are set per world from the pool."""
    from tracker.train import build_env

    a = build_env(tiny_cfg)
    b = build_env(_warp_cfg(tiny_cfg))
    try:
        np.testing.assert_array_equal(a.state, b.state)
        np.testing.assert_array_equal(a.model_idx, b.model_idx)
        assert len(set(a.model_idx.tolist())) > 1  # several pool models in play
        zeros = np.zeros((a.num_envs, 29))
        kp_err = []
        for t in range(20):
            ra, rb = a.step(zeros), b.step(zeros)
            kp_err.append(np.abs(a.sensordata[:, a.kp_slice] - b.sensordata[:, b.kp_slice]).max())
            np.testing.assert_array_equal(ra[2], rb[2], err_msg=f"dones at step {t}")
            assert np.abs(ra[1] - rb[1]).max() < 0.1, t
            assert np.isfinite(rb[0]["critic"]).all()
            np.testing.assert_array_equal(a.model_idx, b.model_idx)  # the same resets, drawn from the same rng
        print("warp vs rollout, max keypoint difference (m) per control step:", np.round(kp_err, 4).tolist())
        assert kp_err[0] < 1e-3 and max(kp_err) < 0.05
        w = b._warp
        gain = np.stack([p.actuator_gainprm[:, 0] for p in b.pool])[b.model_idx]
        np.testing.assert_allclose(w.mw.actuator_gainprm.numpy()[:, :, 0], gain, rtol=1e-6)
        mass = np.stack([p.body_mass for p in b.pool])[b.model_idx]
        np.testing.assert_allclose(w.mw.body_mass.numpy(), mass, rtol=1e-6)
        assert w.overflows == 0
    finally:
        a.close()
        b.close()


@needs_warp
def test_warp_buffer_overflow_counts_as_divergence(tiny_cfg):
    """A world whose constraints overflow Warp's buffers has no valid result: it ends as a diverged fall and
    restarts, as a MuJoCo instability does on the CPU."""
    from tracker.train import build_env

    env = build_env(_warp_cfg(tiny_cfg, warp_njmax=1))  # one constraint row: the feet on the floor overflow it
    try:
        obs, rew, done, info = env.step(np.zeros((env.num_envs, 29)))
        assert env._warp.overflows > 0 and info["diverged"].any() and done[info["diverged"]].all()
        assert np.isfinite(rew).all() and np.isfinite(obs["critic"]).all() and np.isfinite(env.state).all()
    finally:
        env.close()


@pytest.fixture(scope="module")
def warp_run(tiny_cfg, tmp_path_factory):
    """The GPU backend's code path on the CPU: `motiongen train-tracker` with env.stepper warp on Warp's CPU device,
    8 environments, two PPO iterations."""
    import yaml

    tmp = tmp_path_factory.mktemp("warp_run")
    cfg_file = tmp / "tracker.yaml"
    cfg_file.write_text(yaml.safe_dump(_warp_cfg({**tiny_cfg, "max_steps": 2})))
    t = time.time()
    r = _cli("train-tracker", "--config", cfg_file, "--output-dir", tmp / "run")
    seconds = time.time() - t
    print(f"warp smoke run (2 iterations, 8 envs, Warp CPU device): {seconds:.1f} s")
    return tmp / "run", r


@needs_warp
def test_warp_backend_trains_two_iterations_on_the_cpu_device(warp_run):
    from tracker.policy import list_checkpoints

    run, r = warp_run
    assert r.returncode == 0, r.stderr[-3000:]
    assert [c.name for c in list_checkpoints(run)] == ["ckpt_000000", "ckpt_000001"]
    cfg = json.loads((list_checkpoints(run)[-1] / "config.json").read_text())
    assert cfg["env"]["stepper"] == "warp" and cfg["env"]["warp_device"] == "cpu"
    prog = [json.loads(x) for x in (run / "progress.jsonl").read_text().splitlines()]
    assert [p["iteration"] for p in prog] == [0, 1, 1]  # save_interval 1, then the final save
    # (rsl_rl's runner raises on a non-finite observation or reward, so a clean exit means finite ones)
    assert any(k.startswith("Sampling/") for k in prog[-1]) and prog[-1]["train_seconds"] > 0
    assert prog[-1]["samples"] == 2 * 8 * 8  # iterations x envs x steps per env


@needs_warp
def test_warp_trained_policy_is_evaluated_on_the_cpu_env_and_runs_in_motiongen_track(warp_run, tiny_corpus, tmp_path):
    """tracker_eval evaluates the Warp-trained checkpoint on the CPU MuJoCo env (and, --in-engine, on Warp) and
    exports it as a checkpoints/tracker-style folder; `motiongen track` runs that folder on an exported motion on
    a machine without the gpu extra (warp imports blocked)."""
    run, r = warp_run
    assert r.returncode == 0, r.stderr[-3000:]
    release, res_json = tmp_path / "release", tmp_path / "eval.json"
    r = subprocess.run([sys.executable, "-m", "eval.tracker_eval", "--corpus", str(tiny_corpus), "--split", "val",
                        "--max-clips", "3", "--policy", str(run), "--in-engine", "--warp-device", "cpu",
                        "--ik-clips", "0", "--threads", "1", "--out", str(res_json), "--export", str(release),
                        "--force"], cwd=REPO, capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr[-3000:]
    res = json.loads(res_json.read_text())
    assert res["policy"]["table"]["all"]["n"] == res["policy_warp"]["table"]["all"]["n"] == 3
    assert set(res["sim_to_sim"]) == {"success_cpu_minus_warp", "within_3_points"}
    assert sorted(p.name for p in release.iterdir()) == ["MANIFEST.json", "config.json", "model.safetensors"]
    motions = tmp_path / "motions"
    assert _cli("export-motions", tiny_corpus, "--split", "test", "--max-clips", "1", "--out", motions).returncode == 0
    motion = motions / json.loads((motions / "index.json").read_text())["files"][0]["file"]
    out = tmp_path / "track.json"
    r = _cli("track", motion, "--policy", release, "--json", out, block_warp=True)
    assert r.returncode == 0, r.stderr[-3000:]
    tr = json.loads(out.read_text())
    assert tr["mode"] == "policy" and tr["policy"] == str(release) and not tr["retargeted"]
    assert tr["fps"] == 50.0 and np.isfinite(tr["mpjpe_mean_m"]) and tr["mpjpe_per_frame_m"][0] < 0.01


def test_gpu_config_is_the_cpu_run_on_warp_and_cuda(tmp_path):
    """configs/tracker_gpu.yaml (`base: tracker.yaml`) changes how the run is computed, not what it learns: same
    corpus, env task, rewards and PPO; a base that includes itself is an error."""
    from tracker.train import load_config

    gpu, cpu = load_config(REPO / "configs" / "tracker_gpu.yaml"), load_config(REPO / "configs" / "tracker.yaml")
    assert gpu["env"]["stepper"] == "warp" and gpu["device"] == "cuda" and gpu["env"]["num_envs"] == 4096
    assert {k for k in gpu["env"] if gpu["env"][k] != cpu["env"][k]} == {"stepper", "num_envs"}
    assert gpu["ppo"] == cpu["ppo"] and gpu["corpus"] == cpu["corpus"] and gpu["extra_corpora"] == cpu["extra_corpora"]
    # the std bounds at the CPU run's sample counts (iterations x envs x steps)
    per_it = lambda c: c["env"]["num_envs"] * c["ppo"]["num_steps_per_env"]  # noqa: E731
    for (ig, _), (ic, _) in zip(gpu["std_schedule"], cpu["std_schedule"]):
        assert abs(ig * per_it(gpu) - ic * per_it(cpu)) <= per_it(gpu)
    (tmp_path / "a.yaml").write_text("base: b.yaml\n")
    (tmp_path / "b.yaml").write_text("base: a.yaml\n")
    with pytest.raises(MotionGenError, match="includes itself"):
        load_config(tmp_path / "a.yaml")


@needs_warp
def test_warp_run_resumes_bit_for_bit_on_the_cpu_device(tiny_cfg, tmp_path):
    """Every control step starts from the saved state rows alone (warm start cleared, models set from model_idx),
    so a Warp run stopped after 2 of 3 iterations and re-run ends with the weights of an uninterrupted one."""
    from safetensors.torch import load_file

    from tracker.policy import list_checkpoints
    from tracker.train import train

    cfg = _warp_cfg(tiny_cfg)
    train({**cfg, "max_steps": 3}, tmp_path / "ref")
    train({**cfg, "max_steps": 2}, tmp_path / "run")
    train({**cfg, "max_steps": 3}, tmp_path / "run")
    a, b = (load_file(str(list_checkpoints(tmp_path / r)[-1] / "model.safetensors")) for r in ("ref", "run"))
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
