"""Why (or why not) falls at transitions differ between rows of a deploy table: re-read its deploy.json and print
JSON with (1) the fall rate within the transition window by transition-error bin, pooled over the policy rows and
per row, (2) each row's median transition error and share of transitions above a threshold, and (3) the falls at
transitions on the transitions two rows both reached (same sequence, same command index).

    python -m eval.deploy_analysis eval/results/deploy/deploy.json --rows base r0
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from motiongen.core.errors import MotionGenError
from motiongen.core.io import read_json

DEFAULT_EDGES_MM = (40.0, 80.0, 120.0)


def transitions(records: list[dict], window_s: float | None = None) -> list[dict]:
    """Every transition reached in `records` (a command other than the first that started executing):
    {"key": (kind, index, step), "error_mm", "fell_at_transition"}; transitions without an error are skipped."""
    from eval.deploy_table import fell_at_transition

    return [{"key": (rec["kind"], rec["index"], st["step"]), "error_mm": float(st["transition_error_mm"]),
             "fell_at_transition": fell_at_transition(st, window_s)}
            for rec in records for st in rec["steps"]
            if st["step"] > 0 and st.get("transition_error_mm") is not None]


def by_error_bin(trans: list[dict], edges=DEFAULT_EDGES_MM) -> list[dict]:
    """Falls at transitions per transition-error bin: [{"lo_mm", "hi_mm" (None: open), "n", "falls", "rate"}]."""
    bounds = [0.0, *edges, None]
    out = []
    for lo, hi in zip(bounds[:-1], bounds[1:]):
        sel = [t for t in trans if t["error_mm"] >= lo and (hi is None or t["error_mm"] < hi)]
        k = sum(t["fell_at_transition"] for t in sel)
        out.append({"lo_mm": lo, "hi_mm": hi, "n": len(sel), "falls": k, "rate": k / len(sel) if sel else None})
    return out


def matched(a: list[dict], b: list[dict]) -> dict:
    """Falls at transitions of rows a and b on the transitions both reached."""
    ka = {t["key"]: t for t in a}
    kb = {t["key"]: t for t in b}
    common = sorted(set(ka) & set(kb))
    return {"n": len(common), "falls_a": sum(ka[k]["fell_at_transition"] for k in common),
            "falls_b": sum(kb[k]["fell_at_transition"] for k in common)}


def analyse(payload: dict, rows: list[str] | None = None, threshold_mm: float = 80.0,
            edges=DEFAULT_EDGES_MM) -> dict:
    records = payload.get("records") or {}
    policy_rows = [r["name"] for r in payload.get("rows", []) if not r.get("replay")] or list(records)
    rows = rows or policy_rows
    missing = [r for r in rows if r not in records]
    if missing:
        raise MotionGenError(f"deploy.json has no rows {', '.join(missing)} (it has {', '.join(records)})")
    trans = {r: transitions(records[r]) for r in rows}
    pooled = [t for r in rows for t in trans[r]]
    per_row = {}
    for r in rows:
        e = np.array([t["error_mm"] for t in trans[r]])
        big = [t for t in trans[r] if t["error_mm"] >= threshold_mm]
        per_row[r] = {"transitions": len(e), "falls": sum(t["fell_at_transition"] for t in trans[r]),
                      "median_error_mm": float(np.median(e)) if len(e) else None,
                      f"share_above_{threshold_mm:g}mm": len(big) / len(e) if len(e) else None,
                      f"falls_above_{threshold_mm:g}mm": sum(t["fell_at_transition"] for t in big),
                      f"transitions_above_{threshold_mm:g}mm": len(big),
                      "by_error": by_error_bin(trans[r], edges)}
    out = {"rows": rows, "pooled_by_error": by_error_bin(pooled, edges), "per_row": per_row}
    if len(rows) >= 2:
        out["matched"] = {f"{rows[0]} vs {rows[-1]}": matched(trans[rows[0]], trans[rows[-1]])}
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m eval.deploy_analysis", description=__doc__.split("\n\n")[0])
    p.add_argument("deploy_json", help="deploy.json written by python -m eval.deploy_table")
    p.add_argument("--rows", nargs="+", default=None, help="rows to analyse (default: the policy rows); the "
                   "matched comparison is the first against the last")
    p.add_argument("--threshold-mm", type=float, default=80.0, help="large transition error (default 80 mm)")
    args = p.parse_args(argv)

    if not Path(args.deploy_json).is_file():
        raise MotionGenError(f"{args.deploy_json}: no such file (write it with python -m eval.deploy_table)")
    payload = read_json(args.deploy_json, unreadable="not a deploy table JSON")
    print(json.dumps(analyse(payload, args.rows, args.threshold_mm), indent=1))
    return 0


if __name__ == "__main__":
    from motiongen.core.errors import run_script

    run_script(main, "python -m eval.deploy_analysis")
