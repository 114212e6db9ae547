"""Tracker, third round (issue 25): left-right mirroring, anchor-relative rewards and terminations, the goal's
drift cap, warm starts across observation changes, and the root-relative success rule."""
import json
from pathlib import Path

import numpy as np
import pytest
import torch

from motiongen.core.errors import MotionGenError

torch.set_num_threads(1)

REPO = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("sim", [False, True])
def test_joint_mirror_gives_the_mirrored_keypoints_by_forward_kinematics(sim):
    from motiongen.core.robot import G1Kinematics, joint_mirror, load_g1_model, mirror_root
    from motiongen.core.skeleton import mirror_keypoints

    m = load_g1_model(sim=sim)
    kin = G1Kinematics(m)
    perm, sign = joint_mirror(m)
    rng = np.random.default_rng(0)
    q = rng.uniform(kin.lower, kin.upper, size=(40, 29))
    root = rng.normal(size=(40, 3))
    quat = rng.normal(size=(40, 4))
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    mp, mq = mirror_root(root, quat)
    got = kin.keypoints(sign * q[:, perm], mp, mq)
    assert np.abs(got - mirror_keypoints(kin.keypoints(q, root, quat))).max() < 1e-4
    assert np.array_equal(perm[perm], np.arange(29)) and np.array_equal(sign[perm] * sign, np.ones(29))
    # roll and yaw joints change sign, pitch joints keep it
    names = kin.joint_names
    assert sign[names.index("left_hip_roll_joint")] == -1 and sign[names.index("waist_yaw_joint")] == -1
    assert sign[names.index("left_knee_joint")] == 1 and sign[names.index("waist_pitch_joint")] == 1
    # the mirrored joint ranges are the robot's (Playground's xml gives the right hip roll the left's range)
    lo, hi = sign * kin.lower[perm], sign * kin.upper[perm]
    assert np.allclose(np.minimum(lo, hi), kin.lower) and np.allclose(np.maximum(lo, hi), kin.upper)


def test_mirrored_clips_follow_each_corpus_and_turn_the_other_way(tiny_cfg, tiny_corpus):
    from tracker.motion_lib import yaw_of
    from tracker.train import build_motions

    plain = build_motions({**tiny_cfg, "extra_corpora": [str(tiny_corpus)]})
    ml = build_motions({**tiny_cfg, "mirror": True, "extra_corpora": [str(tiny_corpus)]})
    n = plain.num_clips // 2
    assert ml.num_clips == 2 * plain.num_clips
    # corpus, its mirror, the extra corpus, its mirror: a corpus added later only appends clips
    assert ml.ids[:n] == plain.ids[:n] and ml.ids[n:2 * n] == [i + "~mirror" for i in plain.ids[:n]]
    assert ml.ids[2 * n:3 * n] == plain.ids[n:]
    for c in range(n):
        m = n + c
        assert ml.categories[m] == ml.categories[c].replace("left", "@").replace("right", "left").replace("@", "right")
        a, b = ml.start[c], ml.start[m]
        L = ml.length[c]
        kp, kpm = ml.keypoints[a:a + L], ml.keypoints[b:b + L]
        assert np.abs(kpm[..., 1] + kp[..., 1][:, [0, 5, 6, 7, 8, 1, 2, 3, 4, 12, 13, 14, 9, 10, 11]]).max() < 1e-3
        turn = np.unwrap(yaw_of(ml.root_quat[a:a + L].astype(np.float64)))
        turn_m = np.unwrap(yaw_of(ml.root_quat[b:b + L].astype(np.float64)))
        assert np.allclose(turn_m - turn_m[0], -(turn - turn[0]), atol=1e-3)


def test_anchor_terminations_end_falls_of_the_anchor_but_not_a_robot_behind_its_reference(tiny_cfg):
    from tracker.env import TrackingEnv
    from tracker.train import build_motions

    term = {"max_keypoint_error": 0.0, "max_anchor_height_error": 0.25, "max_anchor_gravity_error": 0.8,
            "max_end_effector_height_error": 0.25}
    env = TrackingEnv({**tiny_cfg["env"], "termination": term}, build_motions(tiny_cfg), num_envs=6, randomize=False)
    env.reset()
    s = env.physics_state()
    bad = {k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in s.items()}
    bad["root_pos"][:, :2] += 0.6  # every robot 0.6 m off its reference horizontally: tracking, not failing
    bad["keypoints"][:, :, :2] += 0.6
    bad["keypoint_error"][:] = 0.6
    fell, fail = env._terminations(bad)
    assert not fell.any() and not fail.any()
    bad["root_pos"][1, 2] += 0.3  # anchor 30 cm above its reference
    bad["ref_torso_up_z"][2], bad["torso_up_z"][2] = 0.1, 1.0  # upright where the reference bows deeply
    bad["keypoints"][3, 11, 2] += 0.3  # the left hand 30 cm too high
    bad["keypoints"][4, 3, 2] += 0.2  # an ankle 20 cm too high: within the bound
    fell, fail = env._terminations(bad)
    assert fail.tolist() == [False, True, True, True, False, False]
    env.close()
    # end_effectors chooses what the end-effector bound checks: the ankles only let the high hand go on
    feet = TrackingEnv({**tiny_cfg["env"], "termination": {**term, "end_effectors": ["left_ankle", "right_ankle"]}},
                       env.motions, num_envs=6, randomize=False)
    bad["keypoints"][4, 3, 2] += 0.1  # the ankle now 30 cm too high
    assert feet._terminations(bad)[1].tolist() == [False, True, True, False, True, False]
    feet.close()
    with pytest.raises(MotionGenError, match="left_wrist"):
        TrackingEnv({**tiny_cfg["env"], "termination": {**term, "end_effectors": ["left_wrist"]}}, env.motions,
                    num_envs=2, randomize=False)


def test_anchor_relative_keypoint_reward_ignores_drift_and_heading_but_the_global_terms_do_not(tiny_cfg):
    from tracker import rewards as R
    from tracker.env import TrackingEnv
    from tracker.train import build_motions

    env = TrackingEnv(tiny_cfg["env"], build_motions(tiny_cfg), num_envs=4, randomize=False)
    env.reset()
    s0 = env.physics_state(anchored=True)
    assert R.keypoints_local(s0).min() > 0.99 and s0["local_keypoint_error"].max() < 0.01
    root_on_reference = R.root_pos(s0).min()  # (s0 holds views of the state, which changes below)
    # turn every robot 30 degrees about its pelvis and move it 0.4 m sideways
    v0 = 1 + env.model.nq
    yaw = np.deg2rad(30)
    qz = np.array([np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)])
    st = env.state.copy()
    w1, v1 = qz[0], qz[1:]
    for i in range(4):
        w2, v2 = st[i, 4], st[i, 5:8]
        st[i, 4], st[i, 5:8] = w1 * w2 - v1 @ v2, w1 * v2 + w2 * v1 + np.cross(v1, v2)
    st[:, 2] += 0.4
    st[:, v0:] = 0
    env.set_physics_state(np.arange(4), st)
    s = env.physics_state(anchored=True)
    assert s["local_keypoint_error"].max() < 0.01 and R.keypoints_local(s).min() > 0.99
    assert s["keypoint_error"].min() > 0.3 and R.root_pos(s).max() < root_on_reference
    assert R.keypoints(s).max() < 0.9  # the second round's term: world-oriented, so the heading enters it
    env.close()


def test_goal_drift_cap_keeps_the_goal_near_the_reference_and_clips_it_far_away(tiny_cfg):
    from tracker.env import TrackingEnv
    from tracker.train import build_motions

    ml = build_motions(tiny_cfg)
    envs = [TrackingEnv({**tiny_cfg["env"], "max_goal_drift": cap}, ml, num_envs=3, randomize=False)
            for cap in (0.0, 0.5)]
    for e in envs:
        e.set_fixed_clips(np.arange(3))
        e.reset()
    layout = envs[0].observation_layout()
    a = sum(d["size"] for d in layout[:[d["name"] for d in layout].index("goal")])
    goal = slice(a, a + next(d["size"] for d in layout if d["name"] == "goal"))
    g0, g1 = (e.observations()["actor"][:, goal] for e in envs)
    assert np.allclose(g0, g1, atol=1e-5)  # on the reference: the same goal
    for e, shift in zip(envs, (0.3, 2.0)):
        st = e.state.copy()
        st[:, 1] -= shift  # the robots fall behind their references by `shift` along x
        e.set_physics_state(np.arange(3), st)
    near = envs[0].observations()["actor"][:, goal]  # uncapped, 0.3 m behind
    far = envs[1].observations()["actor"][:, goal]  # capped at 0.5, 2 m behind
    kp = slice(29, 29 + 45)  # the first future frame's keypoints
    d_near = (near[:, kp] - g0[:, kp]).reshape(3, 15, 3)
    d_far = (far[:, kp] - g0[:, kp]).reshape(3, 15, 3)
    assert np.allclose(np.linalg.norm(d_near, axis=-1), 0.3, atol=0.02)
    assert np.allclose(np.linalg.norm(d_far, axis=-1), 0.5, atol=0.02)
    for e in envs:
        e.close()


def test_init_from_starts_a_new_run_with_the_source_networks(tiny_cfg, tmp_path):
    from tracker.policy import list_checkpoints, load_tensors, sub_state
    from tracker.train import train

    src = tmp_path / "src"
    train({**tiny_cfg, "max_steps": 1}, src)
    ck = list_checkpoints(src)[-1]
    dst = tmp_path / "dst"
    train({**tiny_cfg, "max_steps": 1, "init_from": str(src), "init_normalizer_count": 5, "save_every": 1,
           "ppo": {**tiny_cfg["ppo"], "algorithm": {**tiny_cfg["ppo"]["algorithm"], "learning_rate": 0.0}}}, dst)
    a, b = load_tensors(ck), load_tensors(list_checkpoints(dst)[0])
    for net in ("actor", "critic"):
        sa, sb = sub_state(a, net), sub_state(b, net)
        for k in sa:
            if "normalizer" not in k:  # with learning rate 0 the weights are the source's
                assert torch.equal(sa[k], sb[k]), k
    # the normalisers restart from the source's statistics with their count capped, then follow the new data
    assert int(sub_state(b, "actor")["obs_normalizer.count"]) < int(sub_state(a, "actor")["obs_normalizer.count"]) + 5 + 10_000
    with pytest.raises(MotionGenError, match="has no critic weights"):
        from tracker.policy import export_policy

        release = export_policy(ck, tmp_path / "release", metrics={})
        train({**tiny_cfg, "max_steps": 1, "init_from": str(release)}, tmp_path / "dst2")


def test_success_is_judged_on_the_root_relative_error_and_the_global_error_is_kept(tiny_cfg):
    from tracker.rollouts import SUCCESS_ERROR, category_table, run_clips
    from tracker.train import build_motions

    ml = build_motions({**tiny_cfg, "max_clips": 4})
    res = run_clips(tiny_cfg["env"], ml, policy=None)
    for r in res:
        assert r["success"] == (not r["fell"] and r["mean_keypoint_error_root_relative"] <= SUCCESS_ERROR)
        assert r["success_global"] == (not r["fell"] and r["mean_keypoint_error"] <= SUCCESS_ERROR)
    t = category_table(res)["all"]
    assert {"success_rate", "success_rate_global", "mean_keypoint_error_root_relative"} <= set(t)
    assert json.dumps(t)  # plain numbers


def test_window_clips_start_mid_motion_and_the_eval_reports_them(tiny_corpus, tmp_path):
    from eval.tracker_eval import main
    from motiongen.data.schema import load_corpus
    from tracker.motion_lib import clips_from_split, window_clip

    clip = clips_from_split(load_corpus(tiny_corpus)["test"], max_clips=1)[0]
    T = len(clip.joint_pos)
    w = window_clip(clip, 0.33, 2.0, min_seconds=0.5)
    a = int(round(0.33 * (T - 1)))
    assert w.id == f"{clip.id}@{a}" and np.array_equal(w.joint_pos, clip.joint_pos[a:a + 41])
    assert window_clip(clip, 0.99, 10.0) is None  # less than 2 s left
    out = tmp_path / "eval.json"
    assert main(["--corpus", str(tiny_corpus), "--split", "test", "--max-clips", "3", "--ik-clips", "0",
                 "--threads", "1", "--window-start", "0.33", "--window-seconds", "2", "--out", str(out)]) == 0
    res = json.loads(out.read_text())
    assert res["window"] == {"start_fraction": 0.33, "max_seconds": 2.0}
    assert all("@" in c["id"] and c["duration_s"] <= 2.0 + 1e-9 for c in res["replay"]["clips"])
    with pytest.raises(MotionGenError, match="window-start"):
        main(["--corpus", str(tiny_corpus), "--window-start", "1.5"])
    # --time-scale plays the same frames slower; --categories keeps only those clips
    cat = str(clip.category)
    for scale in (1.0, 0.5):
        assert main(["--corpus", str(tiny_corpus), "--split", "test", "--ik-clips", "0", "--threads", "1",
                     "--time-scale", str(scale), "--config", str(REPO / "configs" / "tracker_tiny.yaml"),
                     "--out", str(tmp_path / f"s{scale}.json")]) == 0
    full, half = (json.loads((tmp_path / f"s{s}.json").read_text()) for s in (1.0, 0.5))
    assert half["time_scale"] == 0.5
    assert [c["id"] for c in half["replay"]["clips"]] == [c["id"] for c in full["replay"]["clips"]]
    # every reference lasts twice as long at half speed
    assert all(b["duration_s"] == pytest.approx(2 * a["duration_s"], rel=0.02)
               for a, b in zip(full["replay"]["clips"], half["replay"]["clips"]))
    assert main(["--corpus", str(tiny_corpus), "--split", "test", "--ik-clips", "0", "--threads", "1",
                 "--categories", cat, "--config", str(REPO / "configs" / "tracker_tiny.yaml"),
                 "--out", str(tmp_path / "cat.json")]) == 0
    picked = json.loads((tmp_path / "cat.json").read_text())
    assert picked["categories"] == [cat] and {c["category"] for c in picked["replay"]["clips"]} == {cat}
    with pytest.raises(MotionGenError, match="time-scale"):
        main(["--corpus", str(tiny_corpus), "--time-scale", "0"])


def test_acceptance_holds_scripted_and_real_clips_to_their_targets():
    from eval.tracker_eval import acceptance

    def table(rows, jump=None):
        t = {k: {"n": 10, "success_rate": s, "fall_rate": f} for k, (s, f) in rows.items()}
        n = sum(r["n"] for r in t.values())
        t["all"] = {"n": n, "success_rate": sum(r["success_rate"] for r in t.values()) / len(rows),
                    "fall_rate": sum(r["fall_rate"] for r in t.values()) / len(rows)}
        t["non_jump"] = dict(t["all"])
        t["jump"] = {"n": 0} if jump is None else {"n": 10, "success_rate": jump}
        return t

    good = acceptance(table({"walk_forward": (0.96, 0.0), "wave": (1.0, 0.0)}, jump=0.9), real=False)
    assert good["meets_targets"]
    one_low = acceptance(table({"walk_forward": (0.84, 0.1), "wave": (1.0, 0.0), "squat": (1.0, 0.0),
                                "bow": (1.0, 0.0)}, jump=0.95), real=False)
    assert one_low["non_jump_success"] >= 0.95 and not one_low["meets_targets"]
    assert one_low["worst_category"] == "walk_forward"
    real = acceptance(table({"bvh-walk": (0.85, 0.05), "bvh-kick": (0.95, 0.0)}), real=True)
    assert real["success"] >= 0.85 and real["walk_success"] == pytest.approx(0.85) and not real["meets_targets"]
    assert acceptance(table({"bvh-walk": (0.95, 0.05), "bvh-kick": (0.95, 0.0)}), real=True)["meets_targets"]


def test_learning_curve_plots_each_validation_corpus(tmp_path):
    from eval.tracker_curve import corpus_names, main, read_progress

    run = tmp_path / "run"
    run.mkdir()
    recs = [{"iteration": i, "samples": 1000 * i, "train_seconds": 10.0 * i, "val/success_non_jump": 0.5 + 0.1 * i,
             "val/success_jump": 0.4, "val/success_all": 0.5, "val/corpus/success_all": 0.9,
             "val/bandai_g1/success_all": 0.1 * i, "val/bandai_g1/fall_rate": 1 - 0.1 * i} for i in range(3)]
    (run / "progress.jsonl").write_text("\n".join(json.dumps(r) for r in recs) + "\n{\"iteration\": 3}\n")
    rows = read_progress(run)
    assert [r["iteration"] for r in rows] == [0, 1, 2] and corpus_names(rows) == ["corpus", "bandai_g1"]
    assert main(["--run", str(run), "--out", str(tmp_path / "curve.png")]) == 0
    assert (tmp_path / "curve.png").stat().st_size > 1000
    from eval.tracker_curve import markdown_table

    table = markdown_table(rows).splitlines()
    assert table[0].startswith("| iteration") and "corpus success" in table[0] and table[-1].startswith("| 2 | 0.00 | 90% / 0% | 20% / 80% |")


def test_diagnosis_reports_falls_first_terminations_and_stance(tiny_corpus, tmp_path):
    from eval.tracker_diagnose import main

    out = tmp_path / "diag.json"
    assert main(["--policy", str(REPO / "checkpoints" / "tracker"), "--corpus", str(tiny_corpus), "--split", "test",
                 "--max-clips", "3", "--threads", "1", "--compare", str(tiny_corpus), "--out", str(out)]) == 0
    d = json.loads(out.read_text())
    assert d["clips"] == 3 and sum(v["n"] for v in d["falls_without_terminations"].values()) == 3
    assert len(d["first_terminations"]) == 3 and all(e["why"] for e in d["first_terminations"])
    st = d["stance"][str(tiny_corpus)]
    assert st["clips"] == 3 and 0.0 < st["knee_rad_p5_p50_p95"][1] < 2.0 and 0.5 < st["pelvis_z_m_p5_p50_p95"][1] < 1.0


def test_source_floor_keeps_every_corpus_in_the_sampling_mix(tiny_cfg, tiny_corpus, tmp_path):
    from tracker.env import TrackingEnv, floor_group_shares
    from tracker.train import build_motions

    real = tmp_path / "real"
    real.symlink_to(tiny_corpus, target_is_directory=True)
    cfg = {**tiny_cfg, "mirror": True, "extra_corpora": [str(real)]}
    ml = build_motions(cfg)
    first = np.array(ml.sources) == Path(tiny_corpus).name
    assert first.sum() == ml.num_clips // 2 and set(ml.sources) == {Path(tiny_corpus).name, "real"}  # mirrors too
    sampling = {**cfg["env"]["sampling"], "source_floor": 0.3}
    env = TrackingEnv({**cfg["env"], "sampling": sampling}, ml, num_envs=2, seed=0)
    # the first corpus solved, the real one failing: without the floor it would get almost nothing
    env.rho[:] = np.where(first, 0.0, 50.0)
    env.rho[~first] += np.arange((~first).sum())
    w = env.sampling_weights()
    assert w.sum() == pytest.approx(1.0) and w[first].sum() == pytest.approx(0.3)
    raw = (env.rho + sampling["eps"]) ** sampling["alpha"]
    assert raw[first].sum() / raw.sum() < 0.01
    assert np.allclose(w[~first] / w[~first].sum(), raw[~first] / raw[~first].sum())  # ratios kept within a source
    # a group raised to the floor can push another below it: every group ends at or above the floor
    out = floor_group_shares(np.array([0.01, 0.01, 0.4, 0.5, 0.08]), np.array([0, 0, 1, 1, 2]), 1 / 3)
    assert np.allclose(np.bincount([0, 0, 1, 1, 2], weights=out), 1 / 3)
    with pytest.raises(MotionGenError, match="source_floor"):
        TrackingEnv({**cfg["env"], "sampling": {**sampling, "source_floor": 0.6}}, ml, num_envs=2, seed=0)


def test_category_floor_keeps_every_category_near_its_uniform_share(tiny_cfg):
    from tracker.env import TrackingEnv, floor_group_shares
    from tracker.train import build_motions

    ml = build_motions(tiny_cfg)
    cats = np.asarray(ml.categories)
    names, idx = np.unique(cats, return_inverse=True)
    assert len(names) >= 3
    sampling = {**tiny_cfg["env"]["sampling"], "category_floor": 0.8}
    env = TrackingEnv({**tiny_cfg["env"], "sampling": sampling}, ml, num_envs=2, seed=0)
    # one category failing on every episode, the others solved: without the floor it takes nearly all the mass
    hard = idx == 0
    env.rho[:] = np.where(hard, 90.0, 0.0)
    env.rho[~hard] += 0.01 * np.arange((~hard).sum())
    w = env.sampling_weights()
    uniform = np.bincount(idx) / len(idx)
    share = np.bincount(idx, weights=w)
    assert w.sum() == pytest.approx(1.0) and (share >= 0.8 * uniform - 1e-12).all()
    raw = (env.rho + sampling["eps"]) ** sampling["alpha"]
    assert np.bincount(idx, weights=raw / raw.sum())[1:].max() < 0.5 * uniform[1:].min()  # the floor is what holds them
    assert share[0] > uniform[0] + 0.15 * (1 - uniform[0])  # the failing category keeps the mass the floors leave
    for c in range(1, len(names)):  # ratios kept within a category
        m = idx == c
        assert np.allclose(w[m] / w[m].sum(), raw[m] / raw[m].sum())
    # off (0) leaves the failure weights as they are; per-group floors as an array
    env0 = TrackingEnv(tiny_cfg["env"], ml, num_envs=2, seed=0)
    env0.rho[:] = env.rho
    assert np.allclose(env0.sampling_weights(), raw / raw.sum())
    out = floor_group_shares(np.array([0.01, 0.01, 0.9, 0.08]), np.array([0, 0, 1, 2]), np.array([0.3, 0.0, 0.2]))
    assert np.allclose(np.bincount([0, 0, 1, 2], weights=out), [0.3, 0.5, 0.2])
    with pytest.raises(MotionGenError, match="category_floor"):
        TrackingEnv({**tiny_cfg["env"], "sampling": {**sampling, "category_floor": 1.5}}, ml, num_envs=2, seed=0)


def test_keypoint_velocity_reward_follows_the_reference_and_turns_with_the_heading(tiny_cfg):
    from tracker import rewards as R
    from tracker.env import TrackingEnv, merge_config
    from tracker.train import build_motions

    ml = build_motions(tiny_cfg)
    c = ml.start[1] + 3  # forward differences inside a clip; a clip's last frame repeats the one before it
    assert np.allclose(ml.keypoint_vel[c], (ml.keypoints[c + 1] - ml.keypoints[c]) * ml.rate, atol=1e-5)
    last = ml.start[0] + ml.length[0] - 1
    assert np.array_equal(ml.keypoint_vel[last], ml.keypoint_vel[last - 1])
    cfg = merge_config(tiny_cfg["env"], {"reward": {"weights": {"keypoint_vel": 0.3}}, "random_start": False})
    env = TrackingEnv(cfg, ml, num_envs=2, randomize=False)
    env.set_fixed_clips(np.array([0, 1]))
    env.reset()
    _, _, _, info = env.step(np.zeros((2, env.action.shape[1])))
    s = env.physics_state()
    assert 0.3 < info["terms"]["keypoint_vel"].min() <= 1.0  # PD replay's first step follows the reference closely
    # the robot's velocities: the keypoints' motion over the last substep
    so = env._sens_out[:, :, env.kp_slice].reshape(2, -1, 15, 3)
    assert np.allclose(s["keypoint_vel"], (so[:, -1] - so[:, -2]) / env.model.opt.timestep)
    # a robot moving exactly as its reference, turned 90 degrees left: the reference turns with it
    s2 = dict(s, keypoint_vel=np.stack([-s["anchored_ref_keypoint_vel"][..., 1], s["anchored_ref_keypoint_vel"][..., 0],
                                        s["anchored_ref_keypoint_vel"][..., 2]], -1))
    assert R.keypoint_vel(dict(s2, anchored_ref_keypoint_vel=s2["keypoint_vel"])).min() == pytest.approx(1.0)
    fast = dict(s, keypoint_vel=s["anchored_ref_keypoint_vel"] + 1.0)
    assert R.keypoint_vel(fast).max() < np.exp(-2.9)  # 1 m/s off on each axis: |dv|^2 = 3
    env.close()


def test_the_actor_can_read_its_linear_velocity_with_training_noise(tiny_cfg):
    from tracker.env import OBSERVATION_TERMS, TrackingEnv, merge_config
    from tracker.train import build_motions

    ml = build_motions(tiny_cfg)
    plain = TrackingEnv(tiny_cfg["env"], ml, num_envs=3, randomize=False, seed=0)
    cfg = merge_config(tiny_cfg["env"], {"actor_critic_terms": ["lin_vel"], "actor_obs_noise": {"lin_vel": 0.25}})
    clean = TrackingEnv(cfg, ml, num_envs=3, randomize=False, seed=0)
    layout = clean.observation_layout()
    actor = [d["name"] for d in layout if d["group"] == "actor"]
    assert actor == [t.name for t in OBSERVATION_TERMS if t.group == "actor"] + ["lin_vel"]
    assert sorted(d["name"] for d in layout) == sorted(t.name for t in OBSERVATION_TERMS)
    a0, a1 = plain.observations()["actor"], clean.observations()["actor"]
    crit = plain.observations()["critic"]
    col = sum(d["size"] for d in plain.observation_layout()[:[d["name"] for d in plain.observation_layout()].index("lin_vel")])
    assert np.array_equal(a1[:, :a0.shape[1]], a0) and np.array_equal(a1[:, a0.shape[1]:], crit[:, col:col + 3])
    assert clean.observations()["critic"].shape == crit.shape
    # noise only where training randomises, within +-0.25 m/s (x obs scale 0.5) of the clean value
    noisy = TrackingEnv(cfg, ml, num_envs=3, randomize=True, seed=0)
    v = noisy.observations()["actor"][:, a0.shape[1]:]
    clean_v = noisy.observations()["critic"]  # a second draw: compare each with the state's own velocity
    from tracker.env import _lin_vel

    truth = _lin_vel(noisy, noisy._observation_frame())
    assert 0 < np.abs(v - truth).max() <= 0.125 + 1e-6 and not np.array_equal(v, clean_v[:, a0.shape[1]:a0.shape[1] + 3])
    with pytest.raises(MotionGenError, match="not critic observation terms"):
        TrackingEnv(merge_config(tiny_cfg["env"], {"actor_critic_terms": ["gravity"]}), ml, num_envs=1)
    with pytest.raises(MotionGenError, match="not actor observation terms"):
        TrackingEnv(merge_config(tiny_cfg["env"], {"actor_obs_noise": {"foot_force": 1.0}}), ml, num_envs=1)
    for e in (plain, clean, noisy):
        e.close()


def test_gait_diagnostic_reads_stance_feet_and_touchdowns(tiny_cfg):
    from eval.tracker_diagnose import gait, gait_table
    from tracker.train import build_motions

    ml = build_motions(tiny_cfg, split="train", categories=["walk_forward", "stand"])
    assert set(ml.categories) <= {"walk_forward", "stand"} and ml.num_clips >= 2

    def replay(obs):
        return np.zeros((len(obs["actor"]), 29))

    rows = gait(tiny_cfg["env"], ml, replay)
    by = {c: [r for r in rows if r["category"] == c] for c in set(ml.categories)}
    for r in by.get("stand", []):  # double support throughout: nothing to compare, nothing lands
        assert r["stance_agreement"] is None and r["touchdowns"] == 0
    walks = by["walk_forward"]
    assert walks and all(r["stance_agreement"] is None or 0 <= r["stance_agreement"] <= 1 for r in walks)
    assert all(r["touchdowns"] >= 1 for r in walks)  # a foot swings and lands before the replay falls
    # the reference swings a leg, so the swing hip is measured; replay adds no residual to it
    assert all(r["swing_hip_pitch_lag_rad"] is not None and r["swing_hip_pitch_residual_rad"] == 0 for r in walks)
    table = gait_table(rows)
    assert table["walk_forward"]["n"] == len(walks)


def test_category_filter_for_training_and_validation(tiny_cfg):
    """`categories` keeps a specialist run's training clips (and their mirrored copies) to those categories;
    `eval_categories` picks the val clips among those categories first, then at most eval_clips of them."""
    from tracker.train import build_eval_motions, build_motions

    full = build_motions({**tiny_cfg, "mirror": False})
    walk = build_motions({**tiny_cfg, "mirror": True, "categories": ["walk_forward"]})
    n_walk = sum(c == "walk_forward" for c in full.categories)
    assert 0 < n_walk < full.num_clips
    assert set(walk.categories) == {"walk_forward"} and walk.num_clips == 2 * n_walk  # each clip and its mirror
    from motiongen.data.schema import load_corpus

    val_cats = list(load_corpus(tiny_cfg["corpus"])["val"]["category"])
    cat = val_cats[-1]  # the last val clip's category: picked first, so it is found whatever eval_clips' sample
    (lib,) = build_eval_motions({**tiny_cfg, "eval_clips": 1, "eval_categories": [cat]}).values()
    assert lib.categories == [cat]
    if val_cats.count(cat) > 1:
        (lib,) = build_eval_motions({**tiny_cfg, "eval_clips": 2, "eval_categories": [cat]}).values()
        assert lib.categories == [cat, cat]
    with pytest.raises(MotionGenError, match="no clips of the categories"):
        build_motions({**tiny_cfg, "categories": ["no_such_motion"]})


def test_category_min_share_holds_named_categories_above_their_clip_share(tiny_cfg):
    from tracker.env import TrackingEnv
    from tracker.train import build_motions

    ml = build_motions(tiny_cfg)
    names, idx = np.unique(np.asarray(ml.categories), return_inverse=True)
    uniform = np.bincount(idx) / len(idx)
    target = names[-1]  # a category held at 40% of the samples, far above its share of the clips
    assert uniform[-1] < 0.4
    sampling = {**tiny_cfg["env"]["sampling"], "category_floor": 0.5, "category_min_share": {str(target): 0.4}}
    env = TrackingEnv({**tiny_cfg["env"], "sampling": sampling}, ml, num_envs=2, seed=0)
    env.rho[:] = np.where(idx == 0, 90.0, 0.0)  # another category fails on every episode and pulls the mass
    share = np.bincount(idx, weights=env.sampling_weights())
    assert share[-1] == pytest.approx(0.4, abs=1e-9)
    assert (share[1:-1] >= 0.5 * uniform[1:-1] - 1e-12).all()  # the others keep category_floor x their share
    assert share[0] > uniform[0]  # and the failing one keeps what the floors leave
    with pytest.raises(MotionGenError, match="no training clips of categories"):
        TrackingEnv({**tiny_cfg["env"], "sampling": {**sampling, "category_min_share": {"wlak": 0.2}}}, ml,
                    num_envs=2, seed=0)
    with pytest.raises(MotionGenError, match="sum to"):
        TrackingEnv({**tiny_cfg["env"], "sampling": {**sampling, "category_min_share": {str(n): 0.5 for n in names}}},
                    ml, num_envs=2, seed=0)
    # evaluation fixes its clips: a subset without the named categories still builds its env
    from tracker.rollouts import eval_env_config

    sub = build_motions({**tiny_cfg, "categories": [str(names[0])]})
    train_env_cfg = {**tiny_cfg["env"], "sampling": sampling}
    with pytest.raises(MotionGenError, match="no training clips of categories"):
        TrackingEnv(train_env_cfg, sub, num_envs=1, seed=0)
    assert TrackingEnv(eval_env_config(train_env_cfg, sub), sub, num_envs=1, seed=0).motions.num_clips == sub.num_clips
