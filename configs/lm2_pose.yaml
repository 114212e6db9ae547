# Second round, pose-aware SFT, fine-tuned from configs/lm2.yaml's base: the pose slot holds the clip's own
# first pose, or (start_pose: any_frame, half of each epoch's examples) a frame from anywhere in another clip --
# mid-squat, mid-lunge, mid-step -- with a transition from that pose into the clip as the start of the target
# (motiongen/lm/start_poses.py; 2 precomputed pairs per clip, cached). The val loss that picks best/ is the
# first-frame one, as in the first round; the any-frame val loss is logged beside it. 20 min instead of the
# first round's 14: the pairs are more varied.
# `motiongen train-lm --config configs/lm2_pose.yaml` (after configs/lm2.yaml)
model:
  n_layer: 4
  n_embd: 192
  n_head: 6
  n_positions: 320
  dropout: 0.1
  text_encoder: minilm
  text_word_embeddings: true   # + MiniLM's frozen word-piece embeddings (its final states blur left/right)
  init_from: checkpoints/lm2-base
train:
  corpus: data/corpus2
  vqvae_dir: checkpoints/vqvae
  cache_dir: runs/lm_cache
  output_dir: runs/lm2-pose-sft
  export_dir: checkpoints/lm2-pose-sft
  export_fp16: true         # half-size file (loaded back as float32): keeps checkpoints/ under 80 MB
  pose_conditioning: true
  start_pose: any_frame
  any_frame_rate: 0.5
  any_frame_variants: 2
  cond_drop: 0.1
  seed: 1
  batch_size: 32
  lr: 1.0e-3
  weight_decay: 0.01
  warmup_steps: 20
  max_steps: 2000           # upper bound; the time budget below usually ends the run
  min_lr_ratio: 0.05
  grad_clip: 1.0
  log_every: 20
  eval_every: 200
  save_every: 50
  val_clips: 320
  max_steps_per_motion: 50
  num_threads: 1
  time_budget_minutes: 20
  bf16: auto           # bfloat16 only where the hardware has it (emulated: 8x slower per step)
