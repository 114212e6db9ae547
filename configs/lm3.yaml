# Third round (issue 27), base LM: configs/lm2.yaml's model (frozen MiniLM + its word-piece embeddings) on the
# combined corpus (data/combined3: scripted with the curved walks, the retargeted Bandai-Namco clips, every train
# clip also mirrored with its sides swapped) and its VQ-VAE (configs/vqvae3.yaml). New: 20% of the examples see
# the sentence embedding alone (text_piece_drop; what an unseen phrasing falls back on). Both are to be checked on
# val against text_piece_drop 0 (the pilot the issue asks for).
#   motiongen train-lm --config configs/lm3.yaml        (after configs/vqvae3.yaml; re-run to resume)
base: lm2.yaml
train:
  corpus: data/combined3
  vqvae_dir: state/vqvae3
  cache_dir: runs/lm3_cache
  output_dir: runs/lm3-base
  export_dir: state/lm3-base
  text_piece_drop: 0.2
