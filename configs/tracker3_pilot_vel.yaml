# Pilot for issue 25 (tracker third round): BeyondMimic's body linear-velocity reward beside the anchor-relative
# positions. At iteration 1450 the policy lands its swing feet 0.2-0.35 m short on real walks and falls forward
# over them at ~1 s (the pelvis follows its reference, the feet do not); the position kernel alone barely tells a
# lagging swing foot which way to go, and mjlab/BeyondMimic weight body velocities as much as body positions.
#   motiongen train-tracker --config configs/tracker3_pilot_vel.yaml --resume-from state/tracker3
base: tracker3.yaml
output_dir: runs/tracker3_pilot_vel
env:
  reward:
    weights: {keypoint_vel: 0.3}
    params: {keypoint_vel: {sigma: 1.0}}
  threads: 1          # one core: the pilot runs beside the LM's training (configs/lm3.yaml, one thread)
torch_threads: 1
