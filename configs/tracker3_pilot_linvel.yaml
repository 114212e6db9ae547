# Pilot for issue 25 (tracker third round): the actor reads its own linear velocity. Its observation is one frame
# (gravity, gyro, joints, last action, goal): it cannot tell standing from moving at 1 m/s, and foot placement
# depends on exactly that. mjlab's and BeyondMimic's G1 trackers give the actor base_lin_vel (the robot's state
# estimator; +-0.5 m/s uniform noise in training); here +-0.25 m/s, so that a walk's ~0.5-1 m/s stays readable in
# one frame. With the KL target of configs/tracker3_pilot_kl.yaml (the new input's weights start at zero).
# Started from the iteration-1450 weights (init_from; the observation grew, so not a resume):
#   motiongen train-tracker --config configs/tracker3_pilot_linvel.yaml
base: tracker3_pilot_kl.yaml
output_dir: runs/tracker3_pilot_linvel
init_from: state/tracker3
env:
  actor_critic_terms: [lin_vel]
  actor_obs_noise: {lin_vel: 0.25}
