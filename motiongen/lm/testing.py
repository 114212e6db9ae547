"""Tiny VQ-VAE + LM trained in-process in a few seconds, for tests and smoke runs (not for real use)."""
from __future__ import annotations

from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[2]


def train_tiny(root, corpus, lm_steps: int = 30, pose_conditioning: bool = False) -> tuple[Path, Path]:
    """Train configs/vqvae_tiny.yaml and configs/lm_tiny.yaml on `corpus` under `root`.
    Returns (vqvae checkpoint dir, exported LM dir)."""
    from motiongen.train_lm import load_config, train
    from tokenizer_vqvae.train import load_config as vq_config
    from tokenizer_vqvae.train import train as vq_train

    root = Path(root)
    vc = vq_config(REPO_ROOT / "configs" / "vqvae_tiny.yaml")
    vc["train"].update(corpus=str(corpus), output_dir=str(root / "vqvae"))
    vq_train(vc, progress=False)
    vq_dir = root / "vqvae" / "best"
    cfg = load_config(REPO_ROOT / "configs" / "lm_tiny.yaml")
    cfg["train"].update(corpus=str(corpus), vqvae_dir=str(vq_dir), cache_dir=str(root / "cache"),
                        output_dir=str(root / "lm_run"), export_dir=str(root / "lm"), max_steps=lm_steps,
                        pose_conditioning=pose_conditioning)
    train(cfg, command="tests: train_tiny", progress=False)
    return vq_dir, root / "lm"
