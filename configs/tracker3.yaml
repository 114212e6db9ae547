# Tracker, third round (issue 25): real human motion beside the scripted clips, BeyondMimic-style anchor-relative
# goals, rewards and terminations, left-right mirror augmentation, warm-started from the second round's run state.
#   motiongen train-tracker --config configs/tracker3.yaml            (resumable; --max-minutes to stop in time)
# Needs data/corpus (motiongen data build), data/references (motiongen references --max-train 1200 --max-val 100
# --max-test 100 --out data/references) and data/bandai_g1 (motiongen data import-bvh --bvh .../dataset
# --out data/bandai_g1): the Bandai-Namco real corpus, read from where you keep it, never committed.
base: tracker.yaml
output_dir: runs/tracker3
extra_corpora: [data/bandai_g1, data/references]
mirror: true
# The second round's policy and critic (iteration 6725) start this run: what it knows of balance carries over (the
# observation is the same; a goal that carries more than 0.5 m of drift is clipped, see env.max_goal_drift).
init_from: state/tracker
# The normalisers keep the second round's statistics: a pilot that capped their sample count at 2M (so that they
# follow the new data) lost scripted val 93% -> 81% over iterations 100-300 while real val stayed at 15-16%.
init_normalizer_count: null
max_steps: 8000
# The policy forward and the PPO update run while the physics threads wait: both cores (issue 25's step budget).
torch_threads: 2
save_every: 25
eval_interval: 50
eval_corpora: [data/corpus, data/bandai_g1]
eval_clips: 100
# New motions to explore: the std bound starts where the second round's was at 3825 (0.15). It was to halve at
# 1500; it stays: with the bound at 0.15 the adaptive schedule already held the learning rate at 1.7e-5 - 5.9e-5
# (configured 1e-3), and a pilot that kept the halving sat at the 1e-5 floor (docs/RESULTS.md, fourth session).
std_schedule: [[0, 0.15]]
# From iteration 1450: a KL target sized to that std (configs/tracker3_pilot_kl.yaml: learning rate ~2e-4, scripted
# val 91% -> 94-95% within 150 iterations, real unchanged).
ppo:
  algorithm: {desired_kl: 0.05}
env:
  max_goal_drift: 0.5
  # From iteration 650: each corpus (scripted, real, IK references) keeps >= 20% of the sampling mass. By 600 the
  # failure weights had put 82% on the real clips and 12% on the scripted ones (lunge 0.2%), and the scripted test
  # split fell 90.8% -> 81.2% (lunge 100% -> 14%): forgetting.
  sampling: {source_floor: 0.2}
  termination:
    max_keypoint_error: 0.0              # no global-error termination: a robot a little behind its reference goes on
    max_anchor_height_error: 0.25        # BeyondMimic's three
    max_anchor_gravity_error: 0.8
    max_end_effector_height_error: 0.25
  reward:
    # keypoints -> keypoints_local (the anchor-relative body positions); root_pos / root_ori stay the looser global
    # anchor terms (sigma 0.3 m / 0.4 rad)
    weights: {keypoints: 0.0, keypoints_local: 0.3}
    params: {keypoints_local: {sigma: 0.1}}
