"""`motiongen train-vqvae --config configs/vqvae.yaml`: train the five-part VQ-VAE with accelerate.

Random `window`-frame windows from the train split (each canonicalised by its own first frame), AdamW with
warmup + cosine decay, periodic validation on whole val clips (world-frame MPJPE), an atomic `last/`
checkpoint every `save_every` steps (model + optimizer + trainer state + RNG states, all safetensors/JSON) and
`best/` by validation MPJPE. Re-running the same command resumes from `last/` exactly (a killed run ends with the
same weights as an uninterrupted one; the resume rule of motiongen.core.training). Logs go to `<output_dir>/log.jsonl`.
Config: `VQVAERunConfig` (model/loss/train sections) from the YAML file plus `section.key=value` overrides.
The same script runs unchanged on several GPUs under `accelerate launch`.
"""
from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

# On a CPU shared with other jobs, OpenMP's default busy-waiting makes a 2-thread step 10-50x slower (threads
# spin on cores the scheduler has given to someone else); passive waiting keeps it near the ideal. Must be
# set before torch initialises OpenMP.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
import torch  # after the OpenMP setting above (ruff allows imports after an os.environ setting)
from safetensors.torch import load_file
from tqdm.auto import tqdm

from motiongen.core.errors import MotionGenError
from motiongen.core.io import git_commit, load_rng_state, save_rng_state
from motiongen.core.skeleton import PART_NAMES
from motiongen.core.training import (
    RunFolder, SteppedConfig, TrainerCLI, load_optimizer, lr_at, optimizer_step, option, with_defaults,
)
from tokenizer_vqvae.api import MotionVQVAE
from tokenizer_vqvae.checkpoint import load_model_weights, save_checkpoint
from tokenizer_vqvae.data import WindowSampler, clip_features, feature_stats, load_split_keypoints
from tokenizer_vqvae.metrics import reconstruction_metrics
from tokenizer_vqvae.model import VQVAE, LossWeights, VQVAEConfig, reconstruction_loss


@dataclass
class VQVAETrainConfig(with_defaults(
        SteppedConfig, output_dir=("runs/vqvae", "run folder: last/ (resume state), best/ (by val MPJPE), log.jsonl"),
        seed=(0, "torch and window-sampler seed"), max_steps=(4000, "total optimizer steps (the cosine ends here)"),
        save_every=(250, "steps between last/ checkpoints"), warmup_steps=200,
        batch_size=(64, "windows per step"), eval_every=500, val_clips=300)):
    window: int = option(64, "frames per training window")
    init_from: str | None = option(None, "VQ-VAE checkpoint whose weights start a new run (same model config)")


@dataclass
class VQVAERunConfig:
    model: VQVAEConfig = option(VQVAEConfig, "the VQ-VAE (tokenizer_vqvae.model.VQVAEConfig)")
    loss: LossWeights = option(LossWeights, "reconstruction loss weights (tokenizer_vqvae.model.LossWeights)")
    train: VQVAETrainConfig = option(VQVAETrainConfig, "training")


CLI = TrainerCLI("train-vqvae", VQVAERunConfig, ("corpus", "threads", "max_minutes"), "train.lr=5e-4 model.code_num=256",
                 lambda cfg, command, progress, args: train(cfg, command=command, progress=progress))
add_arguments, run, load_config = CLI.add_arguments, CLI.run, CLI.load_config  # the motiongen CLI's entry points


def train(cfg: dict, command: str = "", progress: bool = True) -> dict:
    """Train (or resume) according to `cfg` (as returned by load_config); returns the last validation
    metrics. Importable so tests can train a tiny model in-process."""
    from accelerate import Accelerator

    t = cfg["train"]
    torch.set_num_threads(int(t["num_threads"]))
    torch.set_flush_denormal(True)  # tiny Adam moments/activations as denormals slow CPU math 10-100x
    accelerator = Accelerator()
    folder = RunFolder(t["output_dir"], t["resume"], main_process=accelerator.is_main_process)
    last, best = folder.last, folder.best
    accelerator.wait_for_everyone()
    torch.manual_seed(t["seed"] + accelerator.process_index)

    train_kp = load_split_keypoints(t["corpus"], "train", t["train_clips"])
    val_kp = load_split_keypoints(t["corpus"], "val", t["val_clips"])
    train_feats = [clip_features(k) for k in tqdm(train_kp, desc="features", disable=not progress, leave=False)]
    sampler = WindowSampler(train_feats, t["window"], seed=t["seed"] * 1000 + accelerator.process_index)

    model_cfg = VQVAEConfig.from_dict(cfg["model"])
    model = VQVAE(model_cfg)
    mean, std = feature_stats(train_feats)
    model.feat_mean.copy_(torch.from_numpy(mean))
    model.feat_std.copy_(torch.from_numpy(std))
    optimizer = torch.optim.AdamW(model.parameters(), lr=t["lr"], weight_decay=t["weight_decay"])

    step, best_mpjpe, history = 0, float("inf"), []
    state = folder.resume_state(cfg["model"], VQVAEConfig)
    if state is None and t["init_from"]:
        src = Path(t["init_from"])
        theirs = json.loads((src / "config.json").read_text()) if (src / "config.json").is_file() else None
        if theirs is None:
            raise MotionGenError(f"train.init_from {src}: not a VQ-VAE checkpoint folder (no config.json)")
        theirs = theirs.get("config", theirs)
        if VQVAEConfig.from_dict(theirs) != model_cfg:
            raise MotionGenError(f"train.init_from {src}: its model config differs from this run's model section")
        load_model_weights(model, src)  # weights, codebooks and feature statistics
        accelerator.print(f"starting from the weights of {src}")
    elif state is not None:
        load_model_weights(model, last)
        load_optimizer(last, optimizer)
        step, best_mpjpe = int(state["step"]), float(state.get("best_mpjpe_mm", float("inf")))
        accelerator.print(f"resuming from {last} at step {step}")
    model, optimizer = accelerator.prepare(model, optimizer)
    raw = accelerator.unwrap_model(model)
    weights = LossWeights(**cfg["loss"])
    counts = np.zeros((len(PART_NAMES), model_cfg.code_num), dtype=np.int64)  # code usage since the last eval
    metrics: dict = {}
    if state is not None:
        # Continue exactly as an uninterrupted run would: the window sampler's and torch's RNG (dead-code
        # resets) where the checkpoint left them, and the usage counts and last metrics since the last eval.
        if not (accelerator.is_main_process and load_rng_state(last, {"sampler": sampler.rng})):
            # other ranks (only the main one's state is saved) or a checkpoint from before RNG states were kept
            sampler.reseed(t["seed"] * 1000 + accelerator.process_index + 7919 * step)
        if (last / "code_counts.safetensors").is_file():
            counts[:] = load_file(str(last / "code_counts.safetensors"))["counts"].numpy()
        metrics = state.get("metrics") or {}

    def manifest(metrics):
        return {"command": command, "config": cfg, "seed": t["seed"], "git_commit": git_commit(), "step": step,
                "metrics": {"val": metrics}, "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}

    def resume_files(tmp: Path):
        from safetensors.torch import save_file

        save_rng_state(tmp, {"sampler": sampler.rng})
        save_file({"counts": torch.from_numpy(counts.copy())}, str(tmp / "code_counts.safetensors"))

    def save_last(metrics=None):
        if accelerator.is_main_process:
            save_checkpoint(last, raw, manifest=manifest(metrics), optimizer=optimizer,
                            trainer_state={"step": step, "best_mpjpe_mm": best_mpjpe, "metrics": metrics or {},
                                           "config": cfg}, extra=resume_files)
        accelerator.wait_for_everyone()

    def validate() -> dict:
        raw.eval()
        vq = MotionVQVAE(model_cfg, raw, device=accelerator.device)
        m = reconstruction_metrics(vq, val_kp)
        raw.train()
        return m

    folder.trim_log(step)
    started = time.time()
    deadline = started + 60 * float(t["max_minutes"]) if t["max_minutes"] else None
    bar = tqdm(total=t["max_steps"], initial=step, desc="train-vqvae", disable=not progress or not accelerator.is_main_process)
    model.train()
    while step < t["max_steps"]:
        feat, mask = sampler.sample(t["batch_size"])
        feat, mask = feat.to(accelerator.device), mask.to(accelerator.device)
        lr = lr_at(step, lr=t["lr"], warmup_steps=t["warmup_steps"], total_steps=t["max_steps"],
                   min_lr_ratio=t["min_lr_ratio"])
        pred, tokens, commit, ppl = model(feat)
        losses = reconstruction_loss(raw, pred, feat, mask, weights)
        loss = losses["recon"] + model_cfg.beta * commit
        optimizer_step(optimizer, loss, lr, model, t["grad_clip"], accelerator)
        step += 1
        tok = tokens.detach().cpu().numpy().reshape(-1, len(PART_NAMES))
        for p in range(len(PART_NAMES)):
            counts[p] += np.bincount(tok[:, p], minlength=model_cfg.code_num)
        bar.update(1)
        if step % t["log_every"] == 0 or step == t["max_steps"]:
            rec = {"step": step, "lr": lr, "loss": float(loss.detach()), "commit": float(commit.detach()),
                   **{k: float(v.detach()) for k, v in losses.items()}, "perplexity": [round(float(x), 1) for x in ppl],
                   "elapsed_s": round(time.time() - started, 1)}
            bar.set_postfix(loss=f"{rec['loss']:.3f}", mpjpe_mm=f"{1000 * rec['mpjpe_m']:.1f}")
            folder.log(rec)
        out_of_time = deadline is not None and time.time() > deadline
        if step % t["eval_every"] == 0 or step == t["max_steps"] or out_of_time:
            if accelerator.is_main_process:
                metrics = validate()
                metrics["train_window_usage"] = {n: float((counts[p] > 0).mean()) for p, n in enumerate(PART_NAMES)}
                counts[:] = 0
                rec = {"step": step, "val": metrics}
                folder.log(rec)
                history.append(rec)
                bar.write(f"step {step}: val mpjpe {metrics['mpjpe_mm']:.1f} mm (p95 {metrics['mpjpe_p95_mm']:.1f}), "
                          f"bones ok {100 * metrics['bone_frames_within_1cm']:.1f}%, usage "
                          + " ".join(f"{v:.2f}" for v in metrics["train_window_usage"].values()))
                if metrics["mpjpe_mm"] < best_mpjpe:
                    best_mpjpe = metrics["mpjpe_mm"]
                    save_checkpoint(best, raw, manifest=manifest(metrics))
            accelerator.wait_for_everyone()
            save_last(metrics)
        elif step % t["save_every"] == 0:
            save_last(metrics or None)
        if out_of_time:
            accelerator.print(f"stopping at step {step}: max_minutes reached (re-run to resume)")
            break
    bar.close()
    return metrics
