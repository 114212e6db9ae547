# Third round (issue 27), pose-aware SFT: configs/lm2_pose.yaml's recipe fine-tuned from the round-3 base with the
# side contrast (configs/lm3_side*.yaml -> state/lm3-side) on the combined corpus (data/combined3) with its VQ-VAE
# (state/vqvae3): half of each epoch's examples start from a frame anywhere in another clip, with a transition from
# it into the clip as the start of the target; text_piece_drop as in the base, and the side contrast kept on (its
# hinge is what took the other-side samples 66 -> 5 of 310). A lower peak rate than lm2_pose's 1e-3: the start is
# a trained model, not a base. Exported to state/ until it is measured.
#   motiongen train-lm --config configs/lm3_pose.yaml        (after configs/lm3_side_continue2.yaml; re-run to resume)
base: lm2_pose.yaml
model:
  init_from: state/lm3-side
train:
  corpus: data/combined3
  vqvae_dir: state/vqvae3
  cache_dir: runs/lm3_cache
  output_dir: runs/lm3-pose-sft
  export_dir: state/lm3-pose-sft
  text_piece_drop: 0.2
  seed: 6
  lr: 3.0e-4
  side_contrast: 1.0
  side_contrast_margin: 5.0
  side_contrast_max: 8
  time_budget_minutes: 30
