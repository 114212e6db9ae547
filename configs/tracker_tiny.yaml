# Tiny tracker config for tests: a handful of envs, small networks, a few iterations.
seed: 0
corpus: null               # tests pass the tiny_corpus fixture path
split: train
max_clips: 8
output_dir: runs/tracker_tiny
max_steps: 3
save_every: 1
keep_checkpoints: 2
torch_threads: 1
env:
  num_envs: 8
  threads: 1
  sim_dt: 0.004
  randomization: {enabled: true, pool_size: 3}
ppo:
  num_steps_per_env: 8
  algorithm: {num_learning_epochs: 1, num_mini_batches: 2}
  actor: {hidden_dims: [32, 32]}
  critic: {hidden_dims: [32, 32]}
