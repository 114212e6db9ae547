# Diagnostic for issue 25, second arm of configs/tracker3_pilot_overfit.yaml: the same 8 real train walks, warm start
# and validation, with BeyondMimic's servos on every joint (env.gains: armature: kp, kd from each motor's armature at
# 10 Hz, damping ratio 2) instead of the MJCF's (kp 75 / ankle pitch 20 / ankle roll 2, no kd). On the full mix the
# warm-started policy lost half its val with these servos (its residuals were learnt for the others) and 200
# iterations could not judge them; on 8 clips the two arms compare at equal iterations.
#   motiongen train-tracker --config configs/tracker3_pilot_overfit_armature.yaml
base: tracker3_pilot_overfit.yaml
output_dir: runs/tracker3_pilot_overfit_armature
env:
  gains: armature
