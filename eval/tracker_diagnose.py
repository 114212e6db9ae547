"""Why a tracker fails on a corpus: per category, how many clips fall and when (no terminations, as in
eval.tracker_eval), which training termination ends each clip first (the config's terminations on), and the
starting stance of the clips (knee and hip pitch angles, pelvis height) beside another corpus'.

    python -m eval.tracker_diagnose --policy runs/tracker3 --corpus data/bandai_g1 --split val --max-clips 60 \
        --compare data/corpus --out eval/results/tracker3_diagnose.json
    python -m eval.tracker_diagnose --policy runs/tracker3 --corpus data/bandai_g1 --split val --max-clips 0 \
        --categories bvh-walk bvh-walk-turn-left bvh-walk-turn-right --gait-only --out eval/results/gait.json

The gait measures (`gait`): does the robot stand on the foot its reference stands on, and does its swing hip
follow the reference's?
"""
from __future__ import annotations

import argparse
import collections
import json

import numpy as np

from motiongen.core.io import check_output_path, write_atomic_file
from motiongen.core.skeleton import KEYPOINT_NAMES


def stance(corpus: str, split: str, n: int, seed: int = 0) -> dict:
    """Median and 5th/95th percentiles of the first frame's knee and hip pitch angles and pelvis height."""
    from motiongen.data.schema import load_corpus
    from tracker.motion_lib import clips_from_split

    clips = clips_from_split(load_corpus(corpus)[split], max_clips=n, seed=seed)
    first = np.array([c.joint_pos[0] for c in clips])

    def pct(x):
        return [round(float(v), 3) for v in np.percentile(x, [5, 50, 95])]

    return {"clips": len(clips), "knee_rad_p5_p50_p95": pct(first[:, [3, 9]].ravel()),
            "hip_pitch_rad_p5_p50_p95": pct(first[:, [0, 6]].ravel()),
            "pelvis_z_m_p5_p50_p95": pct([c.root_pos[0][2] for c in clips])}


def first_terminations(cfg: dict, motions, policy, max_steps: int = 500) -> list[dict]:
    """Run every clip from its first frame with the training terminations on: the step and the reasons that end it."""
    from tracker.env import TrackingEnv

    env = TrackingEnv(cfg["env"], motions, num_envs=motions.num_clips, randomize=False)
    env.set_fixed_clips(np.arange(motions.num_clips))
    obs = env.reset()
    t = env.cfg["termination"]
    first: dict[int, dict] = {}
    for step in range(max_steps):
        obs, _, done, info = env.step(policy(obs))
        s = env.physics_state()
        for i in np.flatnonzero(done):
            if i in first:
                continue
            ee = env.end_effectors
            dz = np.abs(s["keypoints"][i, ee, 2] - s["ref_keypoints"][i, ee, 2])
            why = [name for name, hit in (
                ("fell", info["fell"][i]),
                ("anchor_height", t["max_anchor_height_error"] > 0
                 and abs(s["root_pos"][i, 2] - s["ref_root_pos"][i, 2]) > t["max_anchor_height_error"]),
                ("anchor_gravity", t["max_anchor_gravity_error"] > 0
                 and abs(s["torso_up_z"][i] - s["ref_torso_up_z"][i]) > t["max_anchor_gravity_error"]),
                (f"height:{KEYPOINT_NAMES[ee[dz.argmax()]] if len(ee) else ''}",
                 t["max_end_effector_height_error"] > 0 and len(ee) and dz.max() > t["max_end_effector_height_error"]),
                ("keypoint_error", info["keypoint_fail"][i] and t["max_keypoint_error"] > 0
                 and s["keypoint_error"][i] > t["max_keypoint_error"]),
                ("end", info["time_out"][i])) if hit]
            first[i] = {"clip": motions.ids[i], "category": motions.categories[i], "step": step + 1, "why": why}
        if len(first) == motions.num_clips:
            break
    env.close()
    return [first[i] for i in sorted(first)]


# Single support: one reference ankle this much higher than the other; on the robot, one foot carrying this share
# of the two feet's vertical force.
SWING_HEIGHT, STANCE_SHARE, MIN_FORCE = 0.02, 0.8, 50.0


def gait(env_cfg: dict, motions, policy, threads: int = 1, max_s: float = 3.0) -> list[dict]:
    """Per clip, from its first frame (no tracking terminations, as eval.tracker_eval), over at most `max_s`: how
    often the robot stands on the foot its reference stands on (steps where both are in single support), when they
    first disagree, the swing leg's hip-pitch lag (robot - reference, rad; positive: the hip flexes less than the
    reference's) with the policy's residual on that hip (action x scale, rad), and where each foot lands against
    its reference ankle along the reference heading (median over touchdowns, m; negative: short)."""
    from tracker.env import TrackingEnv
    from tracker.rollouts import eval_env_config

    cfg = eval_env_config(env_cfg, motions, threads)
    n = motions.num_clips
    env = TrackingEnv(cfg, motions, num_envs=n, randomize=False)
    env.set_fixed_clips(np.arange(n))
    obs = env.reset()
    la, ra = KEYPOINT_NAMES.index("left_ankle"), KEYPOINT_NAMES.index("right_ankle")
    hips = np.array([list(env.kin.joint_names).index(f"{s}_hip_pitch_joint") for s in ("left", "right")])
    alive = np.ones(n, dtype=bool)
    agree, both, first_off = np.zeros(n), np.zeros(n), np.full(n, np.nan)
    lag, resid, swing_steps = np.zeros(n), np.zeros(n), np.zeros(n)
    loaded = None  # per foot: on the ground (from the first step's forces on)
    touchdowns: list[list] = [[] for _ in range(n)]
    for step in range(min(int(motions.length.max()) - 1, int(max_s * motions.rate))):
        act = policy(obs)
        obs, _, done, info = env.step(act)
        s = env.physics_state()
        dz = s["ref_keypoints"][:, la, 2] - s["ref_keypoints"][:, ra, 2]
        ref_stance = np.where(dz > SWING_HEIGHT, 1, np.where(dz < -SWING_HEIGHT, 0, -1))  # 0 left, 1 right
        fz = np.abs(env.foot_force[:, :, 2])
        tot = fz.sum(1)
        share = fz[:, 0] / np.maximum(tot, 1e-9)
        robot_stance = np.where(tot < MIN_FORCE, -1, np.where(share > STANCE_SHARE, 0,
                                                              np.where(share < 1 - STANCE_SHARE, 1, -1)))
        live = alive & ~info["fell"]
        m = live & (ref_stance >= 0) & (robot_stance >= 0)
        both += m
        agree += m & (ref_stance == robot_stance)
        newly_off = m & (ref_stance != robot_stance) & np.isnan(first_off)
        first_off[newly_off] = (step + 1) / motions.rate
        # touchdown: a foot that carried < MIN_FORCE / 2 now carries > MIN_FORCE; where it lands against where its
        # reference ankle is, along the reference's heading (negative: the step fell short)
        now = fz > MIN_FORCE
        loaded = fz > MIN_FORCE / 2 if loaded is None else loaded
        down = now & ~loaded & live[:, None]
        loaded = np.where(now, True, np.where(fz < MIN_FORCE / 2, False, loaded))
        if down.any():
            yaw = env.motions.root_yaw[env.motions.index(env.clip, env.t0 + env.episode_length_buf)]
            head = np.stack([np.cos(yaw), np.sin(yaw)], 1)
            for i, f in zip(*np.nonzero(down)):
                k = (la, ra)[f]
                d = s["keypoints"][i, k, :2] - s["ref_keypoints"][i, k, :2]
                touchdowns[i].append(float(d @ head[i]))
        sw = live & (ref_stance >= 0)
        hip = hips[1 - np.maximum(ref_stance, 0)]  # the swing leg's hip
        rows = np.arange(n)
        lag += np.where(sw, s["joint_pos"][rows, hip] - s["ref_joint_pos"][rows, hip], 0)
        resid += np.where(sw, act[rows, hip] * env.action_scale[hip], 0)
        swing_steps += sw
        alive &= ~(done | info["fell"])
        if not alive.any():
            break
    env.close()
    return [{"clip": motions.ids[i], "category": motions.categories[i],
             "stance_agreement": float(agree[i] / both[i]) if both[i] else None,
             "first_stance_mismatch_s": None if np.isnan(first_off[i]) else float(first_off[i]),
             "swing_hip_pitch_lag_rad": float(lag[i] / swing_steps[i]) if swing_steps[i] else None,
             "swing_hip_pitch_residual_rad": float(resid[i] / swing_steps[i]) if swing_steps[i] else None,
             "touchdowns": len(touchdowns[i]),
             "touchdown_along_heading_m": float(np.median(touchdowns[i])) if touchdowns[i] else None}
            for i in range(n)]


def gait_table(rows: list[dict]) -> dict:
    """Per category: the median of gait()'s measures over its clips."""
    out = {}
    for cat in sorted({r["category"] for r in rows}):
        rs = [r for r in rows if r["category"] == cat]

        def med(k, rs=rs):
            v = [r[k] for r in rs if r[k] is not None]
            return round(float(np.median(v)), 3) if v else None

        out[cat] = {"n": len(rs), **{k: med(k) for k in ("stance_agreement", "first_stance_mismatch_s",
                                                         "swing_hip_pitch_lag_rad", "swing_hip_pitch_residual_rad",
                                                         "touchdowns", "touchdown_along_heading_m")}}
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m eval.tracker_diagnose", description=__doc__.split("\n\n")[0])
    p.add_argument("--policy", required=True, help="tracker checkpoint or run folder")
    p.add_argument("--corpus", default="data/bandai_g1")
    p.add_argument("--split", default="val")
    p.add_argument("--max-clips", type=int, default=60, help="0 = every clip (of --categories)")
    p.add_argument("--compare", default=None, help="another corpus whose starting stance is listed beside")
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--categories", nargs="+", default=None, help="only these categories (e.g. bvh-walk)")
    p.add_argument("--gait-only", action="store_true",
                   help="only the gait measures (stance foot against the reference's, swing-hip lag; gait())")
    p.add_argument("--out", default=None)
    args = p.parse_args(argv)
    if args.out:
        check_output_path(args.out, what="result")

    import torch

    from tracker.policy import TrackerPolicy
    from tracker.rollouts import run_clips
    from tracker.train import build_motions

    torch.set_num_threads(1)
    policy = TrackerPolicy.from_pretrained(args.policy)
    cfg = {**policy.config, "corpus": args.corpus}
    motions = build_motions(cfg, split=args.split, max_clips=args.max_clips or None, categories=args.categories)
    rows = gait(cfg["env"], motions, policy, threads=args.threads)
    if args.gait_only:
        out = {"policy": str(policy.path), "corpus": args.corpus, "split": args.split, "clips": motions.num_clips,
               "gait": gait_table(rows), "gait_clips": rows}
        print(json.dumps({k: v for k, v in out.items() if k != "gait_clips"}, indent=1))
        if args.out:
            write_atomic_file(args.out, json.dumps(out, indent=1) + "\n")
        return 0
    results = run_clips(cfg["env"], motions, policy=policy, threads=args.threads, progress=True)
    falls = {}
    for cat in sorted({r["category"] for r in results}):
        rs = [r for r in results if r["category"] == cat]
        falls[cat] = {"n": len(rs), "fell": sum(r["fell"] for r in rs),
                      "fall_times_s": [round(r["fall_time_s"], 2) for r in rs if r["fell"]],
                      "mean_keypoint_error_root_relative": float(np.mean([r["mean_keypoint_error_root_relative"]
                                                                          for r in rs]))}
    ends = first_terminations(cfg, motions, policy)
    out = {"policy": str(policy.path), "corpus": args.corpus, "split": args.split, "clips": motions.num_clips,
           "falls_without_terminations": falls,
           "first_termination_counts": dict(collections.Counter(w for e in ends for w in e["why"]).most_common()),
           "first_termination_median_step": float(np.median([e["step"] for e in ends])),
           "first_terminations": ends, "gait": gait_table(rows), "gait_clips": rows,
           "stance": {args.corpus: stance(args.corpus, args.split, args.max_clips, args.seed)}}
    if args.compare:
        out["stance"][args.compare] = stance(args.compare, args.split, args.max_clips, args.seed)
    print(json.dumps({k: v for k, v in out.items() if k not in ("first_terminations", "gait_clips")}, indent=1))
    if args.out:
        write_atomic_file(args.out, json.dumps(out, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    from motiongen.core.errors import run_script

    run_script(main, "python -m eval.tracker_diagnose")
