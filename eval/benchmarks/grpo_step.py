#!/usr/bin/env python
"""Seconds per GRPO step at the default config (configs/grpo.yaml) on this machine, and where the time goes.

    python -m eval.benchmarks.grpo_step [--config configs/grpo.yaml] [--steps 4] [key=value ...]

Prints JSON: mean seconds per optimizer step (the first step, which warms caches, is excluded) and the mean
seconds per step spent in generation (`model.generate` inside TRL), VQ-VAE decoding, reward computation
(parsing + reward functions, excluding decoding) and the rest (reference/policy log-probs, backward,
optimizer).
"""
from __future__ import annotations

import argparse
import functools
import json
import tempfile
import time
from pathlib import Path

from motiongen.grpo.config import load_config
from motiongen.grpo.trainer import build_trainer


def main() -> int:
    ap = argparse.ArgumentParser(prog="python -m eval.benchmarks.grpo_step",
                                 description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--config", default="configs/grpo.yaml")
    ap.add_argument("--steps", type=int, default=4)
    ap.add_argument("overrides", nargs="*")
    a = ap.parse_args()
    out = Path(tempfile.mkdtemp(prefix="grpo_bench_"))
    cfg = load_config(a.config, a.overrides + [f"output_dir={out}", f"max_steps={a.steps}",
                                                            f"save_steps={a.steps + 100}", "report_to=[]"])
    trainer, suite, tok, timer = build_trainer(cfg, out)
    spent = {"generation": [], "decode": [], "reward": []}

    def timed(fn, key):
        @functools.wraps(fn)
        def wrapper(*args, **kw):
            t0 = time.perf_counter()
            try:
                return fn(*args, **kw)
            finally:
                spent[key].append((len(timer.get("steps", [])), time.perf_counter() - t0))
        return wrapper

    trainer._generate_single_turn = timed(trainer._generate_single_turn, "generation")
    suite.vq.decode_batch = timed(suite.vq.decode_batch, "decode")
    trainer._calculate_rewards = timed(trainer._calculate_rewards, "reward")
    trainer.train()
    steps = timer["steps"]
    keep = range(1, len(steps)) if len(steps) > 1 else range(len(steps))

    def per_step(key):
        return sum(t for s, t in spent[key] if s in keep) / max(len(keep), 1)

    total = sum(steps[i] for i in keep) / max(len(keep), 1)
    gen, dec, rew = per_step("generation"), per_step("decode"), per_step("reward")
    res = {
        "benchmark": "grpo_step",
        "config": a.config,
        "model": cfg["model"],
        "completions_per_step": int(cfg["per_device_train_batch_size"]) * int(cfg.get("gradient_accumulation_steps", 1)),
        "group_size": int(cfg["num_generations"]),
        "max_completion_length": int(cfg["max_completion_length"]),
        "steps_measured": len(keep),
        "seconds_per_step": round(total, 3),
        "seconds_generation": round(gen, 3),
        "seconds_vq_decode": round(dec, 3),
        "seconds_reward_excluding_decode": round(max(rew - dec, 0.0), 3),
        "seconds_logprobs_backward_optimizer": round(max(total - gen - rew, 0.0), 3),
        "torch_threads": int(cfg.get("num_threads", 2)),
    }
    print(json.dumps(res, indent=1))
    return 0


if __name__ == "__main__":
    from motiongen.core.errors import run_script

    run_script(main, "python -m eval.benchmarks.grpo_step")
