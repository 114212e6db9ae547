"""Corpus clips -> tokenizer features, and random training windows.

Features of a window equal the clip's features over that window with frame 0's velocity and heading
change zeroed (see tokenizer_vqvae.features), so each clip is featurised once and windows are slices:
every window is thereby canonicalised by its own first frame, as the tokenizer sees it at inference.
"""
from __future__ import annotations

import numpy as np
import torch

from motiongen.core.errors import MotionGenError
from motiongen.core.geometry import canonicalize
from motiongen.core.skeleton import check_keypoints
from motiongen.data.schema import load_corpus
from tokenizer_vqvae.features import keypoints_to_features


def load_split_keypoints(corpus_path, split: str, limit: int | None = None,
                         source: str | None = None) -> list[np.ndarray]:
    """The keypoints of a split's clips (the first `limit`; with `source`, only the clips from that source, e.g.
    scripted or bvh)."""
    ds = load_corpus(corpus_path)[split]
    if source is not None:
        keep = [i for i, s in enumerate(ds["source"]) if s == source]
        if not keep:
            raise MotionGenError(f"{corpus_path} {split}: no clips of source {source!r}")
        ds = ds.select(keep)
    n = len(ds) if limit is None else min(limit, len(ds))
    col = ds.select(range(n))["keypoints"]
    return [check_keypoints(col[i], f"{split} clip {i}") for i in range(n)]


def clip_features(kp: np.ndarray) -> np.ndarray:
    canon, _ = canonicalize(kp)
    return keypoints_to_features(torch.from_numpy(canon.astype(np.float64))).float().numpy()


class WindowSampler:
    """Uniformly random `window`-frame windows over all frames of all clips (long clips give more windows).
    Clips shorter than the window are padded by holding their last frame, with a mask marking padding."""

    def __init__(self, feats: list[np.ndarray], window: int, seed: int):
        self.window = window
        self.feats = feats
        self.lengths = np.array([len(f) for f in feats])
        starts = np.maximum(self.lengths - window, 0) + 1  # number of distinct windows per clip
        self.weights = starts / starts.sum()
        self.rng = np.random.default_rng(seed)

    def reseed(self, seed: int):
        self.rng = np.random.default_rng(seed)

    def sample(self, batch_size: int) -> tuple[torch.Tensor, torch.Tensor]:
        clips = self.rng.choice(len(self.feats), size=batch_size, p=self.weights)
        W = self.window
        out = np.empty((batch_size, W, self.feats[0].shape[1]), dtype=np.float32)
        mask = np.zeros((batch_size, W), dtype=np.float32)
        for b, c in enumerate(clips):
            f, n = self.feats[c], self.lengths[c]
            s = int(self.rng.integers(0, max(n - W, 0) + 1))
            w = f[s : s + W].copy()
            w[0, 1:4] = 0.0  # the window's own first frame: no velocity, no heading change
            m = len(w)
            if m < W:  # hold the last pose, standing still
                tail = np.repeat(w[-1:], W - m, 0)
                tail[:, 1:4] = 0.0
                w = np.concatenate([w, tail], 0)
            out[b], mask[b, :m] = w, 1.0
        return torch.from_numpy(out), torch.from_numpy(mask)


def feature_stats(feats: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    allf = np.concatenate(feats, 0).astype(np.float64)
    mean, std = allf.mean(0), allf.std(0)
    return mean.astype(np.float32), np.maximum(std, 1e-3).astype(np.float32)
