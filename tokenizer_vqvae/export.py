"""Copy a training checkpoint (e.g. runs/vqvae/best) into a shippable tokenizer folder (checkpoints/vqvae):
weights without the EMA statistics, config, and a MANIFEST.json carrying over the run's command, config,
seed and git commit. Measured metrics are then added by `python -m eval.vqvae_eval --manifest`.

    python -m tokenizer_vqvae.export runs/vqvae/best checkpoints/vqvae
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from motiongen.core.io import git_commit


def export(src, dst) -> Path:
    from tokenizer_vqvae.api import MotionVQVAE

    vq = MotionVQVAE.from_pretrained(src)
    mpath = Path(src) / "MANIFEST.json"
    manifest = json.loads(mpath.read_text()) if mpath.is_file() else {}
    manifest["exported_from"] = str(src)
    manifest["export_git_commit"] = git_commit()
    return vq.save_pretrained(dst, manifest=manifest, inference_only=True)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description="export a VQ-VAE training checkpoint for shipping")
    p.add_argument("src")
    p.add_argument("dst")
    args = p.parse_args(argv)
    out = export(args.src, args.dst)
    size = sum(f.stat().st_size for f in out.iterdir()) / 1e6
    print(f"exported {args.src} -> {out} ({size:.2f} MB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
