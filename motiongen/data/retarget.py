"""Human keypoints -> the G1: its bone lengths, planted feet kept planted, then G1 joints by mink IK.

`retarget_to_g1(keypoints)` takes a human clip from `motiongen.data.mocap.normalise` (metres, z up, 20 fps, floor
at 0) and returns a `RetargetedClip` whose keypoints are the G1's forward kinematics of the solved joints, with its
quality measured and the reason if it is out of tolerance (`TOLERANCE`).

1. **G1 proportions** (`g1_targets`). The pelvis frame (hips' axis and the trunk's up) and the torso frame
   (shoulders' axis and the trunk's up) come from the source; the G1's own pelvis->hip, pelvis->waist and
   waist->shoulder offsets (measured on the model at its stand pose) are placed in them; every limb keeps the
   source bone's direction at the G1's bone length. Two constant corrections put the G1's rest onto the human's:
   the thigh is abducted by the G1's stand angle (its knees sit 5.5 cm outside its hips), and the foot's pitch is
   shifted so that the source's flat foot (its median pitch on contact frames) becomes the G1's flat foot. The hip
   centre's height above the ankles and the horizontal path are scaled by the leg-length ratio, so strides match
   the G1's legs.
2. **Contacts** (`detect_contacts`): an ankle or toe is planted where it is within 3 cm of its resting height and
   moves under 0.3 m/s. Each planted run is locked at its mean position, on the floor (toe at 0, ankle at the G1's
   flat-foot height), with the toe at the G1's foot length ahead of a planted ankle; the lock blends out over 4
   frames. A foot in the air is lifted where its heel or toe would go below the floor.
3. **IK**: `tracker.retarget.Retargeter` (mink; joint-position and joint-velocity limits), with orientation
   tasks on the feet (heading and pitch from the foot's targets, no roll). A frame whose solution still has a sole
   point below the floor is lifted by that depth.
4. **Quality** (`RetargetQuality`): IK residual, foot skating on contact frames (horizontal slip per frame of the
   planted point on the robot), floor penetration of the sole points, joint-limit and velocity-limit violations.
"""
from __future__ import annotations

import multiprocessing as mp
from dataclasses import asdict, dataclass
from functools import lru_cache

import mujoco
import numpy as np

from motiongen.core.errors import MotionGenError
from motiongen.core.robot import ANKLE_HEIGHT, KEYPOINT_BODIES, SOLE_POINTS, g1_kinematics, stand_keypoints
from motiongen.core.skeleton import FPS, KP, NUM_KEYPOINTS
from motiongen.data.mocap import rotation_between, unit

TOLERANCE = {"ik_residual_m": 0.02, "foot_skate_m": 0.01, "penetration_m": 0.01}
CONTACT_HEIGHT = 0.03  # m above a point's resting height
CONTACT_SPEED = 0.3  # m/s
BLEND_FRAMES = 4
# Wrist pitch/yaw held near zero: the G1's hand keypoint is off those axes, so a bent wrist changes the
# elbow-hand length (the skeleton check's band is +-5 mm); human hand data says nothing about the G1's wrist.
WRIST_POSTURE_COST = 1.0
# Contact points in order: left ankle, left toe, right ankle, right toe.
CONTACT_POINTS = (KP["left_ankle"], KP["left_toe"], KP["right_ankle"], KP["right_toe"])
SIDES = ("left", "right")


@dataclass(frozen=True)
class G1Geometry:
    """The G1's rest geometry, from its stand keyframe (metres, in the pelvis frame at the stand pose)."""

    pelvis_to_hip: np.ndarray  # (2, 3) left, right
    pelvis_to_waist: np.ndarray  # (3,)
    waist_to_shoulder: np.ndarray  # (2, 3)
    thigh: float
    shank: float
    foot: float
    upper_arm: float
    forearm: float
    thigh_rest_dir: np.ndarray  # (2, 3) unit hip -> knee
    foot_pitch: float  # rad, ankle -> toe below the horizontal
    ankle_flat_height: float  # ankle keypoint above the floor, foot flat
    heel_in_foot: tuple[float, float]  # heel sole point relative to the ankle keypoint, along (foot dir, foot normal)


@lru_cache(maxsize=1)
def g1_geometry() -> G1Geometry:
    kp = stand_keypoints().astype(np.float64)
    kin = g1_kinematics()
    pos, _ = kin.body_poses(kin.stand_joint_pos[None], kin.stand_root_pos[None], kin.stand_root_quat[None])
    lift = kp[KP["pelvis"], 2] - pos[0, kin.root_body, 2]  # stand_keypoints() puts the soles on the floor
    waist = pos[0, mujoco.mj_name2id(kin.model, mujoco.mjtObj.mjOBJ_BODY, "torso_link")] + [0.0, 0.0, lift]
    P = kp[KP["pelvis"]]
    hips = np.stack([kp[KP[f"{s}_hip"]] - P for s in SIDES])
    sh = np.stack([kp[KP[f"{s}_shoulder"]] - waist for s in SIDES])
    seg = lambda a, b: float(np.mean([np.linalg.norm(kp[KP[f"{s}_{b}"]] - kp[KP[f"{s}_{a}"]]) for s in SIDES]))  # noqa: E731
    thigh_dir = np.stack([(kp[KP[f"{s}_knee"]] - kp[KP[f"{s}_hip"]]) for s in SIDES])
    thigh_dir /= np.linalg.norm(thigh_dir, axis=1, keepdims=True)
    foot_vec = kp[KP["left_toe"]] - kp[KP["left_ankle"]]
    pitch = float(np.arctan2(-foot_vec[2], np.linalg.norm(foot_vec[:2])))
    ankle_h = float(kp[KP["left_ankle"], 2])
    # heel: the rear sole points (x = -0.05 in the ankle-roll frame) at the floor, relative to the ankle keypoint
    # the rear sole points sit SOLE_POINTS[0, 0] along the foot from the ankle-roll origin, the toe keypoint its
    # KEYPOINT_BODIES offset: the heel at the floor, relative to the ankle keypoint
    toe_ahead = KEYPOINT_BODIES["left_toe"][1][0]
    heel = np.array([kp[KP["left_toe"], 0] - toe_ahead + SOLE_POINTS[0, 0] - kp[KP["left_ankle"], 0], -ankle_h])
    u = np.array([np.cos(pitch), -np.sin(pitch)])
    n = np.array([np.sin(pitch), np.cos(pitch)])
    return G1Geometry(hips, waist - P, sh, seg("hip", "knee"), seg("knee", "ankle"), seg("ankle", "toe"),
                      seg("shoulder", "elbow"), seg("elbow", "hand"), thigh_dir, pitch, ankle_h,
                      (float(heel @ u), float(heel @ n)))


def _frame(lateral: np.ndarray, up: np.ndarray) -> np.ndarray:
    """(T, 3, 3) rotations with columns (forward, left, up) from a left-pointing and an up-pointing vector."""
    y = unit(lateral)
    z = unit(up - np.sum(up * y, axis=-1, keepdims=True) * y)
    x = np.cross(y, z)
    return np.stack([x, y, z], axis=-1)


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, stop) of the runs of True."""
    d = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)))


def detect_contacts(kp: np.ndarray, fps: float = FPS) -> np.ndarray:
    """(T, 15, 3) human keypoints, floor at 0 -> (T, 4) planted flags of CONTACT_POINTS."""
    pts = kp[:, list(CONTACT_POINTS)]
    rest = np.percentile(pts[..., 2], 5, axis=0)
    vel = np.gradient(pts[..., :2], axis=0) * fps if len(kp) > 1 else np.zeros_like(pts[..., :2])
    c = (pts[..., 2] < rest + CONTACT_HEIGHT) & (np.linalg.norm(vel, axis=-1) < CONTACT_SPEED)
    for j in range(c.shape[1]):  # fill one-frame gaps, drop one-frame contacts
        col = c[:, j]
        gaps = (~col[1:-1]) & col[:-2] & col[2:]
        col[1:-1] |= gaps
        for a, b in _runs(col):
            if b - a < 2:
                col[a:b] = False
    return c


def g1_targets(kp: np.ndarray, contacts: np.ndarray | None = None, fps: float = FPS):
    """Human keypoints (T, 15, 3) -> G1-proportioned keypoint targets (T, 15, 3), the contacts (T, 4) used and the
    feet's horizontal headings (T, 2, 2)."""
    g = g1_geometry()
    kp = np.asarray(kp, dtype=np.float64)
    T = len(kp)
    contacts = detect_contacts(kp, fps) if contacts is None else contacts
    L = {s: kp[:, KP[f"{s}_hip"]] for s in SIDES}
    hip_c = (L["left"] + L["right"]) / 2
    sh_c = (kp[:, KP["left_shoulder"]] + kp[:, KP["right_shoulder"]]) / 2
    R_p = _frame(L["left"] - L["right"], sh_c - hip_c)
    R_t = _frame(kp[:, KP["left_shoulder"]] - kp[:, KP["right_shoulder"]], sh_c - hip_c)
    src_leg = np.median(np.concatenate([
        np.linalg.norm(kp[:, KP[f"{s}_knee"]] - kp[:, KP[f"{s}_hip"]], axis=-1)
        + np.linalg.norm(kp[:, KP[f"{s}_ankle"]] - kp[:, KP[f"{s}_knee"]], axis=-1) for s in SIDES]))
    scale = (g.thigh + g.shank) / src_leg
    ankle_rest = np.percentile(kp[:, [KP["left_ankle"], KP["right_ankle"]], 2], 5)
    out = np.zeros_like(kp)
    hip_c_g1 = np.empty((T, 3))
    hip_c_g1[:, :2] = scale * hip_c[:, :2]
    hip_c_g1[:, 2] = g.ankle_flat_height + scale * (hip_c[:, 2] - ankle_rest)
    mean_hip = g.pelvis_to_hip.mean(axis=0)
    pelvis = hip_c_g1 - np.einsum("tij,j->ti", R_p, mean_hip)
    out[:, KP["pelvis"]] = pelvis
    waist = pelvis + np.einsum("tij,j->ti", R_p, g.pelvis_to_waist)
    down = np.array([0.0, 0.0, -1.0])
    headings = np.zeros((T, 2, 2))
    for i, s in enumerate(SIDES):
        hip = pelvis + np.einsum("tij,j->ti", R_p, g.pelvis_to_hip[i])
        # thigh: the source direction, abducted in the pelvis frame by the G1's rest angle
        d_src = unit(kp[:, KP[f"{s}_knee"]] - L[s])
        Q = rotation_between(down, g.thigh_rest_dir[i])
        d = np.einsum("tij,jk,tlk,tl->ti", R_p, Q, R_p, d_src)
        knee = hip + g.thigh * d
        ankle = knee + g.shank * unit(kp[:, KP[f"{s}_ankle"]] - kp[:, KP[f"{s}_knee"]])
        out[:, KP[f"{s}_hip"]], out[:, KP[f"{s}_knee"]], out[:, KP[f"{s}_ankle"]] = hip, knee, ankle
        f = kp[:, KP[f"{s}_toe"]] - kp[:, KP[f"{s}_ankle"]]
        horiz = np.linalg.norm(f[:, :2], axis=-1)
        pitch = np.arctan2(-f[:, 2], horiz)
        planted = contacts[:, 2 * i] | contacts[:, 2 * i + 1]
        flat = np.median(pitch[planted]) if planted.any() else np.percentile(pitch, 50)
        pitch = pitch - flat + g.foot_pitch
        heading = _foot_heading(f, R_p[:, :2, 0])
        # a captured foot pointing more than 60 degrees away from the pelvis' forward (some mocap toes flip
        # backwards in fast motion) is not a foot pose the G1 can take: use the pelvis heading and a flat pitch
        fwd = unit(R_p[:, :2, 0])
        off = np.sum(heading * fwd, axis=-1) < np.cos(np.radians(60))
        heading[off] = fwd[off]
        pitch[off] = g.foot_pitch
        headings[:, i] = heading
        foot_dir = np.concatenate([np.cos(pitch)[:, None] * heading, -np.sin(pitch)[:, None]], axis=-1)
        out[:, KP[f"{s}_toe"]] = ankle + g.foot * foot_dir
    for i, s in enumerate(SIDES):
        sh = waist + np.einsum("tij,j->ti", R_t, g.waist_to_shoulder[i])
        el = sh + g.upper_arm * unit(kp[:, KP[f"{s}_elbow"]] - kp[:, KP[f"{s}_shoulder"]])
        out[:, KP[f"{s}_shoulder"]], out[:, KP[f"{s}_elbow"]] = sh, el
        out[:, KP[f"{s}_hand"]] = el + g.forearm * unit(kp[:, KP[f"{s}_hand"]] - kp[:, KP[f"{s}_elbow"]])
    _plant_feet(out, contacts, headings, g)
    return out, contacts, headings


def _foot_heading(f: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    """(T, 2) unit horizontal heading of foot vectors f (T, 3). A steep foot (toe-off) has almost no horizontal
    part, so its heading is noise: there the angle is interpolated between the frames where the foot is within 60
    degrees of level, or the pelvis' forward `fallback` where it never is."""
    horiz = np.linalg.norm(f[:, :2], axis=-1)
    good = horiz > 0.5 * np.linalg.norm(f, axis=-1)
    if not good.any():
        return unit(fallback)
    ang = np.unwrap(np.arctan2(f[good, 1], f[good, 0]))
    t = np.arange(len(f))
    a = np.interp(t, t[good], ang)
    return np.stack([np.cos(a), np.sin(a)], axis=-1)


def _plant_feet(out: np.ndarray, contacts: np.ndarray, headings: np.ndarray, g: G1Geometry) -> None:
    """Lock each planted foot on the floor as one rigid foot (blending in and out), then lift feet out of the floor.

    Within a run of frames where a foot's ankle or toe is planted, the planted point is held at one place: the ankle
    at the mean of its planted frames (the toe then one flat G1 foot ahead of it, on the run's heading), or, in a
    run with a planted toe only, the toe at its mean. The other point follows the foot's own direction at the G1's
    foot length, so the foot stays rigid and its toe stays ahead of its heel."""
    T = len(out)
    flat_reach = g.foot * np.cos(g.foot_pitch)
    for i in range(2):
        a_idx, t_idx = CONTACT_POINTS[2 * i], CONTACT_POINTS[2 * i + 1]
        ca, ct = contacts[:, 2 * i], contacts[:, 2 * i + 1]
        foot_dir = unit(out[:, t_idx] - out[:, a_idx])
        new_a, new_t = out[:, a_idx].copy(), out[:, t_idx].copy()
        run_of = np.full(T, -1)
        runs = _runs(ca | ct)
        for r, (a, b) in enumerate(runs):
            run_of[a:b] = r
            h = unit(headings[a:b, i].mean(axis=0))
            h3 = np.array([h[0], h[1], 0.0])
            if ca[a:b].any():
                ank = np.append(out[a:b, a_idx, :2][ca[a:b]].mean(axis=0), g.ankle_flat_height)
                toe = ank + flat_reach * h3
                toe[2] = 0.0
            else:
                toe = np.append(out[a:b, t_idx, :2].mean(axis=0), 0.0)
                ank = toe - flat_reach * h3
                ank[2] = g.ankle_flat_height
            for t in range(a, b):
                if ca[t] and ct[t]:
                    new_a[t], new_t[t] = ank, toe
                elif ca[t]:
                    new_a[t], new_t[t] = ank, ank + g.foot * foot_dir[t]
                elif ct[t]:
                    new_t[t], new_a[t] = toe, toe - g.foot * foot_dir[t]
        # blend the lock's offset out over BLEND_FRAMES before and after each run
        off_a, off_t = new_a - out[:, a_idx], new_t - out[:, t_idx]
        weight = np.zeros(T)
        src = np.full(T, -1)
        for a, b in runs:
            for k in range(1, BLEND_FRAMES + 1):
                w = 1.0 - k / (BLEND_FRAMES + 1)
                for t, ref in ((a - k, a), (b - 1 + k, b - 1)):
                    if 0 <= t < T and run_of[t] < 0 and w > weight[t]:
                        weight[t], src[t] = w, ref
        has = src >= 0
        inside = run_of >= 0
        out[inside, a_idx] += off_a[inside]
        out[inside, t_idx] += off_t[inside]
        out[has, a_idx] += off_a[src[has]] * weight[has, None]
        out[has, t_idx] += off_t[src[has]] * weight[has, None]
        # a foot in the air must not dip into the floor: lift the foot (ankle and toe) by the deficit
        u = unit(out[:, t_idx] - out[:, a_idx])
        n = unit(np.array([0.0, 0.0, 1.0]) - u[:, 2:3] * u)  # the foot's normal in its sagittal plane
        heel_z = out[:, a_idx, 2] + g.heel_in_foot[0] * u[:, 2] + g.heel_in_foot[1] * n[:, 2]
        lift = np.maximum(0.0, -np.minimum(heel_z, out[:, t_idx, 2]))
        out[:, a_idx, 2] += lift
        out[:, t_idx, 2] += lift


def foot_rotations(targets: np.ndarray, headings: np.ndarray) -> np.ndarray:
    """G1 targets (T, 15, 3) and foot headings (T, 2, 2) -> (T, 2, 3, 3) foot (ankle-roll link) orientations: the
    heading given, the pitch of the ankle -> toe line less the G1's flat-foot pitch, no roll."""
    g = g1_geometry()
    out = np.zeros((len(targets), 2, 3, 3))
    for i in range(2):
        u = unit(targets[:, CONTACT_POINTS[2 * i + 1]] - targets[:, CONTACT_POINTS[2 * i]])
        h = unit(headings[:, i])
        theta = np.arcsin(np.clip(-u[:, 2], -1.0, 1.0)) - g.foot_pitch
        x = np.concatenate([np.cos(theta)[:, None] * h, -np.sin(theta)[:, None]], axis=-1)
        y = np.stack([-h[:, 1], h[:, 0], np.zeros(len(h))], axis=-1)
        out[:, i] = np.stack([x, y, np.cross(x, y)], axis=-1)
    return out


@dataclass
class RetargetQuality:
    ik_residual_m: float  # mean |FK - target| over frames and keypoints
    ik_residual_max_m: float
    foot_skate_m: float  # mean horizontal slip per frame of planted points, on the robot
    penetration_m: float  # deepest sole point below the floor (0 if none)
    limit_violation_frames: int
    velocity_violation_frames: int
    contact_frames: int

    def reason(self) -> str | None:
        """Why this clip is out of tolerance, or None."""
        why = []
        if self.ik_residual_m > TOLERANCE["ik_residual_m"]:
            why.append(f"IK residual {self.ik_residual_m * 100:.1f} cm")
        if self.foot_skate_m > TOLERANCE["foot_skate_m"]:
            why.append(f"foot skating {self.foot_skate_m * 100:.1f} cm/frame")
        if self.penetration_m > TOLERANCE["penetration_m"]:
            why.append(f"sole {self.penetration_m * 100:.1f} cm below the floor")
        if self.limit_violation_frames:
            why.append(f"joint limits in {self.limit_violation_frames} frame(s)")
        if self.velocity_violation_frames:
            why.append(f"joint velocity limits in {self.velocity_violation_frames} frame(s)")
        return "; ".join(why) or None

    def as_dict(self) -> dict:
        return asdict(self)


@dataclass
class RetargetedClip:
    keypoints: np.ndarray  # (T, 15, 3) float32, FK of the solution
    joint_pos: np.ndarray  # (T, 29)
    root_pos: np.ndarray  # (T, 3)
    root_quat: np.ndarray  # (T, 4) wxyz
    contacts: np.ndarray  # (T, 4) bool, CONTACT_POINTS
    targets: np.ndarray  # (T, 15, 3) the G1-proportioned targets the IK solved for
    quality: RetargetQuality

    @property
    def reason(self) -> str | None:
        return self.quality.reason()


def measure_quality(kin, joint_pos, root_pos, root_quat, keypoints, targets, contacts, fps=FPS) -> RetargetQuality:
    res = np.linalg.norm(keypoints - targets, axis=-1)
    pts = keypoints[:, list(CONTACT_POINTS), :2]
    slip = np.linalg.norm(np.diff(pts, axis=0), axis=-1)  # (T-1, 4)
    both = contacts[1:] & contacts[:-1]
    skate = float(slip[both].mean()) if both.any() else 0.0
    sole = kin.sole_points(joint_pos, root_pos, root_quat)[..., 2].min(axis=(1, 2))
    vel = np.abs(np.diff(joint_pos, axis=0)) * fps
    return RetargetQuality(
        ik_residual_m=float(res.mean()), ik_residual_max_m=float(res.max()), foot_skate_m=skate,
        penetration_m=float(max(0.0, -sole.min())),
        limit_violation_frames=int((~kin.within_limits(joint_pos, tol=1e-4)).sum()),
        velocity_violation_frames=int((vel > kin.velocity_limit + 1e-6).any(axis=1).sum()),
        contact_frames=int(contacts.any(axis=1).sum()))


class G1Retargeter:
    """Reusable (the IK model is built once): `G1Retargeter()(human_keypoints) -> RetargetedClip`."""

    def __init__(self, **ik_kwargs):
        from tracker.retarget import Retargeter

        self.ik = Retargeter(**{"wrist_posture_cost": WRIST_POSTURE_COST, **ik_kwargs})
        self.kin = g1_kinematics()

    def __call__(self, keypoints, fps: float = FPS, contacts: np.ndarray | None = None) -> RetargetedClip:
        kp = np.asarray(keypoints, dtype=np.float64)
        if kp.ndim != 3 or kp.shape[1:] != (NUM_KEYPOINTS, 3) or len(kp) < 2:
            raise MotionGenError(f"retarget: expected (T >= 2, {NUM_KEYPOINTS}, 3) keypoints, got {tuple(kp.shape)}")
        if not np.isfinite(kp).all():
            raise MotionGenError("retarget: keypoints contain NaN or inf")
        targets, contacts, headings = g1_targets(kp, contacts, fps)
        r = self.ik(targets, fps=fps, foot_rotations=foot_rotations(targets, headings))
        jp, rp, rq = r.joint_pos, r.root_pos.copy(), r.root_quat
        # where the solution still puts a sole point under the floor (a pose at a joint limit), lift the whole robot
        # in that frame: a planted foot rises by that much, it does not slide
        low = self.kin.sole_points(jp, rp, rq)[..., 2].min(axis=(1, 2))
        rp[:, 2] += np.maximum(0.0, -low)
        fk = self.kin.keypoints(jp, rp, rq).astype(np.float64)
        q = measure_quality(self.kin, jp, rp, rq, fk, targets, contacts, fps)
        return RetargetedClip(fk.astype(np.float32), jp.astype(np.float32), rp.astype(np.float32),
                              rq.astype(np.float32), contacts, targets.astype(np.float32), q)


def retarget_to_g1(keypoints, fps: float = FPS) -> RetargetedClip:
    return G1Retargeter()(keypoints, fps)


__all__ = ["ANKLE_HEIGHT", "G1Retargeter", "RetargetQuality", "RetargetedClip", "TOLERANCE", "detect_contacts",
           "g1_geometry", "g1_targets", "retarget_to_g1"]


_WORKER_RT: G1Retargeter | None = None


def _init_batch_worker():
    import torch

    torch.set_num_threads(1)
    global _WORKER_RT
    _WORKER_RT = G1Retargeter()


def _retarget_job(kp: np.ndarray):
    try:
        return _WORKER_RT(kp)
    except MotionGenError as exc:
        return str(exc)


def retarget_batch(clips: list[np.ndarray], workers: int = 2, progress: bool = True, desc: str = "retarget to G1"):
    """Retarget many human clips -> per clip a RetargetedClip, or the error message (str) for one that failed."""
    from tqdm.auto import tqdm

    if workers <= 1:
        _init_batch_worker()
        it = map(_retarget_job, clips)
        return [r for r in tqdm(it, total=len(clips), desc=desc, unit="clip", disable=not progress)]

    with mp.get_context("spawn").Pool(workers, initializer=_init_batch_worker) as pool:
        it = pool.imap(_retarget_job, clips, chunksize=1)
        return [r for r in tqdm(it, total=len(clips), desc=desc, unit="clip", disable=not progress)]
