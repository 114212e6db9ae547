"""Why a tracker fails on a corpus: per category, how many clips fall and when (no terminations, as in
eval.tracker_eval), which training termination ends each clip first (the config's terminations on), and the
starting stance of the clips (knee and hip pitch angles, pelvis height) beside another corpus'.

    python -m eval.tracker_diagnose --policy runs/tracker3 --corpus data/bandai_g1 --split val --max-clips 60 \
        --compare data/corpus --out eval/results/tracker3_diagnose.json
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


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m eval.tracker_diagnose", description=__doc__.split("\n\n")[0])
    p.add_argument("--policy", required=True, help="tracker checkpoint or run folder")
    p.add_argument("--corpus", default="data/bandai_g1")
    p.add_argument("--split", default="val")
    p.add_argument("--max-clips", type=int, default=60)
    p.add_argument("--compare", default=None, help="another corpus whose starting stance is listed beside")
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--seed", type=int, default=0)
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
    motions = build_motions(cfg, split=args.split, max_clips=args.max_clips)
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
           "first_terminations": ends,
           "stance": {args.corpus: stance(args.corpus, args.split, args.max_clips, args.seed)}}
    if args.compare:
        out["stance"][args.compare] = stance(args.compare, args.split, args.max_clips, args.seed)
    print(json.dumps({k: v for k, v in out.items() if k != "first_terminations"}, indent=1))
    if args.out:
        write_atomic_file(args.out, json.dumps(out, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    from motiongen.core.errors import run_script

    run_script(main, "python -m eval.tracker_diagnose")
