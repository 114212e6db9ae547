# Third round (issue 27), pose-aware SFT: configs/lm2_pose.yaml's recipe fine-tuned from the round-3 base
# (configs/lm3.yaml -> state/lm3-base) on the combined corpus (data/combined3) with its VQ-VAE (state/vqvae3):
# half of each epoch's examples start from a frame anywhere in another clip, with a transition from it into the
# clip as the start of the target; text_piece_drop as in the base. Exported to state/ until it is measured.
#   motiongen train-lm --config configs/lm3_pose.yaml        (after configs/lm3.yaml; re-run to resume)
base: lm2_pose.yaml
model:
  init_from: state/lm3-base
train:
  corpus: data/combined3
  vqvae_dir: state/vqvae3
  cache_dir: runs/lm3_cache
  output_dir: runs/lm3-pose-sft
  export_dir: state/lm3-pose-sft
  text_piece_drop: 0.2
