"""Tracking references as deployment makes them (`motiongen references`).

At deployment the tracker never sees the corpus' scripted joint angles: it gets keypoints (generated ones, decoded
by the VQ-VAE) retargeted to G1 joints by mink IK. IK fills the joints keypoints leave free (ankle roll, waist,
wrists) from its posture prior, and the decoder adds its own jitter, so a policy trained only on the scripted
angles falls on the IK round trip of a clip it tracks perfectly (measured: march in place, wave both). This module
writes a corpus with the same schema and splits whose joint columns are the IK's, from two sources per clip:

- `ik`: the corpus keypoints retargeted (the retargeting artefacts alone);
- `vq_ik`: the VQ-VAE reconstruction of the keypoints retargeted (plus the decoder's artefacts, as generated motions
  have them).

`motiongen train-tracker ... extra_corpora=[data/references]` then trains on both the corpus and these. Nothing here
looks at test results: the same transformation runs on every split.
"""
from __future__ import annotations

import json
import multiprocessing as mp
import sys
import time
from pathlib import Path

import numpy as np

from motiongen.core.errors import MotionGenError
from motiongen.core.io import check_output_dir, git_commit, write_atomic_file
from motiongen.data.schema import SPLITS, load_corpus, save_corpus_atomic

SOURCES = ("ik", "vq_ik")
DEFAULT_VQVAE_DIR = Path(__file__).resolve().parents[2] / "checkpoints" / "vqvae"  # the tokenizer the shipped LMs use

_RT = None


def init_retarget_worker():
    import torch

    torch.set_num_threads(1)
    global _RT
    from tracker.retarget import Retargeter

    _RT = Retargeter()


def retarget_job(job):
    kp, fps = job
    r = _RT(kp, fps=fps)
    return (r.joint_pos.astype(np.float32), r.root_pos.astype(np.float32), r.root_quat.astype(np.float32),
            float(r.mean_error))


def select_rows(n: int, max_clips: int | None, seed: int) -> np.ndarray:
    if max_clips is None or max_clips >= n:
        return np.arange(n)
    return np.sort(np.random.default_rng(seed).choice(n, size=max_clips, replace=False))


def build_references(corpus, out, vqvae=None, sources=SOURCES, max_clips: dict | None = None, workers: int = 2,
                     seed: int = 0, progress: bool = True) -> dict:
    """Write the reference corpus to `out` (atomically) -> summary {split: {source: n, mean_retarget_error_m}}."""

    from tqdm import tqdm

    bad = [s for s in sources if s not in SOURCES]
    if bad or not sources:
        raise MotionGenError(f"unknown reference source(s) {bad or sources}: choose from {', '.join(SOURCES)}")
    if workers < 1:
        raise MotionGenError(f"--workers must be at least 1, got {workers}")
    dd = load_corpus(corpus)
    vq = None
    if "vq_ik" in sources:
        from tokenizer_vqvae import MotionVQVAE

        vq = MotionVQVAE.from_pretrained(vqvae or DEFAULT_VQVAE_DIR)
    max_clips = max_clips or {}
    splits, summary = {}, {}
    ctx = mp.get_context("spawn")  # a fresh interpreter per worker: no forked MuJoCo / torch thread state
    with ctx.Pool(workers, initializer=init_retarget_worker) as pool:
        for name in SPLITS:
            split = dd[name]
            rows = select_rows(len(split), max_clips.get(name), seed)
            sel = split.select(rows.tolist())
            cols = {k: [] for k in ("id", "texts", "category", "fps", "length", "keypoints", "joint_pos",
                                    "root_pos", "root_quat")}
            jobs, meta = [], []
            for row in sel:
                kp = np.asarray(row["keypoints"], dtype=np.float32)
                for src in sources:
                    k = kp if src == "ik" else vq.reconstruct(kp).astype(np.float32)
                    jobs.append((k, float(row["fps"])))
                    meta.append((row, src, k))
            errs = {s: [] for s in sources}
            it = pool.imap(retarget_job, jobs, chunksize=4)
            for (row, src, k), (jp, rp, rq, err) in tqdm(zip(meta, it), total=len(jobs), disable=not progress,
                                                         desc=f"retarget {name}", unit="clip"):
                cols["id"].append(f"{row['id']}#{src}")
                cols["texts"].append(list(row["texts"]))
                cols["category"].append(row["category"])
                cols["fps"].append(int(row["fps"]))
                cols["length"].append(int(len(k)))
                cols["keypoints"].append(k)
                cols["joint_pos"].append(jp.tolist())
                cols["root_pos"].append(rp.tolist())
                cols["root_quat"].append(rq.tolist())
                errs[src].append(err)
            splits[name] = cols
            summary[name] = {s: {"clips": len(e), "mean_retarget_error_m": float(np.mean(e)) if e else None}
                             for s, e in errs.items()}
    save_corpus_atomic(splits, out)
    return summary


def add_arguments(p):
    p.description = (__doc__ or "").split("\n\n")[0] + (": corpus keypoints (and their VQ-VAE reconstructions) "
                                                        "retargeted to G1 joints by mink IK, as a corpus folder")
    p.add_argument("--corpus", default="data/corpus", help="source corpus (default %(default)s)")
    p.add_argument("--out", default="data/references", help="output corpus folder (default %(default)s)")
    p.add_argument("--vqvae", default=None, help="VQ-VAE for the vq_ik source (default: the shipped one)")
    p.add_argument("--sources", nargs="+", default=list(SOURCES), help=f"of {', '.join(SOURCES)} (default: both)")
    p.add_argument("--max-train", type=int, default=None, help="train clips used (default: all; seeded choice)")
    p.add_argument("--max-val", type=int, default=None, help="val clips used (default: all)")
    p.add_argument("--max-test", type=int, default=None, help="test clips used (default: all)")
    p.add_argument("--workers", type=int, default=2, help="IK processes (default %(default)s)")
    p.add_argument("--seed", type=int, default=0)


def run(args) -> int:
    out = check_output_dir(args.out, "references corpus")
    if out.exists() and any(out.iterdir()):
        raise MotionGenError(f"{out} exists; remove it or pick another --out")
    t = time.time()
    summary = build_references(args.corpus, out, args.vqvae, tuple(args.sources),
                               {"train": args.max_train, "val": args.max_val, "test": args.max_test},
                               workers=args.workers, seed=args.seed)
    manifest = {"command": "motiongen references " + " ".join(sys.argv[2:]), "git_commit": git_commit(),
                "corpus": args.corpus, "vqvae": args.vqvae or "default", "seed": args.seed, "summary": summary,
                "seconds": round(time.time() - t, 1)}
    write_atomic_file(out / "MANIFEST.json", json.dumps(manifest, indent=1) + "\n")
    print(json.dumps(summary, indent=1))
    print(f"references written to {out} in {manifest['seconds']:.0f} s")
    return 0
