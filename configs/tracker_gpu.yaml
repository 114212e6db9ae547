# The tracker of configs/tracker.yaml (same corpus, environment, rewards, terminations, randomisation, sampling and
# networks) trained on GPUs: physics on MuJoCo Warp (env.stepper warp), PPO on CUDA, 8x the environments.
#   1 GPU:  motiongen train-tracker --config configs/tracker_gpu.yaml
#   N GPUs: torchrun --standalone --nproc_per_node N -m motiongen.apps.cli train-tracker --config configs/tracker_gpu.yaml
# (under torchrun every process takes cuda:LOCAL_RANK and its own 4096 environments; rank 0 writes the run folder).
base: tracker.yaml
output_dir: runs/tracker_gpu
device: cuda
# 4096 envs x 24 steps = 98,304 samples an iteration, 8x the CPU run's 12,288: its 8000 iterations (98M samples)
# are 1000 here; 2000 leaves room to reach the targets. The std bounds come at the CPU run's sample counts.
max_steps: 2000
std_schedule: [[416, 0.3], [478, 0.15], [669, 0.075]]
eval_interval: 25          # the same 100 val clips, on the CPU MuJoCo env (rank 0)
env:
  num_envs: 4096
  stepper: warp
  warp_device: cuda
save_every: 25
