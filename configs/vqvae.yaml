# Five-part VQ-VAE motion tokenizer (tokenizer_vqvae). `motiongen train-vqvae --config configs/vqvae.yaml`
model:
  code_num: 512        # codes per part (T2M-GPT default)
  code_dim: 64
  enc_width: 96        # per-part encoder channels
  dec_width: 256       # decoder channels at token rate (128 at full frame rate)
  depth: 2             # residual blocks per resolution
  dilation_growth: 3
  ema_decay: 0.99
  reset_threshold: 1.0 # EMA usage count below which a code is re-seeded from encoder outputs
  beta: 0.02           # commitment weight
loss:
  feat: 1.0            # smooth-L1 on standardised features
  pos: 1.0             # L1 on integrated canonical keypoints (x pos_scale)
  vel: 0.5             # L1 on per-frame keypoint displacement (x pos_scale)
  bone: 4.0            # L1 on the six checked bone lengths (x pos_scale); 1.0 for steps 0-1750 of the shipped run
  pos_scale: 10.0
train:
  corpus: data/corpus
  output_dir: runs/vqvae
  seed: 0
  window: 64
  batch_size: 64
  lr: 1.0e-3
  warmup_steps: 200
  max_steps: 4500
  min_lr_ratio: 0.05
  grad_clip: 1.0
  log_every: 20
  eval_every: 500
  save_every: 250
  val_clips: 300
  num_threads: 2
