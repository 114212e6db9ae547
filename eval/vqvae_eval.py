"""Acceptance numbers of the VQ-VAE tokenizer, printed as JSON (and optionally written to a file / a
checkpoint's MANIFEST.json):

- reconstruction MPJPE in the world frame (mm, all 15 keypoints) on the test split: mean, per part, p95;
- bone segments: fraction of decoded frames whose six segments are all within 1 cm of the `g1` nominal;
- codebook usage (fraction of codes used) and perplexity per part, on the training split;
- invariance: tokens of every test clip moved by (+3 m, -2 m) and turned 90 degrees about z are identical.

    python -m eval.vqvae_eval --checkpoint checkpoints/vqvae --corpus data/corpus [--manifest]
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from motiongen.core.errors import MotionGenError
from motiongen.core.geometry import rot_z
from motiongen.core.io import check_output_path, print_json
from tokenizer_vqvae.metrics import codebook_metrics, reconstruction_metrics


def invariance(vq, clips, dx=3.0, dy=-2.0, yaw=np.pi / 2) -> dict:
    """Tokens of each clip vs. the clip moved by (dx, dy) and turned by yaw about z. Reported twice: with the
    moved clip kept in float64 (the tokenizer's own invariance) and rounded to float32 (adds ~1e-7 m of input
    rounding, which can tip a rare near-tie between two codes)."""
    R = rot_z(yaw)
    base = vq.encode_batch(clips)
    moved64 = [c.astype(np.float64) @ R.T + np.array([dx, dy, 0.0]) for c in clips]
    out = {"clips": len(clips), "shift_m": [dx, dy], "yaw_deg": float(np.degrees(yaw))}
    for name, moved in (("float64", moved64), ("float32", [m.astype(np.float32) for m in moved64])):
        other = vq.encode_batch(moved)
        same = sum(int(np.array_equal(a, b)) for a, b in zip(base, other))
        diff = sum(int((a != b).sum()) for a, b in zip(base, other))
        out[name] = {"identical_clips": same, "fraction_identical": same / max(1, len(clips)),
                     "differing_tokens": diff, "tokens": int(sum(a.size for a in base))}
    return out


def evaluate(checkpoint, corpus, split="test", train_limit=None, threads=2, progress=True, split_clips=None,
             source=None) -> dict:
    import torch

    from tokenizer_vqvae import MotionVQVAE
    from tokenizer_vqvae.data import load_split_keypoints

    torch.set_num_threads(threads)
    t0 = time.time()
    vq = MotionVQVAE.from_pretrained(checkpoint)
    test = load_split_keypoints(corpus, split, split_clips or None, source=source)
    train = load_split_keypoints(corpus, "train", train_limit)
    rec = reconstruction_metrics(vq, test)
    code = codebook_metrics(vq, train)
    inv = invariance(vq, test)
    targets = {
        "mpjpe_mm<=25": rec["mpjpe_mm"] <= 25.0,
        "bone_frames_within_1cm>=0.95": rec["bone_frames_within_1cm"] >= 0.95,
        "codebook_usage_min>=0.40": code["usage_min"] >= 0.40,
        "invariance_identical_float64": inv["float64"]["fraction_identical"] == 1.0,
        "invariance_identical_float32": inv["float32"]["fraction_identical"] == 1.0,
    }
    return {"checkpoint": str(checkpoint), "corpus": str(corpus), "split": split, "source": source, "reconstruction": rec,
            "codebook_train": {**code, "clips": len(train)}, "invariance": inv, "targets_met": targets,
            "eval_seconds": round(time.time() - t0, 1)}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m eval.vqvae_eval", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--checkpoint", default="checkpoints/vqvae")
    p.add_argument("--corpus", default="data/corpus")
    p.add_argument("--split", default="test")
    p.add_argument("--train-limit", type=int, default=None, help="use only the first N training clips for usage")
    p.add_argument("--split-clips", type=int, default=0,
                   help="use only the first N clips of --split (0 = all; 640 = the test split before it grew)")
    p.add_argument("--source", default=None, help="only the --split clips of this source (scripted, bvh, ...)")
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--out", help="also write the JSON here")
    p.add_argument("--manifest", action="store_true", help="store the metrics in the checkpoint's MANIFEST.json")
    args = p.parse_args(argv)
    if args.out:
        check_output_path(args.out, what="result")  # fails now, not after the work

    try:
        res = evaluate(args.checkpoint, args.corpus, args.split, args.train_limit, args.threads,
                       split_clips=args.split_clips, source=args.source)
    except MotionGenError as exc:
        print(f"vqvae_eval: error: {exc}", file=sys.stderr)
        return 2

    print_json(res, args.out)
    if args.manifest:
        mpath = Path(args.checkpoint) / "MANIFEST.json"
        manifest = json.loads(mpath.read_text()) if mpath.is_file() else {}
        manifest.setdefault("metrics", {})["eval"] = res
        manifest["metrics"]["eval_command"] = "python -m eval.vqvae_eval " + " ".join(argv if argv is not None else sys.argv[1:])
        tmp = mpath.with_suffix(".json.tmp")
        tmp.write_text(json.dumps(manifest, indent=2, default=str))
        tmp.replace(mpath)  # atomic
    return 0


if __name__ == "__main__":
    from motiongen.core.errors import run_script

    run_script(main, "python -m eval.vqvae_eval")
