# Base text-to-motion LM (SFT): the pose slot always holds the G1 stand pose, as the paper's base model,
# which knows only the standard initial posture. `motiongen train-lm --config configs/lm.yaml`
model:
  n_layer: 4
  n_embd: 192
  n_head: 6
  n_positions: 320     # 30 text + 7 pose/marker + 250 motion (50 steps = 200 frames) + end
  dropout: 0.1
train:
  corpus: data/corpus
  vqvae_dir: checkpoints/vqvae
  cache_dir: runs/lm_cache
  output_dir: runs/lm-base
  export_dir: checkpoints/lm-base
  pose_conditioning: false
  seed: 0
  batch_size: 32
  lr: 2.0e-3
  weight_decay: 0.01
  warmup_steps: 60
  max_steps: 2000           # upper bound; the time budget below usually ends the run
  min_lr_ratio: 0.05
  grad_clip: 1.0
  log_every: 20
  eval_every: 150
  save_every: 50
  val_clips: 320
  max_steps_per_motion: 50
  num_threads: 1       # 1 thread beats 2 on this shared 2-core CPU
  time_budget_minutes: 26  # cosine schedule over this much wall time (see train_lm.LMTrainConfig)
  bf16: auto           # bfloat16 only where the hardware has it (emulated: 8x slower per step)
