# Pilot for issue 25 (tracker third round): the end-effector height termination on the ankles only. In training,
# walks and runs ended on a hand's height (|z - reference z| > 0.25 m) at 0.2-1.3 s, before they fell
# (eval/results/tracker3_diagnose_val.json: 13 of 18 walks and walking turns, 6 of 7 runs).
#   motiongen train-tracker --config configs/tracker3_pilot_feet.yaml --resume-from runs/tracker3/checkpoints/ckpt_<N>
base: tracker3.yaml
output_dir: runs/tracker3_pilot_feet
env:
  termination:
    end_effectors: [left_ankle, right_ankle]
