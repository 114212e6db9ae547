# Third round (issue 27), lm3-para's recipe for 35 more minutes, from state/lm3-para. At equal steps from lm3-side
# (ninth session), the two text augmentations bought written captions +10.2 / +5.1 points, paraphrases +6.8 and no
# other-side sample, and cost 3.6 points of val category match (configs/lm3_ctrl.yaml: 73.5%, lm3-para 69.9%); the
# double dose (configs/lm3_para_big.yaml) was worse than the single one on every check. Does more training with the
# single dose win the category match back?
#   motiongen train-lm --config configs/lm3_para2.yaml        (after configs/lm3_para.yaml; re-run to resume)
base: lm3_para.yaml
model:
  init_from: state/lm3-para
train:
  output_dir: runs/lm3-para2
  export_dir: state/lm3-para2
  seed: 9
