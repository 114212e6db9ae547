"""Human mocap -> our 15 keypoints: the one path that BVH and HumanML3D imports share.

`to_keypoints(joints, names, skeleton)` maps source joints to our keypoints (by name, through a preset or a YAML
map), and `normalise` does the rest on the 15 keypoints alone, so both front ends meet here:
- units: the factor among metres, centimetres, millimetres and inches that makes the median leg (hip-knee-ankle)
  nearest a human's 0.85 m (or the caller's `units`);
- axes: the up axis is the one the feet-to-shoulders vector follows; the clip is turned by a proper rotation
  (det +1) to z up and then about z so that frame 0 faces +x, with frame 0's pelvis at x = y = 0. A proper rotation
  keeps left on the left (a mirrored file, a left-handed export or swapped side names, shows as feet that point
  against the hips: `feet_agree_with_hips` in the returned info, about -1);
- time: linear interpolation of positions to 20 fps;
- floor: z shifted so that the 5th percentile over frames of the lowest foot keypoint is at 0 (one constant per
  source clip, so a jump keeps its height).
"""
from __future__ import annotations


import numpy as np

from motiongen.core.errors import MotionGenError
from motiongen.core.skeleton import FPS, KEYPOINT_NAMES, KP, NUM_KEYPOINTS

# Preset joint-name maps: our keypoint -> the source joint whose origin is that point. For the feet the source's
# "toe" joint is the ball of the foot (Toes / ToeBase): the retargeting maps it to the G1's toe by direction.
def _preset(pelvis: str, leg: tuple[str, ...], arm: tuple[str, ...], sided) -> dict[str, str]:
    """Our keypoint -> joint name, for a skeleton that names its joints `sided(part, "left" / "right")`: the leg's
    hip, knee, ankle, toe and the arm's shoulder, elbow, hand parts."""
    names = {"pelvis": pelvis}
    for keypoints, parts in ((("hip", "knee", "ankle", "toe"), leg), (("shoulder", "elbow", "hand"), arm)):
        for side in ("left", "right"):
            names.update({f"{side}_{k}": sided(part, side) for k, part in zip(keypoints, parts)})
    return names


_CMU_STYLE = _preset("Hips", ("UpLeg", "Leg", "Foot", "ToeBase"), ("Arm", "ForeArm", "Hand"),
                     lambda part, side: side.capitalize() + part)
SKELETON_PRESETS: dict[str, dict[str, str]] = {
    "bandai": _preset("Hips", ("UpperLeg", "LowerLeg", "Foot", "Toes"), ("UpperArm", "LowerArm", "Hand"),
                      lambda part, side: f"{part}_{side[0].upper()}"),
    # CMU in the MotionBuilder-friendly BVH release (cgspeed); Mixamo uses the same names behind "mixamorig:",
    # which is stripped before matching (any "namespace:" prefix is).
    "cmu": _CMU_STYLE,
    "mixamo": _CMU_STYLE,
    # CMU converted straight from ASF/AMC (joint names of the ASF skeleton).
    "cmu-asf": _preset("hip", ("femur", "tibia", "foot", "toes"), ("humerus", "radius", "wrist"),
                       lambda part, side: side[0] + part),
}
# SMPL-22 (HumanML3D's new_joints): our keypoint -> joint index; SMPL's left joint of each pair has the smaller index.
SMPL_TO_OURS = np.array([0, 1, 4, 7, 10, 2, 5, 8, 11, 16, 18, 20, 17, 19, 21], dtype=np.int64)
UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001, "inch": 0.0254}
HUMAN_LEG_M = 0.85  # hip -> knee -> ankle of an adult, for unit detection
FEET = (KP["left_ankle"], KP["left_toe"], KP["right_ankle"], KP["right_toe"])


def _bare(name: str) -> str:
    return name.rsplit(":", 1)[-1]


def load_skeleton_map(skeleton: str | dict, joint_names=None) -> dict[str, str]:
    """A preset name, `auto` (the first preset whose joints the file has), a YAML path, or a dict -> the map."""
    if isinstance(skeleton, dict):
        mapping = dict(skeleton)
    elif skeleton == "auto":
        have = {_bare(n) for n in (joint_names or ())}
        for m in SKELETON_PRESETS.values():
            if set(m.values()) <= have:
                return dict(m)
        raise MotionGenError(
            f"unknown skeleton (joints {', '.join(sorted(have)[:8])}, ...): no preset of "
            f"{', '.join(SKELETON_PRESETS)} matches; pass --skeleton map.yaml (our keypoint name: source joint)")
    elif skeleton in SKELETON_PRESETS:
        mapping = dict(SKELETON_PRESETS[skeleton])
    elif str(skeleton).endswith((".yaml", ".yml")):
        from motiongen.core.training import read_yaml

        mapping = read_yaml(skeleton)  # one-line errors for a missing file or bad YAML
    else:
        raise MotionGenError(f"unknown skeleton {skeleton!r}: choose auto, {', '.join(SKELETON_PRESETS)} or a .yaml map")
    missing = [k for k in KEYPOINT_NAMES if k not in mapping]
    extra = [k for k in mapping if k not in KP]
    if missing or extra:
        raise MotionGenError(f"skeleton map: missing keypoints {missing}" if missing else
                             f"skeleton map: unknown keypoint names {extra} (ours: {', '.join(KEYPOINT_NAMES)})")
    return {k: str(v) for k, v in mapping.items()}


def to_keypoints(joints: np.ndarray, names, skeleton: str | dict = "auto", what: str = "motion") -> np.ndarray:
    """(T, J, 3) source joint positions with joint `names` -> (T, 15, 3) in source units and axes."""
    mapping = load_skeleton_map(skeleton, names)
    bare = [_bare(n) for n in names]
    idx = []
    for k in KEYPOINT_NAMES:
        src = _bare(mapping[k])
        if src not in bare:
            raise MotionGenError(f"{what}: skeleton has no joint {mapping[k]!r} (for {k}); "
                                 f"its joints: {', '.join(bare[:12])}{', ...' if len(bare) > 12 else ''}")
        idx.append(bare.index(src))
    return np.asarray(joints, dtype=np.float64)[:, idx]


def leg_length(kp: np.ndarray) -> float:
    """Median over frames and both legs of hip-knee + knee-ankle, in the array's units."""
    legs = []
    for side in ("left", "right"):
        h, k, a = (kp[:, KP[f"{side}_{p}"]] for p in ("hip", "knee", "ankle"))
        legs.append(np.linalg.norm(k - h, axis=-1) + np.linalg.norm(a - k, axis=-1))
    return float(np.median(np.concatenate(legs)))


def detect_units(kp: np.ndarray) -> str:
    leg = leg_length(kp)
    if not (np.isfinite(leg) and leg > 0):
        raise MotionGenError("cannot detect units: the legs have zero length")
    return min(UNITS, key=lambda u: abs(np.log(leg * UNITS[u] / HUMAN_LEG_M)))


def unit(v: np.ndarray) -> np.ndarray:
    """Unit vectors along the last axis (a zero vector stays zero)."""
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-9)


def rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The proper rotation taking direction `a` to direction `b` (Rodrigues; a half turn about an axis
    perpendicular to `a` when they are opposite)."""
    a, b = unit(np.asarray(a, dtype=np.float64)), unit(np.asarray(b, dtype=np.float64))
    v, c = np.cross(a, b), float(a @ b)
    if c < -1 + 1e-9:
        axis = unit(np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0]))
        return 2 * np.outer(axis, axis) - np.eye(3)
    vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + vx + vx @ vx / (1 + c)


def detect_up(kp: np.ndarray) -> np.ndarray:
    """The coordinate axis (signed unit vector) the feet -> shoulders direction follows over the clip."""
    feet = kp[:, list(FEET)].mean(axis=1)
    shoulders = kp[:, [KP["left_shoulder"], KP["right_shoulder"]]].mean(axis=1)
    d = (shoulders - feet).mean(axis=0)
    axis = int(np.argmax(np.abs(d)))
    up = np.zeros(3)
    up[axis] = np.sign(d[axis])
    return up


def _facing(kp: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per frame (x, y) facing from the hips (left x up) and from the feet (ankle -> toe), z-up keypoints."""
    lat = kp[:, KP["left_hip"], :2] - kp[:, KP["right_hip"], :2]
    hips = np.stack([lat[:, 1], -lat[:, 0]], axis=-1)  # forward = left rotated by -90 degrees about z
    feet = sum(kp[:, KP[f"{s}_toe"], :2] - kp[:, KP[f"{s}_ankle"], :2] for s in ("left", "right"))
    return hips, feet


def resample(kp: np.ndarray, src_fps: float, fps: float = FPS) -> np.ndarray:
    """Linear interpolation in time to `fps` over the clip's duration."""
    T = len(kp)
    if T == 1 or abs(src_fps - fps) < 1e-6:
        return kp.copy()
    t_src = np.arange(T) / src_fps
    t_new = np.arange(int(np.floor(t_src[-1] * fps + 1e-6)) + 1) / fps
    flat = kp.reshape(T, -1)
    out = np.empty((len(t_new), flat.shape[1]))
    for c in range(flat.shape[1]):
        out[:, c] = np.interp(t_new, t_src, flat[:, c])
    return out.reshape(len(t_new), *kp.shape[1:])


def normalise(kp: np.ndarray, src_fps: float, units: str | None = None, up: str | None = None,
              what: str = "motion", canonical: bool = True) -> tuple[np.ndarray, dict]:
    """Source-unit keypoints (T, 15, 3) -> metres, z up, 20 fps, floor at 0 (and, with `canonical`, frame 0 at the
    origin facing +x). Returns (keypoints, info) with the detected units and up axis."""
    kp = np.asarray(kp, dtype=np.float64)
    if kp.ndim != 3 or kp.shape[1:] != (NUM_KEYPOINTS, 3) or len(kp) == 0:
        raise MotionGenError(f"{what}: expected (T, {NUM_KEYPOINTS}, 3) with T >= 1, got {tuple(kp.shape)}")
    if not np.isfinite(kp).all():
        raise MotionGenError(f"{what}: NaN or inf joint positions")
    units = units or detect_units(kp)
    if units not in UNITS:
        raise MotionGenError(f"{what}: unknown units {units!r} (choose {', '.join(UNITS)})")
    kp = kp * UNITS[units]
    if up is None:
        up_vec = detect_up(kp)
    else:
        sign = -1.0 if up.startswith("-") else 1.0
        if up.lstrip("+-") not in ("x", "y", "z"):
            raise MotionGenError(f"{what}: up axis must be one of x, y, z, -x, -y, -z; got {up!r}")
        up_vec = np.zeros(3)
        up_vec["xyz".index(up.lstrip("+-"))] = sign
    kp = kp @ rotation_between(up_vec, np.array([0.0, 0.0, 1.0])).T
    if canonical:
        hips, _ = _facing(kp)
        yaw = np.arctan2(hips[0, 1], hips[0, 0])
        c, s = np.cos(-yaw), np.sin(-yaw)
        Rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        kp = kp @ Rz.T
        kp[..., :2] -= kp[0, KP["pelvis"], :2]
    kp = resample(kp, src_fps)
    kp[..., 2] -= np.percentile(kp[:, list(FEET), 2].min(axis=1), 5)
    # where the feet point relative to the hips, on frames with a foot flat on the floor: about +1 for a clean clip,
    # -1 for a mirrored one (left-handed axes or swapped side names); recorded, not enforced, because some captured
    # feet (Bandai-Namco runs and dashes) point backwards while the body is fine
    hips, feet = _facing(kp)
    agree = np.sum(unit(hips) * unit(feet), axis=-1)
    flat = np.zeros(len(kp), dtype=bool)
    for s in ("left", "right"):
        z = kp[:, [KP[f"{s}_ankle"], KP[f"{s}_toe"]], 2]
        flat |= (z < np.percentile(z, 5, axis=0) + 0.03).all(axis=1)
    info = {"feet_agree_with_hips": float(np.median(agree[flat])) if flat.any() else None, "units": units, "up": "".join(("-" if v < 0 else "") + "xyz"[i] for i, v in enumerate(up_vec) if v),
            "source_fps": float(src_fps), "leg_length_m": leg_length(kp)}
    return kp, info
