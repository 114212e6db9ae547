# Third round (issue 27), pose-aware SFT on the paraphrase pilot: configs/lm3_pose.yaml's recipe (half of each epoch's
# examples start from a frame anywhere in another clip; text_piece_drop and the side contrast kept on) from
# state/lm3-para, with its two text augmentations kept on (sentence-embedding noise up to 1.5, 15% of the text pieces
# blanked; configs/lm3_para.yaml). Exported to state/ until it is measured.
#   motiongen train-lm --config configs/lm3_pose_para.yaml        (after configs/lm3_para.yaml; re-run to resume)
base: lm3_pose.yaml
model:
  init_from: state/lm3-para
train:
  output_dir: runs/lm3-pose-para
  export_dir: state/lm3-pose-para
  seed: 8
  piece_drop: 0.15
  sentence_noise: 1.5
  time_budget_minutes: 30
