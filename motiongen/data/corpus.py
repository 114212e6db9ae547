"""The embedded text-motion corpus, generated on the G1 itself.

A clip is one category (or a composition of two or three) scripted by `motiongen.data.motions`, its legs solved
by inverse kinematics, turned into keypoints by the G1's forward kinematics, checked (joint limits, joint
velocity limits, IK residual, length 40-200 frames) and described by several texts (`motiongen.data.texts`).
The same seed gives byte-identical clips: every clip draws from its own generator seeded by (seed, index).
"""
from __future__ import annotations

import multiprocessing as mp
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from motiongen.core.errors import MotionGenError
from motiongen.data import motions as M
from motiongen.data.schema import SPLITS, save_corpus_atomic
from motiongen.data.texts import describe, describe_sequence
from motiongen.core.robot import LegIK, g1_kinematics
from motiongen.core.skeleton import FPS

MIN_FRAMES, MAX_FRAMES = 40, 200
DEFAULT_CLIPS = 6400
# Extra clips for the test split only (indices after the 80/10/10 clips, so train/val/test of those stay the
# same): FID of 512-d evaluator embeddings is biased by ~450/N, which at 640 test clips hid the real-vs-train
# floor (0.72) in the same range as a model's FID.
DEFAULT_EXTRA_TEST = 1920
COMPOSITION_RATE = 0.28
MAX_POS_RESIDUAL = 1e-3  # m: a planted foot must be where the script put it
MAX_ROT_RESIDUAL = 3e-2  # rad: a planted foot may tilt up to ~5 mm at its toe where the ankle runs out of range
MAX_PENETRATION = 5e-3  # m: no sole point may sink further than this below the floor
# A foot in the air only follows its scripted path approximately: its residual counts 1/30 (3 cm allowed).
SWING_TOLERANCE_SCALE = 1 / 30


@dataclass
class Clip:
    id: str
    category: str
    texts: list[str]
    keypoints: np.ndarray  # (T,15,3) float32
    joint_pos: np.ndarray  # (T,29)
    root_pos: np.ndarray  # (T,3)
    root_quat: np.ndarray  # (T,4) wxyz
    contact: np.ndarray  # (T,2) scripted foot contacts (kept for validation, not saved)
    parts: list[str]
    starts: list[int]  # first frame of each part


def _rot(rpy: np.ndarray) -> Rotation:
    # intrinsic yaw-pitch-roll: R = Rz(yaw) Ry(pitch) Rx(roll)
    return Rotation.from_euler("ZYX", rpy[..., ::-1])


def _wxyz(r: Rotation) -> np.ndarray:
    q = r.as_quat()  # xyzw
    q = q[..., [3, 0, 1, 2]]
    return q * np.where(q[..., :1] < 0, -1.0, 1.0)  # keep w >= 0 for a continuous, canonical sign


class Solver:
    """Turns a scripted segment into joint angles (legs by IK), root pose and keypoints."""

    def __init__(self):
        self.kin = g1_kinematics()
        self.legs = [LegIK(self.kin, "left"), LegIK(self.kin, "right")]
        self.upper_idx = np.array([self.kin.joint_index(n) for n in M.UPPER])

    def solve(self, seg: M.Segment):
        T = seg.length
        Rp = _rot(seg.pelvis_rpy)
        Rp_inv = Rp.inv()
        q = np.zeros((T, 29))
        pos_res = np.zeros((T, 2))
        rot_res = np.zeros((T, 2))
        for i, leg in enumerate(self.legs):
            # foot target in the pelvis frame
            p = Rp_inv.apply(seg.feet_pos[:, i] - seg.pelvis_pos)
            R = (Rp_inv * _rot(seg.feet_rpy[:, i])).as_matrix()
            wr = np.where(seg.contact[:, i], 1.0, 0.05)  # a foot in the air may tilt
            qi, pr, rr = leg.solve(p, R, rot_weight=wr)
            rr = rr * (wr == 1.0)  # orientation only matters for planted feet
            pr = pr * np.where(seg.contact[:, i], 1.0, SWING_TOLERANCE_SCALE)
            bad = (pr > 1e-5) | (rr > 1e-4)
            # frames that did not converge from the nominal guess: warm-start from a converged neighbour
            for _ in range(4):
                if not bad.any():
                    break
                good = np.flatnonzero(~bad)
                if good.size == 0:
                    break
                nearest = good[np.clip(np.searchsorted(good, np.flatnonzero(bad)), 0, good.size - 1)]
                qb, prb, rrb = leg.solve(p[bad], R[bad], q_init=qi[nearest], iters=80, rot_weight=wr[bad])
                qi[bad], pr[bad], rr[bad] = qb, prb * np.where(seg.contact[bad, i], 1.0, SWING_TOLERANCE_SCALE), rrb * (wr[bad] == 1.0)
                bad = (pr > 1e-5) | (rr > 1e-4)
            q[:, leg.act] = qi
            pos_res[:, i], rot_res[:, i] = pr, rr
        # scripted upper-body offsets can stack past a limit (e.g. a forward lean on a leaning rest pose)
        q[:, self.upper_idx] = np.clip(seg.upper, self.kin.lower[self.upper_idx] + 1e-4, self.kin.upper[self.upper_idx] - 1e-4)
        root_quat = _wxyz(Rp)
        return q, seg.pelvis_pos.copy(), root_quat, pos_res, rot_res

    def check(self, q, pos_res, rot_res, root_pos=None, root_quat=None) -> str | None:
        """Why a solved clip is unusable, or None."""
        if root_pos is not None:
            low = self.kin.sole_points(q, root_pos, root_quat)[..., 2].min()
            if low < -MAX_PENETRATION:
                return f"foot {low * 100:.1f} cm below the floor"
        if pos_res.max() > MAX_POS_RESIDUAL or rot_res.max() > MAX_ROT_RESIDUAL:
            return f"leg IK residual {pos_res.max() * 1000:.1f} mm / {rot_res.max():.3f} rad"
        if not self.kin.within_limits(q).all():
            return "joint limits"
        vel = np.abs(np.diff(q, axis=0)) * FPS
        if (vel > self.kin.velocity_limit).any():
            return "joint velocity limit"
        return None


def concat_segments(segs: list[M.Segment]) -> M.Segment:
    cat = lambda name: np.concatenate([getattr(s, name) for s in segs], axis=0)  # noqa: E731
    return M.Segment(cat("pelvis_pos"), cat("pelvis_rpy"), cat("feet_pos"), cat("feet_rpy"), cat("upper"),
                     cat("contact"), segs[-1].end)


def crop(seg: M.Segment, start: int) -> M.Segment:
    return M.Segment(seg.pelvis_pos[start:], seg.pelvis_rpy[start:], seg.feet_pos[start:], seg.feet_rpy[start:],
                     seg.upper[start:], seg.contact[start:], seg.end)


def _choose_categories(rng: np.random.Generator, names: list[str]) -> list[str]:
    if rng.random() < COMPOSITION_RATE:
        k = 2 if rng.random() < 0.75 else 3
        picked = []
        while len(picked) < k:
            c = names[int(rng.integers(len(names)))]
            if c != "stand" and (not picked or c != picked[-1]):
                picked.append(c)
        return picked
    return [names[int(rng.integers(len(names)))]]


# The stream that gives a clip one of the categories added after the first corpus (motions.NEW_CATEGORIES): its own
# generator per clip, seeded (seed, index, NEW_CATEGORY_STREAM), so the clip's main stream -- and with it every clip
# it does not pick -- is drawn exactly as before they existed.
NEW_CATEGORY_STREAM = 27


def _draw_categories(seed: int, index: int, rng: np.random.Generator) -> list[str]:
    """A clip's categories: drawn from the first corpus's categories by its own stream `rng`, as always; then,
    with probability NEW_CATEGORY_RATE on the separate stream, replaced by one of the new categories (alone, or in
    a two-part composition with an old one at the usual composition rate)."""
    cats = _choose_categories(rng, list(M.BASE_CATEGORIES))
    if not M.NEW_CATEGORIES:
        return cats
    extra = np.random.default_rng([seed, index, NEW_CATEGORY_STREAM])
    if extra.random() >= M.NEW_CATEGORY_RATE:
        return cats
    new = M.NEW_CATEGORIES[int(extra.integers(len(M.NEW_CATEGORIES)))]
    if extra.random() >= COMPOSITION_RATE:
        return [new]
    others = [c for c in M.BASE_CATEGORIES if c != "stand"]
    other = others[int(extra.integers(len(others)))]
    return [new, other] if extra.random() < 0.5 else [other, new]


def _script_candidate(rng: np.random.Generator, cats: list[str]):
    """One random draw of a clip's script (or a reason it is unusable)."""
    rest = M.Rest.sample(rng)
    state = M.State(0.0, 0.0, 0.0)
    segs, parts = [], []
    short = len(cats) > 1
    for c in cats:
        sc, params = M.CATEGORIES[c](rng, rest, state, short)
        seg = sc.build()
        segs.append(seg)
        parts.append((c, params))
        state = seg.end
    seg = concat_segments(segs)
    starts = list(np.cumsum([0] + [s.length for s in segs[:-1]]))
    # some single clips begin mid-motion, so start poses are not always the rest pose
    if len(cats) == 1 and rng.random() < 0.25 and seg.length > MIN_FRAMES + 10:
        seg = crop(seg, int(rng.integers(0, min(20, seg.length - MIN_FRAMES))))
    if not (MIN_FRAMES <= seg.length <= MAX_FRAMES):
        return None, parts, f"length {seg.length}"
    parts = [(c, p, int(s)) for (c, p), s in zip(parts, starts)]
    # place the clip anywhere on the floor, facing any way
    seg = _place(seg, rng.uniform(-np.pi, np.pi), rng.uniform(-2.0, 2.0, size=2))
    return seg, parts, None


class _ClipDraw:
    """The per-clip random stream: deterministic in (seed, index) whatever else is generated alongside."""

    def __init__(self, seed: int, index: int, categories: list[str] | None = None):
        self.seed, self.index = seed, index
        self.rng = np.random.default_rng([seed, index])
        self.cats = _draw_categories(seed, index, self.rng)
        if categories is not None:  # a forced script (tests, previews)
            unknown = [c for c in categories if c not in M.CATEGORIES]
            if unknown:
                raise MotionGenError(f"unknown motion categories: {', '.join(unknown)}")
            self.cats = list(categories)
        self.tries = 0
        self.last_reason = None

    def next_script(self, max_tries: int):
        while self.tries < max_tries:
            self.tries += 1
            seg, parts, reason = _script_candidate(self.rng, self.cats)
            if seg is not None:
                return seg, parts
            self.last_reason = reason
            if reason.startswith("length") and len(self.cats) > 1:
                new = [c for c in self.cats if c in M.NEW_CATEGORIES]
                self.cats = (self.cats[:-1] if len(self.cats) == 3 else new[:1]
                             or _choose_categories(self.rng, list(M.BASE_CATEGORIES)))
        raise RuntimeError(f"clip {self.index} ({'+'.join(self.cats)}) failed {max_tries} tries: {self.last_reason}")


def make_clips(seed: int, indices, solver: Solver, max_tries: int = 60, categories: list[str] | None = None) -> list[Clip]:
    """Generate clips for `indices`, solving all their legs' IK in one batch per round (much faster than one
    clip at a time); clips that fail a check draw new parameters from their own stream and go again."""
    draws = {i: _ClipDraw(seed, i, categories) for i in indices}
    done: dict[int, Clip] = {}
    pending = list(indices)
    while pending:
        scripts = {i: draws[i].next_script(max_tries) for i in pending}
        merged = concat_segments([scripts[i][0] for i in pending])
        q, root_pos, root_quat, pos_res, rot_res = solver.solve(merged)
        kp = solver.kin.keypoints(q, root_pos, root_quat)
        retry, start = [], 0
        for i in pending:
            seg, parts = scripts[i]
            sl = slice(start, start + seg.length)
            start += seg.length
            reason = solver.check(q[sl], pos_res[sl], rot_res[sl], root_pos[sl], root_quat[sl])
            if reason is not None:
                draws[i].last_reason = reason
                retry.append(i)
                continue
            d = draws[i]
            starts = [s for _, _, s in parts]
            parts = [(c, p) for c, p, _ in parts]
            texts = describe(d.cats[0], parts[0][1], d.rng) if len(d.cats) == 1 else describe_sequence(parts, d.rng)
            done[i] = Clip(f"g1_{seed}_{i:06d}", "+".join(d.cats), texts, kp[sl].astype(np.float32),
                           q[sl].astype(np.float32), root_pos[sl].astype(np.float32),
                           root_quat[sl].astype(np.float32), seg.contact, list(d.cats), starts)
        pending = retry
    return [done[i] for i in indices]


def make_clip(seed: int, index: int, solver: Solver | None = None, categories: list[str] | None = None) -> Clip:
    return make_clips(seed, [index], solver or Solver(), categories=categories)[0]


def _place(seg: M.Segment, yaw: float, off: np.ndarray) -> M.Segment:
    c, s = np.cos(yaw), np.sin(yaw)
    Rz = np.array([[c, -s], [s, c]])

    def move(p):
        p = p.copy()
        p[..., :2] = p[..., :2] @ Rz.T + off
        return p

    rpy = seg.pelvis_rpy.copy()
    rpy[:, 2] += yaw
    frpy = seg.feet_rpy.copy()
    frpy[..., 2] += yaw
    return M.Segment(move(seg.pelvis_pos), rpy, move(seg.feet_pos), frpy, seg.upper, seg.contact, seg.end)


_SOLVER: Solver | None = None


def _make_range(args):
    global _SOLVER
    seed, start, stop = args
    _SOLVER = _SOLVER or Solver()  # one per worker process
    return make_clips(seed, list(range(start, stop)), _SOLVER)


def generate_clips(n_clips: int, seed: int = 0, workers: int | None = None, progress: bool = True,
                   start: int = 0) -> list[Clip]:
    """Clips with indices start .. start + n_clips - 1 (each one deterministic in (seed, index))."""
    from tqdm.auto import tqdm

    workers = workers or min(os.cpu_count() or 1, 4)
    chunk = 50
    stop = start + n_clips
    jobs = [(seed, s, min(s + chunk, stop)) for s in range(start, stop, chunk)]
    clips: list[Clip] = []
    bar = tqdm(total=n_clips, desc="generating clips", unit="clip", disable=not progress)
    if workers <= 1:
        for job in jobs:
            res = _make_range(job)
            clips += res
            bar.update(len(res))
    else:
        with mp.get_context("spawn").Pool(workers) as pool:
            for res in pool.imap(_make_range, jobs):  # imap keeps order -> deterministic output
                clips += res
                bar.update(len(res))
    bar.close()
    return clips


def split_clips(clips: list[Clip], seed: int) -> dict[str, list[Clip]]:
    """80/10/10 by clip, seed-deterministic."""
    order = np.random.default_rng([seed, 7]).permutation(len(clips))
    n_val = n_test = max(1, len(clips) // 10)
    idx = {"test": order[:n_test], "val": order[n_test:n_test + n_val], "train": order[n_test + n_val:]}
    return {k: [clips[i] for i in sorted(v)] for k, v in idx.items()}


def to_columns(clips: list[Clip]) -> dict:
    return {
        "id": [c.id for c in clips],
        "texts": [c.texts for c in clips],
        "category": [c.category for c in clips],
        "fps": [FPS] * len(clips),
        "length": [int(c.keypoints.shape[0]) for c in clips],
        "keypoints": [c.keypoints for c in clips],
        "joint_pos": [c.joint_pos for c in clips],
        "root_pos": [c.root_pos for c in clips],
        "root_quat": [c.root_quat for c in clips],
    }


def build_corpus(out: str | os.PathLike, n_clips: int = DEFAULT_CLIPS, seed: int = 0, workers: int | None = None,
                 progress: bool = True, extra_test: int = 0) -> Path:
    """Generate, split (80/10/10) and save the corpus as a `datasets.DatasetDict` at `out` (atomically).
    `extra_test` more clips (indices n_clips ..) are appended to the test split, after its 80/10/10 clips."""
    if n_clips < 3:
        raise MotionGenError(f"--clips must be at least 3 (one per split), got {n_clips}")
    if extra_test < 0:
        raise MotionGenError(f"--extra-test must be >= 0, got {extra_test}")
    clips = generate_clips(n_clips, seed, workers, progress)
    splits = split_clips(clips, seed)
    if extra_test:
        splits["test"] = splits["test"] + generate_clips(extra_test, seed, workers, progress, start=n_clips)
    return save_corpus_atomic({k: to_columns(v) for k, v in splits.items()}, out)


def category_counts(categories) -> dict[str, int]:
    """Counts per base category (a composition counts for each of its parts) plus the composition total."""
    counts: dict[str, int] = {c: 0 for c in M.CATEGORIES}
    comps = 0
    for c in categories:
        parts = str(c).split("+")
        comps += len(parts) > 1
        for p in parts:
            counts[p] = counts.get(p, 0) + 1
    counts["(compositions)"] = comps
    return counts


__all__ = ["DEFAULT_CLIPS", "DEFAULT_EXTRA_TEST", "build_corpus", "generate_clips", "make_clip", "make_clips", "Solver", "split_clips", "category_counts", "SPLITS"]
