"""Table 1 of the paper: text-to-motion quality of generator checkpoints, with a Real row.

    python -m eval.t2m_table --models checkpoints/lm-base checkpoints/lm-r0 [--repeats 20]
    python -m eval.t2m_table --out eval/results/real      # the Real row alone (the evaluator's quality)
    python -m eval.t2m_table --models checkpoints/lm-r0 --executed [--executed-max-clips 64] [--workers 2]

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

Physical block (--executed, issue 15): each model also gets a "<name> (executed)" row. The motions its kinematic
row generated in the first --executed-repeats repetitions, for --executed-max-clips test clips (a seeded choice, the
same for every model; default all), are retargeted by mink IK (--workers processes), tracked from their first frame
by the policy --policy in MuJoCo (one batched tracker.rollouts.run_clips per repetition) and the robot's simulated
keypoints at the 20 fps frame times are scored by the same functions (eval/executed.py says what counts as
executed). After a fall only the frames before it are scored (nothing is filled in) and the fall rate stands beside
the scores; the rows add "Fall rate" and "Track. err (m)" (mean keypoint distance executed vs generated) columns.
The JSON row also holds the same motions scored kinematically on the same clips ("kinematic_same_clips") and one
record per executed motion ("clips").

`evaluate_generator(generator, evaluator, test, reference_emb, ...)` is the reusable core (ablation.py
and the tests call it); a generator is any object with `generate_batch(texts, start_poses=None, seed=...,
**sampling) -> list of (T, 15, 3)`.
"""
from __future__ import annotations

import argparse
import contextlib
import json
import sys
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from eval.executed import execute_motions, retarget_pool
from eval.metrics import diversity, fid, matching_stats, mean_ci, multimodality, wilson
from eval.tables import Column, bar_plot, print_written, write_table
from motiongen.apps.references import select_rows
from motiongen.core.geometry import canonicalize
from motiongen.core.errors import MotionGenError
from motiongen.apps.generate import SAMPLING_FLAGS, add_sampling_arguments, sampling_kwargs
from motiongen.core.io import check_output_path
from motiongen.core.skeleton import check_keypoints
from motiongen.data.schema import load_corpus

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
EXECUTED_COLUMNS = [Column("fall_rate", "Fall rate", "lower"), Column("tracking_error_m", "Track. err (m)", "lower")]
EXECUTED_SUFFIX = " (executed)"
MIN_EXECUTED_FRAMES = 4  # one 4-frame token step, the shortest motion the LM generates


def _stat(values) -> dict:
    """Mean and 95% interval over the repetitions; no interval (None, printed "–") from a single value."""
    m, c = mean_ci(np.asarray(values, dtype=np.float64))
    return {"mean": float(m), "ci": float(c) if len(values) > 1 else None}


def _rp_stats(rows) -> dict:
    """R-Precision top-k over the repetitions (no interval from a single one, as `_stat`)."""
    m, c = mean_ci(np.asarray(rows, dtype=np.float64))
    return {f"top{k + 1}": {"mean": float(m[k]), "ci": float(c[k]) if len(rows) > 1 else None} for k in range(len(m))}


def _text_emb(evaluator, texts: list[str], text_table: dict | None) -> np.ndarray:
    if text_table is not None and all(t in text_table for t in texts):
        return evaluator.embed_sentence_embeddings(np.stack([text_table[t] for t in texts]))
    return evaluator.embed_texts(texts)


def _motion_scores(motions) -> tuple[float, float]:
    from rewards.functions import skeleton_batch, smoothness_batch

    return float(np.mean(skeleton_batch(motions))), float(np.mean(smoothness_batch(motions)))


def _score(evaluator, texts: list[str], motions, reference_emb: np.ndarray, rng, diversity_seed: int,
           batch_size: int) -> dict:
    """One repetition's scores of motions paired with their texts: R-Precision top-1..3 ("rp") and MMDist over
    batches of `batch_size` after a shuffle drawn from `rng` (None for both when there are fewer pairs than one
    batch), FID against `reference_emb`, Diversity, Skeleton, Smooth."""
    n = len(motions)
    m_emb = evaluator.embed_motions(motions)
    t_emb = evaluator.embed_texts(texts)
    order = rng.permutation(n)
    p, d = matching_stats(t_emb[order], m_emb[order], batch_size=batch_size) if n >= batch_size else (None, None)
    skel, smooth = _motion_scores(motions)
    return {"rp": p, "mm_dist": d, "fid": fid(m_emb, reference_emb), "diversity": diversity(m_emb, seed=diversity_seed),
            "skeleton": skel, "smooth": smooth}


def load_eval_data(corpus, evaluator, max_clips: int | None = None, progress: bool = True, split: str = "test") -> dict:
    """The scored split (keypoints, texts, features; the test split unless `split` names another, returned under
    "test") and the evaluator embeddings of the train motions (FID reference). `corpus` is a path or a loaded
    DatasetDict."""
    from eval.data import load_split

    dd = load_corpus(corpus) if isinstance(corpus, (str, Path)) else corpus
    if split not in dd or split == "train":
        raise MotionGenError(f"load_eval_data: no scoreable split {split!r} (have {sorted(dd)})")
    test = load_split(dd[split], max_clips, progress, split)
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
                       progress: bool = True, name: str = "model", batch_size: int = 32, keep_motions: int = 0) -> dict:
    """Score one generator on the test split (see the module notes). `test` is a `load_split` dict,
    `reference_emb` the evaluator embeddings of the real train motions. Returns
    {"metrics": {key: {"mean", "ci"}}, "raw": per-repetition values, "counts": ..., "timing_s": ...}, and with
    `keep_motions` = R also "motions": the first R repetitions' [{"texts", "motions"}] (one per test clip, in
    order), e.g. for `evaluate_executed`."""
    gen_kwargs = dict(gen_kwargs or {})
    mm_repeats = repeats if mm_repeats is None else min(int(mm_repeats), repeats)
    n = len(test["texts"])
    if n < batch_size:  # fails before any generation
        raise MotionGenError(f"R-Precision needs at least batch_size={batch_size} test clips, got {n}")
    mm_n = min(int(mm_texts), n) if mm_samples and mm_samples >= 2 else 0
    total = repeats * n + (mm_repeats * mm_n * mm_samples if mm_n else 0)
    bar = tqdm(total=total, desc=f"generate {name}", unit="motion", disable=not progress)
    t0 = time.time()
    gen_s = 0.0
    raw = {k: [] for k in ("rp", "fid", "mm_dist", "diversity", "skeleton", "smooth", "consistency_mm",
                           "mmodality")}
    kept: list[dict] = []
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
        if r < keep_motions:
            kept.append({"texts": chosen, "motions": motions})
        sc = _score(evaluator, chosen, motions, reference_emb, rng, seed + r, batch_size)
        for k in ("rp", "mm_dist", "fid", "diversity", "skeleton", "smooth"):
            raw[k].append(sc[k])
        if with_start_pose:
            from rewards.functions import consistency_error_mm_batch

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
    out = {"metrics": metrics, "raw": raw,
           "counts": {"repeats": repeats, "batch_size": batch_size, "mm_repeats": mm_repeats if mm_n else 0, "n_test": n,
                      "mm_texts": mm_n, "mm_samples": mm_samples if mm_n else 0,
                      "generations": total, "gen_batch_size": gen_batch_size, "gen_kwargs": gen_kwargs},
           "timing_s": {"generation": round(gen_s, 1), "total": round(time.time() - t0, 1)}}
    if keep_motions:
        out["motions"] = kept
    return out


QUALITY_KEYS = ("rp", "mm_dist", "fid", "diversity", "skeleton", "smooth")


def _metrics_from_raw(raw: dict) -> dict:
    """Per-repetition lists (None: not computed in that repetition) -> {key: {"mean", "ci"} or None}."""
    rp = [p for p in raw.get("rp", []) if p is not None]
    metrics = _rp_stats(rp) if rp else {f"top{k + 1}": None for k in range(3)}
    for k, v in raw.items():
        if k != "rp":
            vals = [x for x in v if x is not None]
            metrics[k] = _stat(vals) if vals else None
    return metrics


def evaluate_executed(kept: list[dict], evaluator, reference_emb: np.ndarray, policy, clips=None,
                      categories: list[str] | None = None, seed: int = 0, batch_size: int = 32, pool=None,
                      threads: int = 1, progress: bool = True, name: str = "model") -> dict:
    """The physical block for one generator: `kept` is `evaluate_generator(..., keep_motions=R)["motions"]`; in each
    of those R repetitions the motions of the test clips `clips` (indices; default all) are retargeted and tracked
    by `policy` (eval.executed.execute_motions: IK in `pool`, one batched run_clips), and the robot's simulated
    keypoints are scored like generated ones (`_score`, the same evaluator, reference and shuffles on both sides),
    plus fall rate and tracking error. A fallen motion is scored up to its fall only; one with fewer than
    MIN_EXECUTED_FRAMES executed frames is left out of the quality scores (counted in "unscored"). Returns
    {"metrics", "kinematic" (the same motions, same clips, scored as generated), "raw", "counts", "timing_s",
    "clips" (one record per executed motion)}."""
    raw = {k: [] for k in (*QUALITY_KEYS, "fall_rate", "tracking_error_m")}
    kin = {k: [] for k in QUALITY_KEYS}
    records, t_rt, t_ph, unscored = [], 0.0, 0.0, 0
    t0 = time.time()
    for r, rep in enumerate(kept):
        idx = list(range(len(rep["motions"]))) if clips is None else [int(i) for i in clips]
        texts = [rep["texts"][i] for i in idx]
        motions = [rep["motions"][i] for i in idx]
        cats = None if categories is None else [categories[i] for i in idx]
        recs, timing = execute_motions(motions, policy, categories=cats, pool=pool, threads=threads,
                                       progress=progress, name=f"{name} rep {r}")
        t_rt += timing["retarget"]
        t_ph += timing["physics"]
        ok = [i for i, x in enumerate(recs) if x["executed_frames"] >= MIN_EXECUTED_FRAMES]
        unscored += len(recs) - len(ok)
        # The same shuffle and Diversity pairs on both sides, so executed and kinematic differ only by physics.
        if len(ok) >= 2:
            sc = _score(evaluator, [texts[i] for i in ok], [recs[i]["executed"] for i in ok], reference_emb,
                        np.random.default_rng([seed, r, 1]), seed + r, batch_size)
            for k in QUALITY_KEYS:
                raw[k].append(sc[k])
        sk = _score(evaluator, texts, motions, reference_emb, np.random.default_rng([seed, r, 1]), seed + r, batch_size)
        for k in QUALITY_KEYS:
            kin[k].append(sk[k])
        raw["fall_rate"].append(float(np.mean([x["fell"] for x in recs])))
        errs = [x["tracking_error_m"] for x in recs if x["tracking_error_m"] is not None]
        raw["tracking_error_m"].append(float(np.mean(errs)) if errs else None)
        for i, c, x in zip(range(len(idx)), idx, recs):
            records.append({"repetition": r, "clip": c, "text": texts[i], "scored": i in ok,
                            **{k: v for k, v in x.items() if k != "executed"}})
    n = len(records)
    falls = sum(x["fell"] for x in records)

    return {"metrics": _metrics_from_raw(raw), "kinematic": _metrics_from_raw(kin), "raw": raw,
            "counts": {"repeats": len(kept), "clips": n // max(len(kept), 1), "executed": n, "falls": int(falls),
                       "unscored": unscored, "batch_size": batch_size, "min_executed_frames": MIN_EXECUTED_FRAMES,
                       "fall_rate_wilson": wilson(falls, n) if n else None},
            "timing_s": {"retarget": round(t_rt, 1), "physics": round(t_ph, 1), "total": round(time.time() - t0, 1)},
            "clips": records}


def load_generator(path):
    try:
        from motiongen.apps.generate import MotionGenerator
    except ImportError as exc:
        raise MotionGenError(f"cannot load generators: motiongen.apps.generate is not available ({exc})") from None
    return MotionGenerator.from_pretrained(path)


def table1(rows: list[dict], out_stem, repeats_note: str, notes: list[str], meta: dict,
           with_consistency: bool = False, executed: bool = False) -> dict:
    cols = TABLE1_COLUMNS + ([CONSISTENCY_COLUMN] if with_consistency else []) + (EXECUTED_COLUMNS if executed else [])
    paths = write_table(out_stem, rows, cols, "Table 1: text-to-motion on the G1 corpus test split",
                        [repeats_note, *notes], meta)
    paths["png"] = bar_plot(Path(out_stem).with_suffix(".png"), rows, cols, "Table 1 (mean ± 95% CI)")
    return paths


def _brief(metrics: dict) -> str:
    return json.dumps({k: v and round(v["mean"], 4) for k, v in metrics.items()})


def _executed_notes(executed: dict, args, n_test: int, n_exec: int) -> list[str]:
    def fmt(m, key, d=3):
        v = m.get(key)
        return "-" if v is None else f"{v['mean']:.{d}f}"

    first = next(iter(executed.values()))["counts"]
    subset = "all" if n_exec == n_test else f"a seeded choice of {n_exec} of the {n_test}"
    notes = [
        f"Executed rows (physical block): the generated motions of {subset} test clips (the same clips for every "
        f"model) in the first {first['repeats']} repetition(s) -- the very motions the kinematic row scored -- "
        f"retargeted to G1 joints by mink IK (tracker.retarget) and tracked from their first frame by the policy "
        f"{args.policy} in MuJoCo (tracker.rollouts.run_clips, all motions of a repetition in one batch); the robot's "
        "simulated keypoints, interpolated to the 20 fps frame times, are scored with the same evaluator, FID "
        "reference and functions as the kinematic rows." + (" A single repetition: no interval ('–')."
                                                            if first["repeats"] == 1 else ""),
        *(["Real (executed): the real test motions of the same clips, with one seeded text each, through the same "
           "retarget -> track -> score path. It shows what physics alone changes (the evaluator was trained on "
           "kinematic motion only); read the model rows against it, not against Real."] if "Real" in executed else []),
        "After a fall: only what was executed is scored -- the frames up to the fall (the step on which the fall is "
        "detected dropped), nothing after it and nothing filled in -- and the fall rate stands beside it; a motion "
        f"with fewer than {MIN_EXECUTED_FRAMES} executed frames is left out of the quality columns (unscored: "
        + ", ".join(f"{k} {v['counts']['unscored']}/{v['counts']['executed']}" for k, v in executed.items()) + ").",
        "Fall rate: share of the executed motions that fell (mean over repetitions; Wilson 95% interval over all "
        "executed motions in the JSON). Track. err: mean keypoint distance (m) of the executed frames to the same "
        "frames of the generated motion (retargeting error included), averaged over the motions.",
        "The same motions scored kinematically on the same clips and shuffles (what physics changes): "
        + "; ".join(f"{k}: top-1 {fmt(v['kinematic'], 'top1')}, FID {fmt(v['kinematic'], 'fid')}, MMDist "
                    f"{fmt(v['kinematic'], 'mm_dist')}, Smooth {fmt(v['kinematic'], 'smooth', 4)}"
                    for k, v in executed.items()) + "."
        + (f" FID over {n_exec} motions is not comparable with the {n_test}-clip rows above (sample-size bias): "
           "compare these." if n_exec != n_test else ""),
        "Physics time: " + ", ".join(f"{k}: retarget {v['timing_s']['retarget']:.0f}s, tracking "
                                     f"{v['timing_s']['physics']:.0f}s" for k, v in executed.items())
        + f" ({args.workers} IK process(es)).",
    ]
    return notes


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
    p.add_argument("--with-start-pose", action="store_true",
                   help="condition on each clip's first frame and add the consistency error (mm) column")
    p.add_argument("--max-steps", type=int, default=None,
                   help="at most this many 4-frame steps per generated motion (default: the checkpoint's; smoke runs)")
    p.add_argument("--batch-size", type=int, default=32,
                   help="R-Precision / MMDist batch (default %(default)s, as the field; smaller only for smoke runs)")
    add_sampling_arguments(p)
    g = p.add_argument_group("executed rows (the physical block)")
    g.add_argument("--executed", action="store_true",
                   help="add a '<model> (executed)' row per model: its generated motions retargeted (mink IK), "
                        "tracked by --policy in MuJoCo, and the simulated keypoints scored, with fall rate and "
                        "tracking error columns")
    g.add_argument("--policy", default="checkpoints/tracker", help="tracker checkpoint or run folder (default %(default)s)")
    g.add_argument("--executed-max-clips", type=int, default=None,
                   help="execute the motions of N test clips (a seeded choice, the same for every model; default: all)")
    g.add_argument("--executed-repeats", type=int, default=1,
                   help="repetitions executed, the first N of --repeats (default %(default)s: no interval, printed '–')")
    g.add_argument("--workers", type=int, default=2, help="retargeting processes (default %(default)s; 1: in this one)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=1, help="torch threads (and physics threads with --executed)")
    p.add_argument("--no-progress", action="store_true")
    return p


def gen_kwargs_from(args) -> dict:
    """The sampling flags given (the rest stay each checkpoint's) and --max-steps."""
    kw = sampling_kwargs(args)
    if getattr(args, "max_steps", None) is not None:
        kw["max_steps"] = args.max_steps
    return kw


def main(argv=None) -> int:
    import torch

    from eval.evaluator import Evaluator

    args = build_parser().parse_args(argv)

    check_output_path(Path(args.out).with_suffix(".json"), what="table")  # fails now, not after the evaluation
    if args.names and len(args.names) != len(args.models):
        raise MotionGenError(f"--names has {len(args.names)} entries for {len(args.models)} models")
    if args.repeats < 1:
        raise MotionGenError("--repeats must be >= 1")
    if args.batch_size < 3:
        raise MotionGenError(f"--batch-size must be >= 3 (R-Precision top-3), got {args.batch_size}")
    if args.max_steps is not None and args.max_steps < 1:
        raise MotionGenError(f"--max-steps must be >= 1, got {args.max_steps}")
    policy = None
    if args.executed:
        if not args.models:
            raise MotionGenError("--executed needs --models (the Real row is not executed)")
        if not 1 <= args.executed_repeats <= args.repeats:
            raise MotionGenError(f"--executed-repeats must be in 1..--repeats={args.repeats} (the executed motions are "
                                 f"those of the first repetitions), got {args.executed_repeats}")
        if args.executed_max_clips is not None and args.executed_max_clips < args.batch_size:
            raise MotionGenError(f"--executed-max-clips must be >= --batch-size={args.batch_size} (R-Precision "
                                 f"batches), got {args.executed_max_clips}")
        if args.workers < 1:
            raise MotionGenError(f"--workers must be >= 1, got {args.workers}")
        from tracker.policy import TrackerPolicy

        policy = TrackerPolicy.from_pretrained(args.policy)  # a missing or bad policy fails now
    torch.set_num_threads(args.threads)
    t0 = time.time()
    ev = Evaluator.from_pretrained(args.evaluator)
    data = load_eval_data(args.corpus, ev, args.max_clips, not args.no_progress)
    real = real_reference(ev, data["test"], repeats=args.repeats, seed=args.seed,
                          reference_emb=data["reference_emb"], batch_size=args.batch_size)
    rows = [{"name": "Real", "metrics": {**_flat_to_metrics(real), "mmodality": None}, "wall_s": real["wall_s"]}]
    names = args.names or [Path(m).name for m in args.models]
    results, sampling_used, executed = {}, {}, {}
    n_test = len(data["test"]["texts"])
    exec_clips = None
    if args.executed:
        exec_clips = select_rows(n_test, args.executed_max_clips, args.seed)
    with contextlib.ExitStack() as stack:
        pool = None
        if args.executed and args.workers > 1:
            pool = stack.enter_context(retarget_pool(args.workers))
        if args.executed:
            # Real motions through the same retarget -> track -> score path: what physics alone does to real
            # data, the reference the executed rows are read against (the evaluator never saw simulated motion).
            rng = np.random.default_rng([args.seed, 7])
            real_kept = [{"texts": [ts[rng.integers(len(ts))] for ts in data["test"]["texts"]],
                          "motions": [np.asarray(k, dtype=np.float32) for k in data["test"]["keypoints"]]}]
            executed["Real"] = evaluate_executed(real_kept, ev, data["reference_emb"], policy, clips=exec_clips,
                                                 categories=data["test"]["category"], seed=args.seed,
                                                 batch_size=args.batch_size, pool=pool, threads=args.threads,
                                                 progress=not args.no_progress, name="Real")
            print(f"t2m_table: Real{EXECUTED_SUFFIX}: {_brief(executed['Real']['metrics'])}", file=sys.stderr)
        for name, path in zip(names, args.models):
            gen = load_generator(path)
            res = evaluate_generator(gen, ev, data["test"], data["reference_emb"], repeats=args.repeats,
                                     seed=args.seed, mm_texts=args.mm_texts, mm_samples=args.mm_samples,
                                     mm_repeats=args.mm_repeats, gen_batch_size=args.gen_batch_size,
                                     gen_kwargs=gen_kwargs_from(args), with_start_pose=args.with_start_pose,
                                     progress=not args.no_progress, name=name, batch_size=args.batch_size,
                                     keep_motions=args.executed_repeats if args.executed else 0)
            kept = res.pop("motions", None)
            results[name] = res
            if hasattr(gen, "sampling_defaults"):  # what was actually used: the checkpoint's defaults + flags
                sampling_used[name] = gen.resolve_sampling(**{k: v for k, v in gen_kwargs_from(args).items()
                                                              if k in SAMPLING_FLAGS})
            rows.append({"name": name, "model": str(path), "mode": "kinematic", "metrics": res["metrics"],
                         "counts": res["counts"], "timing_s": res["timing_s"]})
            print(f"t2m_table: {name}: {_brief(res['metrics'])} ({res['timing_s']['total']:.0f}s)", file=sys.stderr)
            if kept is not None:
                ex = evaluate_executed(kept, ev, data["reference_emb"], policy, clips=exec_clips,
                                       categories=data["test"]["category"], seed=args.seed,
                                       batch_size=args.batch_size, pool=pool, threads=args.threads,
                                       progress=not args.no_progress, name=name)
                executed[name] = ex
                print(f"t2m_table: {name}{EXECUTED_SUFFIX}: {_brief(ex['metrics'])} ({ex['timing_s']['total']:.0f}s)",
                      file=sys.stderr)
    if "Real" in executed:
        ex = executed["Real"]
        rows.append({"name": "Real" + EXECUTED_SUFFIX, "model": None, "mode": "executed", "metrics": ex["metrics"],
                     "kinematic_same_clips": ex["kinematic"], "counts": ex["counts"], "timing_s": ex["timing_s"],
                     "clips": ex["clips"]})
    for name, path in zip(names, args.models):  # the physical block, after the kinematic rows
        if name in executed:
            ex = executed[name]
            rows.append({"name": name + EXECUTED_SUFFIX, "model": str(path), "mode": "executed",
                         "metrics": ex["metrics"], "kinematic_same_clips": ex["kinematic"], "counts": ex["counts"],
                         "timing_s": ex["timing_s"], "clips": ex["clips"]})
    wall = time.time() - t0
    per_model = ", ".join(f"{k}: {v['timing_s']['total']:.0f}s" for k, v in results.items())
    counts = next(iter(results.values()))["counts"] if results else {}
    repeats_note = (f"{args.repeats} repetitions (mean ± 95% CI, 1.96·std/√n) over {len(data['test']['texts'])} "
                    "test clips, one generation per clip per repetition" +
                    (f"; MultiModality: {counts['mm_texts']} texts × {counts['mm_samples']} generations in "
                     f"{counts['mm_repeats']} repetition(s)." if counts.get("mm_texts") else "."))
    notes = [
        f"R-Precision and MMDist over shuffled batches of {args.batch_size} (one text per clip, seeded); FID against the "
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
    if executed:
        notes += _executed_notes(executed, args, n_test, len(exec_clips))
    meta = {"command": "python -m eval.t2m_table " + " ".join(sys.argv[1:] if argv is None else argv),
            "wall_s": round(wall, 1), "evaluator": args.evaluator, "corpus": args.corpus}
    if executed:
        meta["executed"] = {"policy": str(policy.path), "repeats": args.executed_repeats, "workers": args.workers,
                            "clips": [int(i) for i in exec_clips], "min_executed_frames": MIN_EXECUTED_FRAMES}
    paths = table1(rows, REPO_ROOT / args.out if not Path(args.out).is_absolute() else args.out,
                   repeats_note, notes, meta, args.with_start_pose, executed=bool(executed))
    print_written(paths)
    return 0


if __name__ == "__main__":
    from motiongen.core.errors import run_script

    run_script(main, "python -m eval.t2m_table")
