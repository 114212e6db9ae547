# Tiny GRPO run for tests and smoke runs (a few steps of a tiny LM; see tests/test_grpo_smoke.py).
model: runs/lm_tiny_export
vqvae: runs/vqvae_tiny/best
corpus: data/corpus
output_dir: runs/grpo_tiny
seed: 0
n_prompts: 16
pose_sources: {first_frame: 0.4, other_last_frame: 0.4, stand: 0.2}
smooth_variant: plain
mu: 0.08
sigma: 0.104177
skeleton_profile: g1
k: 100.0
w_smooth: 1.0
w_skeleton: 1.0
w_consistency: 1.0
w_sft: 0.8
num_generations: 4
per_device_train_batch_size: 4
gradient_accumulation_steps: 1
max_completion_length: 41
temperature: 1.0
constrained_sampling: true        # sample only well-formed motion (motiongen.lm.grammar); false = raw LM sampling
top_k: 10                          # as configs/grpo.yaml
beta: 0.04
num_iterations: 1
learning_rate: 1.0e-4
lr_scheduler_type: constant
warmup_steps: 0
scale_rewards: group
multi_objective_aggregation: normalize_then_sum
loss_type: dapo
max_steps: 2
save_steps: 1
save_total_limit: null
save_only_model: false
logging_steps: 1
disable_dropout: true
lora: false
lora_r: 4
lora_alpha: 8
use_cpu: true
bf16: false
num_threads: 1
report_to: [tensorboard]
