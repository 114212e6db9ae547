"""Generation latency on CPU: text -> a 4-second motion (20 steps x 5 part tokens, KV cache, constrained
sampling) -> VQ-VAE decode to (80, 15, 3) keypoints, through `MotionGenerator.generate` (prompt building,
pose tokens, placement included). Median of 20 runs after 3 warm-ups; target <= 150 ms with 2 torch threads
(the token loop itself runs on `--sampler-threads`, default 1: see motiongen.lm.model.MotionSampler).
Also sampling throughput (tokens/s) at batch 16 via `generate_batch`. For an LM on the frozen MiniLM
(`text_encoder: minilm`), whose outputs are cached per text, it also times the first command of a new text: the
encoder's cache is emptied before every run (`latency_ms_median_new_text`), and the encoder alone on the same text
(`text_encode_ms_median`). Prints JSON.

    python -m eval.benchmarks.generate_latency [--model checkpoints/lm-r0] [--threads 2]
"""
from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import numpy as np

from motiongen.apps.generate import SAMPLING_FLAGS, MotionGenerator, add_sampling_arguments, sampling_kwargs

ROOT = Path(__file__).resolve().parents[2]


def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m eval.benchmarks.generate_latency", description=__doc__.split("\n")[0])
    p.add_argument("--model", default=str(ROOT / "checkpoints" / "lm-r0"))
    p.add_argument("--vqvae", help="default: the VQ-VAE the LM names")
    p.add_argument("--threads", type=int, default=2, help="torch threads for the process (VQ-VAE decode)")
    p.add_argument("--sampler-threads", type=int, default=1, help="threads of the token loop (MotionSampler)")
    p.add_argument("--runs", type=int, default=20)
    p.add_argument("--steps", type=int, default=20, help="4-frame steps per motion (20 = 4 s at 20 fps)")
    p.add_argument("--batch", type=int, default=16)
    add_sampling_arguments(p)
    args = p.parse_args(argv)

    import torch

    torch.set_num_threads(args.threads)
    gen = MotionGenerator.from_pretrained(args.model, args.vqvae, sampler_threads=args.sampler_threads)
    text = "wave your right hand"
    kw = dict(min_steps=args.steps, max_steps=args.steps, **sampling_kwargs(args))  # a fixed length: same work
    sampling = gen.resolve_sampling(**{k: v for k, v in kw.items() if k in SAMPLING_FLAGS})

    for s in range(3):
        gen.generate(text, seed=s, **kw)
    times, frames = [], 0
    for s in range(args.runs):
        t = time.perf_counter()
        res = gen.generate(text, seed=100 + s, **kw)
        times.append(time.perf_counter() - t)
        frames = len(res.keypoints)
    # a text the process has not seen: the MiniLM cache emptied before each run, so its forward pass is timed too
    new_text, enc_t = [], []
    if gen.meta.get("text_encoder") == "minilm":
        from motiongen.lm.textlm import text_encoder

        enc = text_encoder()
        for s in range(args.runs):
            enc.cache.clear()
            t = time.perf_counter()
            gen.generate(text, seed=300 + s, **kw)
            new_text.append(time.perf_counter() - t)
        ids = tuple(gen.tokenizer(text, add_special_tokens=False)["input_ids"])
        for _ in range(args.runs):
            enc.cache.clear()
            t = time.perf_counter()
            enc.encode_ids([ids])
            enc_t.append(time.perf_counter() - t)
    # the same, split into sampling and decoding
    samp, dec = [], []
    for s in range(args.runs):
        t = time.perf_counter()
        codes = gen.sample_codes([text], seed=200 + s, **kw)
        t1 = time.perf_counter()
        gen.vq.decode_batch(codes)
        samp.append(t1 - t)
        dec.append(time.perf_counter() - t1)

    texts = ["wave your right hand", "squat down", "walk forward", "bow", "jump in place", "turn left",
             "clap your hands", "kick with your right leg"] * ((args.batch + 7) // 8)
    texts = texts[:args.batch]
    gen.generate_batch(texts, seed=0, **kw)
    bt = []
    for s in range(5):
        t = time.perf_counter()
        codes = gen.sample_codes(texts, seed=s, **kw)
        bt.append(time.perf_counter() - t)
    n_tok = sum(c.size for c in codes)
    t = time.perf_counter()
    gen.generate_batch(texts, seed=9, **kw)
    batch_with_decode = time.perf_counter() - t

    n_params = sum(p.numel() for p in gen.model.parameters())
    result = {
        "benchmark": "generate_latency",
        "model": str(args.model),
        "model_params": n_params,
        "fast_kv_path": gen.sampler.fast is not None,
        "sampling": sampling,
        "threads": args.threads,
        "sampler_threads": args.sampler_threads,
        "cpu": platform.processor() or platform.machine(),
        "motion_frames": frames,
        "motion_tokens": args.steps * 5,
        "latency_ms_median": round(1000 * float(np.median(times)), 1),
        "latency_ms_p90": round(1000 * float(np.percentile(times, 90)), 1),
        "sample_ms_median": round(1000 * float(np.median(samp)), 1),
        "decode_ms_median": round(1000 * float(np.median(dec)), 1),
        "latency_ms_median_new_text": round(1000 * float(np.median(new_text)), 1) if new_text else None,
        "text_encode_ms_median": round(1000 * float(np.median(enc_t)), 1) if enc_t else None,
        "target_ms": 150,
        "meets_target": bool(max(np.median(times), np.median(new_text) if new_text else 0) <= 0.150),
        "realtime_factor": round(frames / 20 / float(np.median(times)), 1),
        f"batch{args.batch}_tokens_per_s": round(n_tok / float(np.median(bt)), 1),
        f"batch{args.batch}_s_median": round(float(np.median(bt)), 3),
        f"batch{args.batch}_with_decode_s": round(batch_with_decode, 3),
        "runs": args.runs,
    }
    print(json.dumps(result, indent=2))
    return result


if __name__ == "__main__":
    from motiongen.core.errors import run_script

    run_script(main, "python -m eval.benchmarks.generate_latency")
