"""Tokenizer throughput on CPU: encode + decode of a batch of 64 four-second clips (80 frames at 20 fps)
through the public numpy API (`encode_batch` / `decode_batch`, canonicalisation and placement included).
Prints JSON with frames/s and peak memory. Target: >= 20,000 frames/s on 2 cores.

    python -m eval.benchmarks.vqvae_throughput [--checkpoint checkpoints/vqvae] [--threads 2]
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import time
from pathlib import Path

import numpy as np

# The CPU here is shared: with OpenMP's default busy-waiting, 2 torch threads competing with other jobs run
# 10-25x slower; passive waiting is what the training and eval jobs use too. Set before torch is imported.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")


def clips_for_benchmark(corpus: str, n: int, frames: int) -> tuple[list[np.ndarray], str]:
    """n clips of `frames` frames: crops of corpus test clips when available, else synthetic motions."""
    if Path(corpus, "dataset_dict.json").is_file():
        from tokenizer_vqvae.data import load_split_keypoints

        long = [c[:frames] for c in load_split_keypoints(corpus, "test") if len(c) >= frames]
        if len(long) >= n:
            return long[:n], f"{corpus} (test split, cropped)"
    from tokenizer_vqvae.synthetic import synthetic_clips

    return synthetic_clips(n, seed=0, min_len=frames, max_len=frames), "synthetic"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m eval.benchmarks.vqvae_throughput", description=__doc__.split("\n\n")[0])
    p.add_argument("--checkpoint", default="checkpoints/vqvae")
    p.add_argument("--corpus", default="data/corpus")
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--batch", type=int, default=64)
    p.add_argument("--seconds", type=float, default=4.0)
    p.add_argument("--repeats", type=int, default=10)
    args = p.parse_args(argv)

    import torch

    from motiongen.core.skeleton import FPS
    from tokenizer_vqvae import MotionVQVAE

    torch.set_num_threads(args.threads)
    if Path(args.checkpoint, "config.json").is_file():
        vq, source = MotionVQVAE.from_pretrained(args.checkpoint), args.checkpoint
    else:  # same architecture, untrained: speed does not depend on the weights
        vq, source = MotionVQVAE(), "default config (untrained)"
    frames = int(round(args.seconds * FPS))
    clips, data = clips_for_benchmark(args.corpus, args.batch, frames)
    rss_before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    for _ in range(2):  # warm-up
        vq.decode_batch(vq.encode_batch(clips))
    enc_t, dec_t = [], []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        tokens, placements = vq.encode_batch(clips, return_placement=True)
        t1 = time.perf_counter()
        vq.decode_batch(tokens, placements)
        t2 = time.perf_counter()
        enc_t.append(t1 - t0)
        dec_t.append(t2 - t1)
    n_frames = args.batch * frames
    enc, dec = float(np.median(enc_t)), float(np.median(dec_t))
    print(json.dumps({
        "benchmark": "vqvae_throughput",
        "checkpoint": source,
        "data": data,
        "threads": args.threads,
        "omp_wait_policy": os.environ.get("OMP_WAIT_POLICY"),
        "load_average_1min": os.getloadavg()[0],
        "batch": args.batch,
        "frames_per_clip": frames,
        "encode_frames_per_s": n_frames / enc,
        "decode_frames_per_s": n_frames / dec,
        "encode_decode_frames_per_s": n_frames / (enc + dec),
        "target_frames_per_s": 20000,
        "meets_target": n_frames / (enc + dec) >= 20000,
        "median_batch_ms": {"encode": 1000 * enc, "decode": 1000 * dec},
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,  # Linux: KiB
        "peak_rss_before_timing_mb": rss_before / 1024,
        "params": sum(p.numel() for p in vq.model.parameters()),
    }, indent=2))
    return 0


if __name__ == "__main__":
    from motiongen.core.errors import run_script

    run_script(main, "python -m eval.benchmarks.vqvae_throughput")
