"""Reference motions for the tracker, resampled from the corpus' 20 fps to the 50 Hz control rate.

All clips are concatenated into flat arrays so the environment looks up N references with one fancy index
(`start[clip] + step`). Joints, root position and keypoints are interpolated linearly, root orientation by slerp;
velocities are finite differences at 50 Hz. Reference keypoints are recomputed by forward kinematics of the
simulation model, so that they match what the simulator's keypoint sites report for the same pose.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from motiongen.core.errors import MotionGenError
from motiongen.core.robot import NUM_JOINTS, mirror_root
from motiongen.core.skeleton import FPS, NUM_KEYPOINTS, mirror_keypoints, mirror_name


def wxyz_to_xyzw(q):
    return np.concatenate([q[..., 1:], q[..., :1]], axis=-1)


def xyzw_to_wxyz(q):
    return np.concatenate([q[..., 3:], q[..., :3]], axis=-1)


def is_jump(category: str) -> bool:
    """A jump clip, or a composition with a jump in it."""
    from motiongen.data.motions import JUMP_CATEGORIES

    return any(p in JUMP_CATEGORIES for p in str(category).split("+"))


@dataclass
class Clip:
    """One reference motion at its source frame rate (joint_pos in actuator order, root_quat wxyz)."""
    joint_pos: np.ndarray
    root_pos: np.ndarray
    root_quat: np.ndarray
    keypoints: np.ndarray | None = None
    fps: float = FPS
    id: str = ""
    category: str = ""
    source: str = ""  # the corpus it came from (the sampler's source floor groups clips by it)


def yaw_of(q):
    """Heading (rad) of wxyz quaternions (..., 4)."""
    w, x, y, z = np.moveaxis(q, -1, 0)
    return np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def mirror_clip(clip: Clip, perm: np.ndarray, sign: np.ndarray) -> Clip:
    """The clip mirrored left-right through the x-z plane (motiongen.core.robot.joint_mirror gives perm, sign):
    a left turn becomes a right turn, a left wave a right wave. Its category's side words are swapped and its id
    gets a `~mirror` suffix."""
    pos, quat = mirror_root(clip.root_pos, clip.root_quat)
    kp = None if clip.keypoints is None else mirror_keypoints(clip.keypoints).astype(np.float32)
    return Clip(joint_pos=np.asarray(clip.joint_pos)[:, perm] * sign, root_pos=pos, root_quat=quat, keypoints=kp,
                fps=clip.fps, id=f"{clip.id}~mirror", category=mirror_name(clip.category),
                source=clip.source)


def window_clip(clip: Clip, start_fraction: float, seconds: float, min_seconds: float = 2.0) -> Clip | None:
    """The part of `clip` from `start_fraction` of its length on, at most `seconds` long (the robot starts
    mid-stride or mid-gesture), or None when less than `min_seconds` would remain. Its id gets `@<start frame>`."""
    T = len(clip.joint_pos)
    a = int(round(start_fraction * (T - 1)))
    b = min(T, a + int(round(seconds * clip.fps)) + 1)
    if (b - a - 1) / clip.fps < min_seconds:
        return None

    def cut(x):
        return None if x is None else np.asarray(x)[a:b]

    return Clip(joint_pos=cut(clip.joint_pos), root_pos=cut(clip.root_pos), root_quat=cut(clip.root_quat),
                keypoints=cut(clip.keypoints), fps=clip.fps, id=f"{clip.id}@{a}", category=clip.category,
                source=clip.source)


def resample_clip(clip: Clip, rate: float):
    """-> dict of arrays at `rate` Hz spanning the clip's duration."""
    T = len(clip.joint_pos)
    if T < 2:
        raise MotionGenError(f"clip {clip.id or '?'}: needs at least 2 frames, got {T}")
    duration = (T - 1) / clip.fps
    n = int(np.floor(duration * rate + 1e-9)) + 1
    t_src = np.arange(T) / clip.fps
    t = np.arange(n) / rate

    def lerp(x):
        x = np.asarray(x, dtype=np.float64).reshape(T, -1)
        return np.stack([np.interp(t, t_src, x[:, j]) for j in range(x.shape[1])], axis=1)

    rq = np.asarray(clip.root_quat, dtype=np.float64)
    rq = rq / np.linalg.norm(rq, axis=1, keepdims=True)
    rot = Rotation.from_quat(wxyz_to_xyzw(rq))
    r50 = Slerp(t_src, rot)(np.clip(t, 0, t_src[-1]))
    out = {
        "joint_pos": lerp(clip.joint_pos),
        "root_pos": lerp(clip.root_pos),
        "root_quat": xyzw_to_wxyz(r50.as_quat()),
    }
    # Finite differences (forward, last frame repeats) at the control rate.
    def diff(x):
        d = np.diff(x, axis=0) * rate
        return np.concatenate([d, d[-1:]], axis=0)

    out["joint_vel"] = diff(out["joint_pos"])
    out["root_lin_vel"] = diff(out["root_pos"])
    # Body-frame angular velocity (what MuJoCo's free joint qvel[3:6] holds): log(R_t^-1 R_{t+1}) * rate.
    rel = (r50[:-1].inv() * r50[1:]).as_rotvec() * rate
    out["root_ang_vel"] = np.concatenate([rel, rel[-1:]], axis=0)
    return out


@dataclass
class MotionLibrary:
    """Concatenated 50 Hz references of many clips."""
    rate: float
    joint_pos: np.ndarray
    joint_vel: np.ndarray
    root_pos: np.ndarray
    root_quat: np.ndarray
    root_lin_vel: np.ndarray
    root_ang_vel: np.ndarray
    keypoints: np.ndarray  # (M, 15, 3) FK of the simulation model
    keypoint_vel: np.ndarray  # (M, 15, 3) their velocities (forward differences within each clip, m/s)
    torso_up_z: np.ndarray  # (M,) z component of the torso's up axis (cos of its tilt)
    root_yaw: np.ndarray  # (M,) heading of root_quat (float32: the value yaw_of gives on the stored quaternions)
    foot_bottom_z: np.ndarray  # (M,) height of the lowest point of either foot's collision box
    start: np.ndarray
    length: np.ndarray
    ids: list = field(default_factory=list)
    categories: list = field(default_factory=list)
    sources: list = field(default_factory=list)  # per clip, the corpus it came from
    source_keypoints: list = field(default_factory=list)  # per clip, the given keypoints at the source rate
    source_fps: list = field(default_factory=list)

    @property
    def num_clips(self) -> int:
        return len(self.start)

    def index(self, clip: np.ndarray, step: np.ndarray) -> np.ndarray:
        return self.start[clip] + np.clip(step, 0, self.length[clip] - 1)

    @classmethod
    def from_clips(cls, clips: list[Clip], rate: float, kin) -> "MotionLibrary":
        if not clips:
            raise MotionGenError("motion library: no clips")
        parts = [resample_clip(c, rate) for c in clips]
        lengths = np.array([len(p["joint_pos"]) for p in parts])
        starts = np.concatenate([[0], np.cumsum(lengths)[:-1]])
        # float32 storage: a full corpus is ~1.2M frames at 50 Hz.
        cat = {}
        for k in list(parts[0]):
            cat[k] = np.concatenate([p.pop(k) for p in parts]).astype(np.float32)
        del parts
        # FK in chunks (body_poses holds (n, nbody, 3, 3)); keypoints = site offsets on the body poses.
        M, chunk = len(cat["joint_pos"]), 8192
        kp = np.zeros((M, NUM_KEYPOINTS, 3), dtype=np.float32)
        up_z = np.zeros(M, dtype=np.float32)
        foot_z = np.zeros(M, dtype=np.float32)
        m = kin.model
        torso = m.body("torso_link").id
        bodies, offs = m.site_bodyid[kin.site_ids], m.site_pos[kin.site_ids]
        foot_bodies, foot_corners = foot_contact_points(m)
        for a in range(0, M, chunk):
            sl = slice(a, min(a + chunk, M))
            pos, rot = kin.body_poses(cat["joint_pos"][sl], cat["root_pos"][sl], cat["root_quat"][sl])
            kp[sl] = pos[:, bodies] + np.einsum("nkij,kj->nki", rot[:, bodies], offs)
            up_z[sl] = rot[:, torso, 2, 2]
            corners = pos[:, foot_bodies, None] + np.einsum("nfij,fkj->nfki", rot[:, foot_bodies], foot_corners)
            foot_z[sl] = corners[..., 2].min(axis=(1, 2))
        # forward differences at the control rate, as joint_vel; a clip's last frame repeats the one before it
        kv = np.zeros_like(kp)
        kv[:-1] = (kp[1:] - kp[:-1]) * rate
        last = starts + lengths - 1
        kv[last] = kv[np.maximum(last - 1, starts)]
        return cls(rate=rate, keypoints=kp, keypoint_vel=kv, torso_up_z=up_z, foot_bottom_z=foot_z, start=starts, length=lengths,
                   root_yaw=yaw_of(cat["root_quat"]),
                   ids=[c.id for c in clips], categories=[c.category for c in clips],
                   sources=[c.source for c in clips], source_keypoints=[c.keypoints for c in clips], source_fps=[c.fps for c in clips], **cat)


def foot_contact_points(model) -> tuple[np.ndarray, np.ndarray]:
    """(2,) foot body ids and (2, 8, 3) corners of each foot's collision box in its body frame (the feet-only
    simulation model), or the sole points of the kinematic model when it has no foot boxes."""
    import mujoco

    from motiongen.core.robot import FOOT_BODIES, SOLE_POINTS

    bodies, corners = [], []
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=np.float64)
    for side, body in zip(("left", "right"), FOOT_BODIES):
        b = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, body)
        g = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"{side}_foot")
        bodies.append(b)
        if g >= 0 and model.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX and model.geom_bodyid[g] == b:
            R = np.zeros(9)
            mujoco.mju_quat2Mat(R, model.geom_quat[g])
            corners.append(model.geom_pos[g] + (signs * model.geom_size[g]) @ R.reshape(3, 3).T)
        else:
            corners.append(np.concatenate([SOLE_POINTS, SOLE_POINTS]))
    return np.array(bodies), np.array(corners)


def clips_from_split(split, max_clips: int | None = None, seed: int = 0, categories=None,
                     source: str = "") -> list[Clip]:
    """Corpus split (datasets, numpy format) -> Clips with joint data (imported clips without joints are skipped),
    each marked as coming from `source`."""
    idx = np.arange(len(split))
    if categories is not None:
        # the categories first, then at most max_clips of them ("100 val walks", not the walks among 100 clips)
        wanted = set(categories)
        idx = np.array([i for i, c in enumerate(split["category"]) if c in wanted], dtype=np.int64)
        if not len(idx):
            raise MotionGenError(f"corpus split has no clips of the categories {sorted(wanted)}")
    n = len(idx)
    if max_clips is not None and max_clips < n:
        idx = idx[np.sort(np.random.default_rng(seed).choice(n, size=max_clips, replace=False))]
    out = []
    cols = split.select(idx.tolist()) if len(idx) < len(split) else split
    for row in cols:
        jp = np.asarray(row["joint_pos"])
        if jp.ndim != 2 or jp.shape[1] != NUM_JOINTS:
            continue
        out.append(Clip(joint_pos=jp, root_pos=np.asarray(row["root_pos"]), root_quat=np.asarray(row["root_quat"]),
                        keypoints=np.asarray(row["keypoints"], dtype=np.float32), fps=float(row["fps"]),
                        id=str(row["id"]), category=str(row["category"]), source=source))
    if not out:
        raise MotionGenError("corpus split has no clips with joint positions (retarget imported clips first)")
    return out
