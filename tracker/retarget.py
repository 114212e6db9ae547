"""Keypoints -> G1 joint angles and root pose by differential inverse kinematics with mink.

Position tasks on the 15 keypoint sites `kp_<name>` of the Menagerie G1, a light posture task (towards the stand
pose, so redundant joints such as wrists and waist stay sensible), joint-position and joint-velocity limits.
Each frame is warm-started from the previous frame's solution; the first frame starts from the stand pose placed
at the first pelvis keypoint with the motion's heading, and runs without velocity limits until it converges.
Optionally (`foot_rotations`), orientation tasks on the two feet: ankle and toe keypoints fix a foot's pitch and
heading but not its roll, which the light posture prior alone lets drift until a sole edge dips into the floor.
"""
from __future__ import annotations

from dataclasses import dataclass

import mink
import numpy as np
from tqdm import tqdm

from motiongen.core.errors import MotionGenError
from motiongen.core.geometry import heading
from motiongen.core.robot import FOOT_BODIES, SITE_PREFIX, G1Kinematics, g1_kinematics, load_g1_model
from motiongen.core.skeleton import FPS, KEYPOINT_NAMES, check_plausible_keypoints


@dataclass
class RetargetResult:
    joint_pos: np.ndarray  # (T, 29) actuator order
    root_pos: np.ndarray  # (T, 3)
    root_quat: np.ndarray  # (T, 4) wxyz
    residual: np.ndarray  # (T, 15) metres, |FK(solution) - target| per keypoint

    @property
    def mean_error(self) -> float:
        return float(self.residual.mean())


class Retargeter:
    def __init__(self, posture_cost: float = 1e-3, pelvis_cost: float = 2.0, iters: int = 20, first_iters: int = 300,
                 tol: float = 2e-4, solver: str = "daqp", damping: float = 1e-4, velocity_limits: bool = True,
                 foot_orientation_cost: float = 0.1, wrist_posture_cost: float | None = None):
        self.model = load_g1_model(sim=False)
        self.kin: G1Kinematics = g1_kinematics()
        self.iters, self.first_iters, self.tol = iters, first_iters, tol
        self.solver, self.damping = solver, damping
        self.config = mink.Configuration(self.model)
        self.tasks = [mink.FrameTask(SITE_PREFIX + n, "site", position_cost=pelvis_cost if n == "pelvis" else 1.0,
                                     orientation_cost=0.0) for n in KEYPOINT_NAMES]
        cost = np.full(self.model.nv, posture_cost)
        cost[:6] = 0.0  # the floating base has no posture
        if wrist_posture_cost is not None:
            # the hand keypoint sits off the wrist pitch/yaw axes: holding them keeps elbow-hand at the G1's length
            for i, n in enumerate(self.kin.joint_names):
                if "wrist_pitch" in n or "wrist_yaw" in n:
                    cost[self.kin.dof_adr[i]] = wrist_posture_cost
        self.posture = mink.PostureTask(self.model, cost=cost if wrist_posture_cost is not None else posture_cost)
        self.foot_tasks = [mink.FrameTask(b, "body", position_cost=0.0, orientation_cost=foot_orientation_cost)
                           for b in FOOT_BODIES]
        q_stand = self.kin.qpos(self.kin.stand_joint_pos[None], self.kin.stand_root_pos[None],
                                self.kin.stand_root_quat[None])[0]
        self.q_stand = q_stand
        self.posture.set_target(q_stand)
        self.limits = [mink.ConfigurationLimit(self.model)]
        if velocity_limits:
            vel = {n: self.kin.velocity_limit[i] for i, n in enumerate(self.kin.joint_names)}
            self.limits.append(mink.VelocityLimit(self.model, vel))
        self.config_limit_only = self.limits[:1]

    def _set_targets(self, kp_frame):
        for task, p in zip(self.tasks, kp_frame):
            task.set_target(mink.SE3.from_rotation_and_translation(mink.SO3.identity(), np.asarray(p, dtype=np.float64)))

    def _errors(self, kp_frame):
        d = self.config.data
        sites = self.kin.site_ids
        return np.linalg.norm(d.site_xpos[sites] - kp_frame, axis=1)

    def _solve_frame(self, kp_frame, dt, iters, limits, foot_rot=None):
        self._set_targets(kp_frame)
        tasks = self.tasks + [self.posture]
        if foot_rot is not None:
            for task, R in zip(self.foot_tasks, foot_rot):
                task.set_target(mink.SE3.from_rotation_and_translation(mink.SO3.from_matrix(R), np.zeros(3)))
            tasks = tasks + self.foot_tasks
        err = self._errors(kp_frame)
        for _ in range(iters):
            v = mink.solve_ik(self.config, tasks, dt, self.solver, damping=self.damping, limits=limits)
            self.config.integrate_inplace(v, dt)
            new = self._errors(kp_frame)
            if new.max() < self.tol or abs(err.mean() - new.mean()) < 1e-7:
                err = new
                break
            err = new
        return err

    def __call__(self, keypoints, fps: float = FPS, progress: bool = False, foot_rotations=None) -> RetargetResult:
        """`foot_rotations`: optional (T, 2, 3, 3) world orientations of the left and right ankle-roll links.
        Keypoints that cannot be a body in metres (`check_plausible_keypoints`), and a frame the solver finds no
        solution for, are one-line MotionGenErrors."""
        # every IK of the project comes through here: implausible input stops before the solver, with one line
        kp = check_plausible_keypoints(keypoints, "retarget keypoints").astype(np.float64)
        T = len(kp)
        if foot_rotations is not None:
            foot_rotations = np.asarray(foot_rotations, dtype=np.float64)
            if foot_rotations.shape != (T, 2, 3, 3) or not np.isfinite(foot_rotations).all():
                raise MotionGenError(f"retarget: foot_rotations must be finite (T, 2, 3, 3), got {foot_rotations.shape}")
        q0 = self.q_stand.copy()
        q0[0:2] = kp[0, 0, :2]
        q0[2] = kp[0, 0, 2]
        yaw = float(heading(kp[0]))
        q0[3:7] = [np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)]
        self.config.update(q0)
        out_q = np.zeros((T, self.model.nq))
        res = np.zeros((T, len(KEYPOINT_NAMES)))
        it = range(T)
        if progress:
            it = tqdm(it, desc="retarget", unit="frame")
        for t in it:
            try:
                if t == 0:
                    # Free convergence: the stand pose may be far from the first frame.
                    res[t] = self._solve_frame(kp[t], 0.05, self.first_iters, self.config_limit_only,
                                               None if foot_rotations is None else foot_rotations[t])
                else:
                    # dt per iteration = frame time / iterations: the velocity limits then bound the frame's motion.
                    res[t] = self._solve_frame(kp[t], 1.0 / (fps * self.iters), self.iters, self.limits,
                                               None if foot_rotations is None else foot_rotations[t])
            except mink.NoSolutionFound as exc:
                why = str(exc).splitlines()[0] if str(exc) else "no solution"
                raise MotionGenError(f"retarget: the IK found no solution at frame {t} of {T} ({why})") from None
            out_q[t] = self.config.q
        root_quat = out_q[:, 3:7] / np.linalg.norm(out_q[:, 3:7], axis=1, keepdims=True)
        return RetargetResult(joint_pos=out_q[:, self.kin.qpos_adr].astype(np.float64), root_pos=out_q[:, :3].copy(),
                              root_quat=root_quat, residual=res)


def retarget(keypoints, fps: float = FPS, progress: bool = False, **kwargs) -> RetargetResult:
    if not (np.isfinite(fps) and fps > 0):
        raise MotionGenError(f"retarget: fps must be positive, got {fps}")
    return Retargeter(**kwargs)(keypoints, fps=fps, progress=progress)
