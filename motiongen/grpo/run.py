"""GRPO's run: build the trainer, train or resume from the last complete checkpoint, write `final/` (and with
--select-before-surge `best/`, the last checkpoint before a reward-hacking surge), the curves and the manifest.
`main` is what `grpo_finetune.py` runs."""
from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
from pathlib import Path

import numpy as np
import yaml

from motiongen.core.errors import MotionGenError
from motiongen.grpo.checkpoints import EXTRA_STATE, clean_leftovers
from motiongen.grpo.config import RUN_KEYS, config_help, load_config
from motiongen.grpo.training_logs import checkpoint_before, detect_surge, last_complete_checkpoint, plot_curves, read_jsonl
from motiongen.core.io import check_output_dir, git_commit, write_atomic_dir, write_atomic_file
from motiongen.core.training import add_run_arguments, run_arguments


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


def main(argv=None, description: str = "") -> int:
    """`python grpo_finetune.py` / `accelerate launch grpo_finetune.py` (description: that script's docstring)."""
    ap = argparse.ArgumentParser(prog="grpo_finetune.py", description=description,
                                 formatter_class=argparse.RawDescriptionHelpFormatter, epilog=config_help())
    ap.add_argument("--config", default="configs/grpo.yaml", help="YAML config (default %(default)s)")
    add_run_arguments(ap)
    ap.add_argument("overrides", nargs="*", help="key=value overrides of the config (YAML values)")
    ap.add_argument("--select-before-surge", action="store_true",
                    help="after training, copy the last checkpoint before a reward-hacking surge to OUTPUT/best")
    ap.add_argument("--no-train", action="store_true", help="only analyse an existing run's logs (with --select-before-surge)")
    args = ap.parse_args(argv)
    finished = False
    try:
        run = run_arguments(args)  # the run flags, as GRPOConfig / MotionArgs keys
        cfg = load_config(args.config, args.overrides, {RUN_KEYS.get(k, k): v for k, v in run.items()})
        if not cfg.get("output_dir"):
            raise MotionGenError(f"config {args.config}: set output_dir")
        out = check_output_dir(cfg["output_dir"], "run folder")
        out.mkdir(parents=True, exist_ok=True)
        rc = _run(cfg, out, args)
        finished = True
        return rc
    except MotionGenError as exc:
        print(f"grpo_finetune: error: {exc}", file=sys.stderr)
        return 2
    finally:
        _leave_process_group(together=finished)


def _leave_process_group(together: bool):
    """Leave the torch.distributed group (if any) while the interpreter is whole, every rank at the same point.

    Under `accelerate launch` each rank used to destroy the gloo group on its own and exit (rank 1 as soon as
    rank 0 had written final/, rank 0 after its plots), with the trainer's DDP wrapper and its gloo work objects
    still alive until interpreter shutdown; now and then a rank then aborted in C++ at exit ("terminate called
    without an active exception"). In the order accelerate's `wait_for_everyone()` + `end_training()` uses:
    free what still holds the group (the trainer is garbage by now, in reference cycles: collect it), meet at a
    barrier so that no rank tears down while another still talks to it, then destroy the group. The barrier only
    after a finished run (`together`): after an error another rank may never reach it; then only the local
    teardown, and the launcher stops the rest."""
    import gc

    import torch.distributed as dist

    if not (dist.is_available() and dist.is_initialized()):
        return
    gc.collect()
    if together:
        dist.barrier()
    dist.destroy_process_group()


def _run(cfg: dict, out: Path, args) -> int:
    model_dir = Path(cfg["model"])
    # `accelerate launch` sets ACCELERATE_* variables (and WORLD_SIZE) for its workers
    launcher = "accelerate launch" if any(k.startswith("ACCELERATE_") for k in os.environ) or "WORLD_SIZE" in os.environ \
        else "python"
    command = f"{launcher} grpo_finetune.py " + " ".join(sys.argv[1:])
    trainer = None
    if not args.no_train:
        from motiongen.grpo.trainer import build_trainer  # TRL, transformers, torch: seconds of import

        trainer, suite, tok, timer = build_trainer(cfg, out)
        if trainer.accelerator.is_main_process:
            clean_leftovers(out)
            write_atomic_file(out / "resolved_config.yaml", yaml.safe_dump(cfg, sort_keys=True))
        # the last *complete* checkpoint (transformers' own pick, the highest number, may be one cut short by a kill)
        resume = last_complete_checkpoint(out) if cfg.get("resume", True) else None
        resume_step = int(json.loads((resume / "trainer_state.json").read_text())["global_step"]) if resume else 0
        if resume is not None and (resume / EXTRA_STATE).exists():
            trainer.extra_state[1](json.loads((resume / EXTRA_STATE).read_text()))
        if resume is not None and 0 < trainer.args.max_steps <= resume_step:
            # killed after its last checkpoint (or re-run when finished): transformers would train one step past
            # max_steps from there, so only load the checkpoint's weights (safetensors) and write the outputs
            trainer._load_from_checkpoint(str(resume))
            trainer.state.global_step = resume_step
        else:
            trainer.train(resume_from_checkpoint=str(resume) if resume is not None else None)
        if not trainer.accelerator.is_main_process:
            trainer.accelerator.wait_for_everyone()  # rank 0 has written the outputs; main() then leaves the group
            return 0
        manifest = {
            "command": command, "config": cfg, "seed": trainer.args.seed, "git_commit": git_commit(),
            "base_model": str(model_dir), "w_sft": cfg["w_sft"], "smooth_variant": cfg["smooth_variant"],
            "steps": int(trainer.state.global_step), "world_size": trainer.args.world_size,
            "invalid_completions": {"seen": suite.n_seen, "invalid": suite.n_invalid},
            "mean_step_seconds": float(np.mean(timer["steps"][1:])) if len(timer.get("steps", [])) > 1 else None,
        }
        save_final(trainer, tok, model_dir, out / "final", manifest)
        print(f"final model written to {out / 'final'}")
        trainer.accelerator.wait_for_everyone()
    rows = read_jsonl(out / "log.jsonl")
    surge = detect_surge(rows)
    keys = ["reward", "rewards/smooth/mean", "rewards/skeleton/mean", "rewards/consistency/mean", "rewards/sft/mean",
            "kl", "completions/mean_length", "invalid_rate"]
    if rows:
        plot_curves(rows, keys, out / "curves.png", title=f"GRPO {out.name}", mark_step=surge.step)
    print(f"reward-hacking check: {surge.reason}")
    if args.select_before_surge:
        ckpt = checkpoint_before(out, surge.step, complete_only=True)
        manifest = {"command": command, "config": cfg, "seed": cfg.get("seed"), "git_commit": git_commit(),
                    "w_sft": cfg["w_sft"], "smooth_variant": cfg["smooth_variant"], "surge": surge.reason,
                    "surge_step": surge.step}
        if surge.step is None and (out / "final").exists():
            src = out / "final"
            manifest["chosen"] = "final (no surge detected)"
            manifest["step_chosen"] = int(rows[-1]["step"]) if rows else None
            merged = {**json.loads((src / "MANIFEST.json").read_text()), **manifest}

            def write_best(tmp: Path):
                shutil.copytree(src, tmp, dirs_exist_ok=True)
                (tmp / "MANIFEST.json").write_text(json.dumps(merged, indent=1) + "\n")

            write_atomic_dir(out / "best", write_best)
        elif ckpt is not None:
            manifest["chosen"] = f"{ckpt.name} (last checkpoint before the surge)"
            manifest["step_chosen"] = int(ckpt.name.split("-")[1])
            copy_checkpoint_as_model(ckpt, model_dir, out / "best", manifest)
        else:
            print("no checkpoint to select", file=sys.stderr)
            return 1
        print(f"selected {manifest['chosen']} -> {out / 'best'}")
    return 0
