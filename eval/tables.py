"""Writers for the result tables (Markdown + CSV + JSON) and their PNG plots.

A table is a list of rows `{"name": str, "metrics": {key: {"mean": float, "ci": float | None} | None}, **extra}`
and a list of `Column`s. Each metric is printed as "mean ± ci" (95% interval over the repetitions; "–" for a figure computed once); the best
row per column is bold (when at least two rows compete), where "best" follows the column's direction: higher, lower, or closest to the Real
row ("real", e.g. Diversity). Reference rows (the Real row) never count as best.

A column with `interval="bounds"` holds metrics `{"mean", "lo", "hi", "n"[, "k"]}` instead (eval.metrics.wilson,
bootstrap_mean: intervals that are not symmetric), printed "mean [lo, hi]" ("[–]" without an interval), and with
`percent=True` as a rate "50.0% [23.7, 76.3] (5/10)". Text columns (`text_columns`) show a row key as it is.
"""
from __future__ import annotations

import csv
import io
import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path

from motiongen.core.errors import MotionGenError
from motiongen.core.io import atomic_path, write_atomic_file

ARROWS = {"higher": "↑", "lower": "↓", "real": "→", None: ""}


@dataclass(frozen=True)
class Column:
    key: str
    header: str
    better: str | None = "higher"  # "higher", "lower", "real" (closest to the reference row) or None
    digits: int = 3
    interval: str = "ci"  # "ci": mean ± ci; "bounds": mean [lo, hi] (and n, k in the CSV)
    percent: bool = False  # a rate in [0, 1], printed in % (with k/n when the metric has them)


def cell(m: dict | None, digits: int, column: Column | None = None) -> str:
    """One metric as the table prints it (see the module docstring)."""
    if m is None or m.get("mean") is None:
        return "-"
    if column is not None and column.interval == "bounds":
        s = 100.0 if column.percent else 1.0
        txt = f"{m['mean'] * s:.{digits}f}" + ("%" if column.percent else "")
        # A figure computed once has no interval: "–" rather than an interval of zero width.
        txt += f" [{m['lo'] * s:.{digits}f}, {m['hi'] * s:.{digits}f}]" if m.get("lo") is not None else " [–]"
        if column.percent and m.get("k") is not None:
            txt += f" ({m['k']}/{m['n']})"
        return txt
    mean, ci = m["mean"], m.get("ci")
    s = f"{mean:.{digits}f}"
    # A figure computed once has no interval: "–" rather than a "± 0.000" that looks like a measured one.
    s += f" ± {ci:.{digits}f}" if ci is not None else " ± –"
    return s


def best_rows(rows: list[dict], columns: list[Column], reference: str | None = "Real") -> dict[str, set[int]]:
    """column key -> indices of the best non-reference rows (ties at the printed precision all count)."""
    ref = next((r for r in rows if r["name"] == reference), None)
    out: dict[str, set[int]] = {}
    for c in columns:
        if c.better is None:
            continue
        cand = []
        for i, r in enumerate(rows):
            m = r["metrics"].get(c.key)
            if r is ref or m is None or m.get("mean") is None or not math.isfinite(m["mean"]):
                continue
            v = round(m["mean"], c.digits)
            if c.better == "higher":
                score = -v
            elif c.better == "lower":
                score = v
            elif c.better == "real":
                rm = None if ref is None else ref["metrics"].get(c.key)
                if rm is None or rm.get("mean") is None:
                    continue
                score = round(abs(m["mean"] - rm["mean"]), c.digits)
            else:
                raise MotionGenError(f"column {c.key}: unknown direction {c.better!r}")
            cand.append((score, i))
        if len(cand) >= 2:  # a single candidate is not "best" of anything
            top = min(s for s, _ in cand)
            out[c.key] = {i for s, i in cand if s == top}
    return out


def markdown_table(rows: list[dict], columns: list[Column], reference: str | None = "Real",
                   name_header: str = "Method", text_columns: tuple[tuple[str, str], ...] = ()) -> str:
    """The Markdown table; `text_columns`: (header, row key) pairs shown after the name, as they are."""
    best = best_rows(rows, columns, reference)
    head = [name_header] + [h for h, _ in text_columns] + [f"{c.header} {ARROWS[c.better]}".rstrip() for c in columns]
    lines = ["| " + " | ".join(head) + " |",
             "|" + "|".join([":---"] * (1 + len(text_columns)) + [":---:"] * len(columns)) + "|"]
    for i, r in enumerate(rows):
        cells = [r["name"]] + [str(r.get(k, "")) for _, k in text_columns]
        for c in columns:
            s = cell(r["metrics"].get(c.key), c.digits, c)
            if i in best.get(c.key, ()):
                s = f"**{s}**"
            cells.append(s)
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def csv_table(rows: list[dict], columns: list[Column], extra_keys: tuple[str, ...] = ()) -> str:
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["name", *extra_keys] + [f"{c.key}{s}" for c in columns for s in _csv_fields(c)])
    for r in rows:
        vals = []
        for c in columns:
            m = r["metrics"].get(c.key) or {}
            vals += [m.get(f.lstrip("_")) for f in _csv_fields(c)]
        w.writerow([r["name"], *[r.get(k, "") for k in extra_keys]] + ["" if v is None else v for v in vals])
    return buf.getvalue()


def _csv_fields(c: Column) -> tuple[str, ...]:
    if c.interval == "bounds":
        return ("_mean", "_lo", "_hi", "_n") + (("_k",) if c.percent else ())
    return ("_mean", "_ci")


def write_table(out_stem, rows: list[dict], columns: list[Column], title: str, notes: list[str] = (),
                meta: dict | None = None, reference: str | None = "Real", extra_keys: tuple[str, ...] = (),
                name_header: str = "Method", text_columns: tuple[tuple[str, str], ...] = (),
                markdown_after: str = "", json_extra: dict | None = None) -> dict[str, Path]:
    """Write `<out_stem>.md`, `.csv` and `.json`; returns their paths. `markdown_after`: more Markdown after the
    notes (e.g. a second table); `json_extra`: more top-level keys of the JSON (e.g. per-run records)."""
    if not rows:
        raise MotionGenError(f"{out_stem}: no rows to write")
    out_stem = Path(out_stem)
    md = f"# {title}\n\n" + markdown_table(rows, columns, reference, name_header, text_columns)
    if notes:
        md += "\n" + "\n".join(f"- {n}" for n in notes) + "\n"
    md += markdown_after
    paths = {"md": out_stem.with_suffix(".md"), "csv": out_stem.with_suffix(".csv"),
             "json": out_stem.with_suffix(".json")}
    write_atomic_file(paths["md"], md)
    write_atomic_file(paths["csv"], csv_table(rows, columns, extra_keys))
    payload = {"title": title, "columns": [asdict(c) for c in columns], "rows": rows, "notes": list(notes),
               "meta": meta or {}, **(json_extra or {})}
    write_atomic_file(paths["json"], json.dumps(payload, indent=2, default=_json_default))
    return paths


def print_written(paths: dict) -> None:
    """What a table script prints when done: the Markdown table, then the files it wrote (one JSON line)."""
    print(Path(paths["md"]).read_text())
    print(json.dumps({k: str(v) for k, v in paths.items()}))


def _json_default(o):
    try:
        import numpy as np

        if isinstance(o, np.generic):
            return o.item()
        if isinstance(o, np.ndarray):
            return o.tolist()
    except ImportError:  # pragma: no cover
        pass
    return str(o)


# --------------------------------------------------------------------------------------------------
# Plots (own Agg canvas, so the global matplotlib backend is left alone)


def _figure(w: float, h: float):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(w, h), dpi=110)
    FigureCanvasAgg(fig)
    return fig


def _save_png(fig, path: Path) -> Path:
    with atomic_path(path) as tmp:
        fig.savefig(str(tmp))
    return Path(path)


def _error_bar(m: dict | None, c: Column) -> tuple[float, float, float]:
    """(bar height, error below, error above) of one metric, in the units the table prints."""
    m = m or {}
    s = 100.0 if c.percent else 1.0
    mean = (m.get("mean") or 0.0) * s
    if c.interval == "bounds":
        if m.get("lo") is None:
            return mean, 0.0, 0.0
        return mean, mean - m["lo"] * s, m["hi"] * s - mean
    return mean, (m.get("ci") or 0.0) * s, (m.get("ci") or 0.0) * s


def bar_plot(path, rows: list[dict], columns: list[Column], title: str = "", reference: str | None = "Real",
             max_cols: int = 4) -> Path:
    """One panel per column: a bar per row with its 95% interval as an error bar (the reference row grey)."""
    cols = [c for c in columns if any((r["metrics"].get(c.key) or {}).get("mean") is not None for r in rows)]
    if not cols:
        raise MotionGenError(f"{path}: nothing to plot")
    ncol = min(max_cols, len(cols))
    nrow = math.ceil(len(cols) / ncol)
    fig = _figure(3.2 * ncol, 2.8 * nrow)
    names = [r["name"] for r in rows]
    for k, c in enumerate(cols):
        ax = fig.add_subplot(nrow, ncol, k + 1)
        bars = [_error_bar(r["metrics"].get(c.key), c) for r in rows]
        colors = ["0.6" if n == reference else f"C{i % 10}" for i, n in enumerate(names)]
        ax.bar(range(len(rows)), [b[0] for b in bars], yerr=[[b[1] for b in bars], [b[2] for b in bars]],
               color=colors, capsize=3)
        ax.set_xticks(range(len(rows)))
        ax.set_xticklabels(names, rotation=30, ha="right", fontsize=7)
        ax.set_title(f"{c.header}{' (%)' if c.percent else ''} {ARROWS[c.better]}".strip(), fontsize=9)
        ax.tick_params(axis="y", labelsize=7)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return _save_png(fig, path)


def scatter_plot(path, rows: list[dict], x_key: str, y_key: str, x_label: str, y_label: str,
                 group_key: str | None = None, label_key: str = "name", title: str = "",
                 reference_rows: list[dict] = ()) -> Path:
    """Scatter of two metrics (with 95% intervals as error bars), one colour per `group_key` value, each
    point labelled with `label_key` (the paper's Fig. 4 layout); `reference_rows` (e.g. the SFT model the
    runs start from) are drawn as black crosses labelled with their name."""
    pts = [r for r in rows if (r["metrics"].get(x_key) or {}).get("mean") is not None
           and (r["metrics"].get(y_key) or {}).get("mean") is not None]
    if not pts:
        raise MotionGenError(f"{path}: no rows with both {x_key} and {y_key}")
    fig = _figure(5.0, 4.0)
    ax = fig.add_subplot(1, 1, 1)
    groups = list(dict.fromkeys(str(r.get(group_key, "")) for r in pts)) if group_key else [""]
    for gi, g in enumerate(groups):
        sel = [r for r in pts if not group_key or str(r.get(group_key, "")) == g]
        xs = [r["metrics"][x_key]["mean"] for r in sel]
        ys = [r["metrics"][y_key]["mean"] for r in sel]
        xe = [r["metrics"][x_key].get("ci") or 0.0 for r in sel]
        ye = [r["metrics"][y_key].get("ci") or 0.0 for r in sel]
        ax.errorbar(xs, ys, xerr=xe, yerr=ye, fmt="o", color=f"C{gi}", capsize=2, label=g or None)
        for r, x, y in zip(sel, xs, ys):
            ax.annotate(str(r.get(label_key, r["name"])), (x, y), textcoords="offset points", xytext=(4, 4), fontsize=7)
    for r in reference_rows:
        mx, my = r["metrics"].get(x_key), r["metrics"].get(y_key)
        if mx and my and mx.get("mean") is not None and my.get("mean") is not None:
            ax.plot([mx["mean"]], [my["mean"]], "kx", markersize=8)
            ax.annotate(r["name"], (mx["mean"], my["mean"]), textcoords="offset points", xytext=(4, -10), fontsize=7)
    ax.set_xlabel(x_label)
    ax.set_ylabel(y_label)
    if group_key:
        ax.legend(fontsize=8)
    if title:
        ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return _save_png(fig, path)
