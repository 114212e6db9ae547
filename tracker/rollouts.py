"""Run clips once each (from their first frame) with a policy or with plain PD replay, and measure them.

The tracker's own rollout code, used by `motiongen track` (one clip), tracker/train.py's periodic evaluation and the
evaluation scripts (eval/tracker_eval.py: the test-split table; eval/executed.py, eval/tracker_generated.py). Clips run batched, one environment
per clip; the tracking terminations (keypoint, anchor and end-effector errors) are off during evaluation, so a clip
ends only by a fall or at its last frame.
Success (issue 25) = no fall over the whole clip and mean keypoint error relative to the root (pelvis) <=
`success_error` (0.1 m); the global error, which adds the drift, is reported beside it (mean_keypoint_error) with
its own success_global.
"""
from __future__ import annotations

import numpy as np
from tqdm import tqdm

from tracker.env import TrackingEnv, merge_config
from tracker.motion_lib import MotionLibrary, is_jump

SUCCESS_ERROR = 0.1


def eval_env_config(env_cfg: dict, motions: MotionLibrary, threads: int | None = None,
                    stepper: str | None = None) -> dict:
    """The evaluation env: no keypoint termination, clips from their first frame. stepper None: a policy trained
    under the GPU backend (stepper warp) is evaluated on the CPU MuJoCo env (sim-to-sim; the CPU steppers agree
    bit for bit), so evaluation and `motiongen track` never need the gpu extra; give "warp" to run in the engine."""
    longest = float(motions.length.max()) / motions.rate + 1.0
    over = {"termination": {"max_keypoint_error": 0.0, "max_anchor_height_error": 0.0, "max_anchor_gravity_error": 0.0,
                            "max_end_effector_height_error": 0.0},
            "random_start": False, "max_episode_s": longest,
            # the clips are fixed (set_fixed_clips): training's sampling floors name categories a subset may lack
            "sampling": {"category_floor": 0.0, "category_min_share": None, "source_floor": 0.0}}
    if stepper is not None:
        over["stepper"] = stepper
    elif env_cfg.get("stepper") == "warp":
        over["stepper"] = "rollout"
    if threads is not None:
        over["threads"] = threads
    return merge_config(env_cfg, over)


def run_clips(env_cfg: dict, motions: MotionLibrary, policy=None, randomize: bool = False, seed: int = 0,
              batch: int = 256, threads: int | None = None, record: bool = False, progress: bool = False,
              success_error: float = SUCCESS_ERROR, init_states: np.ndarray | None = None,
              init_actions: np.ndarray | None = None, stepper: str | None = None) -> list[dict]:
    """policy: callable obs-dict -> actions (N, 29), or None for replay (q_target = q_ref).
    init_states: (num_clips, state size) MuJoCo states to start each clip from instead of its first frame (and
    init_actions the last actions there); with `record`, each result also has the state and action it ended in
    ("final_state", "final_action"), from which the next motion can continue. stepper: see eval_env_config."""
    cfg = eval_env_config(env_cfg, motions, threads, stepper)
    results: list[dict] = [None] * motions.num_clips  # type: ignore[list-item]
    chunks = [np.arange(i, min(i + batch, motions.num_clips)) for i in range(0, motions.num_clips, batch)]
    bar = None
    if progress:
        bar = tqdm(total=motions.num_clips, desc="evaluate" if policy is not None else "replay", unit="clip")
    for ci, ids in enumerate(chunks):
        env = TrackingEnv(cfg, motions, num_envs=len(ids), seed=seed + ci, randomize=randomize)
        env.set_fixed_clips(ids)
        obs = env.reset()
        if hasattr(policy, "check_layout"):
            policy.check_layout(env.observation_layout())
        n = len(ids)
        if init_states is not None:
            env.set_physics_state(np.arange(n), init_states[ids], None if init_actions is None else init_actions[ids])
            obs = env.observations()
        final_state, final_action = env.state.copy(), env.action.copy()
        lengths = motions.length[ids]
        alive = np.ones(n, dtype=bool)
        fell = np.zeros(n, dtype=bool)
        fall_step = np.full(n, -1)
        kp_err_sum, joint_err_sum, root_rel_sum, count = np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n)
        traj_kp, traj_q = ([], []) if record else (None, None)
        for step in range(int(lengths.max()) - 1):
            act = policy(obs) if policy is not None else np.zeros((n, env.action.shape[1]))
            obs, _, done, info = env.step(act)
            s = env.physics_state()
            live = alive.copy()
            kp_err_sum += np.where(live, s["keypoint_error"], 0)
            joint_err_sum += np.where(live, np.mean(np.abs(s["joint_pos"] - s["ref_joint_pos"]), axis=1), 0)
            rel = (s["keypoints"] - s["keypoints"][:, :1]) - (s["ref_keypoints"] - s["ref_keypoints"][:, :1])
            root_rel_sum += np.where(live, np.mean(np.linalg.norm(rel, axis=-1), axis=1), 0)
            count += live
            newly = live & info["fell"]
            fell |= newly
            fall_step[newly] = step + 1
            final_state[live], final_action[live] = env.state[live], env.action[live]
            alive &= ~done
            if record:
                traj_kp.append(s["keypoints"].copy())
                traj_q.append(env.state[:, 1:1 + env.model.nq].copy())
            if not alive.any():
                break
        env.close()
        for k, c in enumerate(ids):
            cnt = max(count[k], 1)
            mean_err, rel_err = float(kp_err_sum[k] / cnt), float(root_rel_sum[k] / cnt)
            r = {"clip": int(c), "id": motions.ids[c], "category": motions.categories[c],
                 "fell": bool(fell[k]), "fall_time_s": float(fall_step[k] / motions.rate) if fell[k] else None,
                 "duration_s": float((lengths[k] - 1) / motions.rate), "mean_keypoint_error": mean_err,
                 "mean_keypoint_error_root_relative": rel_err,
                 "mean_joint_error": float(joint_err_sum[k] / cnt),
                 "success": bool(not fell[k] and rel_err <= success_error),
                 "success_global": bool(not fell[k] and mean_err <= success_error)}
            if record:
                T = int(count[k])
                r["sim_keypoints"] = np.stack([x[k] for x in traj_kp[:T]]) if T else np.zeros((0, 15, 3))
                r["sim_qpos"] = np.stack([x[k] for x in traj_q[:T]]) if T else np.zeros((0, env.model.nq))
                r["final_state"], r["final_action"] = final_state[k].copy(), final_action[k].copy()
            results[c] = r
        if bar is not None:
            bar.update(n)
    if bar is not None:
        bar.close()
    return results


def category_table(results: list[dict], group=None) -> dict:
    """{category: {n, success_rate, fall_rate, mean_keypoint_error}} plus 'non_jump' / 'jump' / 'all' rows."""
    group = group or (lambda c: "composition" if "+" in c else c)
    rows: dict[str, list] = {}
    for r in results:
        rows.setdefault(group(r["category"]), []).append(r)
    rows["non_jump"] = [r for r in results if not is_jump(r["category"])]
    rows["jump"] = [r for r in results if is_jump(r["category"])]
    rows["all"] = list(results)

    def summ(rs):
        if not rs:
            return {"n": 0}
        out = {"n": len(rs), "success_rate": float(np.mean([r["success"] for r in rs])),
               "fall_rate": float(np.mean([r["fell"] for r in rs])),
               "mean_keypoint_error": float(np.mean([r["mean_keypoint_error"] for r in rs]))}
        if all("success_global" in r for r in rs):
            out["success_rate_global"] = float(np.mean([r["success_global"] for r in rs]))
            out["mean_keypoint_error_root_relative"] = float(np.mean([r["mean_keypoint_error_root_relative"]
                                                                      for r in rs]))
        return out

    return {k: summ(v) for k, v in rows.items()}
