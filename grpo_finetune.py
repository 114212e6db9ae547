#!/usr/bin/env python
"""Humanoid-R0: GRPO fine-tuning of the text-to-motion LM with physics-aware rewards (TRL GRPOTrainer).

    accelerate launch grpo_finetune.py --config configs/grpo.yaml [key=value ...] [--select-before-surge]
    python grpo_finetune.py --config configs/grpo.yaml max_steps=5            # one CPU process
    accelerate launch --cpu --num_processes 2 grpo_finetune.py --config configs/grpo.yaml max_steps=5

Rewards (paper eq. 10): R = R_smooth (or R+) + R_skeleton + R_cons + w_SFT * R_SFT, one TRL reward function per
term (`rewards.trl_adapters`), combined by TRL's `reward_weights`. Prompts come from the training split with the
pose slot filled by real poses (a clip's own first frame, the last frame of another clip, or the stand pose),
so the consistency reward has something to teach. Logs per step go to TensorBoard and `log.jsonl` in the output
folder; checkpoints every `save_steps`; re-running the same command resumes from the last checkpoint.

Multi-GPU: the same script under `accelerate launch --config_file <your accelerate/deepspeed yaml>`; set
`use_cpu: false` and `bf16: true` in the config (see configs/grpo.yaml).
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import time
from pathlib import Path

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("TRANSFORMERS_OFFLINE", "1")

import numpy as np  # noqa: E402
import yaml  # noqa: E402

from motiongen.errors import MotionGenError  # noqa: E402
from motiongen.io import git_commit, write_atomic_dir  # noqa: E402

REWARD_KEYS = ("smooth_variant", "mu", "sigma", "skeleton_profile", "k", "w_smooth", "w_skeleton", "w_consistency", "w_sft")


def parse_overrides(pairs: list[str]) -> dict:
    out = {}
    for p in pairs:
        if "=" not in p:
            raise MotionGenError(f"override {p!r} is not key=value")
        k, v = p.split("=", 1)
        out[k.strip()] = yaml.safe_load(v)
    return out


def load_config(path: str, overrides: list[str]) -> dict:
    p = Path(path)
    if not p.exists():
        raise MotionGenError(f"config {path} not found")
    cfg = yaml.safe_load(p.read_text()) or {}
    ov = parse_overrides(overrides)
    unknown = sorted(set(ov) - set(cfg))
    if unknown:
        raise MotionGenError(f"unknown config key(s) {', '.join(unknown)} (known: {', '.join(sorted(cfg))})")
    cfg.update(ov)
    return cfg


def build_prompts(cfg: dict, vq, split, rng: np.random.Generator):
    """Rows (prompt, gt_index, pose) and the canonical ground-truth motions they point to."""
    from motiongen.geometry import canonicalize
    from motiongen.lm.prompt import build_prompt
    from motiongen.robot import stand_keypoints

    n = min(int(cfg["n_prompts"]), len(split))
    picked = rng.choice(len(split), size=n, replace=False)
    gts, rows = [], []
    stand = canonicalize(stand_keypoints()[None])[0][0]
    fr = cfg["pose_sources"]
    probs = np.array([fr["first_frame"], fr["other_last_frame"], fr["stand"]], dtype=np.float64)
    probs /= probs.sum()
    all_kp = split["keypoints"]
    for j, i in enumerate(picked):
        kp, _ = canonicalize(np.asarray(all_kp[int(i)], dtype=np.float32))
        gts.append(kp)
        texts = list(split[int(i)]["texts"])
        text = texts[int(rng.integers(len(texts)))]
        src = rng.choice(3, p=probs)
        if src == 0:
            pose = kp[0]
        elif src == 1:
            other = np.asarray(all_kp[int(rng.integers(len(split)))], dtype=np.float32)
            pose = canonicalize(other[-1:])[0][0]
        else:
            pose = stand
        tokens = vq.pose_tokens(pose)[0]
        rows.append({"prompt": build_prompt(text, tokens), "gt_index": j, "pose": pose.reshape(-1).tolist(),
                     "pose_source": ["first_frame", "other_last_frame", "stand"][src]})
    return rows, gts


def _jsonl_callback(path: Path):
    from transformers import TrainerCallback

    class JsonlLogger(TrainerCallback):
        """Every log event as one JSON line (main process only), appended so resumed runs keep their history."""

        def on_log(self, args, state, control, logs=None, **kwargs):
            if not state.is_world_process_zero or not logs:
                return
            row = {"step": int(state.global_step), "time": time.time()}
            row.update({k: (float(v) if isinstance(v, (int, float, np.floating)) else v) for k, v in logs.items()})
            with path.open("a") as f:
                f.write(json.dumps(row) + "\n")

    return JsonlLogger()


def _timing_callback(trainer_ref: dict):
    from transformers import TrainerCallback

    class StepTimer(TrainerCallback):
        def on_step_begin(self, args, state, control, **kwargs):
            trainer_ref["t0"] = time.perf_counter()

        def on_step_end(self, args, state, control, **kwargs):
            trainer_ref.setdefault("steps", []).append(time.perf_counter() - trainer_ref.get("t0", time.perf_counter()))

    return StepTimer()


def build_trainer(cfg: dict, output_dir: Path):
    import torch
    from datasets import Dataset
    from transformers import AutoModelForCausalLM, AutoTokenizer
    from trl import GRPOConfig, GRPOTrainer

    from motiongen.data.schema import load_corpus
    from motiongen.lm.vocab import MotionVocab
    from rewards.config import RewardConfig
    from rewards.trl_adapters import MotionRewardSuite
    from tokenizer_vqvae import MotionVQVAE

    torch.set_num_threads(int(cfg.get("num_threads", 2)))
    model_dir = Path(cfg["model"])
    if not (model_dir / "config.json").exists():
        raise MotionGenError(f"model folder {model_dir} has no config.json (train one with `motiongen train-lm`)")
    tok = AutoTokenizer.from_pretrained(str(model_dir))
    vocab = MotionVocab.from_tokenizer(tok)
    vq_dir = cfg.get("vqvae")
    if not vq_dir:
        meta = json.loads((model_dir / "motiongen.json").read_text()) if (model_dir / "motiongen.json").exists() else {}
        vq_dir = meta.get("vqvae_dir", "checkpoints/vqvae")
    vq = MotionVQVAE.from_pretrained(vq_dir)
    dd = load_corpus(cfg["corpus"])
    rng = np.random.default_rng(int(cfg["seed"]))
    rows, gts = build_prompts(cfg, vq, dd["train"], rng)
    dataset = Dataset.from_list(rows)

    model = AutoModelForCausalLM.from_pretrained(str(model_dir), dtype=torch.float32)
    # TRL stops generation at the model's eos; ours is the end-of-motion marker
    model.generation_config.eos_token_id = vocab.end_id
    model.generation_config.pad_token_id = vocab.pad_id
    reward_cfg = RewardConfig.from_dict({k: cfg[k] for k in REWARD_KEYS if k in cfg})
    max_steps_motion = int(cfg["max_completion_length"]) // 5
    suite = MotionRewardSuite(vq, vocab, gts, reward_cfg, max_steps=max_steps_motion)

    peft_config = None
    if cfg.get("lora"):
        from peft import LoraConfig

        peft_config = LoraConfig(r=int(cfg.get("lora_r", 16)), lora_alpha=int(cfg.get("lora_alpha", 32)),
                                 lora_dropout=0.0, target_modules=cfg.get("lora_target_modules", ["c_attn", "c_proj"]),
                                 task_type="CAUSAL_LM")
    use_cpu = bool(cfg.get("use_cpu", not torch.cuda.is_available()))
    args = GRPOConfig(
        output_dir=str(output_dir),
        seed=int(cfg["seed"]),
        use_cpu=use_cpu,
        bf16=bool(cfg.get("bf16", False)) and not use_cpu,
        learning_rate=float(cfg["learning_rate"]),
        lr_scheduler_type=cfg.get("lr_scheduler_type", "constant_with_warmup"),
        warmup_steps=int(cfg.get("warmup_steps", 0)),
        max_steps=int(cfg["max_steps"]),
        per_device_train_batch_size=int(cfg["per_device_train_batch_size"]),
        gradient_accumulation_steps=int(cfg.get("gradient_accumulation_steps", 1)),
        num_generations=int(cfg["num_generations"]),
        max_completion_length=int(cfg["max_completion_length"]),
        temperature=float(cfg.get("temperature", 1.0)),
        top_k=cfg.get("top_k"),
        beta=float(cfg["beta"]),
        num_iterations=int(cfg.get("num_iterations", 1)),
        reward_weights=suite.reward_weights(),
        scale_rewards=cfg.get("scale_rewards", "group"),
        multi_objective_aggregation=cfg.get("multi_objective_aggregation", "sum_then_normalize"),
        loss_type=cfg.get("loss_type", "dapo"),
        logging_steps=1,
        save_steps=int(cfg["save_steps"]),
        save_total_limit=cfg.get("save_total_limit"),
        save_only_model=bool(cfg.get("save_only_model", False)),
        report_to=cfg.get("report_to", ["tensorboard"]),
        disable_dropout=True,
        remove_unused_columns=False,
        dataloader_num_workers=0,
        log_completions=False,
    )
    timer: dict = {}
    trainer = GRPOTrainer(model=model, reward_funcs=suite.reward_funcs(), args=args, train_dataset=dataset,
                          processing_class=tok, peft_config=peft_config,
                          callbacks=[_jsonl_callback(output_dir / "log.jsonl"), _timing_callback(timer)])
    if cfg.get("constrained_sampling", True):
        # sample within the motion grammar (see motiongen.lm.grammar); rewards still parse every completion
        from motiongen.lm.grammar import constrain_generate

        constrain_generate(trainer.model, vocab, min_steps=1, max_steps=max_steps_motion)
    return trainer, suite, tok, timer


def _lm_folder_writer(files_from: Path, model_dir: Path, manifest: dict, save_model=None):
    def write(tmp: Path):
        if save_model is not None:
            save_model(tmp)
        else:
            for name in ("config.json", "generation_config.json", "model.safetensors", "tokenizer.json",
                         "tokenizer_config.json", "special_tokens_map.json"):
                if (files_from / name).exists():
                    shutil.copy(files_from / name, tmp / name)
        if (model_dir / "motiongen.json").exists():
            shutil.copy(model_dir / "motiongen.json", tmp / "motiongen.json")
        (tmp / "MANIFEST.json").write_text(json.dumps(manifest, indent=1) + "\n")
    return write


def save_final(trainer, tok, model_dir: Path, out: Path, manifest: dict):
    """Write a loadable LM folder (model + tokenizer + motiongen.json + MANIFEST.json) atomically."""
    model = trainer.model
    if hasattr(model, "merge_and_unload"):  # LoRA: ship the merged weights (same format as the base model)
        model = model.merge_and_unload()

    def save_model(tmp: Path):
        model.save_pretrained(str(tmp), safe_serialization=True)
        tok.save_pretrained(str(tmp))

    return write_atomic_dir(out, _lm_folder_writer(out, model_dir, manifest, save_model))


def copy_checkpoint_as_model(ckpt: Path, model_dir: Path, out: Path, manifest: dict):
    """A Trainer checkpoint folder -> a clean LM folder (weights, config, tokenizer, motiongen.json)."""
    return write_atomic_dir(out, _lm_folder_writer(ckpt, model_dir, manifest))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--config", default="configs/grpo.yaml")
    ap.add_argument("overrides", nargs="*", help="key=value overrides of the config (YAML values)")
    ap.add_argument("--select-before-surge", action="store_true",
                    help="after training, copy the last checkpoint before a reward-hacking surge to OUTPUT/best")
    ap.add_argument("--no-train", action="store_true", help="only analyse an existing run's logs (with --select-before-surge)")
    args = ap.parse_args(argv)
    try:
        cfg = load_config(args.config, args.overrides)
        out = Path(cfg["output_dir"])
        out.mkdir(parents=True, exist_ok=True)
        return _run(cfg, out, args)
    except MotionGenError as exc:
        print(f"grpo_finetune: error: {exc}", file=sys.stderr)
        return 2


def _run(cfg: dict, out: Path, args) -> int:
    from motiongen.training_logs import checkpoint_before, detect_surge, plot_curves, read_jsonl

    model_dir = Path(cfg["model"])
    # `accelerate launch` sets ACCELERATE_* variables (and WORLD_SIZE) for its workers
    launcher = "accelerate launch" if any(k.startswith("ACCELERATE_") for k in os.environ) or "WORLD_SIZE" in os.environ \
        else "python"
    command = f"{launcher} grpo_finetune.py " + " ".join(sys.argv[1:])
    trainer = None
    if not args.no_train:
        trainer, suite, tok, timer = build_trainer(cfg, out)
        (out / "resolved_config.yaml").write_text(yaml.safe_dump(cfg, sort_keys=True))
        resume = any(p.name.startswith("checkpoint-") for p in out.iterdir())
        trainer.train(resume_from_checkpoint=True if resume else None)
        if not trainer.accelerator.is_main_process:
            return 0
        rows = read_jsonl(out / "log.jsonl")
        manifest = {
            "command": command, "config": cfg, "seed": cfg["seed"], "git_commit": git_commit(),
            "base_model": str(model_dir), "w_sft": cfg["w_sft"], "smooth_variant": cfg["smooth_variant"],
            "steps": int(trainer.state.global_step),
            "invalid_completions": {"seen": suite.n_seen, "invalid": suite.n_invalid},
            "mean_step_seconds": float(np.mean(timer["steps"][1:])) if len(timer.get("steps", [])) > 1 else None,
        }
        save_final(trainer, tok, model_dir, out / "final", manifest)
        print(f"final model written to {out / 'final'}")
    rows = read_jsonl(out / "log.jsonl")
    surge = detect_surge(rows)
    keys = ["reward", "rewards/smooth/mean", "rewards/skeleton/mean", "rewards/consistency/mean", "rewards/sft/mean",
            "kl", "completions/mean_length", "invalid_rate"]
    if rows:
        plot_curves(rows, keys, out / "curves.png", title=f"GRPO {out.name}", mark_step=surge.step)
    print(f"reward-hacking check: {surge.reason}")
    if args.select_before_surge:
        ckpt = checkpoint_before(out, surge.step)
        manifest = {"command": command, "config": cfg, "seed": cfg["seed"], "git_commit": git_commit(),
                    "w_sft": cfg["w_sft"], "smooth_variant": cfg["smooth_variant"], "surge": surge.reason,
                    "surge_step": surge.step}
        if surge.step is None and (out / "final").exists():
            src = out / "final"
            manifest["chosen"] = "final (no surge detected)"
            manifest["step_chosen"] = int(rows[-1]["step"]) if rows else None
            shutil.rmtree(out / "best", ignore_errors=True)
            shutil.copytree(src, out / "best")
            (out / "best" / "MANIFEST.json").write_text(json.dumps({**json.loads((src / "MANIFEST.json").read_text()), **manifest}, indent=1) + "\n")
        elif ckpt is not None:
            manifest["chosen"] = f"{ckpt.name} (last checkpoint before the surge)"
            manifest["step_chosen"] = int(ckpt.name.split("-")[1])
            copy_checkpoint_as_model(ckpt, model_dir, out / "best", manifest)
        else:
            print("no checkpoint to select", file=sys.stderr)
            return 1
        print(f"selected {manifest['chosen']} -> {out / 'best'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
