"""Tracking reward terms as plain functions of batched NumPy arrays (one value per environment).

Imitation terms are DeepMimic-style kernels exp(-err / sigma^2) in [0, 1]; preference terms (SMILE) and
regularisers are non-negative penalties, given negative weights in the config. The environment calls every
function named in `reward.weights` and logs each term separately.
"""
from __future__ import annotations

import numpy as np


def _kernel(err, sigma):
    return np.exp(-err / (sigma * sigma))


def joint_pos(s, sigma=0.5):
    """Mean squared joint-angle error (rad^2)."""
    return _kernel(np.mean((s["joint_pos"] - s["ref_joint_pos"]) ** 2, axis=1), sigma)


def joint_vel(s, sigma=3.0):
    return _kernel(np.mean((s["joint_vel"] - s["ref_joint_vel"]) ** 2, axis=1), sigma)


def keypoints(s, sigma=0.15):
    """Keypoints relative to the pelvis (world orientation), mean squared distance (m^2)."""
    rel = s["keypoints"] - s["keypoints"][:, :1]
    ref = s["ref_keypoints"] - s["ref_keypoints"][:, :1]
    return _kernel(np.mean(np.sum((rel - ref) ** 2, axis=-1), axis=1), sigma)


def keypoints_local(s, sigma=0.1):
    """BeyondMimic's body positions relative to the anchor: the reference pose placed at the robot's pelvis and
    heading (TrackingEnv.physics_state's anchored_ref_keypoints), mean squared distance (m^2). Neither the global
    drift nor a heading lag enters it; root_pos and root_ori are the separate global anchor terms."""
    return _kernel(np.mean(np.sum((s["keypoints"] - s["anchored_ref_keypoints"]) ** 2, axis=-1), axis=1), sigma)


def keypoint_vel(s, sigma=1.0):
    """BeyondMimic's body linear velocities: the keypoints' world velocities against the reference's turned to the
    robot's heading (anchored_ref_keypoint_vel), mean squared difference ((m/s)^2). Positions alone say little to
    a swing foot that lags: its reward is nearly flat until it is close."""
    return _kernel(np.mean(np.sum((s["keypoint_vel"] - s["anchored_ref_keypoint_vel"]) ** 2, axis=-1), axis=1), sigma)


def root_pos(s, sigma=0.3):
    return _kernel(np.sum((s["root_pos"] - s["ref_root_pos"]) ** 2, axis=1), sigma)


def root_ori(s, sigma=0.4):
    return _kernel(quat_angle(s["root_quat"], s["ref_root_quat"]) ** 2, sigma)


def stumble(s, force=100.0):
    """SMILE: 1 per foot whose horizontal contact force exceeds `force` newtons (a toe catching the ground)."""
    return np.sum(np.linalg.norm(s["foot_force"][..., :2], axis=-1) > force, axis=1).astype(np.float64)


def slip(s, contact_force=5.0):
    """SMILE: squared foot speed while the foot is in contact."""
    contact = np.linalg.norm(s["foot_force"], axis=-1) > contact_force
    return np.sum(np.sum(s["foot_vel"] ** 2, axis=-1) * contact, axis=1)


def foot_orientation(s):
    """SMILE: horizontal part of gravity in each foot frame, |g_xy| = sqrt(1 - (foot z-axis . world z)^2)."""
    return np.sum(np.sqrt(np.clip(1.0 - s["foot_up_z"] ** 2, 0.0, 1.0)), axis=1)


def action_rate(s):
    return np.sum((s["action"] - s["last_action"]) ** 2, axis=1)


def torque(s):
    return np.sum(s["torque"] ** 2, axis=1)


def power(s):
    return np.sum(np.abs(s["torque"] * s["joint_vel"]), axis=1)


def alive(s):
    return np.ones(len(s["joint_pos"]))


TERMS = {f.__name__: f for f in (joint_pos, joint_vel, keypoints, keypoints_local, keypoint_vel, root_pos, root_ori,
                                  stumble, slip, foot_orientation, action_rate, torque, power, alive)}


def quat_angle(q1, q2):
    """Rotation angle between unit quaternions (wxyz), (N, 4) -> (N,) in [0, pi]."""
    d = np.abs(np.sum(q1 * q2, axis=-1))
    return 2.0 * np.arccos(np.clip(d, 0.0, 1.0))
