# Third round (issue 27), the control for configs/lm3_para.yaml: the same 721 steps from state/lm3-side (seed 7, lr
# 3e-4, the same cosine), without the two text augmentations (piece_drop 0, sentence_noise 0). lm3-para's gains over
# lm3-side (written captions +6.8 / +8.5, corpus texts +4.4, no other-side sample) mix the augmentations with 721 more
# steps of training; this run has the steps alone. Judged with the same evals as lm3-para.
#   motiongen train-lm --config configs/lm3_ctrl.yaml        (after configs/lm3_side_continue2.yaml; re-run to resume)
base: lm3_side_continue2.yaml
train:
  output_dir: runs/lm3-ctrl
  export_dir: state/lm3-ctrl
  seed: 7
  lr: 3.0e-4
  piece_drop: 0.0
  sentence_noise: 0.0
  max_steps: 721
  time_budget_minutes: null
