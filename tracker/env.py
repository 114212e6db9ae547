"""Batched MuJoCo environment: the G1 tracking a reference motion (MuJoCo-Playground style: config, reset, step).

- Physics: Playground's feet-only G1, `sim_dt` physics steps, `ctrl_dt` control (50 Hz) with the model's PD
  position actuators. All N environments advance in one call on `threads` cores (the C thread pool releases the
  GIL): `stepper: rollout` runs `mujoco.rollout` from the state rows and copies every substep's state out;
  `stepper: batch` runs a `mujoco.batch.Batch` whose state rows `self.state` is a live view of, so nothing is
  copied in or out. Both give the same physics bit for bit (the batch's solver warm start is cleared before every
  control step, as `mujoco.rollout` starts each call from a state without one). `stepper: warp` runs the same step
  batched on MuJoCo Warp (the GPU backend, tracker/warp_stepper.py), all else unchanged. Keypoints, foot forces and
  velocities come back as sensor data (sensors added to the model via MjSpec), so no per-environment Python runs
  in the step.
- Actions: residuals around the reference, q_target = q_ref(t+1) + s * a, with s per joint (see `action_scales`).
- Observations (dict of float32 arrays): "actor" (proprioception + goal for a few future frames) and "critic"
  (actor + privileged state: root linear velocity, foot contact forces, randomisation parameters, phase).
- Episodes: reference-state initialisation at a random phase of a clip drawn by failure frequency (SMILE);
  termination on a fall, and on tracking errors as configured: the global keypoint error (second round) or
  BeyondMimic's anchor height, anchor tilt and end-effector height errors (third round); time-out at the clip's end.
- Rewards (tracker/rewards.py) read `physics_state()`, which also places the reference pose at the robot's pelvis
  and heading (anchored_ref_keypoints: BeyondMimic's anchor-relative body targets).
- Domain randomisation: a pool of model copies with scaled foot friction, link masses and actuator strength,
  one drawn per episode; random pushes as root velocity kicks.
"""
from __future__ import annotations

import copy
import time
from dataclasses import dataclass

import mujoco
import numpy as np
from mujoco import batch as mj_batch
from mujoco import rollout as mj_rollout

from motiongen.core.errors import MotionGenError
from motiongen.core.robot import G1Kinematics, NUM_JOINTS, SITE_PREFIX, load_g1_spec, quat_to_mat
from motiongen.core.skeleton import KEYPOINT_NAMES, NUM_KEYPOINTS
from motiongen.core.training import build_config, config_to_dict, option
from tracker import rewards as R
from tracker.motion_lib import MotionLibrary, yaw_of

@dataclass
class TerminationConfig:
    min_pelvis_height: float = option(0.4, "m; also allowed below when the reference itself is lower (squat)")
    pelvis_height_margin: float = option(0.15, "m below a low reference pelvis before it counts as a fall")
    max_tilt_deg: float = option(60.0, "torso tilt beyond the reference's own tilt")
    ground_contact_height: float = option(0.05, "a non-foot keypoint this close to the floor touches it")
    max_keypoint_error: float = option(0.25, "mean keypoint error (m) that ends an episode; <= 0 disables")
    # BeyondMimic's terminations (issue 25): on the anchor's height and tilt and the end effectors' heights, not on
    # the global keypoint error, so that a robot a little behind its reference is not cut short. 0 disables each.
    max_anchor_height_error: float = option(0.0, "|pelvis z - reference pelvis z| (m) that ends an episode")
    max_anchor_gravity_error: float = option(0.0, "|torso up-axis z - reference's| (projected gravity) that ends "
                                                  "an episode (BeyondMimic 0.8)")
    max_end_effector_height_error: float = option(0.0, "largest |z - reference z| of the end_effectors (m) that "
                                                       "ends an episode")
    end_effectors: list = option(["left_ankle", "right_ankle", "left_hand", "right_hand"],
                                 "keypoints max_end_effector_height_error checks (BeyondMimic: ankles and wrists)")


@dataclass
class TrackingRewardConfig:
    weights: dict = option({"joint_pos": 0.3, "joint_vel": 0.05, "keypoints": 0.3, "root_pos": 0.15,
                            "root_ori": 0.2, "stumble": -0.05, "slip": -0.1, "foot_orientation": -0.05,
                            "action_rate": -0.002, "torque": -1.0e-5, "power": -5.0e-5},
                           "reward term -> weight (open keys: the terms of tracker/rewards.py; 0 turns one off)")
    params: dict = option({"joint_pos": {"sigma": 0.2}, "joint_vel": {"sigma": 1.0}, "keypoints": {"sigma": 0.1},
                           "root_pos": {"sigma": 0.3}, "root_ori": {"sigma": 0.4}, "stumble": {"force": 100.0},
                           "slip": {"contact_force": 5.0}}, "reward term -> its kernel parameters (open keys)")


@dataclass
class RandomizationConfig:
    enabled: bool = option(True, "domain randomisation on")
    pool_size: int = option(64, "model copies with drawn parameters (one per episode)")
    friction: list = option([0.8, 1.2], "foot friction scale range")
    mass: list = option([0.8, 1.2], "link mass scale range")
    strength: list = option([0.8, 1.2], "actuator strength scale range")
    push_interval_s: list = option([3.0, 8.0], "seconds between pushes (range)")
    push_velocity: float = option(0.5, "push: root velocity kick, m/s uniform in [-v, v] on x and y")


@dataclass
class SamplingConfig:
    alpha: float = option(1.0, "SMILE: failure-frequency exponent of the clip sampling")
    eps: float = option(0.1, "SMILE: floor of every clip's weight")
    eta: float = option(0.99, "SMILE: decay of the failure statistics")
    # Within a clip, where an episode starts (BeyondMimic's adaptive sampling): clips are cut into bins of bin_s
    # seconds; a bin's weight is its decayed fall rate plus bin_eps, and a fall also credits the bin before it
    # (x bin_lambda), because what makes the robot fall starts before the fall. 0 = uniform random start.
    bin_s: float = option(0.0, "time-bin length (s) of failure-based start sampling; 0 turns it off")
    bin_eps: float = option(0.1, "floor of every time bin's weight")
    bin_lambda: float = option(0.8, "share of a bin's falls credited to the bin before it")
    # Across sources (corpora: scripted, IK references, real), failure-based weights drift to whichever source
    # fails most and the others are forgotten: each source keeps at least this share of the sampling mass.
    source_floor: float = option(0.0, "least share of clip-sampling mass per source corpus (0 = off)")
    # Within a corpus the same drift happens between categories: on the real corpus the failing runs took 46% of
    # the samples and the walks fell to 3% (uniform: 6%), and the held-out walks went 4/6 -> 0/6 (issue 25). So a
    # category keeps at least category_floor x its uniform share (its share of the clips): failure-based weights
    # may add mass to a category, never starve it below that (1 would leave nothing to add: uniform categories).
    category_floor: float = option(0.0, "least share of clip-sampling mass per category, as a multiple of its share "
                                        "of the clips (0 = off; 0.8: 20% of the mass follows the failures freely)")
    # The acceptance weighs some categories above their clip counts (walks and walking turns >= 90%, issue 25),
    # and they are a twentieth of the clips: these categories keep at least the named share of the mass (replacing
    # category_floor for them).
    category_min_share: dict | None = option(None, "least share of clip-sampling mass for named categories, "
                                            "{category: share} (absolute; overrides category_floor for them)")


@dataclass
class AssistConfig:
    # An assistive-force curriculum (Yu, Turk & Liu 2018, "Learning symmetric and low-energy locomotion"): early in
    # training a virtual force and torque on the pelvis pull it toward the reference, so episodes last and the
    # policy sees whole clips; the trainer's assist_schedule anneals its scale to 0. Applied as a velocity change
    # of the free joint at each control step (like the pushes), so every stepper supports it. Evaluation never
    # sets the scale: it is 0 there.
    pos_kp: float = option(100.0, "1/s^2: pelvis acceleration per metre of error to the reference pelvis, scale 1")
    pos_kd: float = option(20.0, "1/s: pelvis acceleration per m/s of velocity error to the reference's, scale 1")
    rot_kp: float = option(100.0, "1/s^2: angular acceleration per radian of pelvis orientation error, scale 1")
    rot_kd: float = option(20.0, "1/s: angular acceleration per rad/s of pelvis angular velocity, scale 1")
    max_lin_acc: float = option(20.0, "m/s^2: cap of the assist's linear acceleration (before the scale)")
    max_ang_acc: float = option(40.0, "rad/s^2: cap of the assist's angular acceleration (before the scale)")


@dataclass
class ObsScalesConfig:
    joint_vel: float = option(0.05, "")
    ang_vel: float = option(0.25, "")
    lin_vel: float = option(0.5, "")
    force: float = option(0.005, "")


@dataclass
class EnvConfig:
    num_envs: int = option(256, "parallel environments")
    threads: int = option(2, "physics thread pool (cores)")
    stepper: str = option("rollout", "rollout: mujoco.rollout from the state rows every control step; batch: a "
                                     "mujoco.batch.Batch that holds the state rows (no copies; same physics bit for "
                                     "bit); warp: MuJoCo Warp on warp_device (GPU backend, the gpu extra; float32)")
    warp_device: str = option("cuda", "stepper warp: Warp device (cuda, cuda:N, or cpu for tests)")
    warp_nconmax: int = option(0, "stepper warp: contacts allocated per world (0: MuJoCo Warp's default)")
    warp_njmax: int = option(0, "stepper warp: constraint rows allocated per world (0: 160, tracker.warp_stepper)")
    warp_graph: bool = option(True, "stepper warp: run a control step's substeps as one CUDA graph (GPU only)")
    batch_persistent: bool = option(False, "stepper batch: one MjData per environment (persistent=True) instead of "
                                           "one per thread; same results, ~0.3 MB more per environment")
    gains: str = option("model", "PD gains: model (the MJCF's: kp 75, ankle pitch 20, ankle roll 2; no kd), stiff "
                                 "(kp 300 / kd 5 on hips, knees, ankles and waist, 40 / 1 elsewhere, implicitfast; "
                                 "the servo set of issue 13's pilots, within the MJCF torque limits) or armature "
                                 "(BeyondMimic's: kp, kd from each motor's armature at 10 Hz, damping ratio 2; "
                                 "ankle roll 28.5 instead of 2; implicitfast) or ankles (the MJCF's, the ankles' "
                                 "from armature: 28.5 / 1.81 on pitch and roll; implicitfast)")
    sim_dt: float = option(0.004, "physics step (0.005 diverges on some reference-state starts)")
    ctrl_dt: float = option(0.02, "control step (50 Hz)")
    action_scale: float = option(0.25, "q_target = q_ref + s * a (see action_scale_mode)")
    action_scale_mode: str = option("effort", "effort: s_j = action_scale * effort_limit_j / kp_j (BeyondMimic), "
                                              "capped at max_action_scale; uniform: s_j = action_scale")
    max_action_scale: float = option(1.0, "cap of s_j (rad)")
    action_clip: float = option(10.0, "actions are clipped to [-c, c]")
    future_steps: list = option([1, 2, 5, 10], "reference frames ahead in the actor's goal")
    max_episode_s: float = option(10.0, "episode time-out")
    # Reset height: when the reference's lowest foot point is within init_snap_height of the floor (a stance,
    # not the flight phase of a jump), the root is shifted so that this point starts init_foot_clearance above
    # the floor: reference feet float a few mm above it or dip into it, and the robot would drop or pop out.
    init_foot_clearance: float = option(0.0, "m above the floor of the lowest foot point at a reset in a stance")
    init_snap_height: float = option(0.03, "a reference foot this close to the floor is snapped to it at a reset")
    random_start: bool = option(True, "episodes start at a random phase of their clip")
    # The goal's reference keypoints sit relative to the robot's pelvis as they are in the world, so they carry the
    # global drift, which the policy steers by (the same network fed drift-free, anchor-relative goals fell on 25 of
    # 30 val clips it tracks otherwise; issue 25). Far behind its reference, a robot would be asked to lunge: cap
    # the horizontal drift the goal carries (0: no cap, the second round's goal).
    # The actor's observation is one frame: without its own linear velocity it cannot tell standing from moving at
    # 1 m/s, which is what foot placement depends on (mjlab's and BeyondMimic's actors read base_lin_vel, from a
    # state estimator on the robot, with +-0.5 m/s noise in training).
    actor_critic_terms: list = option([], "critic observation terms the actor also reads (e.g. [lin_vel]); they "
                                          "follow the actor's own terms")
    actor_obs_noise: dict = option({}, "actor term -> half-width of uniform noise added to it in training (the "
                                       "term's units before its obs_scales; e.g. {lin_vel: 0.5} m/s)")
    max_goal_drift: float = option(0.0, "m: the reference pelvis' horizontal offset from the robot's that the goal "
                                        "carries is clipped to this norm (0: not clipped)")
    termination: TerminationConfig = option(TerminationConfig, "")
    reward: TrackingRewardConfig = option(TrackingRewardConfig, "")
    randomization: RandomizationConfig = option(RandomizationConfig, "")
    sampling: SamplingConfig = option(SamplingConfig, "")
    obs_scales: ObsScalesConfig = option(ObsScalesConfig, "")
    assist: AssistConfig = option(AssistConfig, "gains of the assistive pelvis force; its scale is env.assist_scale "
                                                "(set by the trainer's assist_schedule; 0, off, unless set)")


DEFAULT_ENV_CONFIG: dict = config_to_dict(EnvConfig())

_KEEP_SENSORS = {"upvector_torso", "left_foot_global_linvel", "right_foot_global_linvel", "left_foot_upvector",
                 "right_foot_upvector"}
# Non-foot keypoints: any of them touching the floor is a fall.
_BODY_KP = np.array([i for i, n in enumerate(KEYPOINT_NAMES) if not n.endswith(("ankle", "toe"))])


def merge_config(base: dict | None, override: dict | None) -> dict:
    """The env config `base` with `override` merged in (nested sections key by key), over EnvConfig's defaults ->
    a new dict. A key EnvConfig does not have is a MotionGenError (reward weights and params are open)."""
    return config_to_dict(build_config(EnvConfig, base, override, source="env config"))


def build_sim_spec(sim_dt: float) -> mujoco.MjSpec:
    """Playground feet-only G1 + keypoint sites + sensors the tracker reads (keypoint positions, foot contact
    forces in the world frame)."""
    spec = load_g1_spec(sim=True)
    spec.option.timestep = sim_dt
    # Drop Playground's sensors we do not read: the accelerometers and force sensors would make every substep
    # run the post-constraint RNE pass.
    for s in list(spec.sensors):
        if s.name not in _KEEP_SENSORS:
            spec.delete(s)
    # Visual meshes never collide here (feet-only model; masses come from <inertial>), but they make each model
    # copy of the randomisation pool ~80 MB: drop them (rendering uses the Menagerie model).
    for g in list(spec.geoms):
        if g.type == mujoco.mjtGeom.mjGEOM_MESH:
            spec.delete(g)
    for mesh in list(spec.meshes):
        spec.delete(mesh)
    for name in KEYPOINT_NAMES:
        spec.add_sensor(name="kpos_" + name, type=mujoco.mjtSensor.mjSENS_FRAMEPOS,
                        objtype=mujoco.mjtObj.mjOBJ_SITE, objname=SITE_PREFIX + name)
    for side in ("left", "right"):
        s = spec.add_sensor(name=f"{side}_foot_contact_force", type=mujoco.mjtSensor.mjSENS_CONTACT,
                            objtype=mujoco.mjtObj.mjOBJ_GEOM, objname=f"{side}_foot",
                            reftype=mujoco.mjtObj.mjOBJ_GEOM, refname="floor")
        s.intprm[0] = 2  # data: force
        s.intprm[1] = 3  # reduce: net force over all contacts (global frame)
        s.intprm[2] = 1
    return spec


# Stiffer servos (issue 13): the joints that hold the robot up (hips, knees, ankles, waist) and the rest.
STIFF_GAINS = {"support": (300.0, 5.0), "other": (40.0, 1.0)}
_SUPPORT_JOINTS = ("hip", "knee", "ankle", "waist")


# BeyondMimic's / mjlab's G1 servos: each joint a critically over-damped second-order system about its motor's
# reflected inertia (the MJCF's armature): natural frequency 10 Hz, damping ratio 2.
ARMATURE_FREQ_HZ, ARMATURE_DAMPING_RATIO = 10.0, 2.0


def armature_gains(m: mujoco.MjModel) -> np.ndarray:
    """(nu, 2) kp, kd per actuator: kp = armature * w^2, kd = 2 * zeta * armature * w (w = 2 pi 10 Hz): hip pitch 40.2
    / 2.56, hip roll and knee 99.1 / 6.31, ankles 28.5 / 1.81, shoulders 14.3 / 0.91 (shared field facts)."""
    w = 2 * np.pi * ARMATURE_FREQ_HZ
    arm = np.array([m.dof_armature[m.jnt_dofadr[int(m.actuator_trnid[i, 0])]] for i in range(m.nu)])
    return np.stack([arm * w * w, 2 * ARMATURE_DAMPING_RATIO * arm * w], axis=1)


def apply_gains(m: mujoco.MjModel, gains: str) -> None:
    """Set the position actuators' kp (gainprm[0] = -biasprm[1]) and kd (-biasprm[2]) of `m` in place."""
    if gains == "model":
        return
    if gains == "stiff":
        table = []
        for i in range(m.nu):
            joint = m.joint(int(m.actuator_trnid[i, 0])).name
            table.append(STIFF_GAINS["support" if any(k in joint for k in _SUPPORT_JOINTS) else "other"])
        table = np.array(table)
    elif gains == "armature":
        table = armature_gains(m)
    elif gains == "ankles":
        # the MJCF's servos but the ankles' from their armature (issue 25): with the MJCF's ankle roll (kp 2, its
        # range +-0.26 rad) the policy's ankle-roll torque stays under 2% of the motor's 50 N.m on real walks
        # while its ankle-roll actions saturate (p95 |a| 2.5-4.6)
        table = np.array([[m.actuator_gainprm[i, 0], -m.actuator_biasprm[i, 2]] for i in range(m.nu)])
        ankles = [i for i in range(m.nu) if "ankle" in m.joint(int(m.actuator_trnid[i, 0])).name]
        table[ankles] = armature_gains(m)[ankles]
    else:
        raise MotionGenError(f"unknown gains {gains!r} (model, stiff, armature or ankles)")
    for i, (kp, kd) in enumerate(table):
        m.actuator_gainprm[i, 0], m.actuator_biasprm[i, 1], m.actuator_biasprm[i, 2] = kp, -kp, -kd
    m.opt.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST  # damping in the actuators: Euler goes unstable


# ---------------------------------------------------------------------------------------------- observation terms
@dataclass(frozen=True)
class ObservationTerm:
    """One named part of the tracker's observation: `build(env, frame)` -> (N, size) float64, where `frame` holds
    what the terms share (TrackingEnv._observation_frame). Adding an observation is one entry of
    OBSERVATION_TERMS; a policy checkpoint records the layout it was trained with (obs_layout)."""

    name: str
    group: str  # "actor": seen by the actor (and the critic); "critic": privileged, the critic's only
    build: object


def _goal(env, f) -> np.ndarray:
    """Per future frame (env.future): reference joints - stand, its keypoints in the pelvis frame, its root height,
    sin/cos of its heading relative to the robot's."""
    ml, fidx, N = f["ml"], f["future_idx"], f["N"]
    dyaw = ml.root_yaw[fidx] - yaw_of(f["state"][:, 4:8])
    ref_q, ref_z = ml.joint_pos[fidx] - f["stand"], ml.root_pos[fidx, 2:3]
    goal = []
    for k in range(len(env.future)):
        goal += [ref_q[k], f["future_kp_local"][k].reshape(N, -1), ref_z[k], np.sin(dyaw[k])[:, None],
                 np.cos(dyaw[k])[:, None]]
    return np.concatenate(goal, axis=1)


def _lin_vel(env, f) -> np.ndarray:
    v0 = f["v0"]
    return np.einsum("nij,nj->ni", f["R"].transpose(0, 2, 1), f["state"][:, v0:v0 + 3]) * f["scales"]["lin_vel"]


OBSERVATION_TERMS: tuple[ObservationTerm, ...] = (
    # the actor's: proprioception and the goal
    ObservationTerm("gravity", "actor", lambda env, f: -f["R"][:, 2, :]),  # R^T (0, 0, -1)
    ObservationTerm("ang_vel", "actor",  # free-joint angular velocity, pelvis frame (= gyro)
                    lambda env, f: f["state"][:, f["v0"] + 3:f["v0"] + 6] * f["scales"]["ang_vel"]),
    ObservationTerm("joint_pos", "actor", lambda env, f: f["state"][:, env.qadr] - f["stand"]),
    ObservationTerm("joint_vel", "actor", lambda env, f: f["state"][:, env.vadr] * f["scales"]["joint_vel"]),
    ObservationTerm("last_action", "actor", lambda env, f: env.action),
    ObservationTerm("goal", "actor", _goal),
    # the critic's privileged state
    ObservationTerm("lin_vel", "critic", _lin_vel),
    ObservationTerm("foot_force", "critic", lambda env, f: env.foot_force.reshape(f["N"], 6) * f["scales"]["force"]),
    ObservationTerm("randomization", "critic", lambda env, f: env.pool_params[env.model_idx]),
    ObservationTerm("phase", "critic",
                    lambda env, f: (f["steps"] / np.maximum(f["ml"].length[env.clip] - 1, 1))[:, None]),
    ObservationTerm("ref_joint_vel", "critic", lambda env, f: f["ml"].joint_vel[f["idx"]] * f["scales"]["joint_vel"]),
    ObservationTerm("height_error", "critic", lambda env, f: f["root_pos"][:, 2:3] - f["ml"].root_pos[f["idx"], 2:3]),
)


def floor_group_shares(w: np.ndarray, group: np.ndarray, floor) -> np.ndarray:
    """Probabilities `w` (sum 1) rescaled within groups so that every group's share is at least `floor` (one
    number, or one per group; their sum at most 1); groups above it keep their relative shares. Within a group the
    weights keep their ratios."""
    share = np.bincount(group, weights=w)
    floor = np.broadcast_to(np.asarray(floor, dtype=np.float64), share.shape)
    low = share < floor
    for _ in range(len(share)):  # raising some groups lowers the others, which may then fall below the floor
        rest = share[~low].sum()
        target = np.where(low, floor, share * (1.0 - floor[low].sum()) / rest if rest > 0 else floor)
        if ((low | (target < floor)) == low).all():
            break
        low |= target < floor
    out = w * (target / np.maximum(share, 1e-300))[group]
    return out / out.sum()


class TrackingEnv:
    """N G1 environments tracking clips of a MotionLibrary. NumPy in, NumPy out."""

    def __init__(self, cfg: dict | None, motions: MotionLibrary, num_envs: int | None = None, seed: int = 0,
                 randomize: bool | None = None):
        self.cfg = merge_config(DEFAULT_ENV_CONFIG, cfg)
        unknown = [n for n in self.cfg["termination"]["end_effectors"] if n not in KEYPOINT_NAMES]
        if unknown:
            raise MotionGenError(f"termination.end_effectors: unknown keypoints {unknown} (known: {KEYPOINT_NAMES})")
        # the end effectors' keypoint indices, in KEYPOINT_NAMES order
        self.end_effectors = np.array([i for i, n in enumerate(KEYPOINT_NAMES)
                                       if n in self.cfg["termination"]["end_effectors"]], dtype=np.int64)
        c = self.cfg
        self.num_envs = int(num_envs or c["num_envs"])
        self.motions = motions
        self.rng = np.random.default_rng(seed)
        self.ctrl_dt = float(c["ctrl_dt"])
        self.n_substeps = int(round(self.ctrl_dt / c["sim_dt"]))
        if self.n_substeps < 1 or abs(self.n_substeps * c["sim_dt"] - self.ctrl_dt) > 1e-9:
            raise MotionGenError(f"ctrl_dt {self.ctrl_dt} must be a multiple of sim_dt {c['sim_dt']}")
        if abs(motions.rate * self.ctrl_dt - 1.0) > 1e-9:
            raise MotionGenError(f"motion library at {motions.rate} Hz but control at {1 / self.ctrl_dt} Hz")
        self.model = build_sim_spec(c["sim_dt"]).compile()
        m = self.model
        apply_gains(m, c["gains"])
        self.kin = G1Kinematics(m)
        self.qadr = self.kin.qpos_adr + 1  # +1: the state vector starts with time
        self.vadr = self.kin.dof_adr + 1 + m.nq
        self.nstate = mujoco.mj_stateSize(m, mujoco.mjtState.mjSTATE_FULLPHYSICS)
        assert self.nstate == 1 + m.nq + m.nv + m.na, "unexpected MuJoCo state layout"
        self.sens = {mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_SENSOR, i): slice(m.sensor_adr[i], m.sensor_adr[i] + m.sensor_dim[i])
                     for i in range(m.nsensor)}
        self.kp_slice = slice(self.sens["kpos_pelvis"].start, self.sens["kpos_right_hand"].stop)
        self.kp_gain = m.actuator_gainprm[:, 0].copy()
        self.effort = m.jnt_actfrcrange[self.kin.joint_ids, 1].copy()
        self.action_scale = self._action_scales()
        self.future = np.asarray(c["future_steps"], dtype=np.int64)
        self.max_goal_drift = float(c["max_goal_drift"])
        self.max_episode_length = int(round(c["max_episode_s"] / self.ctrl_dt))
        self.randomize = bool(c["randomization"]["enabled"] if randomize is None else randomize)
        self._build_model_pool()
        self.threads = int(c["threads"])
        self.stepper = str(c["stepper"])
        N = self.num_envs
        self._roll = self._batch = self._warp = None
        if self.stepper == "rollout":
            self._roll = mj_rollout.Rollout(nthread=self.threads if self.threads > 1 else 0)
            self.state = np.zeros((N, self.nstate))  # mjSTATE_FULLPHYSICS rows
            self._state_out = np.zeros((N, self.n_substeps, self.nstate))
        elif self.stepper == "batch":
            self._init_batch(N)
        elif self.stepper == "warp":
            from tracker.warp_stepper import WarpStepper  # the gpu extra, imported only when asked for

            self.state = np.zeros((N, self.nstate))
            self._warp = WarpStepper(self.pool, N, self.n_substeps, device=str(c["warp_device"]),
                                     nconmax=int(c["warp_nconmax"]), njmax=int(c["warp_njmax"]),
                                     graph=bool(c["warp_graph"]))
        else:
            raise MotionGenError(f"unknown stepper {self.stepper!r} (rollout, batch or warp)")
        self._datas = [mujoco.MjData(m) for _ in range(max(1, self.threads))]
        # Buffers
        self._sens_out = np.zeros((N, self.n_substeps, m.nsensordata))
        self.sensordata = np.zeros((N, m.nsensordata))
        self._ctrl = np.zeros((N, self.n_substeps, m.nu))
        self.foot_force = np.zeros((N, 2, 3))
        self.clip = np.zeros(N, dtype=np.int64)
        self.t0 = np.zeros(N, dtype=np.int64)
        self.episode_length_buf = np.zeros(N, dtype=np.int64)
        self.action = np.zeros((N, NUM_JOINTS))
        self.last_action = np.zeros((N, NUM_JOINTS))
        self.q_target = np.zeros((N, NUM_JOINTS))
        self.model_idx = np.zeros(N, dtype=np.int64)
        self.next_push = np.zeros(N, dtype=np.int64)
        # Clip sampling by failure frequency (SMILE): rho_i <- eta rho_i + fail fraction of this round.
        self.rho = np.zeros(motions.num_clips)
        sources = motions.sources if len(motions.sources) == motions.num_clips else [""] * motions.num_clips
        self.source_names, self._source_index = np.unique(np.asarray(sources, dtype=str), return_inverse=True)
        floor = float(c["sampling"].get("source_floor", 0.0))
        if floor * len(self.source_names) > 1.0 + 1e-9:
            raise MotionGenError(f"sampling.source_floor {floor} x {len(self.source_names)} sources exceeds 1")
        cat_floor = float(c["sampling"].get("category_floor", 0.0))
        if not 0.0 <= cat_floor <= 1.0:
            raise MotionGenError(f"sampling.category_floor must be within [0, 1] (a multiple of each category's "
                                 f"share of the clips), got {cat_floor}")
        cats = motions.categories if len(motions.categories) == motions.num_clips else [""] * motions.num_clips
        cat_names, self._category_index = np.unique(np.asarray(cats, dtype=str), return_inverse=True)
        self._category_floor = cat_floor * np.bincount(self._category_index) / motions.num_clips
        min_share = dict(c["sampling"].get("category_min_share") or {})
        unknown = sorted(set(min_share) - set(cat_names.tolist()))
        if unknown:
            raise MotionGenError(f"sampling.category_min_share: no training clips of categories {unknown} "
                                 f"(known: {cat_names.tolist()})")
        for name, share in min_share.items():
            if not 0.0 <= float(share) <= 1.0:
                raise MotionGenError(f"sampling.category_min_share[{name}] must be within [0, 1], got {share}")
            self._category_floor[cat_names.tolist().index(name)] = float(share)
        if self._category_floor.sum() > 1.0 + 1e-9:
            raise MotionGenError(f"sampling: the category floors sum to {self._category_floor.sum():.3f} > 1 "
                                 f"(category_floor x clip shares plus category_min_share)")
        self._round_fail = np.zeros(motions.num_clips)
        self._round_tries = np.zeros(motions.num_clips)
        # Failure-based start sampling over time bins within each clip (flat over all clips).
        self.bin_steps = int(round(float(c["sampling"]["bin_s"]) / self.ctrl_dt))
        nb = (np.maximum(motions.length - 1, 1) + max(self.bin_steps, 1) - 1) // max(self.bin_steps, 1)
        self.bin_count = nb if self.bin_steps > 0 else np.ones(motions.num_clips, dtype=np.int64)
        self.bin_start = np.concatenate([[0], np.cumsum(self.bin_count)[:-1]]).astype(np.int64)
        self.rho_bin = np.zeros(int(self.bin_count.sum()))
        self._round_bin_fail = np.zeros_like(self.rho_bin)
        self.fixed_clips: np.ndarray | None = None  # evaluation: env i plays clip fixed_clips[i] from frame 0
        self.auto_reset = True
        self.term_names = list(c["reward"]["weights"])
        self.observation_terms = actor_observation_terms(c["actor_critic_terms"])
        unknown = set(c["actor_obs_noise"]) - {t.name for t in self.observation_terms if t.group == "actor"}
        if unknown:
            raise MotionGenError(f"env config actor_obs_noise: {sorted(unknown)} are not actor observation terms")
        # noise half-widths in the observation's units (the terms are scaled by obs_scales where they are built)
        self._obs_noise = {k: float(v) * float(c["obs_scales"].get(k, 1.0)) for k, v in c["actor_obs_noise"].items()}
        self._anchored_reward = any(c["reward"]["weights"].get(k, 0) for k in ("keypoints_local", "keypoint_vel"))
        self.obs_sizes = None
        self.physics_seconds = 0.0  # wall time inside the physics call (the steppers), summed over steps
        self.assist_scale = 0.0  # the assistive force's scale (AssistConfig); the trainer's assist_schedule sets it
        self.reset()

    # ----------------------------------------------------------------------------------------------- setup
    def _action_scales(self):
        c = self.cfg
        if c["action_scale_mode"] == "effort":
            return np.minimum(c["action_scale"] * self.effort / self.kp_gain, c["max_action_scale"])
        if c["action_scale_mode"] == "uniform":
            return np.full(NUM_JOINTS, float(c["action_scale"]))
        raise MotionGenError(f"unknown action_scale_mode {c['action_scale_mode']!r} (effort or uniform)")

    def _build_model_pool(self):
        """Randomised model copies; index 0 is always the nominal model. Parameters kept for the critic."""
        r = self.cfg["randomization"]
        m = self.model
        K = int(r["pool_size"]) if self.randomize else 1
        self.pool, self.pool_params = [], []
        foot_pairs = [i for i in range(m.npair) if m.geom(m.pair_geom1[i]).name == "floor"]
        for k in range(K):
            mk = copy.copy(m)
            if k == 0:
                f, ms, st = 1.0, np.ones(m.nbody - 1), np.ones(m.nu)
            else:
                f = self.rng.uniform(*r["friction"])
                ms = self.rng.uniform(*r["mass"], size=m.nbody - 1)
                st = self.rng.uniform(*r["strength"], size=m.nu)
                mk.pair_friction[foot_pairs, :2] = m.pair_friction[foot_pairs, :2] * f
                mk.body_mass[1:] = m.body_mass[1:] * ms
                mk.body_inertia[1:] = m.body_inertia[1:] * ms[:, None]
                mk.actuator_gainprm[:, 0] = m.actuator_gainprm[:, 0] * st
                mk.actuator_biasprm[:, 1] = m.actuator_biasprm[:, 1] * st
            self.pool.append(mk)
            self.pool_params.append(np.concatenate([[f], ms, st]))
        self.pool_params = np.array(self.pool_params)

    def _init_batch(self, n: int):
        """stepper batch: a mujoco.batch.Batch of n simulations. Its state rows (mjSTATE_INTEGRATION) begin with
        the mjSTATE_FULLPHYSICS components (time, qpos, qvel, act), so `self.state` is a live view of their first
        `nstate` columns: resets, pushes, set_physics_state and set_run_state write the batch's state directly, and
        a step leaves its result there. What else a row holds is cleared or set before every step (solver warm
        start, controls; the applied forces stay zero), so the batch is a function of `self.state`, `model_idx`
        and the targets alone, like mujoco.rollout from a state: a saved run state resumes bit for bit."""
        m = self.model
        b = mj_batch.Batch(m, n, nthread=max(1, self.threads), persistent=bool(self.cfg["batch_persistent"]))
        self._batch = b
        self.state = b.state[:, :self.nstate]
        # the layout this relies on: time, qpos, qvel, act at the start of every row
        base = b.state.__array_interface__["data"][0]
        item = b.state.itemsize
        for name, col in (("time", 0), ("qpos", 1), ("qvel", 1 + m.nq)) + ((("act", 1 + m.nq + m.nv),) if m.na else ()):
            if b.bind(name).__array_interface__["data"][0] != base + col * item:
                raise MotionGenError(f"mujoco.batch state rows: {name} is not at column {col} (MuJoCo "
                                     f"{mujoco.__version__}); use stepper: rollout")
        self._warmstart = b.bind("qacc_warmstart")
        self._batch_model_idx = None  # the model_idx the batch's models were last set for

    def _sync_batch_models(self):
        """stepper batch: run simulation i on pool[model_idx[i]] (set again whenever model_idx changed)."""
        if self._batch_model_idx is None or not np.array_equal(self._batch_model_idx, self.model_idx):
            self._batch.set_models([self.pool[i] for i in self.model_idx])
            self._batch_model_idx = self.model_idx.copy()

    # ---------------------------------------------------------------------------------------------- sampling
    def sampling_weights(self) -> np.ndarray:
        s = self.cfg["sampling"]
        w = (self.rho + s["eps"]) ** s["alpha"]
        w = w / w.sum()
        if self._category_floor.sum() > 0 and len(self._category_floor) > 1:
            w = floor_group_shares(w, self._category_index, self._category_floor)
        floor = float(s.get("source_floor", 0.0))
        return floor_group_shares(w, self._source_index, floor) if floor > 0 and len(self.source_names) > 1 else w

    def end_round(self):
        """One SMILE update of the failure counts from the episodes that ended since the last call."""
        tried = self._round_tries > 0
        delta = np.where(tried, self._round_fail / np.maximum(self._round_tries, 1), 0.0)
        self.rho = self.cfg["sampling"]["eta"] * self.rho + delta
        # a bin's statistic: the share of its clip's episodes of this round that fell in it
        per_clip_tries = np.repeat(np.maximum(self._round_tries, 1), self.bin_count)
        self.rho_bin = self.cfg["sampling"]["eta"] * self.rho_bin + self._round_bin_fail / per_clip_tries
        self._round_fail[:] = 0
        self._round_tries[:] = 0
        self._round_bin_fail[:] = 0

    def start_bin_weights(self, clip: int) -> np.ndarray:
        """Probabilities of the time bins of `clip` as episode starts (sum 1)."""
        s = self.cfg["sampling"]
        r = self.rho_bin[self.bin_start[clip]:self.bin_start[clip] + self.bin_count[clip]]
        credited = r + s["bin_lambda"] * np.append(r[1:], 0.0)
        w = credited + s["bin_eps"]
        return w / w.sum()

    def _sample_starts(self, clips: np.ndarray) -> np.ndarray:
        """Start steps of new episodes on `clips`: uniform over the clip, or failure-weighted over its time bins."""
        ml = self.motions
        hi = np.maximum(ml.length[clips] - 10, 1)  # keep at least a few steps of reference ahead of the start
        u = self.rng.random(len(clips))
        if self.bin_steps <= 0:
            return (u * hi).astype(np.int64)
        starts = np.empty(len(clips), dtype=np.int64)
        for j, c in enumerate(clips):
            b = self.rng.choice(self.bin_count[c], p=self.start_bin_weights(c))
            starts[j] = min(int((b + u[j]) * self.bin_steps), int(hi[j]) - 1)
        return np.maximum(starts, 0)

    # ------------------------------------------------------------------------------------------------- reset
    def reset(self):
        self._reset_envs(np.arange(self.num_envs), forward=True)
        return self.observations()

    def _reset_envs(self, ids: np.ndarray, forward: bool = False):
        if len(ids) == 0:
            return
        ml = self.motions
        n = len(ids)
        if self.fixed_clips is not None:
            self.clip[ids] = self.fixed_clips[ids]
            self.t0[ids] = 0
        else:
            self.clip[ids] = self.rng.choice(ml.num_clips, size=n, p=self.sampling_weights())
            if self.cfg["random_start"]:
                self.t0[ids] = self._sample_starts(self.clip[ids])
            else:
                self.t0[ids] = 0
        idx = ml.index(self.clip[ids], self.t0[ids])
        st = np.zeros((n, self.nstate))
        st[:, 1:4] = ml.root_pos[idx]
        fz = ml.foot_bottom_z[idx]
        st[:, 3] += np.where(fz < self.cfg["init_snap_height"], self.cfg["init_foot_clearance"] - fz, 0.0)
        st[:, 4:8] = ml.root_quat[idx]
        st[:, self.qadr] = ml.joint_pos[idx]
        v0 = 1 + self.model.nq
        st[:, v0:v0 + 3] = ml.root_lin_vel[idx]
        st[:, v0 + 3:v0 + 6] = ml.root_ang_vel[idx]
        st[:, self.vadr] = ml.joint_vel[idx]
        self.state[ids] = st
        self.episode_length_buf[ids] = 0
        self.action[ids] = 0
        self.last_action[ids] = 0
        self.q_target[ids] = ml.joint_pos[idx]
        if self.randomize:
            self.model_idx[ids] = self.rng.integers(0, len(self.pool), size=n)
            lo, hi = self.cfg["randomization"]["push_interval_s"]
            self.next_push[ids] = (self.rng.uniform(lo, hi, size=n) / self.ctrl_dt).astype(np.int64)
        else:
            self.model_idx[ids] = 0
            self.next_push[ids] = np.iinfo(np.int64).max
        # Automatic resets skip the forward pass: sensor data is refreshed by the next step, and until then only
        # the critic's foot forces (zero) would read it. A full reset() computes it, so physics_state() is valid.
        self.foot_force[ids] = 0.0
        if forward:
            self._refresh_sensors(ids)

    def _refresh_sensors(self, ids):
        """Sensor data of environments `ids` at their current state (one mj_forward each)."""
        d = self._datas[0]
        for i in ids:
            mi = self.pool[self.model_idx[i]]
            mujoco.mj_setState(mi, d, self.state[i], mujoco.mjtState.mjSTATE_FULLPHYSICS)
            mujoco.mj_forward(mi, d)
            self.sensordata[i] = d.sensordata

    # Everything that decides how the run goes on from here (the physics state and the episode bookkeeping), so
    # that a training resumed from a checkpoint continues exactly as if it had never stopped.
    _RUN_STATE = ("state", "sensordata", "foot_force", "clip", "t0", "episode_length_buf", "action", "last_action",
                  "q_target", "model_idx", "next_push", "rho", "_round_fail", "_round_tries", "rho_bin",
                  "_round_bin_fail")
    # Added after runs were saved without them: such a run resumes with these statistics at zero.
    _RUN_STATE_ADDED = ("rho_bin", "_round_bin_fail")
    _PER_CLIP = ("rho", "_round_fail", "_round_tries", "rho_bin", "_round_bin_fail")  # indexed by clip (or its bins)

    def get_run_state(self) -> tuple[dict, dict]:
        """-> (arrays for safetensors, JSON-able state: the random generator)."""
        return ({k: np.ascontiguousarray(getattr(self, k)).copy() for k in self._RUN_STATE},
                {"rng": self.rng.bit_generator.state})

    def set_run_state(self, arrays: dict, meta: dict) -> None:
        for k in self._RUN_STATE:
            cur = getattr(self, k)
            if k not in arrays and k in self._RUN_STATE_ADDED:
                cur[...] = 0
                continue
            if k in self._PER_CLIP and k in arrays and 0 < len(arrays[k]) < len(cur) and arrays[k].ndim == 1:
                # the library grew by appended clips (e.g. extra_corpora added to a run): the saved statistics
                # cover the clips it had, the new ones start at zero
                cur[...] = 0
                cur[:len(arrays[k])] = arrays[k]
                continue
            if k not in arrays or arrays[k].shape != cur.shape:
                raise MotionGenError(f"run state: {k} is missing or has shape "
                                     f"{getattr(arrays.get(k), 'shape', None)}, expected {cur.shape} "
                                     "(was the run started with another number of environments or clips?)")
            cur[...] = arrays[k]
        self.rng.bit_generator.state = meta["rng"]

    def set_physics_state(self, ids, states: np.ndarray, actions: np.ndarray | None = None) -> None:
        """Start environments `ids` from given MuJoCo states (mjSTATE_FULLPHYSICS rows), e.g. where the previous
        command left the robot, instead of on their reference; `actions`: the last policy actions there."""
        ids = np.asarray(ids, dtype=np.int64)
        states = np.asarray(states, dtype=np.float64).reshape(len(ids), self.nstate)
        if not np.isfinite(states).all():
            raise MotionGenError("set_physics_state: the states contain NaN or inf")
        self.state[ids] = states
        if actions is not None:
            self.action[ids] = actions
            self.last_action[ids] = actions
        self._refresh_sensors(ids)

    def set_fixed_clips(self, clips: np.ndarray | None):
        """Evaluation mode: env i plays clip `clips[i]` from its first frame, once (no automatic reset)."""
        if clips is not None and len(clips) != self.num_envs:
            raise MotionGenError(f"{len(clips)} clips for {self.num_envs} environments")
        self.fixed_clips = None if clips is None else np.asarray(clips, dtype=np.int64)
        self.auto_reset = clips is None

    def _foot_force(self, sens):
        f = np.stack([sens[..., self.sens["left_foot_contact_force"]], sens[..., self.sens["right_foot_contact_force"]]], axis=-2)
        return f.mean(axis=1)  # mean over substeps

    # -------------------------------------------------------------------------------------------------- step
    def step(self, action: np.ndarray):
        ml = self.motions
        a = np.clip(np.asarray(action, dtype=np.float64), -self.cfg["action_clip"], self.cfg["action_clip"])
        self.last_action[:] = self.action
        self.action[:] = a
        nxt = ml.index(self.clip, self.t0 + self.episode_length_buf + 1)
        self.q_target[:] = np.clip(ml.joint_pos[nxt] + self.action_scale * a, self.kin.lower, self.kin.upper)
        if self.randomize:
            self._push()
        if self.assist_scale > 0:
            self._assist(nxt)
        t_before = self.state[:, 0].copy()
        t_physics = time.perf_counter()
        self._ctrl[:] = self.q_target[:, None, :]
        if self._batch is not None:
            b = self._batch
            self._sync_batch_models()
            # mujoco.rollout starts every call from a state, with no solver warm start: so does the batch, which
            # makes the two steppers agree bit for bit and keeps the warm start out of the run state
            self._warmstart[...] = 0
            b.warning[...] = 0  # a simulation stops stepping when its warning counters rise within a call
            b.rollout(self.n_substeps, self._ctrl, record=("sensordata",), out={"sensordata": self._sens_out})
        elif self._warp is not None:
            self._warp.step(self.state, self.q_target, self.model_idx, self._sens_out)
        else:
            models = [self.pool[i] for i in self.model_idx]  # skip_checks needs explicit lists
            self._roll.rollout(models, self._datas, self.state,
                               self._ctrl, nstep=self.n_substeps, state=self._state_out,
                               sensordata=self._sens_out, skip_checks=True)
            self.state[:] = self._state_out[:, -1]
        self.physics_seconds += time.perf_counter() - t_physics  # what the policy/observation budget is against
        self.sensordata[:] = self._sens_out[:, -1]
        self.foot_force[:] = self._foot_force(self._sens_out)
        self.episode_length_buf += 1

        s = self.physics_state()
        terms = {}
        total = np.zeros(self.num_envs)
        params = self.cfg["reward"]["params"]
        for name, w in self.cfg["reward"]["weights"].items():
            if w == 0:
                continue
            v = R.TERMS[name](s, **params.get(name, {}))
            terms[name] = v
            total += w * v
        fell, kp_fail = self._terminations(s)
        # A diverged simulation counts as a fall, so that hours of training never see NaN or a teleported robot
        # as a normal transition. MuJoCo's instability warning resets the data (time back to 0): detect that too.
        v0 = 1 + self.model.nq
        diverged = (~np.isfinite(self.state).all(axis=1) | (np.abs(self.state[:, v0:]).max(axis=1) > 1e3)
                    | (self.state[:, 0] < t_before + 0.5 * self.ctrl_dt))
        fell |= diverged
        kp_fail &= ~diverged
        total = np.where(diverged, 0.0, np.nan_to_num(total))
        terminated = fell | kp_fail
        step_now = self.t0 + self.episode_length_buf
        time_out = ~terminated & ((step_now >= ml.length[self.clip] - 1) | (self.episode_length_buf >= self.max_episode_length))
        done = terminated | time_out
        info = {"terms": terms, "fell": fell, "diverged": diverged, "keypoint_fail": kp_fail, "time_out": time_out,
                "keypoint_error": s["keypoint_error"], "episode_length": self.episode_length_buf.copy(),
                "clip": self.clip.copy()}
        ended = np.flatnonzero(done)
        if len(ended):
            np.add.at(self._round_tries, self.clip[ended], 1)
            np.add.at(self._round_fail, self.clip[ended], terminated[ended].astype(np.float64))
            if self.bin_steps > 0:
                fail = ended[terminated[ended]]
                b = np.minimum(step_now[fail] // self.bin_steps, self.bin_count[self.clip[fail]] - 1)
                np.add.at(self._round_bin_fail, self.bin_start[self.clip[fail]] + b, 1.0)
            if self.auto_reset:
                self._reset_envs(ended)
        return self.observations(), total, done, info

    def _push(self):
        due = np.flatnonzero(self.episode_length_buf >= self.next_push)
        if len(due):
            r = self.cfg["randomization"]
            v0 = 1 + self.model.nq
            self.state[due, v0:v0 + 2] += self.rng.uniform(-r["push_velocity"], r["push_velocity"], size=(len(due), 2))
            lo, hi = r["push_interval_s"]
            self.next_push[due] = self.episode_length_buf[due] + (self.rng.uniform(lo, hi, size=len(due)) / self.ctrl_dt).astype(np.int64)

    def _assist(self, nxt: np.ndarray):
        """The assistive force (AssistConfig) as a velocity change of the free joint over one control step: a PD
        pull of the pelvis toward the reference pelvis of frame `nxt` (position and orientation), capped, x scale."""
        a, ml, dt, st = self.cfg["assist"], self.motions, self.ctrl_dt, self.state
        v0 = 1 + self.model.nq
        lin = a["pos_kp"] * (ml.root_pos[nxt] - st[:, 1:4]) + a["pos_kd"] * (ml.keypoint_vel[nxt, 0] - st[:, v0:v0 + 3])
        Rm, Rr = quat_to_mat(st[:, 4:8]), quat_to_mat(ml.root_quat[nxt])
        E = Rr @ Rm.transpose(0, 2, 1)  # rotation from the robot's pelvis to the reference's (world frame)
        err = 0.5 * np.stack([E[:, 2, 1] - E[:, 1, 2], E[:, 0, 2] - E[:, 2, 0], E[:, 1, 0] - E[:, 0, 1]], axis=1)
        # the free joint's angular velocity is in the pelvis frame: turn the world-frame error into it
        ang = a["rot_kp"] * np.einsum("nji,nj->ni", Rm, err) - a["rot_kd"] * st[:, v0 + 3:v0 + 6]

        def capped(x, cap):
            n = np.linalg.norm(x, axis=1, keepdims=True)
            return x * np.minimum(1.0, cap / np.maximum(n, 1e-12))

        st[:, v0:v0 + 3] += self.assist_scale * dt * capped(lin, a["max_lin_acc"])
        st[:, v0 + 3:v0 + 6] += self.assist_scale * dt * capped(ang, a["max_ang_acc"])

    def physics_state(self, anchored: bool = False) -> dict:
        """Current simulated and reference quantities the rewards and terminations read (with `anchored`, or when
        the keypoints_local reward is on, also anchored_ref_keypoints and local_keypoint_error)."""
        ml = self.motions
        st, sd = self.state, self.sensordata
        idx = ml.index(self.clip, self.t0 + self.episode_length_buf)
        q = st[:, self.qadr]
        qd = st[:, self.vadr]
        kp = sd[:, self.kp_slice].reshape(-1, NUM_KEYPOINTS, 3)
        strength = self.pool_params[self.model_idx, -NUM_JOINTS:]
        tau = np.clip(self.kp_gain * strength * (self.q_target - q), -self.effort, self.effort)
        foot_vel = np.stack([sd[:, self.sens["left_foot_global_linvel"]], sd[:, self.sens["right_foot_global_linvel"]]], 1)
        foot_up_z = np.stack([sd[:, self.sens["left_foot_upvector"]][:, 2], sd[:, self.sens["right_foot_upvector"]][:, 2]], 1)
        ref_kp = ml.keypoints[idx]
        out = {
            "joint_pos": q, "joint_vel": qd, "ref_joint_pos": ml.joint_pos[idx], "ref_joint_vel": ml.joint_vel[idx],
            "keypoints": kp, "ref_keypoints": ref_kp,
            "root_pos": st[:, 1:4], "root_quat": st[:, 4:8], "ref_root_pos": ml.root_pos[idx], "ref_root_quat": ml.root_quat[idx],
            "foot_force": self.foot_force, "foot_vel": foot_vel, "foot_up_z": foot_up_z,
            "action": self.action, "last_action": self.last_action, "torque": tau,
            "torso_up_z": sd[:, self.sens["upvector_torso"]][:, 2], "ref_torso_up_z": ml.torso_up_z[idx],
            "keypoint_error": np.mean(np.linalg.norm(kp - ref_kp, axis=-1), axis=1),
        }
        if anchored or self._anchored_reward:
            # The reference pose placed at the robot (BeyondMimic's anchor-relative body targets): about the
            # reference pelvis, turned to the robot's heading, at the robot's pelvis (x, y) and the reference pelvis
            # height. Only computed when a reward reads it (the step budget, issue 25) or when asked.
            ref_root, root = ml.root_pos[idx], st[:, 1:4]
            dyaw = yaw_of(st[:, 4:8]) - ml.root_yaw[idx]
            c, sn = np.cos(dyaw)[:, None], np.sin(dyaw)[:, None]
            d = ref_kp - ref_root[:, None]
            out["anchored_ref_keypoints"] = a = np.stack([root[:, None, 0] + c * d[..., 0] - sn * d[..., 1],
                                                          root[:, None, 1] + sn * d[..., 0] + c * d[..., 1],
                                                          ref_root[:, None, 2] + d[..., 2]], axis=-1)
            out["local_keypoint_error"] = np.mean(np.linalg.norm(kp - a, axis=-1), axis=1)
            # velocities: the robot's over the step's last substep, the reference's turned by the heading offset
            rv = ml.keypoint_vel[idx]
            out["anchored_ref_keypoint_vel"] = np.stack([c * rv[..., 0] - sn * rv[..., 1], sn * rv[..., 0] + c * rv[..., 1],
                                                         rv[..., 2]], axis=-1)
            so = self._sens_out
            out["keypoint_vel"] = ((so[:, -1, self.kp_slice] - so[:, -2, self.kp_slice]).reshape(-1, NUM_KEYPOINTS, 3)
                                   / self.model.opt.timestep if so.shape[1] > 1 else np.zeros_like(kp))
        return out

    def _terminations(self, s):
        t = self.cfg["termination"]
        pelvis_z = s["root_pos"][:, 2]
        # Squats and pick-ups take the reference pelvis below min_pelvis_height: allow a margin below it then.
        low = pelvis_z < np.minimum(t["min_pelvis_height"], s["ref_root_pos"][:, 2] - t["pelvis_height_margin"])
        tilt = np.arccos(np.clip(s["torso_up_z"], -1, 1)) - np.arccos(np.clip(s["ref_torso_up_z"], -1, 1))
        tilted = tilt > np.deg2rad(t["max_tilt_deg"])
        ground = s["keypoints"][:, _BODY_KP, 2].min(axis=1) < t["ground_contact_height"]
        fell = low | tilted | ground
        kp_fail = np.zeros_like(fell)
        bound = t["max_keypoint_error"]
        if bound and bound > 0:
            kp_fail |= s["keypoint_error"] > bound
        if t["max_anchor_height_error"] > 0:
            kp_fail |= np.abs(s["root_pos"][:, 2] - s["ref_root_pos"][:, 2]) > t["max_anchor_height_error"]
        if t["max_anchor_gravity_error"] > 0:
            kp_fail |= np.abs(s["torso_up_z"] - s["ref_torso_up_z"]) > t["max_anchor_gravity_error"]
        if t["max_end_effector_height_error"] > 0 and len(self.end_effectors):
            ee = self.end_effectors
            dz = np.abs(s["keypoints"][:, ee, 2] - s["ref_keypoints"][:, ee, 2])
            kp_fail |= dz.max(axis=1) > t["max_end_effector_height_error"]
        return fell, kp_fail & ~fell

    # ------------------------------------------------------------------------------------------ observations
    def _observation_frame(self) -> dict:
        """What the observation terms share for the current state (rotations, future reference frames)."""
        ml, sc = self.motions, self.cfg["obs_scales"]
        st = self.state
        root_p = st[:, 1:4]
        Rm = quat_to_mat(st[:, 4:8])
        steps = self.t0 + self.episode_length_buf
        # all future frames in one gather (per-element arithmetic as one frame at a time: the same bits)
        fidx = ml.index(self.clip[None], steps[None] + self.future[:, None])  # (F, N)
        idx = ml.index(self.clip, steps)
        anchor = root_p
        if self.max_goal_drift > 0:
            # the reference seen from a point between the robot's pelvis and the reference's, at most
            # max_goal_drift (horizontally) from the reference's: the drift the goal carries is clipped
            drift = ml.root_pos[idx, :2] - root_p[:, :2]
            n = np.linalg.norm(drift, axis=1, keepdims=True)
            anchor = root_p.copy()
            anchor[:, :2] += drift * np.maximum(0.0, 1.0 - self.max_goal_drift / np.maximum(n, 1e-12))
        rel = ml.keypoints[fidx] - anchor[:, None]  # (F, N, K, 3)
        # R^T rel as rows: rel @ R, batched over (F, N) by matmul (a quarter of the time of the written-out sum)
        kp_local = rel @ Rm[None]
        return {"ml": ml, "scales": sc, "state": st, "N": self.num_envs, "root_pos": root_p, "R": Rm,
                "v0": 1 + self.model.nq, "stand": self.kin.stand_joint_pos, "steps": steps, "future_idx": fidx,
                "future_kp_local": kp_local, "idx": idx}

    def observations(self) -> dict:
        """{"actor", "critic"}: the terms of OBSERVATION_TERMS concatenated in order (the actor's are the critic's
        prefix), as float32 with NaN/inf zeroed. `observation_layout()` names the columns."""
        f = self._observation_frame()
        parts = [(term, term.build(self, f)) for term in self.observation_terms]
        if self._obs_noise and self.randomize:
            parts = [(t, x + self.rng.uniform(-1.0, 1.0, size=x.shape) * self._obs_noise[t.name])
                     if t.name in self._obs_noise else (t, x) for t, x in parts]
        self._obs_layout = [{"name": t.name, "group": t.group, "size": int(x.shape[1])} for t, x in parts]
        n_actor = sum(x.shape[1] for t, x in parts if t.group == "actor")
        # build, cast and clean one array: the actor's observation is its prefix
        critic = np.concatenate([x for _, x in parts], axis=1, dtype=np.float32)
        if not np.isfinite(critic).all():
            np.nan_to_num(critic, copy=False)
        return {"actor": np.ascontiguousarray(critic[:, :n_actor]), "critic": critic}

    def observation_layout(self) -> list[dict]:
        """The observation's parts in column order: [{"name", "group" (actor: also the critic's; critic: the
        critic's only), "size"}] (what a policy checkpoint records as obs_layout)."""
        if getattr(self, "_obs_layout", None) is None:
            self.observations()
        return [dict(d) for d in self._obs_layout]

    def close(self):
        if self._roll is not None:
            self._roll.close()
        # the batch stays: self.state is a view of its state rows and may still be read


def actor_observation_terms(promoted=()) -> tuple[ObservationTerm, ...]:
    """OBSERVATION_TERMS with the critic terms named in `promoted` moved into the actor's group, after the actor's
    own terms (the actor's observation stays a prefix of the critic's)."""
    import dataclasses

    names = {t.name: t for t in OBSERVATION_TERMS}
    bad = [n for n in promoted if n not in names or names[n].group != "critic"]
    if bad:
        raise MotionGenError(f"env config actor_critic_terms: {bad} are not critic observation terms "
                             f"({[t.name for t in OBSERVATION_TERMS if t.group == 'critic']})")
    actor = [t for t in OBSERVATION_TERMS if t.group == "actor"]
    actor += [dataclasses.replace(names[n], group="actor") for n in promoted]
    return tuple(actor) + tuple(t for t in OBSERVATION_TERMS if t.group == "critic" and t.name not in promoted)
