"""Tiny VQ-VAE + LM trained in-process in a few seconds, for the tests (`from lm_testing import train_tiny`; pytest puts
tests/ on sys.path)."""
from __future__ import annotations

from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[1]


def train_tiny(root, corpus, lm_steps: int = 30, pose_conditioning: bool = False, text_encoder: str = "words",
               vq_dir=None, init_from=None, **overrides) -> tuple[Path, Path]:
    """Train configs/vqvae_tiny.yaml (unless `vq_dir` is given) and configs/lm_tiny.yaml on `corpus` under `root`;
    `overrides` sets more train keys. Returns (vqvae checkpoint dir, exported LM dir)."""
    from motiongen.lm.train import load_config, train
    from tokenizer_vqvae.train import load_config as vq_config
    from tokenizer_vqvae.train import train as vq_train

    root = Path(root)
    if vq_dir is None:
        vc = vq_config(REPO_ROOT / "configs" / "vqvae_tiny.yaml")
        vc["train"].update(corpus=str(corpus), output_dir=str(root / "vqvae"))
        vq_train(vc, progress=False)
        vq_dir = root / "vqvae" / "best"
    vq_dir = Path(vq_dir)
    cfg = load_config(REPO_ROOT / "configs" / "lm_tiny.yaml")
    cfg["model"].update(text_encoder=text_encoder, init_from=str(init_from) if init_from else None)
    cfg["train"].update(corpus=str(corpus), vqvae_dir=str(vq_dir), cache_dir=str(root / "cache"),
                        output_dir=str(root / "lm_run"), export_dir=str(root / "lm"), max_steps=lm_steps,
                        pose_conditioning=pose_conditioning, **overrides)
    train(cfg, command="tests: train_tiny", progress=False)
    return vq_dir, root / "lm"
