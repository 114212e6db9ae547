"""Choose an LM checkpoint's sampling defaults (top-k, classifier-free guidance) on the *validation* split.

    python -m eval.select_sampling --model checkpoints/lm-base [--top-k 0 5 10 20] [--guidance 1 1.5 2 3] [--write]
        [--skeleton-floor checkpoints/lm2-base]

Every (top-k, guidance) pair runs the category check of eval/lm_category_check.py on the val split (one text
per single-category clip, same seed for every pair); the pair with the highest category match wins (ties: the
smaller guidance, then the larger top-k, i.e. the milder change to plain sampling).

`--skeleton-floor MODEL` adds a constraint, for a fine-tuned model that must not lose bone-length plausibility
to the model it came from (issue 14: R0's Skeleton >= the base's): MODEL runs the same check on the same val texts
with its own saved sampling, and only pairs whose mean Skeleton (rewards.skeleton over the generated motions) is
at least MODEL's are eligible. Strong guidance and large top-k raise category match and lower Skeleton, so the
unconstrained choice trades one for the other. If no pair is eligible, the one with the highest Skeleton is
chosen and `skeleton_floor.met` is false. `--write` stores the winner
in the checkpoint's motiongen.json ("generation"), which `motiongen generate` uses. The test split is never
touched, so test-split numbers measured afterwards stay honest. Prints one JSON object (also --out).
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from motiongen.core.io import check_output_path, print_json, write_atomic_file

ROOT = Path(__file__).resolve().parents[1]


def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m eval.select_sampling", description=__doc__.split("\n")[0])
    p.add_argument("--model", default=str(ROOT / "checkpoints" / "lm-base"))
    p.add_argument("--corpus", default="data/corpus")
    p.add_argument("--cache-dir", default=str(ROOT / "runs" / "lm_cache"), help="token cache of the corpus")
    p.add_argument("--top-k", type=int, nargs="+", default=[0, 5, 10, 20], help="0 = no top-k")
    p.add_argument("--guidance", type=float, nargs="+", default=[1.0, 1.5, 2.0, 3.0], help="1 = no guidance")
    p.add_argument("--guidance-start", type=int, default=0,
                   help="motion steps sampled before guidance starts (fixed over the grid; chosen with the "
                        "consistency error of eval.r0_compare, which this check does not measure)")
    p.add_argument("--skeleton-floor", metavar="MODEL",
                   help="only pairs whose val Skeleton is at least MODEL's (at MODEL's own sampling) are eligible")
    p.add_argument("--texts-per-clip", type=int, default=1)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--write", action="store_true", help="store the winner in MODEL/motiongen.json")
    p.add_argument("--out", help="also write the JSON here")
    args = p.parse_args(argv)
    if args.out:
        check_output_path(args.out, what="result")  # fails now, not after the work

    from eval.lm_category_check import main as category_check

    def check(model, sampling):
        return category_check(["--model", model, "--corpus", args.corpus, "--cache-dir", args.cache_dir, "--split", "val",
                               "--texts-per-clip", str(args.texts_per_clip), "--compositions", "0",
                               "--seed", str(args.seed), "--threads", str(args.threads), *sampling])

    floor = None
    if args.skeleton_floor:
        r = check(args.skeleton_floor, [])  # its own saved sampling
        floor = {"model": args.skeleton_floor, "sampling": r["sampling"], "skeleton": r["skeleton"],
                 "category_match": r["category_match"]}
        print(f"skeleton floor ({args.skeleton_floor}): {r['skeleton']:.5f}", file=sys.stderr)
    rows = []
    for k in args.top_k:
        for g in args.guidance:
            r = check(args.model, ["--temperature", "1.0", "--top-k", str(k), "--guidance", str(g),
                                   "--guidance-start", str(args.guidance_start)])
            rows.append({"top_k": k, "guidance": g, "category_match": r["category_match"], "skeleton": r["skeleton"],
                         "mean_generated_frames": r["mean_generated_frames"], "texts": r["texts"]})
            print(f"top_k={k} guidance={g}: {r['category_match']:.3f} (skeleton {r['skeleton']:.5f})", file=sys.stderr)
    eligible = [r for r in rows if floor is None or r["skeleton"] >= floor["skeleton"]]
    if eligible:
        best = max(eligible, key=lambda r: (r["category_match"], -r["guidance"], r["top_k"]))
    else:
        best = max(rows, key=lambda r: (r["skeleton"], r["category_match"]))
    if floor is not None:
        floor["met"] = bool(eligible)
        floor["eligible_pairs"] = len(eligible)
    rule = "category match" + (f", Skeleton >= {args.skeleton_floor}'s" if floor else "")
    result = {"model": args.model, "split": "val", "seed": args.seed, "rule": rule, "skeleton_floor": floor,
              "grid": rows,
              "chosen": {"temperature": 1.0, "top_k": best["top_k"] or None, "top_p": None,
                         "guidance": best["guidance"], "guidance_start": args.guidance_start},
              "chosen_val_category_match": best["category_match"], "chosen_val_skeleton": best["skeleton"]}
    if args.write:
        meta_path = Path(args.model) / "motiongen.json"
        meta = json.loads(meta_path.read_text())
        # a side_guidance chosen by eval.side_check --select-side-guidance stays
        meta["generation"] = {**{k: v for k, v in (meta.get("generation") or {}).items() if k == "side_guidance"},
                              **result["chosen"]}
        meta["generation_selected_by"] = f"python -m eval.select_sampling (val split, {rule})"
        write_atomic_file(meta_path, json.dumps(meta, indent=2) + "\n")

    print_json(result, args.out)
    return result


if __name__ == "__main__":
    from motiongen.core.errors import run_script

    run_script(main, "python -m eval.select_sampling")
