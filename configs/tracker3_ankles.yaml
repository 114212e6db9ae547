# Pilot for issue 25 (tracker third round), on the full training mix: configs/tracker3.yaml with the ankles' servos
# from their armature (env.gains: ankles), warm-started from the main run's state at iteration 1,875 (state/tracker3).
# The walking specialist with these servos (configs/tracker3_pilot_walk_ankles.yaml) kept 2 of 66 real val walks to
# their end at +675 and recovered its scripted val from 40% to 60-71%; here it is compared with the main run at
# equal iterations from 1,875 (docs/RESULTS.md, fifth session).
#   motiongen train-tracker --config configs/tracker3_ankles.yaml --resume-from state/tracker3_ankles
# (run state committed at its iteration 75, val scripted / real 67 / 35 at 0 and 57 / 39 at 50; without --resume-from on
# a fresh machine it starts again from state/tracker3)
base: tracker3.yaml
output_dir: runs/tracker3_ankles
init_from: state/tracker3
ppo:
  algorithm: {learning_rate: 2.0e-4}
env:
  gains: ankles
