#!/usr/bin/env python
"""Humanoid-R0 vs its base model on the robot-control metrics (issue 6 acceptance).

    python -m eval.r0_compare --models checkpoints/lm-base checkpoints/lm-r0 [--clips 200] [--out eval/results/r0_compare]

Same prompts and same seeds for every model: `--clips` single-category test clips, one seeded text each, and
a *non-standard* start pose in the pose slot: a rest-like one (the last frame of another test clip, canonicalised)
and a mid-motion one (a frame from the middle 30-70% of a squat, lunge, bow or reach test clip). Reported per
model: Smooth s (`rewards.smoothness`, lower is better), Skeleton (`rewards.skeleton`, g1 profile), the
keyframe-consistency error (`rewards.consistency_error_mm`: mean over the first four frames of the mean
per-keypoint distance to the given pose, mm; for both kinds of start) and the category match rate of the same nearest-neighbour judge
as `eval/lm_category_check.py` (generation from the stand pose, the LM issue's check). Writes JSON + Markdown.
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from eval.lm_category_check import NearestNeighbour
from motiongen.apps.generate import MotionGenerator, add_sampling_arguments, sampling_kwargs
from motiongen.core.geometry import canonicalize
from motiongen.core.io import check_output_path, print_json, write_atomic_file
from motiongen.data.schema import load_corpus

ROOT = Path(__file__).resolve().parents[1]
MID_MOTION_CATEGORIES = ("squat", "lunge", "bow", "reach_down", "reach_forward", "reach_up")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m eval.r0_compare",
                                description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--models", nargs="+", required=True)
    p.add_argument("--corpus", default=str(ROOT / "data" / "corpus"))
    p.add_argument("--cache-dir", default=str(ROOT / "runs" / "lm_cache"))
    p.add_argument("--split", default="test", choices=("test", "val"),
                   help="the clips drawn (val: to choose a model or recipe; test: to report)")
    p.add_argument("--clips", type=int, default=200)
    p.add_argument("--split-clips", type=int, default=0,
                   help="draw from the first N test clips only (0 = all; 640 = the test split before it grew)")
    p.add_argument("--seed", type=int, default=0)
    add_sampling_arguments(p)
    p.add_argument("--batch-size", type=int, default=50)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--out", default=str(ROOT / "eval" / "results" / "r0_compare"))
    args = p.parse_args(argv)

    check_output_path(Path(args.out).with_suffix(".json"), what="result")  # fails now, not after the work

    import torch

    from motiongen.lm.checkpoint import resolve_path
    from motiongen.lm.data import encode_corpus
    from rewards.functions import consistency_error_mm, skeleton, smoothness

    torch.set_num_threads(args.threads)
    t0 = time.time()
    dd = load_corpus(args.corpus)
    test = dd[args.split]
    if args.split_clips:
        test = test.select(range(min(args.split_clips, len(test))))
    rng = np.random.default_rng(args.seed)
    single = [i for i, c in enumerate(test["category"]) if "+" not in str(c)]
    clips = [int(i) for i in rng.choice(single, size=min(args.clips, len(single)), replace=False)]
    texts = [str(rng.choice(list(test[i]["texts"]))) for i in clips]
    cats = [str(test[i]["category"]) for i in clips]
    others = rng.integers(len(test), size=len(clips))
    poses = [canonicalize(np.asarray(test[int(j)]["keypoints"], np.float32)[-1:])[0][0] for j in others]
    # Mid-motion starts (issue 14): a robot interrupted half-way through a squat, lunge, bow or reach; a frame from
    # the middle 30-70% of such a test clip, drawn with the same seed for every model
    mid_src = [i for i, c in enumerate(test["category"]) if str(c) in MID_MOTION_CATEGORIES]
    mid_poses = []
    for j in rng.choice(mid_src, size=len(clips)):
        kp = np.asarray(test[int(j)]["keypoints"], np.float32)
        f = int(rng.integers(int(0.3 * len(kp)), max(int(0.7 * len(kp)), int(0.3 * len(kp)) + 1)))
        mid_poses.append(canonicalize(kp, f)[0][f])

    results, temperatures = {}, []
    judge = None
    kw = sampling_kwargs(args)
    for model in args.models:
        gen = MotionGenerator.from_pretrained(model)
        temperatures.append(gen.resolve_sampling(**{k: v for k, v in kw.items() if k != "greedy"})["temperature"])
        if judge is None:  # references decoded by the first model's VQ-VAE (all models share it)
            vq_dir = resolve_path(gen.meta["vqvae_dir"], model)
            data = encode_corpus(args.corpus, vq_dir, args.cache_dir, progress=False)
            tr = data["train"]
            keep = [i for i, c in enumerate(tr.categories) if "+" not in c]
            judge = NearestNeighbour(gen.vq.decode_batch([tr.tokens[i] for i in keep]), [tr.categories[i] for i in keep])
        posed, stand, mid = [], [], []
        for s in range(0, len(texts), args.batch_size):
            sl = slice(s, s + args.batch_size)
            posed += gen.generate_batch(texts[sl], start_poses=poses[sl], seed=args.seed + s, **kw)
            mid += gen.generate_batch(texts[sl], start_poses=mid_poses[sl], seed=args.seed + s, **kw)
            stand += gen.generate_batch(texts[sl], seed=args.seed + s, **kw)
        sm = [smoothness(m) for m in posed]
        sk = [skeleton(m) for m in posed]
        ce = [consistency_error_mm(m, pose) for m, pose in zip(posed, poses)]
        acc = float(np.mean([a == b for a, b in zip(judge.predict(stand), cats)]))
        acc_posed = float(np.mean([a == b for a, b in zip(judge.predict(posed), cats)]))
        ce_mid = [consistency_error_mm(m, pose) for m, pose in zip(mid, mid_poses)]
        acc_mid = float(np.mean([a == b for a, b in zip(judge.predict(mid), cats)]))
        results[model] = {"smooth": float(np.mean(sm)), "skeleton": float(np.mean(sk)),
                          "consistency_error_mm": float(np.mean(ce)), "category_match": acc,
                          "category_match_nonstandard_start": acc_posed,
                          "consistency_error_mm_mid_motion": float(np.mean(ce_mid)),
                          "category_match_mid_motion_start": acc_mid,
                          "frames_mean": float(np.mean([len(m) for m in posed]))}
    temperature = temperatures[0] if len(set(temperatures)) == 1 else temperatures  # one per model if they differ
    res = {"split": args.split, "clips": len(clips), "seed": args.seed, "temperature": temperature, "models": results,
           "wall_time_s": round(time.time() - t0, 1)}
    if len(args.models) >= 2:
        b, r = results[args.models[0]], results[args.models[-1]]
        res["relative"] = {
            "smooth_change_pct": 100 * (r["smooth"] - b["smooth"]) / b["smooth"],
            "skeleton_change": r["skeleton"] - b["skeleton"],
            "consistency_error_change_pct": 100 * (r["consistency_error_mm"] - b["consistency_error_mm"]) / b["consistency_error_mm"],
            "consistency_error_mid_motion_change_pct": 100 * (r["consistency_error_mm_mid_motion"]
                                                              - b["consistency_error_mm_mid_motion"]) / b["consistency_error_mm_mid_motion"],
            "category_match_change_points": 100 * (r["category_match"] - b["category_match"]),
        }

    out = Path(args.out)
    lines = ["| model | Smooth s ↓ | Skeleton ↑ | consistency error, rest-like start (mm) ↓ | consistency error, "
             "mid-motion start (mm) ↓ | category match (stand start) | (rest-like start) | (mid-motion start) |",
             "|:--|:--:|:--:|:--:|:--:|:--:|:--:|:--:|"]
    for m, v in results.items():
        lines.append(f"| {m} | {v['smooth']:.4f} | {v['skeleton']:.4f} | {v['consistency_error_mm']:.1f} | "
                     f"{v['consistency_error_mm_mid_motion']:.1f} | {100 * v['category_match']:.1f}% | "
                     f"{100 * v['category_match_nonstandard_start']:.1f}% | {100 * v['category_match_mid_motion_start']:.1f}% |")
    sp = args.split
    write_atomic_file(out.with_suffix(".md"), "\n".join(lines) + f"\n\n{len(clips)} {sp} clips; rest-like start = the last frame of another {sp} clip, mid-motion start = a "
                      f"frame from the middle (30-70%) of a {'/'.join(MID_MOTION_CATEGORIES)} {sp} clip; "
                      f"seed {args.seed}, wall {res['wall_time_s']} s.\n")
    print_json(res, out.with_suffix(".json"), indent=1)
    return 0


if __name__ == "__main__":
    from motiongen.core.errors import run_script

    run_script(main, "python -m eval.r0_compare")
