"""Generated motions executed in physics: `motiongen generate` outputs for test texts (stand start), retargeted to
G1 joints with mink and tracked by the policy (and by PD replay), one episode each from the motion's first frame.

    python -m eval.tracker_generated [--n 100] [--model checkpoints/lm-r0] [--policy checkpoints/tracker]
                                     [--out eval/results/tracker_generated.json]

The texts are drawn from the test split, stratified by category (seeded), so every category the LM knows is
tried; success as in eval.tracker_eval (no fall, mean keypoint error <= 0.1 m), reported per category. Nothing
here is tuned: the generated keypoints are what `motiongen generate` returns for the same text and seed.
"""
from __future__ import annotations

import argparse
import contextlib
import json
import sys
import time

import numpy as np

from motiongen.apps.generate import MotionGenerator
from motiongen.core.errors import MotionGenError
from motiongen.core.io import check_output_path, git_commit, write_atomic_file
from motiongen.core.skeleton import FPS
from motiongen.data.schema import load_corpus


def pick_texts(split, n: int, seed: int) -> list[tuple[str, str]]:
    """-> n (text, category) pairs, round-robin over the categories of the split (seeded)."""
    rng = np.random.default_rng(seed)
    by_cat: dict[str, list[str]] = {}
    for texts, cat in zip(split["texts"], split["category"]):
        by_cat.setdefault(str(cat), []).append(str(texts[int(rng.integers(len(texts)))]))
    cats = sorted(by_cat)
    for c in cats:
        rng.shuffle(by_cat[c])
    order = [cats[i] for i in rng.permutation(len(cats))]
    out, k = [], 0
    while len(out) < n and any(by_cat.values()):
        c = order[k % len(order)]
        if by_cat[c]:
            out.append((by_cat[c].pop(), c))
        k += 1
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m eval.tracker_generated", description=__doc__.split("\n\n")[0])
    p.add_argument("--corpus", default="data/corpus")
    p.add_argument("--split", default="test")
    p.add_argument("--n", type=int, default=100, help="number of generated motions (default %(default)s)")
    p.add_argument("--model", default=None, help="LM folder (default: the one `motiongen generate` uses)")
    p.add_argument("--vqvae", default=None, help="VQ-VAE folder (default: the one `motiongen generate` uses)")
    p.add_argument("--policy", default="checkpoints/tracker", help="tracker checkpoint or run folder")
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--workers", type=int, default=2, help="IK processes (default %(default)s; 1: in this process)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default="eval/results/tracker_generated.json")
    args = p.parse_args(argv)

    from tqdm import tqdm

    from motiongen.core.robot import G1Kinematics
    from tracker.env import build_sim_spec
    from tracker.rollouts import category_table, run_clips
    from tracker.motion_lib import Clip, MotionLibrary
    from tracker.policy import TrackerPolicy
    from eval.executed import retarget_motions, retarget_pool

    if args.n < 1:
        raise MotionGenError(f"--n must be at least 1, got {args.n}")
    check_output_path(args.out, what="result")
    policy = TrackerPolicy.from_pretrained(args.policy)
    gen = MotionGenerator.from_pretrained(args.model, args.vqvae)
    texts = pick_texts(load_corpus(args.corpus)[args.split], args.n, args.seed)
    t_start = time.time()
    kps = [gen.generate(text, seed=args.seed + i).keypoints for i, (text, _) in enumerate(tqdm(texts, desc="generate", unit="motion"))]
    with retarget_pool(args.workers) or contextlib.nullcontext() as pool:
        rts = retarget_motions(kps, float(FPS), pool=pool, progress=True)
    clips, gen_records = [], []
    for i, ((text, cat), kp, (jp, rp, rq, err)) in enumerate(zip(texts, kps, rts)):
        clips.append(Clip(joint_pos=np.asarray(jp, np.float64), root_pos=np.asarray(rp, np.float64),
                          root_quat=np.asarray(rq, np.float64), keypoints=kp, fps=float(FPS), id=f"gen{i:03d}",
                          category=cat))
        gen_records.append({"text": text, "category": cat, "seed": args.seed + i, "frames": int(len(kp)),
                            "retarget_error_m": err})
    env_cfg = policy.config["env"]
    motions = MotionLibrary.from_clips(clips, 1.0 / env_cfg["ctrl_dt"], G1Kinematics(build_sim_spec(env_cfg["sim_dt"]).compile()))
    runs = {"policy": run_clips(env_cfg, motions, policy=policy, threads=args.threads, progress=True),
            "replay": run_clips(env_cfg, motions, policy=None, threads=args.threads, progress=True)}
    for res in runs.values():
        for r, c in zip(res, clips):
            r["category"] = c.category
    tables = {k: category_table(v) for k, v in runs.items()}
    out = {"command": "python -m eval.tracker_generated " + " ".join(argv if argv is not None else sys.argv[1:]),
           "git_commit": git_commit(), "seed": args.seed, "model": str(gen.model_dir) if gen.model_dir else None,
           "policy": str(policy.path), "split": args.split, "n": len(clips),
           "mean_retarget_error_m": float(np.mean([g["retarget_error_m"] for g in gen_records])),
           "seconds": time.time() - t_start, "tables": tables,
           "clips": [{**g, **{f"{k}_{f}": runs[k][i][f] for k in runs for f in ("success", "fell", "mean_keypoint_error")}}
                     for i, g in enumerate(gen_records)]}
    write_atomic_file(args.out, json.dumps(out, indent=1) + "\n")
    for k, t in tables.items():
        print(f"{k}: success non-jump {t['non_jump']['success_rate'] * 100:.1f}% (n={t['non_jump']['n']}), "
              f"jump {t['jump']['success_rate'] * 100 if t['jump']['n'] else float('nan'):.1f}% (n={t['jump']['n']})")
    print(f"written {args.out}")
    return 0


if __name__ == "__main__":
    from motiongen.core.errors import run_script

    run_script(main, "python -m eval.tracker_generated")
