"""`MotionVQVAE`: the numpy-facing tokenizer used by the LM, rewards, metrics and `generate`.

    vq = MotionVQVAE.from_pretrained("checkpoints/vqvae")
    tokens = vq.encode(kp)                        # (T, 15, 3) float -> (ceil(T/4), 5) int64
    tokens, placement = vq.encode(kp, return_placement=True)
    kp_world = vq.decode(tokens, placement)       # (4 * len, 15, 3) float32 in the input's world frame
    kp_canon = vq.decode(tokens)                  # ... canonical: frame 0 pelvis at x = y = 0, facing +x

Lengths: a motion whose length is not a multiple of 4 is padded at the end by repeating its last frame, so
`encode` gives ceil(T / 4) tokens and `decode` gives 4 * ceil(T / 4) frames; trim to T yourself if needed.
Token columns are the parts in `motiongen.core.skeleton.PART_NAMES` order (torso, left_leg, right_leg, left_arm,
right_arm). Encoding is invariant to where the motion stands and which way it faces (the input is
canonicalised by its first frame, see `motiongen.core.geometry.canonicalize`).
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import torch
from safetensors import SafetensorError
from safetensors.torch import load_file

from motiongen.core.errors import MotionGenError
from motiongen.core.geometry import Placement, apply_placement, placement_of
from motiongen.core.io import read_json
from motiongen.core.skeleton import NUM_KEYPOINTS, NUM_PARTS, PART_NAMES, check_keypoints
from tokenizer_vqvae.features import keypoints_to_features, features_to_keypoints
from tokenizer_vqvae.model import DOWNSAMPLE, VQVAE, VQVAEConfig

from tokenizer_vqvae.checkpoint import MODEL_TYPE, load_state, save_checkpoint
CONFIG_FILE, WEIGHTS_FILE = "config.json", "model.safetensors"


def pad_to_multiple(kp: np.ndarray, multiple: int = DOWNSAMPLE) -> np.ndarray:
    """Repeat the last frame until the length is a multiple of `multiple`."""
    extra = (-kp.shape[0]) % multiple
    return kp if extra == 0 else np.concatenate([kp, np.repeat(kp[-1:], extra, 0)], 0)


class MotionVQVAE:
    """Inference wrapper around `tokenizer_vqvae.model.VQVAE` (kept in eval mode, on CPU by default)."""

    def __init__(self, config: VQVAEConfig | dict | None = None, model: VQVAE | None = None, device="cpu"):
        if isinstance(config, dict):
            config = VQVAEConfig.from_dict(config)
        self.config = config or (model.cfg if model is not None else VQVAEConfig())
        self.model = (model or VQVAE(self.config)).to(device).eval()
        self.device = torch.device(device)

    @property
    def code_num(self) -> int:
        return self.config.code_num

    # ---------------------------------------------------------------- checkpoints
    @classmethod
    def from_pretrained(cls, path: str | os.PathLike, device="cpu") -> "MotionVQVAE":
        path = Path(path)
        cfg_path, w_path = path / CONFIG_FILE, path / WEIGHTS_FILE
        if not path.is_dir():
            raise MotionGenError(f"{path}: VQ-VAE checkpoint folder not found")
        if not cfg_path.is_file() or not w_path.is_file():
            raise MotionGenError(f"{path}: not a VQ-VAE checkpoint (needs {CONFIG_FILE} and {WEIGHTS_FILE})")
        meta = read_json(cfg_path, "unreadable config")
        if meta.get("model_type") != MODEL_TYPE:
            raise MotionGenError(f"{path}: checkpoint is {meta.get('model_type')!r}, expected {MODEL_TYPE!r}")
        try:
            config = VQVAEConfig.from_dict(meta["config"])
        except (KeyError, TypeError, ValueError) as exc:
            raise MotionGenError(f"{cfg_path}: bad VQ-VAE config ({exc})") from None
        model = VQVAE(config)
        try:
            state = load_file(str(w_path))
            load_state(model, state)
        except (SafetensorError, OSError, RuntimeError, KeyError) as exc:  # bad file, missing keys, wrong shapes
            raise MotionGenError(f"{path}: weights do not match its config ({str(exc).splitlines()[0]})") from exc
        return cls(config, model, device)

    def save_pretrained(self, path: str | os.PathLike, manifest: dict | None = None, inference_only: bool = True) -> Path:
        """Atomic checkpoint folder; by default without the codebooks' EMA statistics (rebuilt on load)."""
        return save_checkpoint(path, self.model, manifest=manifest, inference_only=inference_only)

    # ---------------------------------------------------------------- validation
    @staticmethod
    def _check_motion(kp, what="keypoints") -> np.ndarray:
        """Validate (shape, finite) and return as float64, keeping all the precision the caller gave:
        a float64 motion moved/turned in float64 encodes to exactly the same tokens; a float32 copy of it
        has ~1e-7 m rounding that can (rarely, ~1e-5 per token) tip a near-tie between two codes."""
        check_keypoints(kp, what, min_frames=1)
        return np.asarray(kp, dtype=np.float64)

    def _check_tokens(self, tokens, what="tokens") -> np.ndarray:
        try:
            t = np.asarray(tokens)
        except (TypeError, ValueError) as exc:
            raise MotionGenError(f"{what}: not an integer array ({exc})") from None
        if t.ndim != 2 or t.shape[1] != NUM_PARTS or t.shape[0] < 1:
            raise MotionGenError(f"{what}: expected shape (L>=1, {NUM_PARTS}), got {tuple(t.shape)}")
        if not np.issubdtype(t.dtype, np.integer):
            if not np.issubdtype(t.dtype, np.floating) or not np.all(np.isfinite(t)) or np.any(t != np.round(t)):
                raise MotionGenError(f"{what}: must be integers, got dtype {t.dtype}")
        t = t.astype(np.int64)
        if t.min() < 0 or t.max() >= self.code_num:
            raise MotionGenError(f"{what}: code indices must be in [0, {self.code_num}), got {t.min()}..{t.max()}")
        return t

    # ---------------------------------------------------------------- encode / decode
    def _features(self, motions: list[np.ndarray]) -> tuple[torch.Tensor, list[Placement]]:
        """Equal-length (padded) motions -> (B, T, 46) float32 features and their placements.
        The features are built from the world-frame input directly: they are placement-free by construction
        (see tokenizer_vqvae.features), equal to those of the canonicalised motion, and skipping the float32
        canonical copy halves the rounding noise that could otherwise flip a borderline token."""
        placements = [placement_of(kp) for kp in motions]
        world = np.stack([pad_to_multiple(kp) for kp in motions]).astype(np.float64)
        feat = keypoints_to_features(torch.from_numpy(world))
        return feat.float(), placements

    @torch.inference_mode()
    def encode_batch(self, motions, return_placement: bool = False):
        """List of (T_i, 15, 3) motions -> list of (ceil(T_i/4), 5) int64 token arrays (and placements).
        Motions with the same padded length run together, so results equal `encode` one by one."""
        motions = [self._check_motion(kp, f"motion {i}") for i, kp in enumerate(motions)]
        out: list = [None] * len(motions)
        placements: list = [None] * len(motions)
        groups: dict[int, list[int]] = {}
        for i, kp in enumerate(motions):
            groups.setdefault(-(-kp.shape[0] // DOWNSAMPLE), []).append(i)
        for _, ids in groups.items():
            feat, pls = self._features([motions[i] for i in ids])
            tokens = self.model.encode(feat.to(self.device)).cpu().numpy().astype(np.int64)
            for k, i in enumerate(ids):
                out[i], placements[i] = tokens[k], pls[k]
        return (out, placements) if return_placement else out

    def encode(self, keypoints, return_placement: bool = False):
        """(T, 15, 3) -> (ceil(T/4), 5) int64 tokens; with `return_placement`, also the Placement that
        `decode` needs to put the motion back where it was."""
        tokens, placements = self.encode_batch([keypoints], return_placement=True)
        return (tokens[0], placements[0]) if return_placement else tokens[0]

    @torch.inference_mode()
    def decode_batch(self, token_list, placements=None):
        """List of (L_i, 5) tokens -> list of (4 L_i, 15, 3) float32 keypoints; each placed in the world
        by its Placement when `placements` is given (None entries stay canonical)."""
        token_list = [self._check_tokens(t, f"tokens {i}") for i, t in enumerate(token_list)]
        if placements is not None and len(placements) != len(token_list):
            raise MotionGenError(f"got {len(placements)} placements for {len(token_list)} token sequences")
        out: list = [None] * len(token_list)
        groups: dict[int, list[int]] = {}
        for i, t in enumerate(token_list):
            groups.setdefault(t.shape[0], []).append(i)
        for _, ids in groups.items():
            batch = torch.from_numpy(np.stack([token_list[i] for i in ids])).to(self.device)
            # Integrate velocities in float64: whole clips are long and drift must come from the model only.
            kp = features_to_keypoints(self.model.decode(batch).double()).cpu().numpy()
            for k, i in enumerate(ids):
                pl = placements[i] if placements is not None else None
                out[i] = apply_placement(kp[k], pl) if pl is not None else kp[k].astype(np.float32)
        return out

    def decode(self, tokens, placement: Placement | None = None) -> np.ndarray:
        """(L, 5) tokens -> (4 L, 15, 3) float32 keypoints: in the world frame of the encoded input when
        given its `placement`, canonical (frame 0 pelvis at x = y = 0, heading +x) otherwise."""
        return self.decode_batch([tokens], None if placement is None else [placement])[0]

    def reconstruct(self, keypoints) -> np.ndarray:
        """Encode then decode, back in the input's world frame, trimmed to the input length."""
        kp = self._check_motion(keypoints)
        tokens, pl = self.encode(kp, return_placement=True)
        return self.decode(tokens, pl)[: kp.shape[0]]

    def pose_tokens(self, pose) -> np.ndarray:
        """(15, 3) pose or (4, 15, 3) window -> (1, 5) tokens of a 4-frame window holding it."""
        p = np.asarray(pose, dtype=np.float32) if not isinstance(pose, np.ndarray) else pose
        if p.shape == (NUM_KEYPOINTS, 3):
            p = np.repeat(p[None], DOWNSAMPLE, 0)
        if p.shape != (DOWNSAMPLE, NUM_KEYPOINTS, 3):
            raise MotionGenError(f"pose: expected shape (15, 3) or (4, 15, 3), got {tuple(p.shape)}")
        return self.encode(p)

    def __repr__(self):
        n = sum(p.numel() for p in self.model.parameters())
        return f"MotionVQVAE(parts={PART_NAMES}, code_num={self.code_num}, params={n:,})"
