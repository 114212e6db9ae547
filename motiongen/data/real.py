"""Import real mocap (BVH) into the corpus schema, retargeted to the G1 (`motiongen data import-bvh`).

`DIR` is searched recursively for `.bvh` files. Labels come from a sibling `.json` (`{"content": i, "style": j}`)
indexing `cfg/content_label.txt` and `cfg/style_label.txt` of an enclosing folder (the Bandai-Namco layout), checked
against the file name `{dataset}_{action}_{style}_{NNN}`; without them, from that file-name pattern, or else the file
stem is the action and the style is "normal".

Each clip: BVH -> forward kinematics -> our 15 keypoints (`motiongen.data.mocap`: skeleton map, units, axes, 20 fps,
floor) -> the G1 (`motiongen.data.retarget`: bone lengths, planted feet, mink IK) -> quality. Results are cached per
clip under `OUT/.import/` (atomic files), so an interrupted import resumes where it stopped; a clip that fails is
recorded with its reason and skipped. The corpus is then written atomically at `OUT`, split by source clip
(stratified by dataset and action, seeded), with `OUT/quality.jsonl` (every clip: quality or reason) and
`OUT/summary.json` / `summary.md` (per action and style).
"""
from __future__ import annotations

import hashlib
import json
import multiprocessing as mp
import re
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from motiongen.core.errors import MotionGenError
from motiongen.core.geometry import heading
from motiongen.core.io import write_atomic_file
from motiongen.core.skeleton import FPS
from motiongen.data.mocap import normalise, to_keypoints
from motiongen.data.schema import COLUMNS, SPLITS, load_corpus, save_corpus_atomic

MIN_FRAMES = 2
BANDAI_NAME = re.compile(r"^(?P<dataset>dataset-\d+)_(?P<action>[a-z\-]+)_(?P<style>[a-z\-]+)_(?P<take>\d+)$")


@dataclass
class BvhItem:
    path: str
    clip_id: str
    dataset: str
    action: str
    style: str
    label_error: str | None = None


def _read_labels(cfg: Path) -> tuple[list[str], list[str]] | None:
    c, s = cfg / "content_label.txt", cfg / "style_label.txt"
    if not (c.is_file() and s.is_file()):
        return None
    strip = lambda lines: [ln.strip().split("_", 1)[-1] for ln in lines if ln.strip()]  # noqa: E731  "dataset-2_walk" -> "walk"
    return strip(c.read_text().splitlines()), strip(s.read_text().splitlines())


def find_bvh(root) -> list[BvhItem]:
    """Every .bvh under `root` with its labels (sorted by path)."""
    root = Path(root)
    if not root.is_dir():
        raise MotionGenError(f"{root}: BVH folder not found")
    files = sorted(root.rglob("*.bvh"))
    if not files:
        raise MotionGenError(f"{root}: no .bvh files found (searched recursively)")
    label_cache: dict[Path, tuple | None] = {}
    items = []
    for f in files:
        m = BANDAI_NAME.match(f.stem)
        dataset, action, style = (m["dataset"], m["action"], m["style"]) if m else (
            f.parent.name, re.sub(r"[\d_\-\s]+$", "", f.stem).lower() or f.stem.lower(), "normal")
        item = BvhItem(str(f), f.stem, dataset, action, style)
        js = f.with_suffix(".json")
        if js.is_file():
            cfg = next((p / "cfg" for p in f.parents if (p / "cfg").is_dir()), None)
            if cfg not in label_cache:
                label_cache[cfg] = _read_labels(cfg) if cfg else None
            labels = label_cache[cfg]
            try:
                lab = json.loads(js.read_text())
                if labels is None:
                    raise KeyError("no cfg/content_label.txt and style_label.txt above it")
                a, s = labels[0][int(lab["content"])], labels[1][int(lab["style"])]
                if m and (a, s) != (action, style):
                    item.label_error = f"label file says {a}/{s}, file name says {action}/{style}"
                item.action, item.style = a, s
            except (ValueError, KeyError, IndexError, TypeError) as exc:
                item.label_error = f"label file {js.name} unreadable ({type(exc).__name__}: {exc})"
        items.append(item)
    return items


# ------------------------------------------------------------------------------------------------ per-clip work
_RT = None


def _init_worker(ik_kwargs):
    import torch

    torch.set_num_threads(1)
    global _RT
    from motiongen.data.retarget import G1Retargeter

    _RT = G1Retargeter(**ik_kwargs)


def source_keypoints(path: str, skeleton="auto", units=None, up=None) -> tuple[np.ndarray, dict]:
    """A BVH file -> (T, 15, 3) human keypoints in metres, z up, 20 fps, floor at 0, and the detection info."""
    from motiongen.data.bvh import read_bvh

    b = read_bvh(path)
    kp = to_keypoints(b.joint_positions(), b.names, skeleton, what=path)
    return normalise(kp, b.fps, units=units, up=up, what=path)


def import_one(job) -> dict:
    """One clip -> a result dict (arrays for an accepted clip, `reason` for a rejected one)."""
    item, skeleton, units, up = job
    t0 = time.time()
    res = {"id": item.clip_id, "path": item.path, "dataset": item.dataset, "action": item.action, "style": item.style}
    if item.label_error:
        return {**res, "reason": item.label_error}
    try:
        src, info = source_keypoints(item.path, skeleton, units, up)
        res["info"] = info
        if len(src) < MIN_FRAMES:
            return {**res, "reason": f"too short ({len(src)} frames at {FPS} fps)"}
        r = _RT(src)
    except MotionGenError as exc:
        return {**res, "reason": str(exc)}
    res.update(quality=r.quality.as_dict(), frames=len(src), seconds=round(time.time() - t0, 2))
    if r.reason:
        return {**res, "reason": r.reason}
    res["arrays"] = {"keypoints": r.keypoints, "joint_pos": r.joint_pos, "root_pos": r.root_pos,
                     "root_quat": r.root_quat, "source_keypoints": src.astype(np.float32), "contacts": r.contacts}
    return res


def _save_result(cache: Path, res: dict) -> None:
    arrays = res.pop("arrays", None)
    if arrays is not None:
        tmp = cache / f".{res['id']}.npz.tmp"
        with open(tmp, "wb") as fh:
            np.savez(fh, **arrays)
        tmp.replace(cache / f"{res['id']}.npz")
    write_atomic_file(cache / f"{res['id']}.json", json.dumps(res) + "\n")  # written last: marks the clip done


def _load_result(cache: Path, clip_id: str) -> dict | None:
    js = cache / f"{clip_id}.json"
    if not js.is_file():
        return None
    try:
        res = json.loads(js.read_text())
    except json.JSONDecodeError:
        return None
    if "reason" not in res:
        npz = cache / f"{clip_id}.npz"
        if not npz.is_file():
            return None
        with np.load(npz, allow_pickle=False) as z:
            res["arrays"] = {k: z[k] for k in z.files}
    return res


# ------------------------------------------------------------------------------------------------ splits, corpus
def split_of(items: list[dict], seed: int = 0) -> dict[str, str]:
    """Source clip id -> split: within each (dataset, action) group, a seeded permutation gives 10% test and 10%
    val (at least one of each in a group of 3 or more), the rest train. A clip is one unit, so every window cut
    from it later stays in its split."""
    groups: dict[tuple, list[str]] = {}
    for it in items:
        groups.setdefault((it["dataset"], it["action"]), []).append(it["id"])
    out = {}
    for key, ids in sorted(groups.items()):
        ids = sorted(ids)
        h = int(hashlib.sha256(f"{seed}/{key[0]}/{key[1]}".encode()).hexdigest()[:8], 16)
        order = np.random.default_rng([seed, h]).permutation(len(ids))
        n = len(ids)
        n_test = max(1, round(0.1 * n)) if n >= 3 else 0
        n_val = max(1, round(0.1 * n)) if n >= 3 else 0
        for rank, i in enumerate(order):
            out[ids[i]] = "test" if rank < n_test else "val" if rank < n_test + n_val else "train"
    return out


def rows_from_results(results: list[dict], seed: int = 0) -> dict[str, dict]:
    """Accepted results -> corpus columns per split (texts drawn per clip from its own seeded generator)."""
    from motiongen.data.real_texts import describe_real

    ok = [r for r in results if "reason" not in r]
    splits = split_of(ok, seed)
    cols = {s: {c: [] for c in COLUMNS} for s in SPLITS}
    for r in sorted(ok, key=lambda r: r["id"]):
        a = r["arrays"]
        h = int(hashlib.sha256(r["id"].encode()).hexdigest()[:8], 16)
        col = cols[splits[r["id"]]]
        col["id"].append(f"bvh_{r['id']}")
        col["texts"].append(describe_real(r["action"], r["style"], np.random.default_rng([seed, h])))
        col["category"].append(f"bvh-{r['action']}")
        col["source"].append("bvh")
        col["style"].append(r["style"])
        col["fps"].append(FPS)
        col["length"].append(int(len(a["keypoints"])))
        for c in ("keypoints", "joint_pos", "root_pos", "root_quat"):
            col[c].append(np.asarray(a[c], dtype=np.float32))
    return cols


def summarize(results: list[dict]) -> dict:
    """Per action x style: clips, accepted, mean IK residual / skating / deepest penetration; totals."""
    table: dict[str, dict] = {}
    for r in results:
        key = f"{r['action']}/{r['style']}"
        e = table.setdefault(key, {"action": r["action"], "style": r["style"], "clips": 0, "accepted": 0,
                                   "ik_residual_m": [], "foot_skate_m": [], "penetration_m": []})
        e["clips"] += 1
        e["accepted"] += "reason" not in r
        for k in ("ik_residual_m", "foot_skate_m", "penetration_m"):
            if "quality" in r:
                e[k].append(r["quality"][k])
    rows = []
    for key in sorted(table):
        e = table[key]
        rows.append({**{k: e[k] for k in ("action", "style", "clips", "accepted")},
                     "ik_residual_cm": round(100 * float(np.mean(e["ik_residual_m"])), 2) if e["ik_residual_m"] else None,
                     "foot_skate_cm": round(100 * float(np.mean(e["foot_skate_m"])), 3) if e["foot_skate_m"] else None,
                     "max_penetration_cm": round(100 * float(np.max(e["penetration_m"])), 2) if e["penetration_m"] else None})
    ok = [r for r in results if "reason" not in r]
    reasons: dict[str, int] = {}
    for r in results:
        if "reason" in r:
            k = re.sub(r"[\d.]+", "N", r["reason"].split(": ")[-1] if r["reason"].startswith("/") else r["reason"])
            reasons[k] = reasons.get(k, 0) + 1
    q = [r["quality"] for r in ok]
    return {
        "clips": len(results), "accepted": len(ok), "accepted_rate": len(ok) / max(len(results), 1),
        "rejected": len(results) - len(ok), "rejected_by_reason": dict(sorted(reasons.items(), key=lambda kv: -kv[1])),
        "accepted_mean_ik_residual_cm": round(100 * float(np.mean([x["ik_residual_m"] for x in q])), 3) if q else None,
        "accepted_mean_foot_skate_cm": round(100 * float(np.mean([x["foot_skate_m"] for x in q])), 4) if q else None,
        "accepted_max_penetration_cm": round(100 * float(np.max([x["penetration_m"] for x in q])), 3) if q else None,
        "frames_at_20fps": int(sum(r.get("frames", 0) for r in ok)),
        "by_action_style": rows,
    }


def summary_markdown(summary: dict) -> str:
    lines = [f"{summary['accepted']} of {summary['clips']} clips retargeted within tolerance "
             f"({100 * summary['accepted_rate']:.1f}%).", "",
             "| action | style | clips | accepted | IK residual (cm) | foot skating (cm/frame) | deepest sole (cm) |",
             "| --- | --- | --- | --- | --- | --- | --- |"]
    for r in summary["by_action_style"]:
        lines.append(f"| {r['action']} | {r['style']} | {r['clips']} | {r['accepted']} | {r['ik_residual_cm']} | "
                     f"{r['foot_skate_cm']} | {r['max_penetration_cm']} |")
    if summary["rejected_by_reason"]:
        lines += ["", "Rejected, by reason:", ""] + [f"- {k}: {v}" for k, v in summary["rejected_by_reason"].items()]
    return "\n".join(lines) + "\n"


def import_bvh(bvh_dir, out, skeleton="auto", units=None, up=None, workers: int = 2, seed: int = 0,
               limit: int | None = None, progress: bool = True, ik_kwargs: dict | None = None) -> dict:
    """Import every BVH under `bvh_dir` into a corpus at `out`; resumable through `out/.import`. -> summary."""
    from tqdm.auto import tqdm

    out = Path(out)
    if workers < 1:
        raise MotionGenError(f"--workers must be at least 1, got {workers}")
    items = find_bvh(bvh_dir)
    if limit:
        items = items[:limit]
    seen: dict[str, str] = {}
    for it in items:
        if it.clip_id in seen:
            raise MotionGenError(f"two files share the clip name {it.clip_id!r}: {seen[it.clip_id]} and {it.path}")
        seen[it.clip_id] = it.path
    cache = out.parent / f".{out.name}.import"  # beside OUT, so OUT itself is only ever written whole
    cache.mkdir(parents=True, exist_ok=True)
    done = {it.clip_id: r for it in items if (r := _load_result(cache, it.clip_id)) is not None}
    todo = [it for it in items if it.clip_id not in done]
    t0 = time.time()
    if todo:
        jobs = [(it, skeleton, units, up) for it in todo]
        bar = tqdm(total=len(items), initial=len(done), desc="import BVH + retarget", unit="clip", disable=not progress)
        if workers == 1:
            _init_worker(ik_kwargs or {})
            it = map(import_one, jobs)
            pool = None
        else:
            pool = mp.get_context("spawn").Pool(workers, initializer=_init_worker, initargs=(ik_kwargs or {},))
            it = pool.imap_unordered(import_one, jobs, chunksize=1)
        try:
            for res in it:
                arrays = res.get("arrays")
                _save_result(cache, res)
                if arrays is not None:
                    res["arrays"] = arrays
                done[res["id"]] = res
                bar.update(1)
        finally:
            if pool is not None:
                pool.terminate()
            bar.close()
    wall = time.time() - t0
    results = [done[it.clip_id] for it in items]
    summary = summarize(results)
    summary["import_seconds_this_run"] = round(wall, 1)
    summary["clips_this_run"] = len(todo)
    summary["clips_per_minute_this_run"] = round(60 * len(todo) / wall, 1) if todo and wall > 0 else None
    summary["workers"] = workers
    cols = rows_from_results(results, seed)
    save_corpus_atomic(cols, out)
    quality = "".join(json.dumps({k: v for k, v in r.items() if k != "arrays"}) + "\n" for r in results)
    write_atomic_file(out / "quality.jsonl", quality)
    write_atomic_file(out / "summary.json", json.dumps(summary, indent=1) + "\n")
    write_atomic_file(out / "summary.md", summary_markdown(summary))
    return summary


# ------------------------------------------------------------------------------------------------ combined corpus
def _windows(row: dict, min_frames: int, max_frames: int) -> list[tuple[str, slice, int, int]]:
    """How one real clip becomes corpus clips of min_frames..max_frames: (id, frames, pad before, pad after).
    A long clip is cut into equal consecutive windows; a walking turn keeps the window where it turns most; a
    short clip is padded by holding its first and last pose (the performer standing before and after)."""
    T = int(row["length"])
    cid = str(row["id"])
    if T < min_frames:
        pad = min_frames - T
        return [(cid, slice(0, T), pad // 2, pad - pad // 2)]
    if T <= max_frames:
        return [(cid, slice(0, T), 0, 0)]
    if "turn" in str(row["category"]):
        yaw = np.unwrap(heading(np.asarray(row["keypoints"], dtype=np.float64)))
        turn = np.abs(yaw[max_frames - 1:] - yaw[:T - max_frames + 1])
        s = int(np.argmax(turn))
        return [(cid, slice(s, s + max_frames), 0, 0)]
    k = int(np.ceil(T / max_frames))
    n = T // k
    return [(f"{cid}#w{i}", slice(i * n, (i + 1) * n), 0, 0) for i in range(k)]


def _cut(x, sl: slice, pre: int, post: int) -> np.ndarray:
    x = np.asarray(x, dtype=np.float32)[sl]
    return np.concatenate([np.repeat(x[:1], pre, 0), x, np.repeat(x[-1:], post, 0)])


def combine_corpora(scripted, real, out, min_frames: int = 40, max_frames: int = 200,
                    mirror_train: bool = False) -> dict:
    """One corpus from the scripted one and an imported real one: same schema, `source` telling them apart, every
    clip min_frames..max_frames long (real clips windowed or padded, each window in its source clip's split).
    mirror_train: the train split also holds every train clip mirrored left-right, sides swapped in its texts and
    category (motiongen.data.mirror), after the clips as they are."""
    a, b = load_corpus(scripted), load_corpus(real)
    splits, counts = {}, {}
    for name in SPLITS:
        cols = {c: list(a[name][c]) for c in COLUMNS}
        n_real = 0
        for row in b[name]:
            for cid, sl, pre, post in _windows(row, min_frames, max_frames):
                for c in ("keypoints", "joint_pos", "root_pos", "root_quat"):
                    cols[c].append(_cut(row[c], sl, pre, post))
                cols["id"].append(cid)
                cols["texts"].append([str(t) for t in row["texts"]])
                for c in ("category", "source", "style"):
                    cols[c].append(str(row[c]))
                cols["fps"].append(int(row["fps"]))
                cols["length"].append(int(len(cols["keypoints"][-1])))
                n_real += 1
        splits[name] = cols
        counts[name] = {"scripted": len(a[name]), "real": n_real}
    if mirror_train:
        from motiongen.data.mirror import Mirror

        cols, mirror = splits["train"], Mirror()
        n = len(cols["id"])
        for i in range(n):
            row = mirror.row({c: cols[c][i] for c in COLUMNS})
            for c in COLUMNS:
                cols[c].append(row[c])
        counts["train"]["mirrored"] = n
    save_corpus_atomic(splits, out)
    return counts
