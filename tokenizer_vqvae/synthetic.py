"""Small synthetic G1 motions for tests and smoke runs (not the corpus): smooth random joint trajectories
around the stand pose, a pelvis walking a random curved path, soles kept on the floor. Produced with the
G1's own forward kinematics, so bone lengths are exactly the robot's."""
from __future__ import annotations

import numpy as np

from motiongen.core.skeleton import FPS
from motiongen.data.schema import save_corpus_atomic


def _yaw_quat(yaw: np.ndarray) -> np.ndarray:
    return np.stack([np.cos(yaw / 2), np.zeros_like(yaw), np.zeros_like(yaw), np.sin(yaw / 2)], -1)


def synthetic_motion(rng: np.random.Generator, length: int) -> np.ndarray:
    """(length, 15, 3) float32 keypoints of one random smooth motion."""
    from motiongen.core.robot import g1_kinematics

    kin = g1_kinematics()
    t = np.arange(length) / FPS
    q = np.repeat(kin.stand_joint_pos[None], length, 0)
    span = np.minimum(kin.upper - kin.lower, 2.0)
    base = rng.uniform(0.3, 1.2)  # one rhythm per clip, like a gait or a wave
    for harmonic in (1, 2):
        amp = rng.uniform(0.0, 0.12 / harmonic, kin.lower.shape) * span
        phase = rng.uniform(0, 2 * np.pi, kin.lower.shape)
        q = q + amp * np.sin(2 * np.pi * base * harmonic * t[:, None] + phase)
    q = np.clip(q, kin.lower, kin.upper)
    speed = rng.uniform(0.0, 1.0)
    yaw_rate = rng.uniform(-0.6, 0.6)
    yaw = rng.uniform(-np.pi, np.pi) + yaw_rate * t
    xy = rng.uniform(-2, 2, 2) + np.cumsum(speed / FPS * np.stack([np.cos(yaw), np.sin(yaw)], -1), 0)
    root = np.concatenate([xy, np.full((length, 1), kin.stand_root_pos[2])], -1)
    quat = _yaw_quat(yaw)
    root[:, 2] -= kin.sole_points(q, root, quat)[..., 2].min(axis=(1, 2))  # lowest sole on the floor
    return kin.keypoints(q, root, quat)


def synthetic_clips(n: int, seed: int = 0, min_len: int = 40, max_len: int = 120) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    return [synthetic_motion(rng, int(rng.integers(min_len, max_len + 1))) for _ in range(n)]


def synthetic_corpus(out, n_train: int = 24, n_val: int = 6, n_test: int = 6, seed: int = 0):
    """Write a tiny corpus folder with the motiongen schema (keypoints only; joint columns empty)."""
    splits = {}
    for k, (name, n) in enumerate((("train", n_train), ("val", n_val), ("test", n_test))):
        clips = synthetic_clips(n, seed=seed * 10 + k)
        splits[name] = {
            "id": [f"syn_{name}_{i:04d}" for i in range(n)],
            "texts": [["a person moves"] for _ in range(n)],
            "category": ["synthetic"] * n,
            "fps": [FPS] * n,
            "length": [len(c) for c in clips],
            "keypoints": clips,
            "joint_pos": [[] for _ in range(n)],
            "root_pos": [[] for _ in range(n)],
            "root_quat": [[] for _ in range(n)],
        }
    return save_corpus_atomic(splits, out)
