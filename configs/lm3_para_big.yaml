# Third round (issue 27), the dose of configs/lm3_para.yaml doubled: sentence-embedding noise of norm ~U(0, 3.0)
# (cosine to the clean embedding down to ~0.32, the low end of where held-out paraphrases lie from their nearest
# training text) and 30% of the text pieces blanked; otherwise the same 721 steps from state/lm3-side (seed 7, lr 3e-4,
# the same cosine). With configs/lm3_ctrl.yaml (no augmentation) and lm3_para (the single dose), a dose-response at
# equal training: do the held-out paraphrases respond to the augmentation at all?
#   motiongen train-lm --config configs/lm3_para_big.yaml        (after configs/lm3_side_continue2.yaml; re-run to resume)
base: lm3_ctrl.yaml
train:
  output_dir: runs/lm3-para-big
  export_dir: state/lm3-para-big
  piece_drop: 0.3
  sentence_noise: 3.0
