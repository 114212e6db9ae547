"""LM checkpoint folders: a plain Hugging Face causal-LM folder plus our own `motiongen.json`.

    config.json, model.safetensors, generation_config.json   (model.save_pretrained, safetensors)
    tokenizer.json, tokenizer_config.json                    (PreTrainedTokenizerFast.save_pretrained)
    motiongen.json                                           (VQ-VAE dir, vocabulary layout, stand pose, limits)
    MANIFEST.json                                            (command, config, seed, git commit, metrics)
    optimizer.safetensors, optimizer.json, trainer_state.json (only in training folders, for resuming)

So `AutoModelForCausalLM.from_pretrained(dir)` / `AutoTokenizer.from_pretrained(dir)` load it (TRL, peft).
Everything is written to a temporary sibling folder and renamed into place.
"""
from __future__ import annotations

import json
from pathlib import Path

import torch

from motiongen.core.errors import MotionGenError
from motiongen.core.io import read_json, write_atomic_dir
from motiongen.lm import textlm  # registers the text-conditioned model type
from motiongen.lm.vocab import MotionVocab, load_tokenizer

META_FILE = "motiongen.json"
FORMAT = "motiongen-lm"
REPO_ROOT = Path(__file__).resolve().parents[2]


def quiet_transformers():
    """No per-shard progress bars or padding hints from transformers (our own bars and errors suffice)."""
    from transformers.utils import logging

    logging.set_verbosity_error()
    logging.disable_progress_bar()


def portable_path(p) -> str:
    """Store a path inside the repository relative to its root (so a fresh clone finds it), else absolute."""
    p = Path(p).resolve()
    try:
        return str(p.relative_to(REPO_ROOT))
    except ValueError:
        return str(p)


def resolve_path(p: str, model_dir) -> Path:
    """Inverse of `portable_path`: absolute as is; relative against the repo root, the cwd, the model folder."""
    q = Path(p)
    if q.is_absolute():
        return q
    for base in (REPO_ROOT, Path.cwd(), Path(model_dir)):
        if (base / q).exists():
            return base / q
    return REPO_ROOT / q


def save_lm(path, model, tokenizer, meta: dict, manifest: dict | None = None, extra=None, fp16: bool = False) -> Path:
    """Save model + tokenizer + motiongen.json (+ MANIFEST, + `extra(tmp)` files) atomically.
    fp16 stores the weights in half precision (loaded back as float32 by `load_lm`)."""
    quiet_transformers()

    def write(tmp: Path):
        m = model
        if fp16:
            import copy

            m = copy.deepcopy(model).to(torch.float16)
        m.save_pretrained(str(tmp), safe_serialization=True)
        tokenizer.save_pretrained(str(tmp))
        (tmp / META_FILE).write_text(json.dumps({"format": FORMAT, **meta}, indent=2))
        if manifest is not None:
            (tmp / "MANIFEST.json").write_text(json.dumps(manifest, indent=2, default=str))
        if extra is not None:
            extra(tmp)

    return write_atomic_dir(path, write)


def read_meta(path) -> dict:
    path = Path(path)
    if not path.is_dir():
        raise MotionGenError(f"{path}: LM checkpoint folder not found (train one with "
                             f"`motiongen train-lm --config configs/lm.yaml`, or pass --model DIR)")
    f = path / META_FILE
    if not f.is_file():
        raise MotionGenError(f"{path}: not a motiongen LM checkpoint ({META_FILE} missing)")
    meta = read_json(f)
    if meta.get("format") != FORMAT:
        raise MotionGenError(f"{path}: {META_FILE} is {meta.get('format')!r}, expected {FORMAT!r}")
    return meta


def load_lm(path, dtype=None):
    """(model in eval mode, tokenizer, MotionVocab, meta) from a checkpoint folder; clear errors when the
    folder is missing, incomplete or its weights do not fit its config/tokenizer."""
    from transformers import AutoModelForCausalLM

    quiet_transformers()
    path = Path(path)
    meta = read_meta(path)
    if not (path / "config.json").is_file() or not (path / "model.safetensors").is_file():
        raise MotionGenError(f"{path}: incomplete LM checkpoint (needs config.json and model.safetensors)")
    tok, vocab = load_tokenizer(path)
    try:
        model = AutoModelForCausalLM.from_pretrained(str(path), dtype=dtype or torch.float32, use_safetensors=True)
    except Exception as exc:
        raise MotionGenError(f"{path}: cannot load the LM ({type(exc).__name__}: {str(exc).splitlines()[0]})") from None
    # a text-conditioned model embeds markers and motion tokens; its text ids (>= text_offset) go to MiniLM
    conditioned = textlm.is_text_conditioned(model)
    if conditioned != (vocab.text_offset is not None):
        raise MotionGenError(f"{path}: the tokenizer's text tokens do not match the model's text conditioning")
    n_tok = vocab.text_offset if conditioned else len(tok)
    if model.get_input_embeddings().num_embeddings < n_tok:
        raise MotionGenError(f"{path}: model has {model.get_input_embeddings().num_embeddings} embeddings but the "
                             f"tokenizer has {n_tok} {'marker and motion ' if conditioned else ''}tokens")
    if conditioned:
        if model.config.text_offset != vocab.text_offset:
            raise MotionGenError(f"{path}: model reads text from id {model.config.text_offset}, the tokenizer "
                                 f"writes it from {vocab.text_offset}")
        model.check_text_encoder()
    saved = meta.get("vocab")
    if saved and MotionVocab(**saved) != vocab:
        raise MotionGenError(f"{path}: tokenizer does not match the vocabulary recorded in {META_FILE}")
    return model.eval(), tok, vocab, meta
