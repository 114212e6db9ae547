"""Start poses from anywhere in clips, for pose-aware SFT (`train.start_pose: any_frame`) and GRPO's prompts
(grpo_finetune.py, `start_pose: any_frame`).

A training pair's pose slot must hold the pose its target motion starts from, or the model learns to ignore the
slot. The corpus clips start at rest-like poses (a quarter of single clips a little into their motion), so a
pair whose pose slot holds a frame from the middle of another clip -- mid-squat, mid-lunge, mid-step, mid-jump
-- needs a target that starts there. `transition_set` makes one per (clip, variant): the source pose is any
frame of another clip of the same split (`source_frame`), the target is (`started_clip`)

    a short transition from that pose into the clip's first frame  +  the clip itself

The transition is made in joint space on the G1 (so bone lengths stay exact): the source frame is moved to the
clip's start position and heading, joint angles and root height are blended with a smoothstep, the root
orientation is slerped, and the root height is corrected per frame so the lowest sole point moves smoothly from
where it is in the source (on the floor, or in the air mid-jump) to where it is at the clip's start. Its length
grows with how far the keypoints have to move (0.4-1.2 s, whole 4-frame steps). The feet may slide during the
transition (no stepping is planned); the clip after it is the corpus motion. The sequences are encoded with the
VQ-VAE once and cached next to the corpus token cache.
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation
from tqdm.auto import tqdm

from motiongen.core.io import write_atomic_dir
from motiongen.core.skeleton import FPS
from motiongen.data.schema import load_corpus
from tokenizer_vqvae.api import MotionVQVAE

VERSION = 1
MIN_S, MAX_S, SPEED = 0.4, 1.2, 0.8  # transition duration bounds (s); mean keypoint speed it is sized for (m/s)
FRAMES_PER_STEP = 4


@dataclass
class TransitionSet:
    """Per clip of the split, `variants` pairs: pose-slot codes (variants, 5) and token arrays (L, 5)."""

    pose: np.ndarray  # (N, variants, 5) int64
    tokens: list[list[np.ndarray]]  # [clip][variant] -> (L, 5) int64
    source: np.ndarray  # (N, variants, 2) int64: (source clip index, source frame)
    transition_steps: np.ndarray  # (N, variants) int64: 4-frame steps of the transition

    def __len__(self):
        return len(self.tokens)


def _yaw(quat_wxyz: np.ndarray) -> np.ndarray:
    w, x, y, z = np.moveaxis(np.asarray(quat_wxyz, dtype=np.float64), -1, 0)
    return np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def _smoothstep(x):
    return x * x * (3 - 2 * x)


def blend(kin, src, dst, n: int | None = None):
    """Joint-space transition from the source frame `src` into the target frame `dst` (each (q (29,), root_pos
    (3,), root_quat (4,) wxyz)). Returns (keypoints (n, 15, 3) float32, n): frame 0 is the source pose placed at
    the target's position and heading; frame n would be the target (not included)."""
    q_s, p_s, r_s = (np.asarray(a, dtype=np.float64) for a in src)
    q_d, p_d, r_d = (np.asarray(a, dtype=np.float64) for a in dst)
    dyaw = _yaw(r_d) - _yaw(r_s)
    Rz = Rotation.from_euler("z", dyaw)
    rot_s = Rz * Rotation.from_quat(r_s[[1, 2, 3, 0]])
    rot_d = Rotation.from_quat(r_d[[1, 2, 3, 0]])
    p_s = np.array([p_d[0], p_d[1], p_s[2]])
    quat = lambda r: r.as_quat()[..., [3, 0, 1, 2]]  # noqa: E731  (xyzw -> wxyz)
    ends = kin.keypoints(np.stack([q_s, q_d]), np.stack([p_s, p_d]), np.stack([quat(rot_s), quat(rot_d)]))
    if n is None:
        move = float(np.linalg.norm(ends[1] - ends[0], axis=-1).max())
        secs = float(np.clip(move / SPEED, MIN_S, MAX_S))
        n = FRAMES_PER_STEP * max(1, int(round(secs * FPS / FRAMES_PER_STEP)))
    w = _smoothstep(np.arange(n) / n)
    q = q_s + w[:, None] * (q_d - q_s)
    p = p_s + w[:, None] * (p_d - p_s)
    rel = (rot_s.inv() * rot_d).as_rotvec()
    rq = quat(rot_s * Rotation.from_rotvec(w[:, None] * rel))
    low_ends = kin.sole_points(np.stack([q_s, q_d]), np.stack([p_s, p_d]),
                               np.stack([quat(rot_s), quat(rot_d)]))[..., 2].reshape(2, -1).min(1)
    low = kin.sole_points(q, p, rq)[..., 2].reshape(n, -1).min(1)
    p[:, 2] += low_ends[0] + w * (low_ends[1] - low_ends[0]) - low
    return kin.keypoints(q, p, rq), n


def started_clip(kin, src, dst, keypoints):
    """A clip started from another pose: the `blend` transition from the frame `src` into the clip's first frame
    `dst` (each (q, root_pos, root_quat)), followed by the clip's `keypoints` (T, 15, 3). Returns (keypoints
    (n + T, 15, 3), n), in the clip's own world frame; frame 0 is the source pose at the clip's start."""
    tr, n = blend(kin, src, dst)
    return np.concatenate([tr, keypoints], 0), n


SFT_STREAM = 1009  # the random stream of the pose-aware SFT's draws (`transition_set`)


def source_frame(lengths, i: int, variant: int = 0, seed: int = 0, stream: int = SFT_STREAM) -> tuple[int, int]:
    """Where clip `i`'s any-frame start pose number `variant` comes from: (j, f), frame f of clip j, with j another
    clip of the split (uniform; i itself only in a one-clip split) and f uniform over its `lengths[j]` frames.
    Deterministic in (seed, stream, i, variant) alone, so a draw does not depend on the order clips are visited.
    The pose-aware SFT draws with `stream` SFT_STREAM; GRPO's prompts (grpo_finetune.py, `start_pose: any_frame`)
    draw the same way from a stream of their own."""
    n = len(lengths)
    rng = np.random.default_rng([seed, stream, i, variant])
    j = int(rng.integers(n - 1)) if n > 1 else 0
    j += j >= i and n > 1  # another clip
    return j, int(rng.integers(int(lengths[j])))


def _key(corpus, vqvae_dir, split: str, n_clips: int, variants: int, seed: int) -> str:
    from motiongen.lm.data import cache_key

    h = hashlib.sha256(f"anyframe-v{VERSION}:{cache_key(corpus, vqvae_dir)}:{split}:{n_clips}:{variants}:{seed}".encode())
    return h.hexdigest()[:20]


def transition_set(corpus, vqvae_dir, cache_dir, split: str = "train", n_clips: int | None = None,
                   variants: int = 2, seed: int = 0, progress: bool = True, batch: int = 256) -> TransitionSet:
    """`variants` any-frame start pairs for each of the first `n_clips` clips of `split` (see the module
    docstring), deterministic in (corpus, VQ-VAE, split, n_clips, variants, seed), cached in `cache_dir`."""
    from motiongen.core.robot import g1_kinematics

    corpus, vqvae_dir = Path(corpus), Path(vqvae_dir)
    ds = load_corpus(corpus)[split]
    n = len(ds) if not n_clips else min(len(ds), int(n_clips))
    folder = Path(cache_dir) / _key(corpus, vqvae_dir, split, n, variants, seed)
    if not (folder / "meta.json").is_file():
        ds = ds.select(range(n)).with_format("numpy", columns=["keypoints", "joint_pos", "root_pos", "root_quat"])
        kps = [np.asarray(k, np.float32) for k in ds["keypoints"]]
        qs = [np.asarray(q, np.float64) for q in ds["joint_pos"]]
        ps = [np.asarray(p, np.float64) for p in ds["root_pos"]]
        rs = [np.asarray(r, np.float64) for r in ds["root_quat"]]
        lengths = [len(q) for q in qs]
        kin = g1_kinematics()
        vq = MotionVQVAE.from_pretrained(vqvae_dir)
        seqs, poses, source, steps = [], [], [], []
        for i in tqdm(range(n), desc=f"any-frame starts ({split})", disable=not progress, leave=False):
            for v in range(variants):
                j, f = source_frame(lengths, i, v, seed)
                seq, m = started_clip(kin, (qs[j][f], ps[j][f], rs[j][f]), (qs[i][0], ps[i][0], rs[i][0]), kps[i])
                seqs.append(seq)
                poses.append(np.repeat(seq[:1], FRAMES_PER_STEP, 0))
                source.append((j, f))
                steps.append(m // FRAMES_PER_STEP)
        toks: list[np.ndarray] = []
        pose_codes: list[np.ndarray] = []
        for s in tqdm(range(0, len(seqs), batch), desc="encode any-frame starts", disable=not progress, leave=False):
            toks += vq.encode_batch(seqs[s:s + batch])
            pose_codes += [c[0] for c in vq.encode_batch(poses[s:s + batch])]

        def write(tmp: Path):
            np.savez(tmp / "transitions.npz", tokens=np.concatenate(toks, 0).astype(np.int16),
                     lengths=np.array([len(t) for t in toks], np.int64), pose=np.stack(pose_codes).astype(np.int16),
                     source=np.array(source, np.int64), steps=np.array(steps, np.int64))
            (tmp / "meta.json").write_text(json.dumps({"corpus": str(corpus.resolve()), "vqvae_dir": str(vqvae_dir.resolve()),
                                                       "split": split, "clips": n, "variants": variants, "seed": seed,
                                                       "version": VERSION}))

        write_atomic_dir(folder, write)
    z = np.load(folder / "transitions.npz", allow_pickle=False)
    flat, lengths = z["tokens"].astype(np.int64), z["lengths"]
    bounds = np.concatenate([[0], np.cumsum(lengths)])
    seq = [flat[bounds[k]:bounds[k + 1]] for k in range(len(lengths))]
    tokens = [seq[i * variants:(i + 1) * variants] for i in range(n)]
    return TransitionSet(z["pose"].astype(np.int64).reshape(n, variants, -1), tokens,
                         z["source"].reshape(n, variants, 2), z["steps"].reshape(n, variants))
