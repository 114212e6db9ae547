# Pilot for issue 25 (tracker third round): the walking specialist of configs/tracker3_pilot_walk.yaml with the
# ankles' servos from their armature (env.gains: ankles; 28.5 / 1.81 N.m/rad on ankle pitch and roll instead of the
# MJCF's 20 / 0 and 2 / 0, every other joint unchanged). On real walks the main run's policy (iteration 1,550) drives
# its ankle-roll actions to saturation (|a| p95 2.5-4.6) and gets under 2% of the motor's torque from them. Same
# warm start, data and validation as the walking pilot: the two curves compare the gains alone.
# Result (fifth session): scripted stepping val 40% at the warm start, 60-71% from +300 to +800; 2 of the 66 real
# val walks kept to their end at +675 (fall median 1.58 s); not adopted (docs/RESULTS.md).
#   motiongen train-tracker --config configs/tracker3_pilot_walk_ankles.yaml
base: tracker3_pilot_walk.yaml
output_dir: runs/tracker3_pilot_walk_ankles
env:
  gains: ankles
