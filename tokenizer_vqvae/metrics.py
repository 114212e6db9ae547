"""Tokenizer quality metrics on whole clips: world-frame MPJPE (overall, per part, 95th percentile), bone
segment error against the G1 profile, codebook usage and perplexity. Shared by training-time validation
and eval/vqvae_eval.py so both report the same numbers."""
from __future__ import annotations

import numpy as np

from motiongen.core.profiles import skeleton_profile
from motiongen.core.skeleton import PART_NAMES, PARTS, SEGMENT_NAMES, segment_lengths


def reconstruction_metrics(vq, clips: list[np.ndarray], batch_size: int = 256, bone_tol: float = 0.01) -> dict:
    """Encode+decode every clip (in the world frame) and compare with the original, frame by frame."""
    per_frame, per_part, bone_err, rel = [], {p: [] for p in PART_NAMES}, [], []
    prof = skeleton_profile("g1")
    nominal = prof.nominal
    band_err = []
    for s in range(0, len(clips), batch_size):
        chunk = clips[s : s + batch_size]
        tokens, placements = vq.encode_batch(chunk, return_placement=True)
        recon = vq.decode_batch(tokens, placements)
        for kp, rc in zip(chunk, recon):
            rc = rc[: len(kp)]
            d = np.linalg.norm(rc.astype(np.float64) - kp, axis=-1)  # (T, 15) metres
            per_frame.append(d.mean(1))
            # pelvis-relative error: the pose alone, without trajectory drift
            rel.append(np.linalg.norm((rc - rc[:, :1]).astype(np.float64) - (kp - kp[:, :1]), axis=-1).mean(1))
            for p in PART_NAMES:
                per_part[p].append(d[:, list(PARTS[p])].mean(1))
            seg = segment_lengths(rc.astype(np.float64))
            bone_err.append(np.abs(seg - nominal))  # (T, 6)
            band_err.append(np.maximum(prof.lo - seg, 0) + np.maximum(seg - prof.hi, 0))  # outside [lo, hi]
    frame = np.concatenate(per_frame) * 1000
    bones = np.concatenate(bone_err)
    clip_means = np.array([f.mean() * 1000 for f in per_frame])
    return {
        "clips": len(clips),
        "frames": int(frame.size),
        "mpjpe_mm": float(frame.mean()),
        "mpjpe_p95_mm": float(np.percentile(frame, 95)),
        "mpjpe_clip_p95_mm": float(np.percentile(clip_means, 95)),
        "mpjpe_max_mm": float(frame.max()),
        "root_relative_mpjpe_mm": float(np.concatenate(rel).mean() * 1000),
        "mpjpe_per_part_mm": {p: float(np.concatenate(v).mean() * 1000) for p, v in per_part.items()},
        "bone_frames_within_1cm": float((bones <= bone_tol).all(1).mean()),
        # looser reading: within 1 cm of the profile's valid band [nominal - 5 mm, nominal + 5 mm]
        "bone_frames_within_1cm_of_band": float((np.concatenate(band_err) <= bone_tol).all(1).mean()),
        "bone_frames_in_band": float((np.concatenate(band_err) <= 0).all(1).mean()),
        "bone_within_1cm_per_segment": {n: float((bones[:, i] <= bone_tol).mean()) for i, n in enumerate(SEGMENT_NAMES)},
        "bone_mean_abs_error_mm": float(bones.mean() * 1000),
    }


def codebook_metrics(vq, clips: list[np.ndarray], batch_size: int = 256) -> dict:
    """Fraction of each part's codes used at least once over `clips`, and the usage perplexity."""
    counts = np.zeros((len(PART_NAMES), vq.code_num), dtype=np.int64)
    for s in range(0, len(clips), batch_size):
        for t in vq.encode_batch(clips[s : s + batch_size]):
            for p in range(len(PART_NAMES)):
                counts[p] += np.bincount(t[:, p], minlength=vq.code_num)
    out = {"usage": {}, "perplexity": {}}
    for p, name in enumerate(PART_NAMES):
        prob = counts[p] / max(counts[p].sum(), 1)
        nz = prob[prob > 0]
        out["usage"][name] = float((counts[p] > 0).mean())
        out["perplexity"][name] = float(np.exp(-(nz * np.log(nz)).sum()))
    out["usage_min"] = min(out["usage"].values())
    return out
