# Tiny VQ-VAE for tests and smoke runs (trains a few steps in seconds).
model:
  code_num: 32
  code_dim: 16
  enc_width: 24
  dec_width: 64
  depth: 1
  dilation_growth: 3
  ema_decay: 0.9
  reset_threshold: 0.5
  beta: 0.02
loss:
  feat: 1.0
  pos: 1.0
  vel: 0.5
  bone: 1.0
  pos_scale: 10.0
train:
  corpus: data/corpus
  output_dir: runs/vqvae_tiny
  seed: 0
  window: 32
  batch_size: 8
  lr: 3.0e-3
  warmup_steps: 5
  max_steps: 30
  min_lr_ratio: 0.1
  grad_clip: 1.0
  log_every: 5
  eval_every: 15
  save_every: 10
  val_clips: 8
  num_threads: 1
