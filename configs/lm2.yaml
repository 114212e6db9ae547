# Second round, base LM (SFT): the text is read by the frozen pretrained MiniLM (model.text_encoder: minilm,
# motiongen/lm/textlm.py) instead of a word vocabulary trained on the corpus; stand pose in the pose slot, as
# configs/lm.yaml. Trained on the corpus rebuilt with the widened texts (data/corpus2: same motions as
# data/corpus, byte for byte). 10% of the texts are replaced by the content-free one, so classifier-free
# guidance contrasts with a learnt unconditional model. One cosine schedule over the wall time that the first
# round's two base stages took together (26 + 45 min on this 2-core CPU; MiniLM adds ~0.1 s per step).
# text_word_embeddings: the first run without it (git 0bdf986 code, 2,264 steps) confused sides: category check
# 74.5% against round 1's 84.4%, wave_right 0%, wave_left 8% (both -> wave_both); MiniLM's final states of "left"
# and "right" in the same sentence have cosine 0.88-0.91, its input embeddings 0.49 (docs/RESULTS.md).
# `motiongen train-lm --config configs/lm2.yaml` (re-run the same command to resume)
model:
  n_layer: 4
  n_embd: 192
  n_head: 6
  n_positions: 320     # ~40 word pieces + 7 pose/marker + 250 motion (50 steps = 200 frames) + end
  dropout: 0.1
  text_encoder: minilm
  text_word_embeddings: true   # + MiniLM's frozen word-piece embeddings (its final states blur left/right)
train:
  corpus: data/corpus2
  vqvae_dir: checkpoints/vqvae
  cache_dir: runs/lm_cache
  output_dir: runs/lm2-base
  export_dir: checkpoints/lm2-base
  pose_conditioning: false
  cond_drop: 0.1
  seed: 0
  batch_size: 32
  lr: 2.0e-3
  weight_decay: 0.01
  warmup_steps: 60
  max_steps: 4000           # upper bound; the time budget below usually ends the run
  min_lr_ratio: 0.05
  grad_clip: 1.0
  log_every: 20
  eval_every: 150
  save_every: 50
  val_clips: 320
  max_steps_per_motion: 50
  num_threads: 1       # 1 thread beats 2 on this shared 2-core CPU
  time_budget_minutes: 72  # cosine schedule over this much wall time (see train_lm.LMTrainConfig)
  bf16: auto           # bfloat16 only where the hardware has it (emulated: 8x slower per step)
