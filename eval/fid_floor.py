"""How much of the Real row's FID is finite-sample bias: FID between real splits under the evaluator.

    python -m eval.fid_floor [--evaluator checkpoints/evaluator] [--corpus data/corpus] [--seed 0]

Prints JSON: FID(test, train) (the Real row), FID(val, train), FID(val, test), FID(random train subset of the
test split's size, train) — the same distribution, so only sample-size bias (and no evaluator overfitting) —
and FID(train half, other train half).
"""
from __future__ import annotations

import argparse
import json

from motiongen.data.schema import load_corpus


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(prog="python -m eval.fid_floor", description=__doc__.split("\n")[0])
    p.add_argument("--evaluator", default="checkpoints/evaluator")
    p.add_argument("--corpus", default="data/corpus")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)

    import numpy as np
    import torch

    from eval.data import load_split
    from eval.evaluator import Evaluator
    from eval.metrics import fid

    torch.set_num_threads(1)
    ev = Evaluator.from_pretrained(args.evaluator)
    dd = load_corpus(args.corpus)
    emb = {s: ev.embed_features(load_split(dd[s], None, False, s)["features"]) for s in ("train", "val", "test")}
    train = emb["train"]
    subset = train[np.random.default_rng(args.seed).permutation(len(train))[:len(emb["test"])]]
    half = len(train) // 2
    result = {"n": {k: len(v) for k, v in emb.items()},
              "fid_test_vs_train": fid(emb["test"], train), "fid_val_vs_train": fid(emb["val"], train),
              "fid_val_vs_test": fid(emb["val"], emb["test"]),
              "fid_train_subset_vs_train": fid(subset, train),
              "fid_train_half_vs_other_half": fid(train[:half], train[half:])}
    print(json.dumps(result, indent=2))
    return result


if __name__ == "__main__":
    from motiongen.core.errors import run_script

    run_script(main, "python -m eval.fid_floor")
