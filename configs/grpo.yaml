# Humanoid-R0 GRPO fine-tuning: `accelerate launch grpo_finetune.py --config configs/grpo.yaml [key=value ...]`
# Our keys (model ... lora_*, num_threads; `python grpo_finetune.py --help`) and TRL GRPOConfig fields (the rest;
# TRL's defaults apply to any left out). An unknown key is an error.
model: checkpoints/lm-pose-sft      # the SFT LM GRPO starts from: base SFT -> pose-aware SFT (configs/lm_pose.yaml)
                                    # -> GRPO; any LM folder from `motiongen train-lm` (e.g. checkpoints/lm-base)
vqvae: checkpoints/vqvae            # decoder used by every reward
corpus: data/corpus                 # `motiongen data build --out data/corpus`
output_dir: runs/grpo
seed: 0
n_prompts: 2000                     # training-split clips turned into prompts
pose_sources:                       # what fills the prompt's pose slot (fractions)
  first_frame: 0.4                  # the clip's own first frame
  other_last_frame: 0.4             # the last frame of another clip (a robot mid-task)
  stand: 0.2                        # the standard standing pose
# rewards (eq. 10): R = w_smooth*R_smooth (or R+) + w_skeleton*R_skeleton + w_consistency*R_cons + w_sft*R_SFT
smooth_variant: plain               # plain: -s (eq. 5) | normalized: exp(-|s-mu|/sigma) (eq. 6)
mu: 0.08
sigma: 0.104177
skeleton_profile: g1
k: 100.0
w_smooth: 1.0
w_skeleton: 1.0
w_consistency: 1.0
w_sft: 0.8
# GRPO
num_generations: 8                  # group size G
per_device_train_batch_size: 16     # completions per step per process (= 2 prompts x G)
gradient_accumulation_steps: 1
max_completion_length: 251          # 50 steps x 5 parts + end marker (10 s)
temperature: 1.0
constrained_sampling: true        # sample only well-formed motion (motiongen.lm.grammar); false = raw LM sampling
top_k: 10                           # sample as `motiongen generate` does (its shipped top-k), so GRPO trains what ships
beta: 0.04                          # KL to the reference model (> 0 so KL is measured and logged)
num_iterations: 1
learning_rate: 3.0e-5
lr_scheduler_type: constant_with_warmup
warmup_steps: 5
scale_rewards: group
# sum_then_normalize (TRL default): advantage of the weighted sum, so the component with the largest spread
# (R_SFT here) decides the ranking; normalize_then_sum: each component standardised within its group first
multi_objective_aggregation: normalize_then_sum   # R_SFT spread is ~15x R_cons and ~60x R_smooth
loss_type: dapo
max_steps: 150
save_steps: 10
save_total_limit: null
save_only_model: false
logging_steps: 1                    # one log.jsonl row per step (the surge detector reads them)
disable_dropout: true
lora: false                         # LoRA through peft (merged into the weights when saved)
lora_r: 16
lora_alpha: 32
lora_target_modules: [c_attn, c_proj]
use_cpu: true                       # multi-GPU: false, with bf16: true and an accelerate/DeepSpeed config
bf16: false
num_threads: 1                      # 1 beats 2 on a shared 2-core CPU; raise on an idle machine
report_to: [tensorboard]
