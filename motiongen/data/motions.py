"""Scripted, parametric motions of the G1.

Each category is a function that, from a random generator, the clip's rest pose and the current placement of
the feet, writes a `Segment`: the pelvis pose, both feet's poses and the 17 upper-body joint angles per frame.
Legs are then solved by inverse kinematics (`motiongen.core.robot.LegIK`) so that a planted foot is exactly where
the script put it: flat on the floor and not sliding. Every offset from the rest pose is shaped by quintic
ramps, so segments start and end at rest with zero velocity and compositions join smoothly.

Conventions (G1 joints): hip/shoulder pitch < 0 swings the limb forward, knee > 0 bends it, ankle pitch > 0
points the toes down, elbow = pi/2 is a straight arm (0 = forearm horizontal forward), waist pitch > 0 leans
forward; left roll > 0 / right roll < 0 abducts.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import partial

import numpy as np

from motiongen.core.robot import ANKLE_HEIGHT
from motiongen.core.skeleton import FPS

# Upper-body joint order: actuator indices 12..28.
UPPER = ("waist_yaw", "waist_roll", "waist_pitch",
         "left_shoulder_pitch", "left_shoulder_roll", "left_shoulder_yaw", "left_elbow",
         "left_wrist_roll", "left_wrist_pitch", "left_wrist_yaw",
         "right_shoulder_pitch", "right_shoulder_roll", "right_shoulder_yaw", "right_elbow",
         "right_wrist_roll", "right_wrist_pitch", "right_wrist_yaw")
U = {n: i for i, n in enumerate(UPPER)}
SIDES = ("left", "right")
SIGN = {"left": 1.0, "right": -1.0}  # lateral sign: +y is left
G = 9.81


def smoothstep(x):
    """Quintic 0->1 ramp with zero velocity and acceleration at both ends."""
    x = np.clip(x, 0.0, 1.0)
    return x * x * x * (x * (6 * x - 15) + 10)


def ramp(t, t0, t1):
    return smoothstep((t - t0) / max(t1 - t0, 1e-6))


def envelope(t, t_in, t_out, dur_in, dur_out=None):
    """0 before t_in, ramps to 1 over dur_in, holds, ramps back to 0 ending at t_out."""
    dur_out = dur_in if dur_out is None else dur_out
    return ramp(t, t_in, t_in + dur_in) * (1 - ramp(t, t_out - dur_out, t_out))


def bump(t, t0, t1):
    """Smooth 0->1->0 bump over [t0, t1] (sin^2)."""
    x = np.clip((t - t0) / max(t1 - t0, 1e-6), 0, 1)
    return np.sin(np.pi * x) ** 2


def lerp(a, b, w):
    return a + (b - a) * w


@dataclass
class Rest:
    """The clip's rest pose: everything a motion returns to. Varied per clip so clips start from varied poses."""

    height: float  # pelvis height
    half_width: float  # lateral distance of each ankle from the body centre line
    splay: float  # toe-out yaw of each foot
    pelvis_pitch: float
    upper: np.ndarray  # (17,)

    @staticmethod
    def sample(rng: np.random.Generator) -> "Rest":
        up = np.zeros(len(UPPER))
        up[U["waist_yaw"]] = rng.uniform(-0.08, 0.08)
        up[U["waist_pitch"]] = rng.uniform(-0.03, 0.08)
        for side in SIDES:
            s = SIGN[side]
            up[U[f"{side}_shoulder_pitch"]] = rng.uniform(-0.15, 0.35)
            up[U[f"{side}_shoulder_roll"]] = s * rng.uniform(0.05, 0.3)
            up[U[f"{side}_shoulder_yaw"]] = rng.uniform(-0.15, 0.15)
            up[U[f"{side}_elbow"]] = rng.uniform(0.7, 1.45)
            up[U[f"{side}_wrist_roll"]] = rng.uniform(-0.2, 0.2)
        return Rest(height=rng.uniform(0.715, 0.765), half_width=rng.uniform(0.1, 0.14),
                    splay=rng.uniform(0.0, 0.12), pelvis_pitch=rng.uniform(-0.03, 0.08), upper=up)


@dataclass
class State:
    """Where the body stands: centre (x, y), heading yaw, and each foot's planar position and yaw."""

    x: float = 0.0
    y: float = 0.0
    yaw: float = 0.0

    def to_world(self, fwd, left):
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        return self.x + c * fwd - s * left, self.y + s * fwd + c * left


@dataclass
class Segment:
    """Per-frame script of one motion, in the world frame."""

    pelvis_pos: np.ndarray  # (T,3)
    pelvis_rpy: np.ndarray  # (T,3) roll, pitch, yaw
    feet_pos: np.ndarray  # (T,2,3) ankle_roll_link origins, left then right
    feet_rpy: np.ndarray  # (T,2,3)
    upper: np.ndarray  # (T,17)
    contact: np.ndarray  # (T,2) bool: the script plants this foot
    end: State
    params: dict = field(default_factory=dict)

    @property
    def length(self) -> int:
        return self.pelvis_pos.shape[0]


class Script:
    """Builder of a segment in the body frame of its start state (x forward, y left), then placed in the world."""

    def __init__(self, rest: Rest, state: State, duration: float):
        self.rest, self.state = rest, state
        self.T = max(int(round(duration * FPS)), 8)
        self.t = np.arange(self.T) / FPS
        self.duration = self.T / FPS
        T = self.T
        self.pelvis = np.zeros((T, 3))
        self.pelvis[:, 2] = rest.height
        self.rpy = np.zeros((T, 3))
        self.rpy[:, 1] = rest.pelvis_pitch
        self.feet = np.zeros((T, 2, 3))
        for i, side in enumerate(SIDES):
            self.feet[:, i, 1] = SIGN[side] * rest.half_width
        self.feet[:, :, 2] = ANKLE_HEIGHT
        self.feet_rpy = np.zeros((T, 2, 3))
        for i, side in enumerate(SIDES):
            self.feet_rpy[:, i, 2] = SIGN[side] * rest.splay
        self.upper = np.tile(rest.upper, (T, 1))
        self.contact = np.ones((T, 2), dtype=bool)
        self.end_local = (0.0, 0.0, 0.0)  # body-frame displacement (fwd, left, dyaw) at the end

    # -- helpers -------------------------------------------------------------------------------------------
    def add_upper(self, name: str, offset):
        self.upper[:, U[name]] += offset

    def set_upper_towards(self, name: str, target, weight):
        """Blend joint `name` from its rest value toward `target` by weight in [0, 1] per frame."""
        self.upper[:, U[name]] = lerp(self.upper[:, U[name]], target, weight)

    def arm_pose(self, side: str, weight, pitch=None, roll=None, yaw=None, elbow=None):
        """Blend one arm toward a pose; roll is given for the left arm and mirrored for the right."""
        for joint, val in (("shoulder_pitch", pitch), ("shoulder_yaw", yaw), ("elbow", elbow)):
            if val is not None:
                self.set_upper_towards(f"{side}_{joint}", val if joint != "shoulder_yaw" else SIGN[side] * val, weight)
        if roll is not None:
            self.set_upper_towards(f"{side}_shoulder_roll", SIGN[side] * roll, weight)

    def arm_swing(self, phase, amp):
        """Counter-swing of the arms while stepping (phase in radians, left arm forward at phase=pi/2)."""
        self.add_upper("left_shoulder_pitch", -amp * np.sin(phase))
        self.add_upper("right_shoulder_pitch", amp * np.sin(phase))

    def build(self) -> Segment:
        st = self.state
        c, s = np.cos(st.yaw), np.sin(st.yaw)
        Rz = np.array([[c, -s], [s, c]])
        pelvis = self.pelvis.copy()
        pelvis[:, :2] = pelvis[:, :2] @ Rz.T + [st.x, st.y]
        feet = self.feet.copy()
        feet[..., :2] = feet[..., :2] @ Rz.T + [st.x, st.y]
        rpy = self.rpy.copy()
        rpy[:, 2] += st.yaw
        frpy = self.feet_rpy.copy()
        frpy[..., 2] += st.yaw
        fwd, lat, dyaw = self.end_local
        ex, ey = st.to_world(fwd, lat)
        return Segment(pelvis, rpy, feet, frpy, self.upper.copy(), self.contact.copy(), State(ex, ey, st.yaw + dyaw))


# ---------------------------------------------------------------------------------------------------------
# Footstep machinery shared by walking, side steps, turning, marching, lunges and kicks.

def swing_foot(sc: Script, i: int, t0: float, t1: float, start, end, lift: float, yaw0=None, yaw1=None,
               pitch: float = 0.0, lead: float = 0.0):
    """Move foot i from planar `start` to `end` (body frame) between t0 and t1 on a smooth arc. `lead` > 0: the
    foot only rises for that fraction of the swing before it moves over the floor (and only sinks for it at the
    end), so a foot near the floor never slides or turns (the curved walks; 0 for every older category)."""
    t = sc.t
    w = ramp(t, t0, t1) if not lead else ramp(t, t0 + lead * (t1 - t0), t1 - lead * (t1 - t0))
    after = t >= t1
    during = (t > t0) & (t < t1)
    for k in range(2):
        sc.feet[:, i, k] = np.where(t <= t0, sc.feet[:, i, k], lerp(start[k], end[k], w))
    sc.feet[:, i, 2] += lift * bump(t, t0, t1)
    sc.feet_rpy[:, i, 1] += pitch * bump(t, t0, t1)
    if yaw0 is not None:
        sc.feet_rpy[:, i, 2] = np.where(t <= t0, sc.feet_rpy[:, i, 2], lerp(yaw0, yaw1, w))
    sc.contact[during, i] = False
    return after


def smooth_series(x: np.ndarray, sigma_frames: float) -> np.ndarray:
    """Gaussian smoothing along time with edge padding (keeps ends at their values)."""
    from scipy.ndimage import gaussian_filter1d

    return gaussian_filter1d(x, sigma_frames, axis=0, mode="nearest")


def pelvis_follow_feet(sc: Script, sway: float, sigma: float = 3.0, lead: float = 0.0):
    """Put the pelvis over the feet: planar mean of the two feet, shifted toward the planted foot by `sway` of the
    stance width during single support, smoothed in time. Yaw follows the mean foot yaw."""
    mid = sc.feet[:, :, :2].mean(axis=1)
    single = sc.contact.sum(axis=1) == 1
    stance = np.where(sc.contact[:, 0], 0, 1)
    target = mid.copy()
    shift = sc.feet[np.arange(sc.T), stance, :2] - mid
    target[single] += sway * shift[single]
    target = smooth_series(target, sigma)
    if lead:
        target[:, 0] += lead
    yaw = sc.feet_rpy[:, :, 2].mean(axis=1)
    sc.pelvis[:, :2] = target
    sc.rpy[:, 2] = smooth_series(yaw, sigma)


# ---------------------------------------------------------------------------------------------------------
# Categories. Each: (rng, rest, state, short) -> (Script, params). `short` asks for a shorter version
# (inside compositions). params feed the text templates: side, reps, speed, distance, angle, ...

def _speed(rng, lo=0.7, hi=1.4):
    f = rng.uniform(lo, hi)
    word = "slowly" if f < 0.85 else ("quickly" if f > 1.2 else None)
    return f, word


def _reps(rng, lo, hi, short):
    return int(rng.integers(lo, (hi if not short else max(lo, hi - 1)) + 1))


def cat_stand(rng, rest, state, short):
    dur = rng.uniform(2.0, 3.0) if short else rng.uniform(2.0, 6.0)
    sc = Script(rest, state, dur)
    t = sc.t
    sc.pelvis[:, 2] += 0.003 * np.sin(2 * np.pi * t / rng.uniform(3, 5) + rng.uniform(0, 6))  # breathing
    shift = rng.uniform(-0.015, 0.015)
    sc.pelvis[:, 1] += shift * envelope(t, 0, sc.duration, 0.8)
    for side in SIDES:
        sc.add_upper(f"{side}_shoulder_pitch", 0.03 * np.sin(2 * np.pi * t / rng.uniform(3, 5)))
    return sc, {}


def _wave(rng, rest, state, short, sides):
    f, speed = _speed(rng)
    reps = _reps(rng, 2, 5, short)
    period = rng.uniform(0.6, 0.9) / f
    up = 0.6 / f
    dur = 2 * up + reps * period + rng.uniform(0.1, 0.5)
    sc = Script(rest, state, dur)
    t = sc.t
    w = envelope(t, 0.05, sc.duration - 0.05, up)
    roll = rng.uniform(1.1, 1.45)
    elbow0 = rng.uniform(-0.1, 0.25)
    amp = rng.uniform(0.3, 0.5)
    osc = np.sin(2 * np.pi * (t - up) / period) * ramp(t, up * 0.6, up) * (1 - ramp(t, sc.duration - up, sc.duration - 0.6 * up))
    for side in sides:
        sc.arm_pose(side, w, pitch=rng.uniform(-0.5, -0.1), roll=roll, yaw=1.45, elbow=elbow0)
        sc.add_upper(f"{side}_elbow", amp * osc * w)
    return sc, {"reps": reps, "speed": speed}


def cat_wave_right(rng, rest, state, short):
    return _wave(rng, rest, state, short, ["right"])


def cat_wave_left(rng, rest, state, short):
    return _wave(rng, rest, state, short, ["left"])


def cat_wave_both(rng, rest, state, short):
    return _wave(rng, rest, state, short, ["left", "right"])


def _raise(rng, rest, state, short, sides, sideways):
    f, speed = _speed(rng)
    up = rng.uniform(0.8, 1.4) / f
    hold = rng.uniform(0.4, 1.5) if not short else rng.uniform(0.3, 0.8)
    sc = Script(rest, state, 2 * up + hold + 0.2)
    w = envelope(sc.t, 0.1, sc.duration - 0.1, up)
    for side in sides:
        if sideways:
            sc.arm_pose(side, w, pitch=rng.uniform(-0.2, 0.1), roll=rng.uniform(1.3, 1.55), yaw=0.0, elbow=rng.uniform(1.3, 1.6))
        else:
            sc.arm_pose(side, w, pitch=rng.uniform(-2.9, -2.5), roll=rng.uniform(0.15, 0.35), yaw=0.0, elbow=rng.uniform(1.3, 1.6))
    return sc, {"speed": speed, "sideways": sideways}


def cat_raise_right_arm(rng, rest, state, short):
    return _raise(rng, rest, state, short, ["right"], rng.random() < 0.3)


def cat_raise_left_arm(rng, rest, state, short):
    return _raise(rng, rest, state, short, ["left"], rng.random() < 0.3)


def cat_raise_both_arms(rng, rest, state, short):
    return _raise(rng, rest, state, short, ["left", "right"], rng.random() < 0.3)


def cat_clap(rng, rest, state, short):
    f, speed = _speed(rng)
    reps = _reps(rng, 2, 6, short)
    period = rng.uniform(0.35, 0.6) / f
    up = 0.6
    sc = Script(rest, state, 2 * up + reps * period + 0.2)
    t = sc.t
    w = envelope(t, 0.1, sc.duration - 0.1, up)
    pitch = rng.uniform(-1.5, -1.1)
    open_ = 0.5 * (1 + np.cos(2 * np.pi * (t - up) / period))  # 1 = open, 0 = hands together
    open_ = lerp(1.0, open_, ramp(t, up * 0.7, up) * (1 - ramp(t, sc.duration - up, sc.duration - 0.7 * up)))
    for side in SIDES:
        sc.arm_pose(side, w, pitch=pitch, yaw=0.0, elbow=rng.uniform(1.2, 1.4))
        roll = lerp(-0.25, 0.35, open_)
        sc.set_upper_towards(f"{side}_shoulder_roll", SIGN[side] * roll, w)
    return sc, {"reps": reps, "speed": speed}


def cat_point(rng, rest, state, short):
    side = SIDES[int(rng.integers(2))]
    direction = ["forward", "sideways", "up"][int(rng.integers(3))]
    up = rng.uniform(0.6, 1.0)
    hold = rng.uniform(0.6, 2.0) if not short else rng.uniform(0.4, 0.8)
    sc = Script(rest, state, 2 * up + hold + 0.2)
    w = envelope(sc.t, 0.1, sc.duration - 0.1, up)
    pitch, roll = {"forward": (-1.5, 0.0), "sideways": (-0.1, 1.5), "up": (-2.3, 0.2)}[direction]
    sc.arm_pose(side, w, pitch=pitch + rng.uniform(-0.15, 0.15), roll=roll + rng.uniform(0, 0.15), yaw=0.0, elbow=1.55)
    sc.add_upper("waist_yaw", SIGN[side] * rng.uniform(0, 0.15) * w * (direction == "sideways"))
    return sc, {"side": side, "direction": direction}


def _reach(rng, rest, state, short, direction):
    sides = [["left"], ["right"], ["left", "right"]][int(rng.integers(3))]
    f, speed = _speed(rng)
    up = rng.uniform(0.8, 1.3) / f
    hold = rng.uniform(0.3, 1.2)
    sc = Script(rest, state, 2 * up + hold + 0.2)
    t = sc.t
    w = envelope(t, 0.1, sc.duration - 0.1, up)
    if direction == "forward":
        lean = rng.uniform(0.1, 0.35)
        sc.add_upper("waist_pitch", lean * w)
        pose = dict(pitch=-1.45 + rng.uniform(-0.1, 0.1), roll=0.05, yaw=0.0, elbow=1.55)
    elif direction == "up":
        sc.pelvis[:, 2] += min(0.015, 0.77 - rest.height) * w  # straighten the knees
        pose = dict(pitch=rng.uniform(-3.0, -2.75), roll=0.2, yaw=0.0, elbow=1.55)
    else:
        drop = rng.uniform(0.05, 0.15)
        sc.pelvis[:, 2] -= drop * w
        sc.rpy[:, 1] += rng.uniform(0.2, 0.45) * w
        sc.pelvis[:, 0] -= 0.04 * w
        sc.add_upper("waist_pitch", rng.uniform(0.3, 0.5) * w)
        pose = dict(pitch=rng.uniform(-0.9, -0.5), roll=0.1, yaw=0.0, elbow=1.55)
    for side in sides:
        sc.arm_pose(side, w, **pose)
    side = sides[0] if len(sides) == 1 else "both"
    return sc, {"side": side, "speed": speed}


def cat_reach_forward(rng, rest, state, short):
    return _reach(rng, rest, state, short, "forward")


def cat_reach_up(rng, rest, state, short):
    return _reach(rng, rest, state, short, "up")


def cat_reach_down(rng, rest, state, short):
    return _reach(rng, rest, state, short, "down")


def cat_pick_up(rng, rest, state, short):
    f, speed = _speed(rng, 0.8, 1.2)
    down = rng.uniform(1.0, 1.5) / f
    hold = rng.uniform(0.3, 0.8)
    sc = Script(rest, state, 2 * down + hold + 0.3)
    t = sc.t
    w = envelope(t, 0.1, sc.duration - 0.2, down)
    sc.pelvis[:, 2] -= rng.uniform(0.26, 0.33) * w
    sc.pelvis[:, 0] -= rng.uniform(0.05, 0.09) * w
    sc.rpy[:, 1] += rng.uniform(0.35, 0.5) * w
    sc.add_upper("waist_pitch", rng.uniform(0.3, 0.45) * w)
    t_grab = down + hold / 2
    lift = ramp(t, t_grab, t_grab + down)  # after grabbing, hands come up to the chest
    for side in SIDES:
        sc.arm_pose(side, w * (1 - lift), pitch=-0.75, roll=0.05, yaw=0.0, elbow=1.5)
        sc.arm_pose(side, w * lift, pitch=-0.7, roll=0.05, yaw=0.0, elbow=0.2)
    return sc, {"speed": speed}


def cat_squat(rng, rest, state, short):
    f, speed = _speed(rng, 0.75, 1.3)
    reps = _reps(rng, 1, 3, short)
    period = rng.uniform(1.6, 2.6) / f
    depth = rng.uniform(0.12, 0.3)
    sc = Script(rest, state, reps * period + 0.4)
    t = sc.t
    w = np.zeros(sc.T)
    for r in range(reps):
        w = np.maximum(w, bump(t, 0.2 + r * period, 0.2 + (r + 1) * period))
    sc.pelvis[:, 2] -= depth * w
    sc.pelvis[:, 0] -= 0.3 * depth * w
    sc.rpy[:, 1] += 1.3 * depth * w
    arms = rng.random() < 0.6
    aw = envelope(t, 0.1, sc.duration - 0.1, 0.6) if arms else w
    for side in SIDES:
        sc.arm_pose(side, aw, pitch=-1.35, roll=0.1, yaw=0.0, elbow=1.5)
    return sc, {"reps": reps, "speed": speed, "deep": depth > 0.24}


def cat_bow(rng, rest, state, short):
    f, speed = _speed(rng, 0.7, 1.3)
    down = rng.uniform(0.9, 1.4) / f
    hold = rng.uniform(0.3, 1.2)
    sc = Script(rest, state, 2 * down + hold + 0.2)
    w = envelope(sc.t, 0.1, sc.duration - 0.1, down)
    sc.rpy[:, 1] += rng.uniform(0.2, 0.4) * w
    sc.pelvis[:, 0] -= 0.05 * w
    sc.add_upper("waist_pitch", rng.uniform(0.3, 0.5) * w)
    for side in SIDES:
        sc.arm_pose(side, w, pitch=rng.uniform(-0.2, 0.1), roll=0.08, elbow=1.5)
    return sc, {"speed": speed}


def cat_bend_sideways(rng, rest, state, short):
    side = SIDES[int(rng.integers(2))]
    f, speed = _speed(rng)
    down = rng.uniform(0.8, 1.3) / f
    hold = rng.uniform(0.2, 1.0)
    sc = Script(rest, state, 2 * down + hold + 0.2)
    w = envelope(sc.t, 0.1, sc.duration - 0.1, down)
    sc.add_upper("waist_roll", -SIGN[side] * rng.uniform(0.3, 0.5) * w)  # bend toward `side`
    other = "left" if side == "right" else "right"
    if rng.random() < 0.5:
        sc.arm_pose(other, w, pitch=-2.7, roll=0.5, elbow=1.5)
    return sc, {"side": side, "speed": speed}


def cat_twist_torso(rng, rest, state, short):
    f, speed = _speed(rng)
    reps = _reps(rng, 1, 3, short)
    period = rng.uniform(1.4, 2.2) / f
    sc = Script(rest, state, reps * period + 0.6)
    t = sc.t
    amp = rng.uniform(0.5, 0.9)
    w = envelope(t, 0.1, sc.duration - 0.1, 0.5)
    sc.add_upper("waist_yaw", amp * np.sin(2 * np.pi * (t - 0.3) / period) * w)
    for side in SIDES:
        sc.arm_pose(side, w, pitch=-0.6, roll=0.35, elbow=0.3)
    return sc, {"reps": reps, "speed": speed}


def cat_punch(rng, rest, state, short):
    mode = ["left", "right", "alternate"][int(rng.integers(3))]
    reps = _reps(rng, 2, 6, short)
    f, speed = _speed(rng)
    period = rng.uniform(0.45, 0.7) / f
    guard = 0.6
    sc = Script(rest, state, 2 * guard + reps * period + 0.2)
    t = sc.t
    w = envelope(t, 0.1, sc.duration - 0.1, guard)
    for side in SIDES:
        sc.arm_pose(side, w, pitch=-0.9, roll=0.15, yaw=0.0, elbow=-0.4)
    for r in range(reps):
        side = mode if mode != "alternate" else SIDES[r % 2]
        t0 = guard + r * period
        e = bump(t, t0, t0 + period)
        sc.add_upper(f"{side}_shoulder_pitch", -0.6 * e)
        sc.add_upper(f"{side}_elbow", 1.9 * e)
        sc.add_upper(f"{side}_shoulder_roll", -SIGN[side] * 0.1 * e)
        sc.add_upper("waist_yaw", -SIGN[side] * 0.2 * e)
    return sc, {"side": mode, "reps": reps, "speed": speed}


# -- locomotion ------------------------------------------------------------------------------------------

def _steps(sc: Script, plan, t_start: float, step_time: float, double: float, lift: float, lead: float = 0.0):
    """Execute a footstep plan: list of (foot index, target fwd, target left, target yaw) in the body frame."""
    t = t_start
    for i, fx, fy, fyaw in plan:
        start = sc.feet[min(int(round(t * FPS)), sc.T - 1), i, :2].copy()
        yaw0 = sc.feet_rpy[min(int(round(t * FPS)), sc.T - 1), i, 2]
        swing_foot(sc, i, t, t + step_time, start, (fx, fy), lift, yaw0, fyaw, lead=lead)
        t += step_time + double
    return t


def _locomotion(rng, rest, state, short, kind):
    f, speed = _speed(rng, 0.8, 1.25)
    step_time = rng.uniform(0.4, 0.6) / f
    double = rng.uniform(0.08, 0.16) / f
    hw, sp = rest.half_width, rest.splay
    if kind in ("walk_forward", "walk_backward"):
        n = _reps(rng, 3, 10, short)
        length = rng.uniform(0.15, 0.32) if kind == "walk_forward" else rng.uniform(0.1, 0.2)
        d = length if kind == "walk_forward" else -length
        first = int(rng.integers(2))
        plan, pos = [], [0.0, 0.0]
        for k in range(n):
            i = (first + k) % 2
            other = pos[1 - i]
            target = other + d if k < n - 1 else other  # last step closes the stance
            pos[i] = target
            plan.append((i, target, SIGN[SIDES[i]] * hw, SIGN[SIDES[i]] * sp))
        end = (pos[0] + pos[1]) / 2
        params = {"steps": n, "distance": abs(end), "speed": speed}
        end_local = (end, 0.0, 0.0)
        lift = rng.uniform(0.04, 0.08)
    elif kind in ("side_step_left", "side_step_right"):
        n_pairs = _reps(rng, 2, 5, short)
        s = 1.0 if kind == "side_step_left" else -1.0
        width = rng.uniform(0.1, 0.2)
        lead = 0 if s > 0 else 1
        plan, y = [], 0.0
        for _ in range(n_pairs):
            y += s * width
            plan.append((lead, 0.0, y + SIGN[SIDES[lead]] * hw, SIGN[SIDES[lead]] * sp))
            plan.append((1 - lead, 0.0, y + SIGN[SIDES[1 - lead]] * hw, SIGN[SIDES[1 - lead]] * sp))
        params = {"steps": n_pairs, "distance": abs(y), "speed": speed}
        end_local = (0.0, y, 0.0)
        lift = rng.uniform(0.04, 0.07)
    elif kind in ("turn_left", "turn_right"):
        total = np.deg2rad(rng.choice([45, 90, 90, 135, 180]))
        s = 1.0 if kind == "turn_left" else -1.0
        n_pairs = int(np.ceil(total / np.deg2rad(30)))
        per = total / n_pairs
        lead = 0 if s > 0 else 1
        plan, yaw = [], 0.0
        for _ in range(n_pairs):
            yaw += s * per
            for i in (lead, 1 - lead):
                c, sn = np.cos(yaw), np.sin(yaw)
                ly = SIGN[SIDES[i]] * hw
                plan.append((i, -sn * ly, c * ly, yaw + SIGN[SIDES[i]] * sp))
        params = {"angle": int(round(np.rad2deg(total))), "speed": speed}
        end_local = (0.0, 0.0, s * total)
        lift = rng.uniform(0.03, 0.06)
    else:  # march in place
        n = 2 * _reps(rng, 2, 5, short)
        first = int(rng.integers(2))
        plan = [((first + k) % 2, 0.0, SIGN[SIDES[(first + k) % 2]] * hw, SIGN[SIDES[(first + k) % 2]] * sp) for k in range(n)]
        params = {"steps": n, "speed": speed}
        end_local = (0.0, 0.0, 0.0)
        lift = rng.uniform(0.12, 0.22)
        step_time *= 1.2
    lead_in = 0.4
    dur = lead_in + len(plan) * (step_time + double) + 0.5
    sc = Script(rest, state, dur)
    _steps(sc, plan, lead_in, step_time, double, lift)
    pelvis_follow_feet(sc, sway=rng.uniform(0.35, 0.6) if kind != "march_in_place" else 0.75, sigma=0.12 * FPS)
    t = sc.t
    active = envelope(t, 0.1, sc.duration - 0.1, 0.4)
    sc.pelvis[:, 2] -= rng.uniform(0.0, 0.02) * active  # slightly crouched gait
    if kind in ("walk_forward", "walk_backward", "march_in_place"):
        phase = np.pi * (t - lead_in) / (step_time + double)
        sc.arm_swing(phase, rng.uniform(0.15, 0.4) * active)
    sc.end_local = end_local
    return sc, params


# Seven categories share one gait generator, told apart by kind; their order is part of BASE_CATEGORIES (below).
for _kind in ("walk_forward", "walk_backward", "side_step_left", "side_step_right", "turn_left", "turn_right",
              "march_in_place"):
    globals()[f"cat_{_kind}"] = partial(_locomotion, kind=_kind)
del _kind


def _one_leg(sc: Script, i: int, t0: float, t1: float, shift_time: float):
    """Shift the pelvis over foot 1-i between t0 and t1 (foot i is lifted inside)."""
    stance = 1 - i
    w = envelope(sc.t, t0, t1, shift_time)
    target = sc.feet[:, stance, :2]
    sc.pelvis[:, :2] = lerp(sc.pelvis[:, :2], target, 0.92 * w[:, None])
    return w


def cat_lunge(rng, rest, state, short):
    i = int(rng.integers(2))
    side = SIDES[i]
    length = rng.uniform(0.22, 0.32)
    depth = rng.uniform(0.05, 0.1)
    step = rng.uniform(0.5, 0.8)
    hold = rng.uniform(0.4, 1.2)
    t0 = 0.3
    dur = t0 + 2 * step + 2 * 0.7 + hold + 0.3
    sc = Script(rest, state, dur)
    t = sc.t
    y = SIGN[side] * rest.half_width
    swing_foot(sc, i, t0, t0 + step, (0.0, y), (length, y), 0.05)
    t_back = sc.duration - 0.3 - step
    swing_foot(sc, i, t_back, t_back + step, (length, y), (0.0, y), 0.05)
    # pelvis: toward the front foot while it is planted forward, then down
    fwd = envelope(t, t0 + step * 0.5, t_back + step * 0.5, 0.5)
    sc.pelvis[:, 0] += 0.4 * length * fwd
    sc.pelvis[:, 1] += 0.1 * y * fwd
    sink = envelope(t, t0 + step, t_back, 0.7)
    sc.pelvis[:, 2] -= depth * sink
    for s2 in SIDES:
        sc.arm_pose(s2, sink, pitch=-0.2, roll=0.25, elbow=1.2)
    return sc, {"side": side}


def cat_kick(rng, rest, state, short):
    i = int(rng.integers(2))
    side = SIDES[i]
    f, speed = _speed(rng, 0.8, 1.3)
    shift = 0.6
    t0 = 0.2 + shift
    kick = rng.uniform(0.6, 0.9) / f
    dur = t0 + kick + shift + 0.3
    sc = Script(rest, state, dur)
    t = sc.t
    _one_leg(sc, i, 0.1, sc.duration - 0.1, shift)
    reach, height = rng.uniform(0.25, 0.4), rng.uniform(0.15, 0.3)
    w = bump(t, t0, t0 + kick)
    sc.feet[:, i, 0] += reach * w
    sc.feet[:, i, 2] += height * w
    sc.feet_rpy[:, i, 1] += -0.35 * w  # toes up as the foot swings forward
    sc.contact[(t > t0) & (t < t0 + kick), i] = False
    for s2 in SIDES:
        sc.arm_pose(s2, envelope(t, 0.1, sc.duration - 0.1, shift), roll=0.45, elbow=1.2)
    return sc, {"side": side, "speed": speed, "high": height > 0.24}


def cat_balance_one_leg(rng, rest, state, short):
    i = int(rng.integers(2))
    side = SIDES[i]  # the lifted foot
    shift = 0.7
    hold = rng.uniform(1.0, 3.5) if not short else rng.uniform(0.8, 1.5)
    lift_t = 0.6
    dur = 0.2 + 2 * shift + 2 * lift_t + hold
    sc = Script(rest, state, dur)
    t = sc.t
    _one_leg(sc, i, 0.1, sc.duration - 0.1, shift)
    t0, t1 = 0.1 + shift, sc.duration - 0.1 - shift
    w = envelope(t, t0, t1, lift_t)
    mode = ["front", "back", "up"][int(rng.integers(3))]
    dx, dz = {"front": (0.15, 0.18), "back": (-0.15, 0.15), "up": (0.05, 0.25)}[mode]
    sc.feet[:, i, 0] += dx * w
    sc.feet[:, i, 2] += dz * rng.uniform(0.8, 1.2) * w
    sc.contact[(t > t0) & (t < t1), i] = False
    arms = rng.random() < 0.6
    for s2 in SIDES:
        if arms:
            sc.arm_pose(s2, envelope(t, 0.1, sc.duration - 0.1, shift), pitch=-0.1, roll=1.3, elbow=1.5)
    return sc, {"side": "left" if side == "right" else "right", "lifted": side, "arms_out": arms}


def _jump(rng, rest, state, short, forward: bool):
    reps = _reps(rng, 1, 3, short) if not forward else _reps(rng, 1, 2, short)
    crouch_t, flight_min = 0.45, 0.22
    flight = rng.uniform(flight_min, 0.32)
    land_t = 0.45
    cycle = crouch_t + flight + land_t
    dur = 0.3 + reps * cycle + 0.4
    sc = Script(rest, state, dur)
    t = sc.t
    depth = rng.uniform(0.08, 0.14)
    dist = rng.uniform(0.2, 0.45) if forward else 0.0
    apex = G * flight ** 2 / 8
    x_off = 0.0
    for r in range(reps):
        c0 = 0.3 + r * cycle
        takeoff, touchdown = c0 + crouch_t, c0 + crouch_t + flight
        # crouch before take-off and absorb after landing
        sc.pelvis[:, 2] -= depth * bump(t, c0, takeoff + 0.04)
        sc.pelvis[:, 2] -= depth * bump(t, touchdown - 0.04, touchdown + land_t)
        fl = (t > takeoff) & (t < touchdown)
        s = np.clip((t - takeoff) / flight, 0, 1)
        height = 4 * apex * s * (1 - s)  # ballistic apex = g t^2 / 8
        sc.pelvis[:, 2] += height
        sc.feet[:, :, 2] += (height * 0.9)[:, None]  # legs tuck a little in the air
        # forward travel: pelvis and feet move together during flight, then stay
        moved = x_off + dist * np.clip((t - takeoff) / flight, 0, 1)
        sc.pelvis[:, 0] = np.where(t > takeoff, moved, sc.pelvis[:, 0])
        sc.feet[:, :, 0] = np.where((t > takeoff)[:, None], moved[:, None], sc.feet[:, :, 0])
        sc.contact[fl] = False
        x_off += dist
        for s2 in SIDES:
            sc.add_upper(f"{s2}_shoulder_pitch", 0.5 * bump(t, c0, takeoff) - 0.9 * bump(t, takeoff - 0.1, touchdown + 0.1))
    sc.pelvis[:, 0] = smooth_series(sc.pelvis[:, 0], 1.0) if forward else sc.pelvis[:, 0]
    sc.end_local = (x_off, 0.0, 0.0)
    params = {"reps": reps}
    if forward:
        params["distance"] = x_off
    return sc, params


def cat_jump_in_place(rng, rest, state, short):
    return _jump(rng, rest, state, short, False)


def cat_jump_forward(rng, rest, state, short):
    return _jump(rng, rest, state, short, True)


# The categories of the first corpus, in the order the corpus builder draws them from (do not reorder: a clip's
# category is drawn by index into this list from the clip's own random stream, see motiongen/data/corpus.py).
BASE_CATEGORIES = tuple(name[4:] for name in list(globals()) if name.startswith("cat_"))


# -- curved walks and walking turns (issue 27) -------------------------------------------------------------
# Walking along a path made of straight lines and circular arcs: each footstep lands on the path at a fixed arc
# length past the other foot (the last one closes the stance), offset sideways by the stance half-width and turned
# with the path's heading, so a planted foot never moves and the body's heading follows the path. Quarter and half
# circles (walk_curve), a whole circle (walk_circle) and a walk with a corner in it (walk_turn), to either side
# (left = counterclockwise seen from above, yaw increasing).

# The share of a curved-walk swing at each end in which the foot only rises or sinks (see swing_foot): with the
# lowest lift, 4 cm, the foot is 5 mm up (the stance threshold of motiongen/data/stats.py) before it moves.
SWING_LEAD = 0.15


def path_pose(segments, u: float) -> tuple[float, float, float]:
    """(fwd, left, yaw) at arc length u along `segments`, each ("line", length) or ("arc", radius, angle, s) with
    s = +1 turning left, -1 right; starts at the origin facing +x."""
    x = y = yaw = 0.0
    for seg in segments:
        if u <= 0:
            break
        if seg[0] == "line":
            d = min(u, seg[1])
            x, y = x + d * np.cos(yaw), y + d * np.sin(yaw)
        else:
            _, r, ang, s = seg
            d = min(u, r * ang)
            cx, cy = x - s * r * np.sin(yaw), y + s * r * np.cos(yaw)  # the circle's centre, on the turning side
            yaw = yaw + s * d / r
            x, y = cx + s * r * np.sin(yaw), cy - s * r * np.cos(yaw)
        u -= d
    return float(x), float(y), float(yaw)


def path_length(segments) -> float:
    return float(sum(seg[1] if seg[0] == "line" else seg[1] * seg[2] for seg in segments))


def _path_walk(rng, rest, state, short, segments, step_range=(0.2, 0.3), max_duration=9.5, speed=(0.8, 1.25)):
    """Walk `segments` (see path_pose) with alternating steps; returns (Script, params without the path's own)."""
    f, speed_word = _speed(rng, *speed)
    step_time = rng.uniform(0.4, 0.6) / f
    double = rng.uniform(0.08, 0.16) / f
    hw, sp = rest.half_width, rest.splay
    total = path_length(segments)
    n = max(3, int(round(total / rng.uniform(*step_range))) + 1)  # n - 1 equal steps along the path, then close
    lead_in, tail = 0.4, 0.5
    per = step_time + double
    if lead_in + n * per + tail > max_duration:  # a long path: a quicker cadence, never under 0.45 s a step
        scale = max((max_duration - lead_in - tail) / (n * per), 0.45 / per)
        step_time, double, per = step_time * scale, double * scale, per * scale
    d = total / (n - 1)
    first = int(rng.integers(2))
    plan, at = [], [0.0, 0.0]
    for k in range(n):
        i = (first + k) % 2
        at[i] = at[1 - i] + d if k < n - 1 else at[1 - i]
        x, y, yaw = path_pose(segments, at[i])
        ly = SIGN[SIDES[i]] * hw
        plan.append((i, x - np.sin(yaw) * ly, y + np.cos(yaw) * ly, yaw + SIGN[SIDES[i]] * sp))
    sc = Script(rest, state, lead_in + n * per + tail)
    _steps(sc, plan, lead_in, step_time, double, rng.uniform(0.04, 0.08), lead=SWING_LEAD)
    pelvis_follow_feet(sc, sway=rng.uniform(0.35, 0.6), sigma=0.12 * FPS)
    t = sc.t
    active = envelope(t, 0.1, sc.duration - 0.1, 0.4)
    sc.pelvis[:, 2] -= rng.uniform(0.0, 0.02) * active
    sc.arm_swing(np.pi * (t - lead_in) / per, rng.uniform(0.15, 0.4) * active)
    sc.end_local = path_pose(segments, total)
    return sc, {"steps": n, "distance": total, "speed": speed_word}


def _walk_curve(rng, rest, state, short, s):
    quarter = rng.random() < 0.5 or short
    angle, radius = (90, rng.uniform(0.7, 1.5)) if quarter else (180, rng.uniform(0.5, 0.9))
    sc, params = _path_walk(rng, rest, state, short, [("arc", radius, np.deg2rad(angle), s)])
    return sc, {**params, "angle": angle, "arc": "quarter" if quarter else "half", "radius": radius}


def _walk_circle(rng, rest, state, short, s):
    radius = rng.uniform(0.4, 0.55)
    sc, params = _path_walk(rng, rest, state, short, [("arc", radius, 2 * np.pi, s)], step_range=(0.26, 0.32),
                            speed=(1.0, 1.25))
    return sc, {**params, "angle": 360, "radius": radius}


def _walk_turn(rng, rest, state, short, s):
    angle = int(rng.choice([45, 90, 90, 90, 135]))
    before = rng.uniform(0.3, 0.8) if not short else rng.uniform(0.2, 0.4)
    after = rng.uniform(0.3, 0.8) if not short else rng.uniform(0.2, 0.4)
    radius = rng.uniform(0.35, 0.5)
    sc, params = _path_walk(rng, rest, state, short,
                            [("line", before), ("arc", radius, np.deg2rad(angle), s), ("line", after)],
                            step_range=(0.22, 0.28))
    return sc, {**params, "angle": angle}


# left: counterclockwise (s = +1), right: clockwise (s = -1)
for _name, _walk in (("walk_curve", _walk_curve), ("walk_circle", _walk_circle), ("walk_turn", _walk_turn)):
    for _side, _s in (("left", 1.0), ("right", -1.0)):
        globals()[f"cat_{_name}_{_side}"] = partial(_walk, s=_s)
del _name, _walk, _side, _s


CATEGORIES = {name[4:]: fn for name, fn in list(globals().items()) if name.startswith("cat_")}
# The categories added after the first corpus. The corpus builder gives them only to the clips that its separate
# stream picks (NEW_CATEGORY_RATE of them), so every other clip is drawn, scripted and described as before.
NEW_CATEGORIES = tuple(c for c in CATEGORIES if c not in BASE_CATEGORIES)
# One share per category: the new ones as frequent as the old ones on average.
NEW_CATEGORY_RATE = len(NEW_CATEGORIES) / len(CATEGORIES)
JUMP_CATEGORIES = ("jump_in_place", "jump_forward")  # both feet leave the floor (the tracker's harder class)
