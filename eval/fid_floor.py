"""How much of the Real row's FID is finite-sample bias: FID between real splits under the evaluator.

    python eval/fid_floor.py [--evaluator checkpoints/evaluator] [--corpus data/corpus] [--seed 0]

Prints JSON: FID(test, train) (the Real row), FID(val, train), FID(val, test), FID(random train subset of the
test split's size, train) — the same distribution, so only sample-size bias (and no evaluator overfitting) —
and FID(train half, other train half).
"""
from __future__ import annotations

if __name__ == "__main__" and not __package__:  # import the package `eval` from the repo root (see t2m_table.py)
    import sys as _sys
    from pathlib import Path as _Path

    _here = _Path(__file__).resolve().parent
    _sys.path[:] = [p for p in _sys.path if _Path(p or ".").resolve() != _here]
    _sys.path.insert(0, str(_here.parent))

import argparse
import json


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--evaluator", default="checkpoints/evaluator")
    p.add_argument("--corpus", default="data/corpus")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)

    import numpy as np
    import torch

    from eval.evaluator import Evaluator
    from eval.metrics import fid
    from eval.train_evaluator import load_split
    from motiongen.data.schema import load_corpus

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
    main()
