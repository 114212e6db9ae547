# Tiny evaluator for tests and smoke runs (a few seconds on the 90-clip test corpus).
model:
  embed_dim: 512
  motion_width: 32
  motion_hidden: 32
  text_hidden: 64
  dropout: 0.0
  embed_scale: 10.0
  init_temperature: 0.07
train:
  corpus: data/corpus
  output_dir: runs/evaluator_tiny_work
  export_dir: runs/evaluator_tiny
  seed: 0
  batch_size: 16
  lr: 3.0e-3
  warmup_steps: 2
  max_epochs: 3
  max_minutes: 5.0
  patience: 3
  num_threads: 1
  val_repeats: 1
  final_repeats: 2
