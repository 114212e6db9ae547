# Tiny LM for tests and smoke runs (trains a few steps in seconds).
model:
  n_layer: 2
  n_embd: 32
  n_head: 2
  n_positions: 320
  dropout: 0.0
train:
  corpus: data/corpus
  vqvae_dir: checkpoints/vqvae
  cache_dir: runs/lm_cache
  output_dir: runs/lm_tiny
  pose_conditioning: false
  seed: 0
  batch_size: 8
  lr: 3.0e-3
  warmup_steps: 5
  max_steps: 30
  log_every: 5
  eval_every: 15
  save_every: 10
  val_clips: 8
  num_threads: 1
