"""Tracker: execute keypoint motions on the simulated G1 with a PPO policy, and detect when they are not physical.

- `retarget.py`: keypoints -> joint angles + root pose (mink IK on the 15 keypoint sites).
- `motion_lib.py`: reference clips resampled to the 50 Hz control rate, concatenated for batched lookup.
- `env.py` / `rewards.py`: batched MuJoCo tracking environment (mujoco.rollout thread pool), DeepMimic kernels,
  SMILE preference terms and failure-frequency clip sampling, domain randomisation.
- `vecenv.py` / `train.py`: rsl_rl VecEnv adapter and `motiongen train-tracker` (OnPolicyRunner, safetensors
  checkpoints, resume).
- `warp_stepper.py`: `env.stepper: warp`, the environment's physics on MuJoCo Warp (GPU backend, the gpu extra);
  `export_motions.py`: `motiongen export-motions`, clips in the BeyondMimic/mjlab motion NPZ format.
- `policy.py`: checkpoint folders and the inference policy; `evaluate.py`: one-episode-per-clip evaluation;
  `track.py`: `motiongen track motion.npz`.
"""
import motiongen  # noqa: F401  (its environment defaults, e.g. MUJOCO_GL, before tracker.env imports mujoco)
