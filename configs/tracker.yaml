# PPO motion tracker for the G1 (motiongen train-tracker --config configs/tracker.yaml).
# Keys not given here take the defaults in tracker/train.py (DEFAULT_CONFIG) and tracker/env.py (DEFAULT_ENV_CONFIG).
seed: 0
corpus: data/corpus
split: train
# IK-retargeted references (what deployment feeds the tracker), built by
#   motiongen references --max-train 1200 --max-val 100 --max-test 100 --out data/references
extra_corpora: [data/references]
max_clips: null
output_dir: runs/tracker
save_every: 25            # iterations between checkpoints, ~every minute
max_steps: 8000            # ~5 h on 2 cores (~2.3 s/iteration); resumable, stop with Ctrl-C or --max-minutes
keep_checkpoints: 3
torch_threads: 1
eval_interval: 50          # success on 100 fixed val clips every 50 iterations (progress.jsonl, TensorBoard Val/)
eval_split: val
eval_clips: 100
# The action std grew to 0.3-1.2 by iteration 3325, and the policy stepped with its noise (val side steps 14% with
# the mean, 50% with sampled actions): bound it so the mean learns to step (issue 13, RESULTS). It applies from the
# given iterations on. At 5350 (bound 0.15) full val was still 89.7% with the mean, 93.7% sampled (side step left
# 21% -> 64%, walk backward 29% -> 71%): halve it again.
std_schedule: [[3325, 0.3], [3825, 0.15], [5350, 0.075]]
env:
  num_envs: 512            # with the small update below: ~2.3 s/iteration (the 25-minute pilots of issue 13)
  threads: 2               # mujoco.rollout thread pool (the 2 cores)
  sim_dt: 0.004            # 5 substeps per 50 Hz control step; 0.005 diverges on RSI starts (measured)
  ctrl_dt: 0.02
  action_scale: 0.25       # q_target = q_ref + s*a, s_j = 0.25 * effort_j / kp_j capped at 1 rad (BeyondMimic)
  action_scale_mode: effort
  max_action_scale: 1.0
  future_steps: [1, 2, 5, 10]
  max_episode_s: 10.0
  termination:
    min_pelvis_height: 0.4
    pelvis_height_margin: 0.15
    max_tilt_deg: 60.0
    ground_contact_height: 0.05
    max_keypoint_error: 0.25
  reward:
    weights: {joint_pos: 0.3, joint_vel: 0.05, keypoints: 0.3, root_pos: 0.15, root_ori: 0.2,
              stumble: -0.05, slip: -0.1, foot_orientation: -0.05, action_rate: -0.002, torque: -1.0e-5,
              power: -5.0e-5}
    # Kernel widths: joints and keypoints as tight as DeepMimic/PHC (exp(-2 sum dq^2) over 29 joints ~ sigma 0.13
    # on the mean; PHC exp(-100 |dp|^2) = sigma 0.1), root as BeyondMimic (0.3 m, 0.4 rad).
    params: {joint_pos: {sigma: 0.2}, joint_vel: {sigma: 1.0}, keypoints: {sigma: 0.1}, root_pos: {sigma: 0.3},
             root_ori: {sigma: 0.4}, stumble: {force: 100.0}, slip: {contact_force: 5.0}}
  randomization:
    enabled: true
    pool_size: 64
    friction: [0.8, 1.2]
    mass: [0.8, 1.2]
    strength: [0.8, 1.2]
    push_interval_s: [3.0, 8.0]
    push_velocity: 0.5
  # clips by failure frequency (SMILE), and within a clip the start by falls per 1 s bin (BeyondMimic)
  sampling: {alpha: 1.0, eps: 0.1, eta: 0.99, bin_s: 1.0, bin_eps: 0.1, bin_lambda: 0.8}
ppo:
  num_steps_per_env: 24
  # An update sized to 2 cores: 3 epochs x 2 mini-batches of a 256-128-64 network (5 x 4 with 512-256-128 made
  # the update the bottleneck: ~3 days for the configured budget).
  algorithm: {class_name: PPO, num_learning_epochs: 3, num_mini_batches: 2, clip_param: 0.2, gamma: 0.99,
              lam: 0.95, value_loss_coef: 1.0, entropy_coef: 0.005, learning_rate: 1.0e-3, max_grad_norm: 1.0,
              schedule: adaptive, desired_kl: 0.01}
  actor:
    class_name: MLPModel
    hidden_dims: [256, 128, 64]
    activation: elu
    obs_normalization: true
    distribution_cfg: {class_name: GaussianDistribution, init_std: 0.5, std_type: scalar}
  critic: {class_name: MLPModel, hidden_dims: [256, 128, 64], activation: elu, obs_normalization: true}
