# Pose-aware SFT variant: the pose slot holds each clip's own first pose. Fine-tuned from the base model
# (which already maps text to motion), so it only has to learn to start from the given pose.
# `motiongen train-lm --config configs/lm_pose.yaml` (after configs/lm.yaml)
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
  output_dir: runs/lm-pose-sft
  export_dir: checkpoints/lm-pose-sft
  pose_conditioning: true
  seed: 1
  batch_size: 32
  lr: 1.0e-3
  weight_decay: 0.01
  warmup_steps: 20
  max_steps: 1000           # upper bound; the time budget below usually ends the run
  min_lr_ratio: 0.05
  grad_clip: 1.0
  log_every: 20
  eval_every: 200
  save_every: 50
  val_clips: 320
  max_steps_per_motion: 50
  num_threads: 1       # 1 thread beats 2 on this shared 2-core CPU
  time_budget_minutes: 14  # cosine schedule over this much wall time (see train_lm.LMTrainConfig)
  bf16: auto           # bfloat16 only where the hardware has it (emulated: 8x slower per step)
