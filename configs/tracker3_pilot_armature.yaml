# Pilot for issue 25 (tracker third round): BeyondMimic's servos (env.gains: armature; kp, kd from each motor's
# armature at 10 Hz, damping ratio 2). The MJCF's ankle roll has kp 2 and no kd: a stance foot can hardly push
# sideways (2 N.m per rad, the joint's range is +-0.26 rad), so lateral balance in single support comes from the hips
# alone; armature gains give the ankles 28.5 / 1.81 on both axes. The action scale follows (0.25 tau_max / kp), so
# the residuals of the warm-started policy change size: judge it by its curve, not its first iterations.
# With the KL target of configs/tracker3_pilot_kl.yaml; resumed from the iteration-1450 run state:
#   motiongen train-tracker --config configs/tracker3_pilot_armature.yaml --resume-from state/tracker3
base: tracker3_pilot_kl.yaml
output_dir: runs/tracker3_pilot_armature
env:
  gains: armature
  threads: 1          # one core: the pilot runs beside the LM's training (configs/lm3.yaml, one thread)
torch_threads: 1
