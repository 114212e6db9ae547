"""Five-part VQ-VAE motion tokenizer: `from tokenizer_vqvae import MotionVQVAE`.

Names are imported lazily (PEP 562) so that `tokenizer_vqvae.train` can set OpenMP's environment before
torch is first imported."""
from __future__ import annotations

import importlib

_EXPORTS = {
    "MotionVQVAE": "tokenizer_vqvae.api",
    "pad_to_multiple": "tokenizer_vqvae.api",
    "VQVAE": "tokenizer_vqvae.model",
    "VQVAEConfig": "tokenizer_vqvae.model",
    "DOWNSAMPLE": "tokenizer_vqvae.model",
}
__all__ = list(_EXPORTS)


def __getattr__(name):
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'tokenizer_vqvae' has no attribute {name!r}")
