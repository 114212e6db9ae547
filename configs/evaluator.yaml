# Text-motion retrieval evaluator (Guo et al. 2022 style) for the T2M tables.
# `motiongen train-evaluator --config configs/evaluator.yaml` (about 10 min on 1 CPU thread).
model:
  embed_dim: 512         # embedding size of both encoders
  motion_width: 128      # conv channels of the motion encoder
  motion_hidden: 128     # bi-GRU hidden size per direction
  text_hidden: 512       # MLP width over the 384-d MiniLM sentence embedding
  dropout: 0.1
  embed_scale: 10.0      # embeddings are unit vectors times this (distances in [0, 20])
  init_temperature: 0.07 # InfoNCE temperature at the start (learned)
train:
  corpus: data/corpus
  output_dir: runs/evaluator          # run folder: MiniLM cache, resume state, best/ (not committed)
  export_dir: checkpoints/evaluator   # the shipped checkpoint (best val epoch)
  seed: 0
  batch_size: 128
  lr: 1.0e-3
  min_lr_ratio: 0.05
  weight_decay: 1.0e-4
  warmup_steps: 100
  max_epochs: 20
  max_minutes: 10.0      # wall-clock budget for the epochs; stops after the epoch that would overrun
  patience: 8            # epochs without a val top-1 gain before stopping
  grad_clip: 1.0
  num_threads: 1         # the CPU is shared with other training jobs
  val_repeats: 5         # text pairings averaged for the per-epoch val score
  final_repeats: 20      # repetitions for the final val and Real-row (test) metrics
