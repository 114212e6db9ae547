"""Tracker evaluation on a corpus split: one episode per clip from its first frame, no randomisation, for the
policy and the PD-replay baseline side by side, per category; optionally again under the training randomisation
ranges (robustness). Also the IK round trip (FK keypoints -> mink IK -> keypoints) on a few clips.

    python -m eval.tracker_eval [--policy checkpoints/tracker] [--max-clips N] [--robustness] [--out result.json]

Success = whole clip without a fall and mean keypoint error relative to the root <= 0.1 m (the global error, with
the drift, beside it). Targets (issue 25, `acceptance`): scripted clips >= 95% non-jump, >= 90% jump, every category
>= 85%; real clips (a corpus without scripted ones) >= 90% without a fall, >= 85% success, walks >= 90%.
`--window-start 0.33` runs the clips from a third in (mid-stride) for at most `--window-seconds`.
"""
from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from motiongen.core.errors import MotionGenError
from motiongen.core.io import check_output_path, write_atomic_file
from motiongen.data.schema import load_corpus


def ik_round_trip(split, n: int, seed: int = 0) -> dict:
    from tracker.motion_lib import clips_from_split
    from tracker.retarget import Retargeter

    rt = Retargeter()
    errs, joint = [], []
    for c in clips_from_split(split, max_clips=n, seed=seed):
        r = rt(c.keypoints, fps=c.fps)
        errs.append(r.mean_error)
        joint.append(float(np.mean(np.abs(r.joint_pos - c.joint_pos))))
    return {"clips": len(errs), "mean_keypoint_error_m": float(np.mean(errs)), "max_clip_mean_error_m": float(np.max(errs)),
            "mean_abs_joint_difference_rad": float(np.mean(joint)), "target_m": 0.01,
            "meets_target": bool(np.mean(errs) <= 0.01)}


WALKS = ("walk", "turn")  # real categories (bvh-walk, bvh-walk-turn-left, ...) held to the walking target


def acceptance(table: dict, real: bool) -> dict:
    """Issue 25's targets on a policy's category table. Scripted clips: >= 95% non-jump and >= 90% jump success,
    every category >= 85%. Real clips: >= 90% without a fall, >= 85% success, walks and walking turns >= 90%."""
    rows = {k: v for k, v in table.items() if k not in ("non_jump", "jump", "all") and v.get("n")}
    if real:
        walks = [r for k, r in rows.items() if any(w in k for w in WALKS)]
        walk_success = (sum(r["success_rate"] * r["n"] for r in walks) / sum(r["n"] for r in walks)) if walks else None
        out = {"kind": "real", "no_fall": 1.0 - table["all"]["fall_rate"], "no_fall_target": 0.9,
               "success": table["all"]["success_rate"], "success_target": 0.85,
               "walk_success": walk_success, "walk_target": 0.9}
        out["meets_targets"] = bool(out["no_fall"] >= 0.9 and out["success"] >= 0.85
                                    and (walk_success is None or walk_success >= 0.9))
    else:
        worst = min(rows.items(), key=lambda kv: kv[1]["success_rate"]) if rows else (None, {"success_rate": None})
        out = {"kind": "scripted", "non_jump_success": table["non_jump"].get("success_rate"), "non_jump_target": 0.95,
               "jump_success": table["jump"].get("success_rate"), "jump_target": 0.9,
               "worst_category": worst[0], "worst_category_success": worst[1]["success_rate"], "category_target": 0.85}
        out["meets_targets"] = bool((out["non_jump_success"] or 0) >= 0.95
                                    and (out["jump_success"] is None or out["jump_success"] >= 0.9)
                                    and (out["worst_category_success"] or 0) >= 0.85)
    return out


def format_table(tables: dict) -> str:
    names = list(tables)
    cats = list(next(iter(tables.values())))
    head = f"{'category':28s}" + "".join(f"{n:>22s}" for n in names)
    lines = [head, "-" * len(head)]
    for c in cats:
        cells = []
        for n in names:
            row = tables[n].get(c, {"n": 0})
            cells.append(f"{row['success_rate'] * 100:6.1f}% ({row['mean_keypoint_error']:.3f}m)" if row["n"] else "-")
        lines.append(f"{c + ' [' + str(tables[names[0]][c]['n']) + ']':28s}" + "".join(f"{x:>22s}" for x in cells))
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m eval.tracker_eval", description=__doc__.split("\n\n")[0])
    p.add_argument("--corpus", default="data/corpus")
    p.add_argument("--split", default="test")
    p.add_argument("--policy", default=None, help="tracker checkpoint or run folder (omit: replay baseline only)")
    p.add_argument("--config", default="configs/tracker.yaml", help="env config for the replay baseline without a policy")
    p.add_argument("--max-clips", type=int, default=None)
    p.add_argument("--robustness", action="store_true", help="also evaluate under the randomisation ranges")
    p.add_argument("--ik-clips", type=int, default=10)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default=None)
    p.add_argument("--export", default=None, help="write the evaluated policy as a release folder here "
                   "(e.g. checkpoints/tracker), only if it meets the success targets unless --force")
    p.add_argument("--force", action="store_true", help="export even below the acceptance targets")
    p.add_argument("--in-engine", action="store_true", help="also run the policy on MuJoCo Warp (stepper warp, the "
                   "GPU backend's engine; needs the gpu extra) beside the CPU MuJoCo env: the sim-to-sim gap")
    p.add_argument("--warp-device", default=None, help="Warp device for --in-engine (default: the policy config's)")
    p.add_argument("--window-start", type=float, default=None, metavar="FRACTION",
                   help="start every clip at this fraction of its length (e.g. 0.33: mid-stride or mid-gesture) "
                        "and run at most --window-seconds from there; clips with less than 2 s left are dropped")
    p.add_argument("--window-seconds", type=float, default=10.0)
    p.add_argument("--categories", nargs="+", default=None, help="only clips of these categories")
    p.add_argument("--time-scale", type=float, default=1.0, help="play every clip this much faster (0.5: at half "
                   "speed, the same poses; a diagnostic of whether a motion's speed is what the policy fails on)")
    p.add_argument("--sampled-actions", action="store_true", help="also run the policy with actions sampled at "
                   "its training std (a diagnostic of how much success depends on exploration noise)")
    args = p.parse_args(argv)

    if args.out:
        check_output_path(args.out, what="result")  # fails now, not after the evaluation

    import torch

    torch.set_num_threads(1)
    from motiongen.core.robot import G1Kinematics
    from tracker.env import build_sim_spec, merge_config
    from tracker.rollouts import category_table, run_clips
    from tracker.motion_lib import MotionLibrary, clips_from_split, window_clip
    from tracker.policy import TrackerPolicy
    from tracker.train import load_config

    split = load_corpus(args.corpus)[args.split]
    policy = TrackerPolicy.from_pretrained(args.policy) if args.policy else None
    env_cfg = policy.config["env"] if policy else load_config(args.config)["env"]
    if args.time_scale <= 0:
        raise MotionGenError(f"--time-scale must be > 0, got {args.time_scale}")
    clips = clips_from_split(split, max_clips=args.max_clips, seed=args.seed, categories=args.categories)
    for c in clips:
        c.fps *= args.time_scale  # the same frames, played at another rate
    if args.window_start is not None:
        if not 0.0 <= args.window_start < 1.0:
            raise MotionGenError(f"--window-start must be in [0, 1), got {args.window_start}")
        clips = [w for w in (window_clip(c, args.window_start, args.window_seconds) for c in clips) if w is not None]
        if not clips:
            raise MotionGenError("no clip leaves 2 s after --window-start")
    motions = MotionLibrary.from_clips(clips, 1.0 / env_cfg["ctrl_dt"], G1Kinematics(build_sim_spec(env_cfg["sim_dt"]).compile()))
    out = {"split": args.split, "clips": motions.num_clips, "policy": str(policy.path) if policy else None,
           "corpus": args.corpus, "window": None if args.window_start is None else
           {"start_fraction": args.window_start, "max_seconds": args.window_seconds},
           "categories": args.categories, "time_scale": args.time_scale}
    stiff = merge_config(env_cfg, {"gains": "stiff"})
    # replay under both gain sets: the policy's (the model's) and stiff servos that can hold the robot open-loop
    runs = {"replay": (None, False, env_cfg), "replay_stiff_gains": (None, False, stiff)}
    if policy:
        runs["policy"] = (policy, False, env_cfg)
    if policy and args.sampled_actions:
        runs["policy_sampled_actions"] = (policy.sampling(args.seed), False, env_cfg)
    if policy and args.in_engine:
        warp_over = {"stepper": "warp"} | ({"warp_device": args.warp_device} if args.warp_device else {})
        runs["policy_warp"] = (policy, False, merge_config(env_cfg, warp_over))
    if args.robustness:
        runs["replay_randomized"] = (None, True, env_cfg)
        if policy:
            runs["policy_randomized"] = (policy, True, env_cfg)
    tables = {}
    for name, (pol, rnd, cfg) in runs.items():
        res = run_clips(cfg, motions, policy=pol, randomize=rnd, seed=args.seed, threads=args.threads, progress=True,
                        stepper=cfg["stepper"] if name == "policy_warp" else None)
        tables[name] = category_table(res)
        out[name] = {"table": tables[name], "clips": [{k: v for k, v in r.items() if not k.startswith("sim_")} for r in res]}
    if policy:
        out["acceptance"] = acceptance(tables["policy"], real="scripted" not in set(split["source"]))
    if "policy_warp" in tables:  # issue 26: success on the CPU env within 3 points of success in the engine
        gap = tables["policy"]["all"].get("success_rate", 0.0) - tables["policy_warp"]["all"].get("success_rate", 0.0)
        out["sim_to_sim"] = {"success_cpu_minus_warp": gap, "within_3_points": bool(abs(gap) <= 0.03)}
    if args.ik_clips:
        out["ik_round_trip"] = ik_round_trip(split, args.ik_clips, seed=args.seed)
    print(format_table(tables), file=sys.stderr)
    summary = {k: (v["table"] if isinstance(v, dict) and "table" in v else v) for k, v in out.items()}
    print(json.dumps({k: summary[k] for k in summary if k not in runs}
                     | {k: {"non_jump": summary[k]["non_jump"], "jump": summary[k]["jump"], "all": summary[k]["all"]}
                        for k in runs}, indent=1))
    if args.out:
        write_atomic_file(args.out, json.dumps(out, indent=1) + "\n")
    if args.export:
        from tracker.policy import export_policy

        if not policy:
            print("--export needs --policy", file=sys.stderr)
            return 2
        acc = out["acceptance"]
        ok = acc["meets_targets"]
        if not (ok or args.force):
            print(f"not exported: success {acc} below the targets (use --force to export anyway)", file=sys.stderr)
            return 1
        metrics = {k: out[k]["table"] for k in runs} | {"acceptance": acc, "meets_targets": ok,
                                                         "ik_round_trip": out.get("ik_round_trip"),
                                                         "split": args.split, "clips": out["clips"]}
        print(f"exported {export_policy(policy.path, args.export, metrics, command='python -m eval.tracker_eval ' + ' '.join(sys.argv[1:]))}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    from motiongen.core.errors import run_script

    run_script(main, "python -m eval.tracker_eval")
