#!/usr/bin/env python
"""Deploy table (issue 15): commands executed one after another in physics, base against pose-aware SFT and R0.

    python -m eval.deploy_table [--pairs 200] [--sequences 50] [--seed 0] [--out eval/results/deploy]
    python -m eval.deploy_table --models base=checkpoints/lm-base r0=checkpoints/lm-r0 --pairs 20 --sequences 5

Sequences: `--pairs` random pairs and `--sequences` random seven-command sequences of commands drawn from the
test split's texts (single-category clips, texts that are one step; distinct clips within a sequence; seeded by
`--seed`), the same sequences and the same per-sequence seeds for every model. Each sequence is run by
`motiongen.apps.simulate.simulate_command`, exactly as `motiongen generate "A then B" --simulate --seed S` runs it:
the robot starts standing, each next command is generated with the robot's *simulated* pose in its pose slot,
retargeted, tracked by the policy from the state the robot is in; a fall ends the sequence (it counts as fallen).
Rows: each `--models` entry tracked by the policy (`--policy`), plus "replay": the R0 model's motions executed by
PD replay of the reference joints, no policy (the same closed loop, so after the first command its motions are
generated from the replay robot's poses).

Measures per row, each with a 95% interval:
- fall rate over whole pairs, and over whole seven-command sequences (Wilson score interval);
- fall rate at transitions: falls within 1 s (motiongen.apps.simulate.TRANSITION_WINDOW_S) after a command other than
  the first starts, over the transitions reached, pairs and sequences pooled (Wilson);
- transition error (mm): first-four-frame error of each new motion to the robot's simulated pose
  (rewards.consistency_error_mm, as simulate reports it), mean over the transitions reached;
- tracking error (m): each executed command's mean keypoint error to its reference (up to the fall, if any), mean
  over the executed commands. Both means: percentile bootstrap over sequences (2000 resamples, seeded), since the
  commands of one sequence are not independent.

Writes `deploy.md`, `deploy.csv`, `deploy.json` (the command, seeds, checkpoints, git commit and every sequence's
per-step record) and `deploy.png` (bars with the intervals) to `--out`. `--example-video PATH` renders one pair
where the base row falls and R0 does not (PATH: base; PATH with `-r0` before the suffix: R0), after the tables
are written. `--workers N` runs sequences in N processes (same records as one process: every sequence is seeded
on its own).
"""
from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from eval.metrics import BOOTSTRAP_RESAMPLES, bootstrap_mean, wilson
from eval.tables import Column, bar_plot, write_table
from motiongen.apps.generate import MotionGenerator
from motiongen.apps.simulate import TRANSITION_WINDOW_S, simulate_command
from motiongen.core.errors import MotionGenError
from motiongen.core.io import check_output_path, git_commit
from motiongen.core.render import check_animation_path
from motiongen.core.skeleton import FPS
from motiongen.data.schema import load_corpus

REPO_ROOT = Path(__file__).resolve().parents[1]
DEFAULT_MODELS = {"base": "checkpoints/lm-base", "pose-sft": "checkpoints/lm-pose-sft", "r0": "checkpoints/lm-r0"}
SEQUENCE_LENGTH = 7
REPLAY_ROW = "replay"

# The table's columns: rates with Wilson intervals (in %, with k/n), means with bootstrap intervals; all lower is
# better, none marked best (the rows are a comparison, not a leaderboard).
MEASURES = [
    Column("fall_pairs", "fall rate, pairs", None, 1, "bounds", percent=True),
    Column("fall_sequences", f"fall rate, {SEQUENCE_LENGTH}-command sequences", None, 1, "bounds", percent=True),
    Column("fall_transitions", "fall rate at transitions (≤ 1 s)", None, 1, "bounds", percent=True),
    Column("transition_error_mm", "transition error (mm)", None, 1, "bounds"),
    Column("tracking_error_m", "tracking error (m)", None, 3, "bounds"),
]


# --------------------------------------------------------------------------------------------------
# Counting on per-sequence records (what simulate_command returns)


def _window(window_s: float | None) -> float:
    if window_s is None:
        return TRANSITION_WINDOW_S
    return window_s


def fell_at_transition(step: dict, window_s: float | None = None) -> bool:
    """Whether a step record is a fall within `window_s` (default motiongen.apps.simulate.TRANSITION_WINDOW_S) after a
    command other than the first started."""
    t = step.get("fall_time_s")
    return bool(step["step"] > 0 and step["fell"] and t is not None and t <= _window(window_s))


def transition_counts(records: list[dict], window_s: float | None = None) -> tuple[int, int]:
    """(falls at transitions, transitions reached): a transition is reached when a command other than the first
    starts executing; it is a fall at the transition when the robot falls within `window_s` (default
    motiongen.apps.simulate.TRANSITION_WINDOW_S) after that command starts."""
    falls = reached = 0
    for rec in records:
        for st in rec["steps"]:
            if st["step"] == 0:
                continue
            reached += 1
            falls += fell_at_transition(st, window_s)
    return falls, reached


def falls_by_category(records: list[dict], window_s: float | None = None) -> dict[str, dict]:
    """Where the falls happen: per category of the command being executed, {"executed", "falls",
    "at_transition"} (a fall within `window_s` after a command other than the first starts), most falls first.
    Records without categories (written before they were kept) are skipped."""
    out: dict[str, dict] = {}
    for rec in records:
        cats = rec.get("categories")
        if not cats:
            continue
        for st in rec["steps"]:
            c = out.setdefault(cats[st["step"]], {"executed": 0, "falls": 0, "at_transition": 0})
            c["executed"] += 1
            c["falls"] += bool(st["fell"])
            c["at_transition"] += fell_at_transition(st, window_s)
    return dict(sorted(out.items(), key=lambda kv: (-kv[1]["falls"], kv[0])))


def row_metrics(records: list[dict], seed: int = 0) -> dict:
    """The table's measures for one row from its per-sequence records (each {"kind": "pair"|"sequence", "fell",
    "steps": [simulate's step records]})."""
    pairs = [r for r in records if r["kind"] == "pair"]
    seqs = [r for r in records if r["kind"] == "sequence"]
    tf, tn = transition_counts(records)
    trans = [[s["transition_error_mm"] for s in r["steps"] if s["step"] > 0 and s["transition_error_mm"] is not None]
             for r in records]
    track = [[s["tracking_error_m"] for s in r["steps"] if s["tracking_error_m"] is not None] for r in records]
    return {"fall_pairs": wilson(sum(r["fell"] for r in pairs), len(pairs)),
            "fall_sequences": wilson(sum(r["fell"] for r in seqs), len(seqs)),
            "fall_transitions": wilson(tf, tn),
            "transition_error_mm": bootstrap_mean(trans, seed=seed),
            "tracking_error_m": bootstrap_mean(track, seed=seed + 1)}


# --------------------------------------------------------------------------------------------------
# Sequences


def draw_sequences(texts: list[list[str]], categories: list[str], pairs: int, sequences: int, seed: int,
                   length: int = SEQUENCE_LENGTH) -> list[dict]:
    """`pairs` two-command and `sequences` `length`-command sequences of test texts: distinct single-category
    clips (where there are enough), one of each clip's one-step texts, joined with " then " into a command that
    `split_command` splits back into exactly those texts. Each gets its own simulation seed. Deterministic in `seed`."""
    from motiongen.lm.prompt import split_command

    pool, pool_cat = [], []
    for ts, cat in zip(texts, categories):
        if "+" in str(cat):
            continue
        one = [t for t in ts if split_command(t) == [t]]
        if one:
            pool.append(one)
            pool_cat.append(str(cat))
    if len(pool) < 2:
        raise MotionGenError(f"the test split has {len(pool)} single-command clips; at least 2 are needed")
    rng = np.random.default_rng(seed)
    out = []
    for kind, count, n in (("pair", pairs, 2), ("sequence", sequences, length)):
        for i in range(count):
            for _ in range(100):
                # distinct clips (a small corpus with fewer clips than commands repeats some)
                clips = rng.choice(len(pool), size=n, replace=len(pool) < n)
                cmds = [str(pool[c][rng.integers(len(pool[c]))]) for c in clips]
                command = " then ".join(cmds)
                if split_command(command) == cmds:
                    break
            else:  # pragma: no cover - the corpus texts are written to split back
                raise MotionGenError(f"could not join {cmds} into a command that splits back into them")
            out.append({"kind": kind, "index": i, "texts": cmds, "command": command,
                        "seed": int(rng.integers(2**31 - 1)), "categories": [pool_cat[c] for c in clips]})
    return out


# --------------------------------------------------------------------------------------------------
# Running (one process, or a pool of them: every sequence is independent and seeded)

_GENERATORS: dict[str, object] = {}
_THREADS = 1


def _init_worker(threads: int) -> None:
    global _THREADS
    import torch

    _THREADS = int(threads)
    torch.set_num_threads(_THREADS)


def _generator(path: str):
    if path not in _GENERATORS:
        _GENERATORS[path] = MotionGenerator.from_pretrained(path, threads=_THREADS, sampler_threads=_THREADS)
    return _GENERATORS[path]


def run_sequence(task: dict) -> dict:
    """One sequence of one row through simulate_command -> its record (the sequence, the outcome, the steps)."""
    gen = _generator(task["model"])
    t0 = time.time()
    res, _ = simulate_command(gen, task["command"], policy_dir=task["policy"], replay=task["replay"],
                              seed=task["seed"], threads=_THREADS, progress=False, **task["sampling"])
    return {"wall_s": round(time.time() - t0, 2), "kind": task["kind"], "index": task["index"],
            "texts": task["texts"], "categories": task.get("categories"), "command": task["command"],
            "seed": task["seed"], "fell": bool(res["fell"]),
            "fell_at": res["fell_at"], "steps_executed": res["steps_executed"], "steps": res["steps"]}


def run_rows(rows: list[dict], seqs: list[dict], policy: str, threads: int, workers: int,
             progress: bool = True, sampling: dict | None = None) -> dict[str, list[dict]]:
    """Every row ({"name", "model", "replay"}) over every sequence -> row name -> records in sequence order.
    sampling: generation keywords for every command (default: each checkpoint's own)."""
    from tqdm import tqdm

    tasks = {r["name"]: [{**s, "model": r["model"], "replay": r["replay"], "policy": None if r["replay"] else policy,
                          "sampling": dict(sampling or {})} for s in seqs] for r in rows}
    out: dict[str, list[dict]] = {}
    if workers <= 1:
        _init_worker(threads)
        for name, ts in tasks.items():
            out[name] = [run_sequence(t) for t in tqdm(ts, desc=name, unit="seq", disable=not progress)]
        return out

    from eval import deploy_table as this  # picklable by module name, also when run as __main__

    with ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn"), initializer=this._init_worker,
                             initargs=(threads,)) as ex:
        for name, ts in tasks.items():
            out[name] = list(tqdm(ex.map(this.run_sequence, ts), total=len(ts), desc=name, unit="seq",
                                  disable=not progress))
    return out


# --------------------------------------------------------------------------------------------------
# Outputs


def falls_markdown(rows: list[dict]) -> str:
    """The "where the falls happen" table: falls / executions per command category and row (at transitions in
    parentheses), categories by the policy rows' total falls."""
    rows = [r for r in rows if r.get("falls_by_category")]
    if not rows:
        return ""
    cats: dict[str, int] = {}
    for r in rows:
        for c, v in r["falls_by_category"].items():
            cats[c] = cats.get(c, 0) + (0 if r["replay"] else v["falls"])
    order = sorted(cats, key=lambda c: (-cats[c], c))
    lines = ["", "## Where the falls happen", "",
             "Falls / commands executed, per category of the command the robot was executing (falls within 1 s of "
             "a transition in parentheses).", "",
             "| command category | " + " | ".join(r["name"] for r in rows) + " |",
             "|:---|" + "|".join([":---:"] * len(rows)) + "|"]
    for c in order:
        cells = []
        for r in rows:
            v = r["falls_by_category"].get(c)
            cells.append("-" if v is None else f"{v['falls']}/{v['executed']} ({v['at_transition']})")
        lines.append(f"| {c} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _example_pair(records: dict[str, list[dict]], base: str = "base", r0: str = "r0") -> int | None:
    """Index (into the sequence list) of the first pair where `base` falls and `r0` does not."""
    if base not in records or r0 not in records:
        return None
    for i, (b, r) in enumerate(zip(records[base], records[r0])):
        if b["kind"] == "pair" and b["fell"] and not r["fell"]:
            return i
    return None


def _r0_video_path(path) -> Path:
    p = Path(path)
    return p.with_name(f"{p.stem}-r0{p.suffix}")


def render_example(path, seq: dict, rows: dict[str, dict], policy: str, threads: int,
                   sampling: dict | None = None) -> dict:
    """Re-run the pair for the base and R0 rows (same seed: the same run) and render both with the video code of
    `motiongen track` (simulated G1 beside the reference stick figure, the current command as caption)."""
    from tracker.track import render_video

    out = {"pair": seq["index"], "command": seq["command"], "seed": seq["seed"], "videos": {}}
    for name, p in (("base", Path(path)), ("r0", _r0_video_path(path))):
        res, extras = simulate_command(_generator(rows[name]["model"]), seq["command"], policy_dir=policy,
                                       seed=seq["seed"], threads=threads, progress=False, **(sampling or {}))
        render_video(p, {"keypoints": extras["keypoints"], "fps": float(FPS)}, extras, captions=extras["captions"],
                     progress=False)
        out["videos"][name] = {"path": str(p), "fell": res["fell"]}
    return out


# --------------------------------------------------------------------------------------------------


def _shown(path) -> str:
    """A path as the tables show it: relative to the repository when inside it (as on a clean checkout)."""
    p = Path(path)
    try:
        return str(p.resolve().relative_to(REPO_ROOT.resolve()))
    except ValueError:
        return str(p)


def parse_models(items: list[str] | None) -> dict[str, str]:
    """`name=path` or a default name (base, pose-sft, r0) -> {name: path}; paths must be LM folders."""
    if not items:
        chosen = dict(DEFAULT_MODELS)
    else:
        chosen = {}
        for it in items:
            name, sep, path = it.partition("=")
            name = name.strip()
            if not sep:
                if name not in DEFAULT_MODELS:
                    raise MotionGenError(f"unknown model {name!r}: give name=path, or one of "
                                         f"{', '.join(DEFAULT_MODELS)}")
                path = DEFAULT_MODELS[name]
            if not name or not path:
                raise MotionGenError(f"--models {it!r}: expected name=path")
            if name in chosen or name == REPLAY_ROW:
                raise MotionGenError(f"--models: the name {name!r} is " +
                                     ("taken by the replay row" if name == REPLAY_ROW else "given twice"))
            chosen[name] = path
    for name, path in chosen.items():
        p = Path(path) if Path(path).is_absolute() else REPO_ROOT / path
        if not (p / "motiongen.json").is_file():
            raise MotionGenError(f"model {name!r}: no LM checkpoint at {path} (a folder with motiongen.json)")
        chosen[name] = str(p)
    return chosen


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m eval.deploy_table", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--pairs", type=int, default=200, help="random pairs of commands (default %(default)s)")
    p.add_argument("--sequences", type=int, default=50,
                   help=f"random {SEQUENCE_LENGTH}-command sequences (default %(default)s; 0: none)")
    p.add_argument("--seed", type=int, default=0, help="draws the sequences and their seeds (default %(default)s)")
    p.add_argument("--models", nargs="+", metavar="NAME[=PATH]",
                   help="LM rows, name=path or a default name (default: " +
                   " ".join(f"{k}={v}" for k, v in DEFAULT_MODELS.items()) + ")")
    p.add_argument("--replay-of", metavar="NAME", help="the model whose motions the replay row executes with PD replay "
                   "(default: r0 if given, else the last model)")
    p.add_argument("--no-replay", action="store_true", help="leave the replay row out")
    p.add_argument("--policy", default="checkpoints/tracker", help="tracker policy (default %(default)s)")
    p.add_argument("--corpus", default="data/corpus", help="corpus whose test texts are drawn (default %(default)s)")
    p.add_argument("--max-steps", type=int, help="at most this many 4-frame steps per command (default: the "
                   "checkpoint's; for smoke runs)")
    p.add_argument("--threads", type=int, default=1, help="torch and physics threads per process (default %(default)s)")
    p.add_argument("--workers", type=int, default=1,
                   help="processes running sequences side by side (default %(default)s)")
    p.add_argument("--out", default="eval/results/deploy", help="output folder (default %(default)s)")
    p.add_argument("--example-video", metavar="PATH", help="render a pair where base falls and r0 does not: PATH "
                   "(.mp4 or .gif) for base, PATH with -r0 before the suffix for r0")
    p.add_argument("--no-progress", action="store_true")
    return p


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)

    if args.pairs < 1:
        raise MotionGenError(f"--pairs must be >= 1, got {args.pairs}")
    if args.sequences < 0:
        raise MotionGenError(f"--sequences must be >= 0, got {args.sequences}")
    if args.threads < 1 or args.workers < 1:
        raise MotionGenError("--threads and --workers must be >= 1")
    if args.max_steps is not None and args.max_steps < 1:
        raise MotionGenError(f"--max-steps must be >= 1, got {args.max_steps}")
    out = Path(args.out)
    out = out if out.is_absolute() else REPO_ROOT / out
    for suffix in (".md", ".csv", ".json", ".png"):  # fail now, not after hours of physics
        check_output_path(out / f"deploy{suffix}", what="table")
    models = parse_models(args.models)
    rows = [{"name": n, "model": p, "replay": False} for n, p in models.items()]
    if not args.no_replay:
        of = args.replay_of or ("r0" if "r0" in models else list(models)[-1])
        if of not in models:
            raise MotionGenError(f"--replay-of {of!r}: not among the models ({', '.join(models)})")
        rows.append({"name": REPLAY_ROW, "model": models[of], "replay": True, "replay_of": of})
    policy = Path(args.policy) if Path(args.policy).is_absolute() else REPO_ROOT / args.policy
    if not policy.exists():
        raise MotionGenError(f"no tracker policy at {args.policy}")
    if args.example_video:
        if "base" not in models or "r0" not in models:
            raise MotionGenError("--example-video needs rows named base and r0")
        from tracker.track import check_offscreen_rendering

        check_animation_path(args.example_video)
        check_animation_path(_r0_video_path(args.example_video))
        check_offscreen_rendering()  # the video comes after all the physics: fail now, not after it

    import torch

    from eval.data import load_split

    torch.set_num_threads(args.threads)
    t0 = time.time()
    corpus = Path(args.corpus) if Path(args.corpus).is_absolute() else REPO_ROOT / args.corpus
    test = load_split(load_corpus(corpus)["test"], progress=not args.no_progress, what="test")
    seqs = draw_sequences(test["texts"], test["category"], args.pairs, args.sequences, args.seed)
    _init_worker(args.threads)
    for r in rows:  # a checkpoint that does not load fails now, before any physics
        _generator(r["model"])
    sampling = {} if args.max_steps is None else {"max_steps": args.max_steps}
    records = run_rows(rows, seqs, str(policy), args.threads, args.workers, progress=not args.no_progress,
                       sampling=sampling)
    wall = time.time() - t0
    for r in rows:
        r["metrics"] = row_metrics(records[r["name"]], seed=args.seed)
        r["falls_by_category"] = falls_by_category(records[r["name"]])
    n_seq = sum(s["kind"] == "sequence" for s in seqs)
    notes = [
        f"{args.pairs} random pairs and {n_seq} random {SEQUENCE_LENGTH}-command sequences of test-split texts "
        f"(seed {args.seed}), the same sequences and seeds for every row; the robot starts standing, each command is "
        "generated from its simulated pose (motiongen.apps.simulate.simulate_command); a fall ends the sequence.",
        "Intervals (95%): Wilson score for the fall rates (k/n in brackets); percentile bootstrap over sequences "
        f"({BOOTSTRAP_RESAMPLES} resamples) for the two means; \"[–]\" where only one sequence holds a value.",
        "Fall rate at transitions: a fall within 1 s after a command other than the first starts, over the "
        "transitions reached (pairs and sequences pooled). Transition error: first-four-frame error of the new "
        "motion to the robot's pose (mm). Tracking error: mean keypoint error of each executed command to its "
        "reference, up to the fall (m).",
        f"Policy rows tracked by {args.policy}; the replay row executes {rows[-1].get('replay_of', '-')}'s motions by "
        "PD replay of the reference joints (no policy), in the same closed loop." if not args.no_replay else
        f"Policy rows tracked by {args.policy}.",
        f"Wall time {wall / 60:.1f} min ({args.workers} process(es), {args.threads} thread(s) each).",
    ]
    command = "python -m eval.deploy_table " + " ".join(sys.argv[1:] if argv is None else argv)
    meta = {"command": command.strip(), "git_commit": git_commit(), "seed": args.seed, "pairs": args.pairs,
            "sequences": n_seq, "sequence_length": SEQUENCE_LENGTH, "checkpoints": {k: _shown(v) for k, v in models.items()}, "policy": _shown(policy),
            "corpus": str(args.corpus), "sampling": sampling, "threads": args.threads, "workers": args.workers,
            "wall_s": round(wall, 1),
            "intervals": {"rates": "Wilson score, 95%",
                          "means": f"percentile bootstrap over sequences, {BOOTSTRAP_RESAMPLES} resamples, 95%"},
            "drawn": [{k: s[k] for k in ("kind", "index", "command", "texts", "categories", "seed")} for s in seqs]}
    example = None
    if args.example_video:
        i = _example_pair(records)
        example = None if i is None else seqs[i]
        meta["example"] = None if example is None else {"pair": example["index"], "command": example["command"],
                                                        "seed": example["seed"]}
    title = "Deploy table: commands executed one after another in physics"
    for r in rows:  # the text columns and the CSV's
        r.update(checkpoint=_shown(r["model"]), checkpoint_md=f"`{_shown(r['model'])}`", mode="replay" if r["replay"] else "policy",
                 tracked_by="PD replay" if r["replay"] else "policy")
    paths = write_table(out / "deploy", rows, MEASURES, title, notes, meta, reference=REPLAY_ROW,
                        extra_keys=("checkpoint", "mode"), name_header="model",
                        text_columns=(("checkpoint", "checkpoint_md"), ("tracked by", "tracked_by")),
                        markdown_after=falls_markdown(rows), json_extra={"records": records})
    paths["png"] = bar_plot(out / "deploy.png", rows, MEASURES, f"{title} (95% intervals)", reference=REPLAY_ROW,
                            max_cols=len(MEASURES))
    print(paths["md"].read_text())
    print(json.dumps({k: str(v) for k, v in paths.items()}))
    rc = 0
    if args.example_video:
        if example is None:
            print("deploy_table: no pair where base falls and r0 does not: no example video", file=sys.stderr)
        else:
            try:
                ex = render_example(args.example_video, example, {r["name"]: r for r in rows}, str(policy),
                                    args.threads, sampling)
                print(json.dumps({"example": ex}))
            except (MotionGenError, OSError, RuntimeError) as exc:  # the tables are kept
                why = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
                print(f"deploy_table: error: example video not written: {why}", file=sys.stderr)
                rc = 2
    return rc


if __name__ == "__main__":
    from motiongen.core.errors import run_script

    run_script(main, "python -m eval.deploy_table")
