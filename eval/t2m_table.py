"""Table 1 of the paper: text-to-motion quality of generator checkpoints, with a Real row.

    python -m eval.t2m_table --models checkpoints/lm-base checkpoints/lm-r0 [--repeats 20]
    python -m eval.t2m_table --out eval/results/real      # the Real row alone (the evaluator's quality)

Protocol (Guo et al. 2022 / T2M-GPT, on this corpus's test split; every number is mean ± 95% CI over
`repeats` repetitions, 1.96 * std / sqrt(n)):
- each repetition pairs every test clip with one of its texts (seeded), generates one motion per text
  (batched, a fresh seed per repetition), embeds texts and motions with the evaluator
  (checkpoints/evaluator) and shuffles the pairs;
- R-Precision top-1/2/3 and MMDist over consecutive batches of 32 (eval/metrics.py);
- FID of the generated motions against the real *train* motions (the same reference as the Real row,
  whose FID is real test vs real train: the floor a perfect generator would reach at this sample size);
- Diversity over 300 random pairs of the generated motions; MultiModality over `mm_samples`
  generations for each of `mm_texts` test texts (10 pairs per text), in the first `mm_repeats` repetitions;
- Skeleton (rewards.skeleton, G1 bone-length band, higher is better) and Smooth (rewards.smoothness,
  mean step of the 45-d pose per frame, lower is better) averaged over the generated motions;
- with --with-start-pose, each text is conditioned on its clip's first frame (canonicalised) and the
  keyframe-consistency error (rewards.consistency_error_mm, first four frames, mm) is added.

`evaluate_generator(generator, evaluator, test, reference_emb, ...)` is the reusable core (ablation.py
and the tests call it); a generator is any object with `generate_batch(texts, start_poses=None, seed=...,
**sampling) -> list of (T, 15, 3)`.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from eval.metrics import diversity, fid, matching_stats, mean_ci, multimodality
from eval.tables import Column, bar_plot, print_written, write_table
from motiongen.geometry import canonicalize
from motiongen.errors import MotionGenError

REPO_ROOT = Path(__file__).resolve().parents[1]

TABLE1_COLUMNS = [
    Column("top1", "R-Prec. Top-1", "higher"),
    Column("top2", "R-Prec. Top-2", "higher"),
    Column("top3", "R-Prec. Top-3", "higher"),
    Column("fid", "FID", "lower"),
    Column("mm_dist", "MMDist", "lower"),
    Column("diversity", "Diversity", "real"),
    Column("mmodality", "MModality", "higher"),
    Column("skeleton", "Skeleton", "higher"),
    Column("smooth", "Smooth", "lower", digits=4),
]
CONSISTENCY_COLUMN = Column("consistency_mm", "Consist. (mm)", "lower", digits=1)


def _stat(values) -> dict:
    """Mean and 95% interval over the repetitions; no interval (None, printed "–") from a single value."""
    m, c = mean_ci(np.asarray(values, dtype=np.float64))
    return {"mean": float(m), "ci": float(c) if len(values) > 1 else None}


def _rp_stats(rows) -> dict:
    m, c = mean_ci(np.asarray(rows, dtype=np.float64))
    return {f"top{k + 1}": {"mean": float(m[k]), "ci": float(c[k])} for k in range(len(m))}


def _text_emb(evaluator, texts: list[str], text_table: dict | None) -> np.ndarray:
    if text_table is not None and all(t in text_table for t in texts):
        return evaluator.embed_sentence_embeddings(np.stack([text_table[t] for t in texts]))
    return evaluator.embed_texts(texts)


def _motion_scores(motions) -> tuple[float, float]:
    from rewards import skeleton_batch, smoothness_batch

    return float(np.mean(skeleton_batch(motions))), float(np.mean(smoothness_batch(motions)))


def load_eval_data(corpus, evaluator, max_clips: int | None = None, progress: bool = True) -> dict:
    """Test split (keypoints, texts, features) and the evaluator embeddings of the train motions (FID
    reference). `corpus` is a path or a loaded DatasetDict."""
    from eval.data import load_split
    from motiongen.data.schema import load_corpus

    dd = load_corpus(corpus) if isinstance(corpus, (str, Path)) else corpus
    test = load_split(dd["test"], max_clips, progress, "test")
    train = load_split(dd["train"], None, progress, "train")
    return {"test": test, "train": train, "reference_emb": evaluator.embed_features(train["features"])}


def real_reference(evaluator, test: dict, train: dict | None = None, repeats: int = 20, seed: int = 0,
                   text_table: dict | None = None, reference_emb: np.ndarray | None = None,
                   batch_size: int = 32) -> dict:
    """The Real row: real test motions scored like generated ones. FID is real test vs real train (one
    number: the motions do not change between repetitions); R-Precision/MMDist vary with the text
    pairing and shuffling, Diversity with its random pairs. Returns flat floats (`<key>` and `<key>_ci`)."""
    t0 = time.time()
    test_emb = evaluator.embed_features(test["features"])
    if reference_emb is None:
        if train is None:
            raise MotionGenError("real_reference: needs the train split or its embeddings")
        reference_emb = evaluator.embed_features(train["features"])
    rng = np.random.default_rng(seed)
    rp, mmd, div = [], [], []
    for r in range(repeats):
        chosen = [ts[rng.integers(len(ts))] for ts in test["texts"]]
        order = rng.permutation(len(chosen))
        te = _text_emb(evaluator, [chosen[i] for i in order], text_table)
        p, d = matching_stats(te, test_emb[order], batch_size=batch_size)
        rp.append(p)
        mmd.append(d)
        div.append(diversity(test_emb, seed=seed + r))
    skel, smooth = _motion_scores(test["keypoints"])
    # FID, Skeleton and Smooth of the real motions are single numbers (nothing varies between repetitions).
    metrics = {**_rp_stats(rp), "fid": {"mean": fid(test_emb, reference_emb), "ci": None},
               "mm_dist": _stat(mmd), "diversity": _stat(div), "skeleton": {"mean": skel, "ci": None},
               "smooth": {"mean": smooth, "ci": None}}
    flat = {}
    for k, v in metrics.items():
        flat[k] = v["mean"]
        flat[f"{k}_ci"] = v["ci"]
    flat.update({"repeats": repeats, "batch_size": batch_size, "n_test": len(test_emb), "n_reference": len(reference_emb),
                 "wall_s": round(time.time() - t0, 1)})
    return flat


def _flat_to_metrics(flat: dict) -> dict:
    return {k: {"mean": flat[k], "ci": flat.get(f"{k}_ci")} for k in
            ("top1", "top2", "top3", "fid", "mm_dist", "diversity", "skeleton", "smooth") if k in flat}


def _generate(generator, texts, seed: int, batch_size: int, gen_kwargs: dict, start_poses=None, bar=None):
    from motiongen.skeleton import check_keypoints

    out = []
    for b, s in enumerate(range(0, len(texts), batch_size)):
        chunk = texts[s : s + batch_size]
        kw = dict(gen_kwargs)
        if start_poses is not None:
            kw["start_poses"] = start_poses[s : s + batch_size]
        motions = list(generator.generate_batch(chunk, seed=int(seed) + b, **kw))
        if len(motions) != len(chunk):
            raise MotionGenError(f"generator returned {len(motions)} motions for {len(chunk)} texts")
        for i, m in enumerate(motions):
            out.append(check_keypoints(m, f"generated motion for {chunk[i]!r}", min_frames=2))
        if bar is not None:
            bar.update(len(chunk))
    return out


def evaluate_generator(generator, evaluator, test: dict, reference_emb: np.ndarray, repeats: int = 20,
                       seed: int = 0, mm_texts: int = 100, mm_samples: int = 30, mm_repeats: int | None = None,
                       gen_batch_size: int = 64, gen_kwargs: dict | None = None, with_start_pose: bool = False,
                       progress: bool = True, name: str = "model", batch_size: int = 32) -> dict:
    """Score one generator on the test split (see the module notes). `test` is a `load_split` dict,
    `reference_emb` the evaluator embeddings of the real train motions. Returns
    {"metrics": {key: {"mean", "ci"}}, "raw": per-repetition values, "counts": ..., "timing_s": ...}."""
    from tqdm import tqdm

    gen_kwargs = dict(gen_kwargs or {})
    mm_repeats = repeats if mm_repeats is None else min(int(mm_repeats), repeats)
    n = len(test["texts"])
    mm_n = min(int(mm_texts), n) if mm_samples and mm_samples >= 2 else 0
    total = repeats * n + (mm_repeats * mm_n * mm_samples if mm_n else 0)
    bar = tqdm(total=total, desc=f"generate {name}", unit="motion", disable=not progress)
    t0 = time.time()
    gen_s = 0.0
    raw = {k: [] for k in ("rp", "fid", "mm_dist", "diversity", "skeleton", "smooth", "consistency_mm",
                           "mmodality")}
    # Start poses in their own canonical frame (pelvis at the origin facing +x): the generator returns motions
    # in the start pose's canonical frame, so the consistency error compares like with like.
    start = [canonicalize(k[:1])[0][0] for k in test["keypoints"]] if with_start_pose else None
    for r in range(repeats):
        rng = np.random.default_rng([seed, r])
        chosen = [ts[rng.integers(len(ts))] for ts in test["texts"]]
        tg = time.time()
        motions = _generate(generator, chosen, seed * 1_000_003 + r * 10_007, gen_batch_size, gen_kwargs,
                            start, bar)
        gen_s += time.time() - tg
        m_emb = evaluator.embed_motions(motions)
        t_emb = evaluator.embed_texts(chosen)
        order = rng.permutation(n)
        p, d = matching_stats(t_emb[order], m_emb[order], batch_size=batch_size)
        raw["rp"].append(p)
        raw["mm_dist"].append(d)
        raw["fid"].append(fid(m_emb, reference_emb))
        raw["diversity"].append(diversity(m_emb, seed=seed + r))
        skel, smooth = _motion_scores(motions)
        raw["skeleton"].append(skel)
        raw["smooth"].append(smooth)
        if with_start_pose:
            from rewards import consistency_error_mm_batch

            raw["consistency_mm"].append(float(np.mean(consistency_error_mm_batch(motions, start))))
        if r < mm_repeats and mm_n:
            pick = rng.choice(n, mm_n, replace=False)
            texts = [test["texts"][i][rng.integers(len(test["texts"][i]))] for i in pick]
            rep_texts = [t for t in texts for _ in range(mm_samples)]
            tg = time.time()
            mm_motions = _generate(generator, rep_texts, seed * 1_000_003 + r * 10_007 + 5_000, gen_batch_size,
                                   gen_kwargs, None if start is None else [start[i] for i in pick for _ in range(mm_samples)],
                                   bar)
            gen_s += time.time() - tg
            emb = evaluator.embed_motions(mm_motions).reshape(mm_n, mm_samples, -1)
            raw["mmodality"].append(multimodality(emb, seed=seed + r))
    bar.close()
    metrics = {**_rp_stats(raw["rp"])}
    for k in ("fid", "mm_dist", "diversity", "skeleton", "smooth", "consistency_mm", "mmodality"):
        metrics[k] = _stat(raw[k]) if raw[k] else None
    return {"metrics": metrics, "raw": raw,
            "counts": {"repeats": repeats, "batch_size": batch_size, "mm_repeats": mm_repeats if mm_n else 0, "n_test": n,
                       "mm_texts": mm_n, "mm_samples": mm_samples if mm_n else 0,
                       "generations": total, "gen_batch_size": gen_batch_size, "gen_kwargs": gen_kwargs},
            "timing_s": {"generation": round(gen_s, 1), "total": round(time.time() - t0, 1)}}


def load_generator(path):
    try:
        from motiongen.generate import MotionGenerator
    except ImportError as exc:
        raise MotionGenError(f"cannot load generators: motiongen.generate is not available ({exc})") from None
    return MotionGenerator.from_pretrained(path)


def table1(rows: list[dict], out_stem, repeats_note: str, notes: list[str], meta: dict,
           with_consistency: bool = False) -> dict:
    cols = TABLE1_COLUMNS + ([CONSISTENCY_COLUMN] if with_consistency else [])
    paths = write_table(out_stem, rows, cols, "Table 1: text-to-motion on the G1 corpus test split",
                        [repeats_note, *notes], meta)
    paths["png"] = bar_plot(Path(out_stem).with_suffix(".png"), rows, cols, "Table 1 (mean ± 95% CI)")
    return paths


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m eval.t2m_table", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--models", nargs="*", default=[],
                   help="generator checkpoint folders (none: only the Real row, i.e. the evaluator's own quality)")
    p.add_argument("--names", nargs="+", help="row names (default: folder names)")
    p.add_argument("--evaluator", default="checkpoints/evaluator", help="evaluator checkpoint folder")
    p.add_argument("--corpus", default="data/corpus", help="corpus folder (its test split is used)")
    p.add_argument("--out", default="eval/results/table1", help="output stem (.md/.csv/.json/.png)")
    p.add_argument("--repeats", type=int, default=20, help="repetitions (default 20, as the field)")
    p.add_argument("--mm-texts", type=int, default=100, help="texts for MultiModality")
    p.add_argument("--mm-samples", type=int, default=30, help="generations per MultiModality text")
    p.add_argument("--mm-repeats", type=int, help="repetitions that include MultiModality (default: all)")
    p.add_argument("--max-clips", type=int, help="use only the first N test clips (smoke runs)")
    p.add_argument("--gen-batch-size", type=int, default=64, help="texts per generate_batch call")
    p.add_argument("--temperature", type=float, default=1.0)
    p.add_argument("--top-k", type=int, default=None)
    p.add_argument("--top-p", type=float, default=None)
    p.add_argument("--with-start-pose", action="store_true",
                   help="condition on each clip's first frame and add the consistency error (mm) column")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=1, help="torch threads")
    p.add_argument("--no-progress", action="store_true")
    return p


def gen_kwargs_from(args) -> dict:
    kw = {"temperature": args.temperature}
    if args.top_k is not None:
        kw["top_k"] = args.top_k
    if args.top_p is not None:
        kw["top_p"] = args.top_p
    return kw


def main(argv=None) -> int:
    import torch

    from eval.evaluator import Evaluator

    args = build_parser().parse_args(argv)
    from motiongen.io import check_output_path

    check_output_path(Path(args.out).with_suffix(".json"), what="table")  # fails now, not after the evaluation
    if args.names and len(args.names) != len(args.models):
        raise MotionGenError(f"--names has {len(args.names)} entries for {len(args.models)} models")
    if args.repeats < 1:
        raise MotionGenError("--repeats must be >= 1")
    torch.set_num_threads(args.threads)
    t0 = time.time()
    ev = Evaluator.from_pretrained(args.evaluator)
    data = load_eval_data(args.corpus, ev, args.max_clips, not args.no_progress)
    real = real_reference(ev, data["test"], repeats=args.repeats, seed=args.seed,
                          reference_emb=data["reference_emb"])
    rows = [{"name": "Real", "metrics": {**_flat_to_metrics(real), "mmodality": None}, "wall_s": real["wall_s"]}]
    names = args.names or [Path(m).name for m in args.models]
    results, sampling_used = {}, {}
    for name, path in zip(names, args.models):
        gen = load_generator(path)
        res = evaluate_generator(gen, ev, data["test"], data["reference_emb"], repeats=args.repeats,
                                 seed=args.seed, mm_texts=args.mm_texts, mm_samples=args.mm_samples,
                                 mm_repeats=args.mm_repeats, gen_batch_size=args.gen_batch_size,
                                 gen_kwargs=gen_kwargs_from(args), with_start_pose=args.with_start_pose,
                                 progress=not args.no_progress, name=name)
        results[name] = res
        if hasattr(gen, "sampling_defaults"):  # what was actually used: the checkpoint's defaults + flags
            sampling_used[name] = {**gen.sampling_defaults(), **gen_kwargs_from(args)}
        rows.append({"name": name, "model": str(path), "metrics": res["metrics"], "counts": res["counts"],
                     "timing_s": res["timing_s"]})
        print(f"t2m_table: {name}: {json.dumps({k: v and round(v['mean'], 4) for k, v in res['metrics'].items()})} "
              f"({res['timing_s']['total']:.0f}s)", file=sys.stderr)
    wall = time.time() - t0
    per_model = ", ".join(f"{k}: {v['timing_s']['total']:.0f}s" for k, v in results.items())
    counts = next(iter(results.values()))["counts"] if results else {}
    repeats_note = (f"{args.repeats} repetitions (mean ± 95% CI, 1.96·std/√n) over {len(data['test']['texts'])} "
                    "test clips, one generation per clip per repetition" +
                    (f"; MultiModality: {counts['mm_texts']} texts × {counts['mm_samples']} generations in "
                     f"{counts['mm_repeats']} repetition(s)." if counts.get("mm_texts") else "."))
    notes = [
        "R-Precision and MMDist over shuffled batches of 32 (one text per clip, seeded); FID against the "
        f"evaluator embeddings of the {len(data['reference_emb'])} real train motions (Real row: real test vs real "
        "train, a single number); Diversity over 300 pairs.",
        "Skeleton: rewards.skeleton (G1 bone-length band, 1 = always inside); Smooth: rewards.smoothness "
        "(mean per-frame step of the 45-d pose, m/frame at 20 fps).",
        f"Evaluator: {args.evaluator}; seed {args.seed}; sampling (each checkpoint's motiongen.json defaults, "
        f"overridden by flags {json.dumps(gen_kwargs_from(args))}): "
        + ("; ".join(f"{k}: {json.dumps(v)}" for k, v in sampling_used.items()) or "none") + ".",
        f"Wall time: {wall / 60:.1f} min for the whole table on this machine "
        f"({per_model or 'no models'}).",
    ]
    meta = {"command": "python -m eval.t2m_table " + " ".join(sys.argv[1:] if argv is None else argv),
            "wall_s": round(wall, 1), "evaluator": args.evaluator, "corpus": args.corpus}
    paths = table1(rows, REPO_ROOT / args.out if not Path(args.out).is_absolute() else args.out,
                   repeats_note, notes, meta, args.with_start_pose)
    print_written(paths)
    return 0


if __name__ == "__main__":
    from motiongen.errors import run_script

    run_script(main, "python -m eval.t2m_table")
