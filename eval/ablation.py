"""Table 2 and Fig. 4 of the paper: the w_SFT ablation of GRPO fine-tuning, for the plain smooth reward
(R_smooth = -s) and the normalized one (R+_smooth = exp(-|s - mu| / sigma)).

    python -m eval.ablation [--config configs/ablation.yaml] [--repeats 5] [--only NAME ...] [--train-only | --eval-only]
                            [--dry-run]

For each run in the config it calls the GRPO script as a subprocess,
    python grpo_finetune.py --config configs/grpo.yaml w_sft=<w> smooth_variant=<v> <overrides> output_dir=<dir>
(skipped when the run's `.done.json` marker exists, so an interrupted ablation continues where it stopped;
the GRPO script itself resumes a half-finished run from its last checkpoint), then scores each run's model
folder (`<output_dir>/final`, config `grpo.model_subdir`) with the same `t2m_table.evaluate_generator` as Table 1 and writes
FID / MMDist / Skeleton / Smooth per run (Markdown + CSV + JSON) and the two scatter plots (FID against
Smooth, FID against Skeleton) under eval/results/.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from eval.tables import Column, print_written, scatter_plot, write_table
from motiongen.core.errors import MotionGenError
from motiongen.core.io import check_output_path, write_atomic_file
from motiongen.core.training import add_config_arguments, config_to_dict, load_config as load, option, read_yaml

REPO_ROOT = Path(__file__).resolve().parents[1]

TABLE2_COLUMNS = [
    Column("fid", "FID", "lower"),
    Column("mm_dist", "MMDist", "lower"),
    Column("skeleton", "Skeleton", "higher"),
    Column("smooth", "Smooth", "lower", digits=4),
]
VARIANT_LABEL = {"plain": "R_smooth", "normalized": "R+_smooth"}


def _resolve(p) -> Path:
    p = Path(p)
    return p if p.is_absolute() else REPO_ROOT / p


@dataclass
class AblationGRPO:
    script: str = option("grpo_finetune.py", "the GRPO script each run calls")
    config: str = option("configs/grpo.yaml", "its --config")
    output_key: str = option("output_dir", "the override that names each run's output folder")
    model_subdir: str = option("final", "the fine-tuned model's folder inside a run's output folder")
    runs_dir: str = option("runs/ablation", "run folders + <name>.done.json markers (reruns skip finished runs)")
    timeout_minutes: float = option(60, "per run")
    overrides: dict = option({}, "key=value overrides passed to every GRPO run (open keys: the GRPO config's)")
    note: str | None = option(None, "a note for the table")


@dataclass
class AblationEval:
    evaluator: str = option("checkpoints/evaluator", "the retrieval evaluator checkpoint")
    corpus: str = option("data/corpus", "corpus folder")
    base_model: str | None = option(None, "the SFT model the runs start from, scored as a reference row (null: skip)")
    reference_models: dict = option({}, "more reference rows, name -> model folder (e.g. the base before the SFT)")
    repeats: int = option(5, "repetitions per run")
    split: str = option("test", "the corpus split scored: test for the table, val to choose a recipe (issue 14)")
    max_clips: int | None = option(None, "the first N clips of the split (null: all)")
    gen_batch_size: int = option(64, "prompts per generation batch")
    temperature: float = option(1.0, "sampling temperature")
    top_k: int | None = option(None, "top-k sampling (null: off)")
    top_p: float | None = option(None, "nucleus sampling (null: off)")
    seed: int = option(0, "evaluation seed")
    threads: int = option(1, "torch CPU threads")


@dataclass
class AblationConfig:
    grpo: AblationGRPO = option(AblationGRPO, "the GRPO runs")
    runs: list = option([], "one mapping per run: w_sft, smooth_variant (plain or normalized), optional name, "
                            "other keys passed to GRPO as overrides")
    eval: AblationEval = option(AblationEval, "scoring")
    out: str = option("eval/results/table2", "output stem of the table files")


def load_config(path, overrides=()) -> dict:
    """configs/ablation.yaml + `overrides` (["eval.repeats=3", ...]) -> a dict (AblationConfig's defaults filled in)."""
    path = Path(path)
    if not path.is_file():
        raise MotionGenError(f"{path}: ablation config not found")
    raw = read_yaml(path)
    for key in ("grpo", "runs", "eval"):
        if key not in raw:
            raise MotionGenError(f"{path}: missing section {key!r}")
    cfg = config_to_dict(load(AblationConfig, path, overrides))
    if not cfg["runs"]:
        raise MotionGenError(f"{path}: no runs listed")
    if cfg["eval"]["split"] not in ("test", "val"):
        raise MotionGenError(f"{path}: eval.split must be test or val, got {cfg['eval']['split']!r}")
    for i, r in enumerate(cfg["runs"]):
        if "w_sft" not in r or r.get("smooth_variant") not in VARIANT_LABEL:
            raise MotionGenError(f"{path}: run {i} needs w_sft and smooth_variant (plain or normalized), got {r}")
    return cfg


def run_name(run: dict) -> str:
    return run.get("name") or f"{run['smooth_variant']}-wsft{run['w_sft']}"


def run_label(run: dict) -> str:
    """The table's name for a run: its reward and w_SFT, plus any other override it sets (beta, max_steps, ...)."""
    extra = [f"{'β' if k == 'beta' else k}={v}" for k, v in run.items() if k not in ("name", "w_sft", "smooth_variant")]
    return ", ".join([f"{VARIANT_LABEL[run['smooth_variant']]}, w_SFT={run['w_sft']}", *extra])


def _fmt(v) -> str:
    # The GRPO script parses each value as YAML; JSON is YAML, so non-strings go as JSON (None -> null).
    return v if isinstance(v, str) else json.dumps(v)


def grpo_command(cfg: dict, run: dict, out_dir: Path, python: str = sys.executable) -> list[str]:
    """The subprocess argv for one ablation run (key=value overrides; the run's own keys win)."""
    g = cfg["grpo"]
    overrides = {**(g.get("overrides") or {}), **{k: v for k, v in run.items() if k != "name"}}
    overrides[g.get("output_key", "output_dir")] = str(out_dir)
    return [python, str(_resolve(g.get("script", "grpo_finetune.py"))), "--config", str(g.get("config", "configs/grpo.yaml")),
            *[f"{k}={_fmt(v)}" for k, v in overrides.items()]]


def train_runs(cfg: dict, only: list[str] | None = None, dry_run: bool = False) -> dict[str, dict]:
    """Launch the GRPO runs that have not finished yet; returns name -> {"dir", "train_s", "skipped"}."""
    g = cfg["grpo"]
    runs_dir = _resolve(g.get("runs_dir", "runs/ablation"))
    timeout = float(g.get("timeout_minutes", 60)) * 60
    out = {}
    for run in cfg["runs"]:
        name = run_name(run)
        if only and name not in only:
            continue
        out_dir = runs_dir / name
        marker = runs_dir / f"{name}.done.json"
        cmd = grpo_command(cfg, run, out_dir)
        if marker.is_file():
            out[name] = {"dir": out_dir, **json.loads(marker.read_text()), "skipped": True}
            continue
        print(f"ablation: {name}: {' '.join(cmd)}", file=sys.stderr)
        if dry_run:
            out[name] = {"dir": out_dir, "command": cmd, "skipped": True}
            continue
        t0 = time.time()
        env = {**os.environ, "PYTHONPATH": str(REPO_ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
        try:
            proc = subprocess.run(cmd, cwd=REPO_ROOT, env=env, timeout=timeout)
        except subprocess.TimeoutExpired:
            raise MotionGenError(f"ablation run {name} exceeded {timeout / 60:.0f} min") from None
        if proc.returncode != 0:
            raise MotionGenError(f"ablation run {name} failed (exit {proc.returncode}): {' '.join(cmd)}")
        info = {"command": cmd, "train_s": round(time.time() - t0, 1)}
        write_atomic_file(marker, json.dumps(info, indent=2))
        out[name] = {"dir": out_dir, **info, "skipped": False}
    return out


def table2(rows: list[dict], out_stem, notes: list[str] = (), meta: dict | None = None) -> dict[str, Path]:
    """Write the Table 2 files and the Fig. 4 scatter plots. Rows: {"name", "metrics", "smooth_variant",
    "w_sft"} (plus optional reference rows such as "Real" or the SFT base model without those keys)."""
    out_stem = Path(out_stem)
    paths = write_table(out_stem, rows, TABLE2_COLUMNS, "Table 2: GRPO w_SFT ablation (plain vs normalized smooth reward)",
                        notes, meta, extra_keys=("smooth_variant", "w_sft"), name_header="Run")
    runs = [dict(r, group=VARIANT_LABEL.get(r.get("smooth_variant"), r.get("smooth_variant")),
                 label=r["name"].split("w_SFT=", 1)[-1]) for r in rows if r.get("smooth_variant")]
    refs = [r for r in rows if not r.get("smooth_variant") and r["name"] != "Real"]
    if runs:
        paths["fid_vs_smooth"] = scatter_plot(out_stem.with_name(out_stem.name + "_fid_vs_smooth.png"), runs,
                                              "smooth", "fid", "Smooth (m/frame, lower is smoother)", "FID",
                                              group_key="group", label_key="label",
                                              title="FID vs Smooth (labels: w_SFT)", reference_rows=refs)
        paths["fid_vs_skeleton"] = scatter_plot(out_stem.with_name(out_stem.name + "_fid_vs_skeleton.png"), runs,
                                                "skeleton", "fid", "Skeleton (higher is better)", "FID",
                                                group_key="group", label_key="label",
                                                title="FID vs Skeleton (labels: w_SFT)", reference_rows=refs)
    return paths


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m eval.ablation", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--config", default="configs/ablation.yaml")
    p.add_argument("--only", nargs="+", help="run names to train/evaluate (default: all)")
    p.add_argument("--repeats", type=int, help="override eval.repeats")
    p.add_argument("--max-clips", type=int, help="override eval.max_clips")
    p.add_argument("--eval-only", action="store_true", help="do not train; evaluate the finished runs")
    p.add_argument("--train-only", action="store_true",
                   help="train the unfinished runs and stop (e.g. two processes with --only on two cores, then --eval-only)")
    p.add_argument("--dry-run", action="store_true", help="print the GRPO commands and stop")
    p.add_argument("--out", help="override the output stem (default: config's out)")
    p.add_argument("--no-progress", action="store_true")
    add_config_arguments(p, AblationConfig, "eval.repeats=3 grpo.overrides.max_steps=10")
    return p


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    cfg = load_config(_resolve(args.config), args.overrides)

    # fails now, not after the trainings
    check_output_path(_resolve(args.out or cfg.get("out", "eval/results/table2")).with_suffix(".json"), what="table")
    e = cfg["eval"]
    if args.repeats is not None:
        e["repeats"] = args.repeats
    if args.max_clips is not None:
        e["max_clips"] = args.max_clips
    t0 = time.time()
    if args.eval_only:
        runs_dir = _resolve(cfg["grpo"].get("runs_dir", "runs/ablation"))
        trained = {run_name(r): {"dir": runs_dir / run_name(r), "skipped": True} for r in cfg["runs"]
                   if not args.only or run_name(r) in args.only}
    else:
        trained = train_runs(cfg, args.only, args.dry_run)
    if args.dry_run or args.train_only:
        return 0
    train_wall = time.time() - t0

    import torch

    from eval.evaluator import Evaluator
    from eval.t2m_table import _flat_to_metrics, evaluate_generator, load_eval_data, load_generator, real_reference

    torch.set_num_threads(int(e.get("threads", 1)))
    t1 = time.time()
    ev = Evaluator.from_pretrained(_resolve(e.get("evaluator", "checkpoints/evaluator")))
    split = e.get("split", "test")
    data = load_eval_data(e.get("corpus", "data/corpus"), ev, e.get("max_clips"), not args.no_progress, split=split)
    repeats, seed = int(e.get("repeats", 5)), int(e.get("seed", 0))
    real = real_reference(ev, data["test"], repeats=repeats, seed=seed, reference_emb=data["reference_emb"])
    rows = [{"name": "Real", "metrics": _flat_to_metrics(real)}]
    gen_kwargs = {"temperature": float(e.get("temperature", 1.0))}
    for k in ("top_k", "top_p"):
        if e.get(k) is not None:
            gen_kwargs[k] = e[k]

    def score(name, path):
        res = evaluate_generator(load_generator(path), ev, data["test"], data["reference_emb"], repeats=repeats,
                                 seed=seed, mm_samples=0, gen_batch_size=int(e.get("gen_batch_size", 64)),
                                 gen_kwargs=gen_kwargs, progress=not args.no_progress, name=name)
        print(f"ablation: {name}: " + json.dumps({k: round(res['metrics'][k]['mean'], 4) for k in
                                                  ('fid', 'mm_dist', 'skeleton', 'smooth')}), file=sys.stderr)
        return res

    if e.get("base_model"):
        res = score("SFT base", _resolve(e["base_model"]))
        rows.append({"name": "SFT base", "model": str(e["base_model"]), "metrics": res["metrics"],
                     "timing_s": res["timing_s"]})
    for ref_name, ref_path in (e.get("reference_models") or {}).items():
        res = score(ref_name, _resolve(ref_path))
        rows.append({"name": ref_name, "model": str(ref_path), "metrics": res["metrics"], "timing_s": res["timing_s"]})
    for run in cfg["runs"]:
        name = run_name(run)
        if name not in trained:
            continue
        model_dir = Path(trained[name]["dir"]) / str(cfg["grpo"].get("model_subdir", "final"))
        res = score(name, model_dir)
        rows.append({"name": run_label(run), "run": name,
                     "smooth_variant": run["smooth_variant"], "w_sft": run["w_sft"], "model": str(model_dir),
                     "metrics": res["metrics"], "train_s": trained[name].get("train_s"), "timing_s": res["timing_s"]})
    eval_wall = time.time() - t1
    g = cfg["grpo"]
    notes = [
        f"{repeats} repetitions (mean ± 95% CI) over {len(data['test']['texts'])} {split} clips, one generation per "
        "clip per repetition; FID against the real train motions (as Table 1); no MultiModality here.",
        f"GRPO runs: {g.get('script', 'grpo_finetune.py')} --config {g.get('config')} with "
        f"{json.dumps(g.get('overrides') or {})} plus each run's w_sft / smooth_variant"
        + (f"; {g['note']}" if g.get("note") else "") + ".",
        f"Wall time: training {sum(float(t.get('train_s') or 0) for t in trained.values()) / 60:.1f} min over the "
        f"runs (their train_s; {train_wall / 60:.1f} min in this invocation, finished runs are reused), "
        f"evaluation {eval_wall / 60:.1f} min.",
    ]
    meta = {"command": "python -m eval.ablation " + " ".join(sys.argv[1:] if argv is None else argv),
            "config": cfg, "train_wall_s": round(train_wall, 1), "eval_wall_s": round(eval_wall, 1)}
    out = _resolve(args.out or cfg.get("out", "eval/results/table2"))
    paths = table2(rows, out, notes, meta)
    print_written(paths)
    return 0


if __name__ == "__main__":
    from motiongen.core.errors import run_script

    run_script(main, "python -m eval.ablation")
