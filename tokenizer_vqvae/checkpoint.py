"""Atomic checkpoint folders: config.json + model.safetensors (+ MANIFEST.json, + optimizer state for
resuming, as motiongen.core.training.save_optimizer writes it). Everything is written into a temporary sibling folder
that is renamed into place, so a crash mid-save never leaves a half-written checkpoint. Nothing is ever pickled."""
from __future__ import annotations

import json
from pathlib import Path

import torch
from safetensors import SafetensorError
from safetensors.torch import load_file, save_file

from motiongen.core.errors import MotionGenError
from motiongen.core.io import write_atomic_dir

MODEL_TYPE = "motiongen-vqvae"


# Quantizer buffers needed only to continue EMA training; an inference checkpoint may leave them out.
TRAINING_ONLY_SUFFIXES = (".code_sum", ".code_count")


def model_state(model, inference_only: bool = False) -> dict:
    # contiguous clones: safetensors refuses shared or strided storage
    return {k: v.detach().cpu().contiguous().clone() for k, v in model.state_dict().items()
            if not (inference_only and k.endswith(TRAINING_ONLY_SUFFIXES))}


def load_state(model, state: dict):
    """Strict load, except that missing EMA statistics are rebuilt from the codebook (each code counted
    once), which is how `_init_codebook` starts them."""
    missing = [k for k in model.state_dict() if k not in state]
    if missing and all(k.endswith(TRAINING_ONLY_SUFFIXES) for k in missing):
        state = dict(state)
        for k in missing:
            prefix = k.rsplit(".", 1)[0]
            cb = state[f"{prefix}.codebook"]
            state[k] = cb.clone() if k.endswith(".code_sum") else torch.ones(cb.shape[0])
    model.load_state_dict(state, strict=True)


def save_checkpoint(path, model, manifest: dict | None = None, optimizer=None, trainer_state: dict | None = None,
                    inference_only: bool = False, extra=None):
    """Save `model` (a tokenizer_vqvae.model.VQVAE) as a checkpoint folder; optionally the optimizer
    (as safetensors + JSON), a trainer state JSON and `extra(tmp)`'s files for resuming. `inference_only`
    drops the codebooks' EMA statistics (smaller file; they are rebuilt on load)."""
    from motiongen.core.training import save_optimizer

    def write(tmp: Path):
        (tmp / "config.json").write_text(json.dumps({"model_type": MODEL_TYPE, "config": model.cfg.to_dict()}, indent=2))
        save_file(model_state(model, inference_only), str(tmp / "model.safetensors"))
        if manifest is not None:
            (tmp / "MANIFEST.json").write_text(json.dumps(manifest, indent=2, default=str))
        if optimizer is not None:
            save_optimizer(tmp, optimizer)
        if trainer_state is not None:
            (tmp / "trainer_state.json").write_text(json.dumps(trainer_state, indent=2))
        if extra is not None:
            extra(tmp)

    return write_atomic_dir(Path(path), write)


def load_model_weights(model, folder: Path):
    try:
        load_state(model, load_file(str(Path(folder) / "model.safetensors")))
    except (SafetensorError, OSError, RuntimeError, KeyError) as exc:  # bad file, missing keys, wrong shapes
        raise MotionGenError(f"{folder}: checkpoint does not match the configured model ({str(exc).splitlines()[0]})") from exc
