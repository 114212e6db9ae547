# Third round (issue 27), base LM with the side contrast, its next stage: configs/lm3_side.yaml's 352 steps took the
# side margins to +1.6 to +10.9 nats and the other-side samples of the side check from 66 to 23 of 310, with waves and
# lunges still often two-sided and kicks and side steps often not done. The same objective, longer, from
# state/lm3-side; exported over it (best val step). Judge it as the pilot was: eval.side_cause, eval.side_check,
# val loss and category match.
#   motiongen train-lm --config configs/lm3_side_continue.yaml        (after configs/lm3_side.yaml; re-run to resume)
base: lm3_side.yaml
model:
  init_from: state/lm3-side
train:
  output_dir: runs/lm3-side-continue
  export_dir: state/lm3-side
  seed: 4
  lr: 5.0e-4
  time_budget_minutes: 60
