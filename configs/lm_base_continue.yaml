# Second stage of the base LM: continue training checkpoints/lm-base (produced by configs/lm.yaml, 26 min,
# val loss still falling) with a fresh cosine schedule. Stand pose in the pose slot, as configs/lm.yaml.
# `motiongen train-lm --config configs/lm_base_continue.yaml` (after configs/lm.yaml)
model:
  n_layer: 4
  n_embd: 192
  n_head: 6
  n_positions: 320
  dropout: 0.1
  init_from: checkpoints/lm-base
train:
  corpus: data/corpus
  vqvae_dir: checkpoints/vqvae
  cache_dir: runs/lm_cache
  output_dir: runs/lm-base-continue
  export_dir: checkpoints/lm-base   # best val step replaces stage 1 at the end (its MANIFEST is kept inside)
  pose_conditioning: false
  seed: 2
  batch_size: 32
  lr: 1.0e-3
  weight_decay: 0.01
  warmup_steps: 30
  max_steps: 4000           # upper bound; the time budget below ends the run
  min_lr_ratio: 0.05
  grad_clip: 1.0
  log_every: 20
  eval_every: 150
  save_every: 50
  val_clips: 320
  max_steps_per_motion: 50
  num_threads: 1
  time_budget_minutes: 45
  bf16: auto           # bfloat16 only where the hardware has it (emulated: 8x slower per step)
