"""Tracker learning curve: success on the fixed val clips against samples (and wall time), from a training run's
progress.jsonl (written by `motiongen train-tracker` at every eval_interval-th iteration).

    python -m eval.tracker_curve --run runs/tracker --out eval/results/tracker_curve.png
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

from motiongen.core.errors import MotionGenError
from motiongen.core.io import check_output_path


def read_progress(run) -> list[dict]:
    path = Path(run) / "progress.jsonl"
    if not path.is_file():
        raise MotionGenError(f"{path}: no progress log (is {run} a train-tracker run folder?)")
    rows = {}
    for line in path.read_text().splitlines():
        try:
            rec = json.loads(line)
        except json.JSONDecodeError:
            continue
        if "val/success_non_jump" in rec:
            rows[rec["iteration"]] = rec  # the last record of an iteration wins (a final re-evaluation)
    if not rows:
        raise MotionGenError(f"{path}: no validation records yet (eval_interval is 0, or too early in the run)")
    return [rows[k] for k in sorted(rows)]


def corpus_names(rows: list[dict]) -> list[str]:
    """The validation corpora a run logged on their own (val/<name>/success_all), in first-seen order."""
    names: list[str] = []
    for r in rows:
        for k in r:
            if k.startswith("val/") and k.endswith("/success_all") and k.count("/") == 2 and k.split("/")[1] not in names:
                names.append(k.split("/")[1])
    return names


def markdown_table(rows: list[dict]) -> str:
    """Iteration, samples, and success / fall rate of every validation (per corpus when several were validated)."""
    names = corpus_names(rows)
    cols = [f"{n} success / falls" for n in names] or ["success non-jump / jump"]
    lines = ["| iteration | samples (M) | " + " | ".join(cols) + " |", "|" + " --- |" * (2 + len(cols))]
    for r in rows:
        cells = [f"{100 * (r.get(f'val/{n}/success_all') or 0):.0f}% / {100 * (r.get(f'val/{n}/fall_rate') or 0):.0f}%"
                 for n in names] or [f"{100 * (r.get('val/success_non_jump') or 0):.0f}% / "
                                     f"{100 * (r.get('val/success_jump') or 0):.0f}%"]
        lines.append(f"| {r['iteration']} | {r['samples'] / 1e6:.2f} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def plot_curve(rows: list[dict], out, title: str = "") -> Path:
    from eval.tables import _figure, _save_png

    out = check_output_path(out, (".png",), "plot")
    fig = _figure(7.0, 3.6)
    ax = fig.add_subplot(1, 1, 1)
    x = [r["samples"] / 1e6 for r in rows]
    for key, label, style in (("val/success_non_jump", "non-jump clips", "-o"), ("val/success_jump", "jump clips", "-s"),
                              ("val/success_all", "all", "--")):
        ax.plot(x, [100 * (r.get(key) or 0.0) for r in rows], style, ms=3, label=label)
    for name in corpus_names(rows):  # a run validated on several corpora (eval_corpora): each on its own
        ax.plot(x, [100 * (r.get(f"val/{name}/success_all") or 0.0) for r in rows], ":^", ms=3, label=f"{name} (all)")
    ax.axhline(90, color="0.6", lw=0.8, ls=":")
    ax.axhline(60, color="0.6", lw=0.8, ls=":")
    ax.set_xlabel("training samples (millions)")
    ax.set_ylabel("val success (%)")
    ax.set_ylim(0, 100)
    hours = rows[-1]["train_seconds"] / 3600
    ax.set_title(title or f"tracker: success on fixed val clips ({rows[-1]['iteration']} iterations, {hours:.1f} h)",
                 fontsize=9)
    ax.legend(fontsize=8, loc="lower right")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return _save_png(fig, out)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--run", default="runs/tracker", help="train-tracker run folder (default %(default)s)")
    p.add_argument("--out", default="eval/results/tracker_curve.png", help="PNG to write (default %(default)s)")
    p.add_argument("--markdown", action="store_true", help="also print every validation as a Markdown table row")
    args = p.parse_args(argv)
    rows = read_progress(args.run)
    path = plot_curve(rows, args.out)
    if args.markdown:
        print(markdown_table(rows))
    last = rows[-1]
    print(json.dumps({"plot": str(path), "points": len(rows), "iteration": last["iteration"],
                      "samples": last["samples"], "train_hours": round(last["train_seconds"] / 3600, 2),
                      "val_success_non_jump": last["val/success_non_jump"], "val_success_jump": last["val/success_jump"]}
                     | {f"val_success_{n}": last.get(f"val/{n}/success_all") for n in corpus_names(rows)}
                     | {f"val_fall_rate_{n}": last.get(f"val/{n}/fall_rate") for n in corpus_names(rows)}))
    return 0


if __name__ == "__main__":
    from motiongen.core.errors import run_script

    run_script(main, "python -m eval.tracker_curve")
