"""mu and sigma of the normalised smoothness reward R+ (eq. 6, `smooth_variant: normalized`) measured on a corpus.

    python -m rewards.smooth_stats --corpus data/corpus --out runs/smooth_stats.json [--split train]

R+ = exp(-|s - mu| / sigma) scores a motion's smoothness metric s (`rewards.functions.smoothness`: the mean
per-frame step of the flattened 45-vector, metres per frame at 20 fps). The paper's mu = 0.08 and sigma =
0.104177 are HumanML3D/AMASS numbers; here mu is the mean of s over the clips of the corpus split and sigma its
standard deviation (population std, ddof = 0), one s per clip, so R+ peaks at the smoothness of our own data.
The JSON written holds mu, sigma, n_clips, the split, the corpus, the command and a few quantiles of s; the GRPO
config takes mu and sigma from it (configs/grpo_lm2.yaml states them with the command that produced them).
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from motiongen.core.errors import MotionGenError
from motiongen.core.io import check_output_path, git_commit, write_atomic_file
from motiongen.data.schema import load_corpus
from rewards.functions import smoothness


def smoothness_stats(motions) -> dict:
    """mu (mean), sigma (population std) and quantiles of s over `motions` ((T, 15, 3) arrays, T >= 2)."""
    s = np.array([smoothness(m) for m in motions], dtype=np.float64)
    if len(s) == 0:
        raise MotionGenError("smooth_stats: no motions")
    q = np.quantile(s, [0.05, 0.5, 0.95])
    return {"mu": float(s.mean()), "sigma": float(s.std()), "n_clips": int(len(s)),
            "quantiles": {"p05": float(q[0]), "median": float(q[1]), "p95": float(q[2])},
            "min": float(s.min()), "max": float(s.max())}


def corpus_smooth_stats(corpus, split: str = "train") -> dict:
    """`smoothness_stats` of every clip of the corpus split (the keypoints as stored: s is unchanged by moving or
    turning a motion, so canonicalising first would give the same numbers)."""
    dd = load_corpus(corpus)
    if split not in dd:
        raise MotionGenError(f"{corpus}: no split {split!r} (splits: {', '.join(dd)})")
    out = smoothness_stats(dd[split]["keypoints"])
    return {**out, "split": split, "corpus": str(corpus)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m rewards.smooth_stats", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--corpus", default="data/corpus", help="corpus folder (`motiongen data build`)")
    ap.add_argument("--split", default="train", help="split measured (default train: the split GRPO prompts use)")
    ap.add_argument("--out", required=True, help="JSON file written")
    args = ap.parse_args(argv)
    try:
        check_output_path(args.out, what="result")  # fails now, not after reading the corpus
        stats = corpus_smooth_stats(args.corpus, args.split)
    except MotionGenError as exc:
        print(f"smooth_stats: error: {exc}", file=sys.stderr)
        return 2
    command = "python -m rewards.smooth_stats " + " ".join(sys.argv[1:] if argv is None else argv)
    doc = {"statistic": "s = rewards.functions.smoothness (m/frame); mu = mean over clips, sigma = std (ddof 0)",
           **stats, "command": command, "git_commit": git_commit()}
    write_atomic_file(Path(args.out), json.dumps(doc, indent=1) + "\n")
    print(f"mu = {stats['mu']:.6f}, sigma = {stats['sigma']:.6f} over {stats['n_clips']} {args.split} clips "
          f"of {args.corpus} -> {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
