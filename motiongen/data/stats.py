"""Measurements of a corpus: category counts, texts, and the physical checks of the foundation issue
(rigid bone lengths, stance feet on the floor and not sliding, joint angles and velocities within limits)."""
from __future__ import annotations

import numpy as np

from motiongen.core.robot import g1_kinematics
from motiongen.core.profiles import skeleton_profile
from motiongen.core.skeleton import FPS, SEGMENT_NAMES, segment_lengths

STANCE_HEIGHT = 0.005  # a foot whose lowest sole point is within 5 mm of the floor is planted
MIN_STANCE_FRAMES = 3


def stance_intervals(low: np.ndarray, speed: np.ndarray | None = None):
    """Contiguous runs of frames where a foot is planted (lowest sole point below STANCE_HEIGHT)."""
    on = low < STANCE_HEIGHT
    runs, start = [], None
    for t, v in enumerate(np.append(on, False)):
        if v and start is None:
            start = t
        elif not v and start is not None:
            if t - start >= MIN_STANCE_FRAMES:
                runs.append((start, t))
            start = None
    return runs


def clip_physics(joint_pos, root_pos, root_quat, category: str) -> dict:
    kin = g1_kinematics()
    soles = kin.sole_points(joint_pos, root_pos, root_quat)  # (T,2,4,3)
    low = soles[..., 2].min(axis=2)  # (T,2)
    out = {"min_sole_z": float(low.min())}
    if category == "stand":
        lowest = low.min(axis=1)
        out["stand_floor_error"] = float(np.abs(lowest).max())
    # sliding: horizontal travel of the sole centre during each stance interval, in stepping clips
    slides = []
    centre = soles[..., :2].mean(axis=2)  # (T,2,2)
    for f in range(2):
        for a, b in stance_intervals(low[:, f]):
            c = centre[a:b, f]
            slides.append(float(np.linalg.norm(c - c[0], axis=1).max()))
    out["max_slide"] = max(slides) if slides else 0.0
    q = np.asarray(joint_pos)
    out["within_limits"] = bool(kin.within_limits(q, tol=1e-4).all())
    vel = np.abs(np.diff(q, axis=0)) * FPS
    out["max_vel_ratio"] = float((vel / kin.velocity_limit).max()) if len(q) > 1 else 0.0
    return out


def corpus_stats(dd, physics: bool = True, progress: bool = True) -> dict:
    from tqdm.auto import tqdm

    from motiongen.data.corpus import category_counts

    cats, n_texts, lengths = [], [], []
    spread = np.zeros(len(SEGMENT_NAMES))
    prof = skeleton_profile("g1")
    max_dev = 0.0
    floor_err, slide_walk, slide_all, lim_ok, vel_ratio, below = [], [], [], [], [], []
    total = sum(len(dd[s]) for s in dd)
    bar = tqdm(total=total, desc="checking clips", disable=not progress)
    for split in dd:
        ds = dd[split]
        for row in ds:
            cat = str(row["category"])
            cats.append(cat)
            n_texts.append(len(set(row["texts"])))
            kp = np.asarray(row["keypoints"], dtype=np.float64)
            lengths.append(kp.shape[0])
            seg = segment_lengths(kp)
            spread = np.maximum(spread, seg.max(0) - seg.min(0))
            max_dev = max(max_dev, float(np.abs(seg - prof.nominal).max()))
            if physics and len(row["joint_pos"]):
                ph = clip_physics(row["joint_pos"], row["root_pos"], row["root_quat"], cat)
                below.append(ph["min_sole_z"])
                if "stand_floor_error" in ph:
                    floor_err.append(ph["stand_floor_error"])
                if cat in ("walk_forward", "walk_backward", "side_step_left", "side_step_right"):
                    slide_walk.append(ph["max_slide"])
                slide_all.append(ph["max_slide"])
                lim_ok.append(ph["within_limits"])
                vel_ratio.append(ph["max_vel_ratio"])
            bar.update(1)
    bar.close()
    counts = category_counts(cats)
    res = {
        "clips": len(cats),
        "splits": {s: len(dd[s]) for s in dd},
        "categories": len([c for c, n in counts.items() if n > 0 and not c.startswith("(")]),
        "composition_fraction": counts["(compositions)"] / max(len(cats), 1),
        "min_distinct_texts_per_clip": int(min(n_texts)),
        "mean_distinct_texts_per_clip": float(np.mean(n_texts)),
        "length_frames": [int(min(lengths)), int(max(lengths))],
        "per_category_counts": counts,
        "bone_length_spread_mm": {n: round(float(s) * 1000, 4) for n, s in zip(SEGMENT_NAMES, spread)},
        "bone_length_max_deviation_from_g1_mm": round(max_dev * 1000, 4),
    }
    if physics and lim_ok:
        res.update({
            "stand_floor_error_max_cm": round(100 * max(floor_err), 3) if floor_err else None,
            "lowest_sole_point_min_cm": round(100 * min(below), 3),
            "walking_stance_slide_max_cm": round(100 * max(slide_walk), 3) if slide_walk else None,
            "stance_slide_max_cm_all_clips": round(100 * max(slide_all), 3),
            "all_joints_within_limits": bool(all(lim_ok)),
            "max_joint_velocity_over_limit_ratio": round(max(vel_ratio), 4),
        })
    return res
