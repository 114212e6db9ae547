# Issue 27: configs/grpo_lm3.yaml with one change, R+'s target. There mu = 0.083 is the mean smoothness of
# data/combined3, which mixes scripted clips (s ~ 0.05 m/frame) and real ones (s ~ 0.14): R0 (state/lm3-r0) slowed the
# real test motions (Table 1 Smooth 0.117 -> 0.103 against the Real row's 0.142) and its FID on the real test split
# rose 7.5 -> 10.5. Here each prompt's mu is the smoothness of its own ground-truth clip (smooth_target:
# ground_truth); sigma as before.
# `python grpo_finetune.py --config configs/grpo_lm3_gt.yaml --select-before-surge`
model: state/lm3-pose-para         # configs/lm3*.yaml (base) -> configs/lm3_pose_para.yaml (pose-aware SFT) -> GRPO
vqvae: state/vqvae3                # decoder used by every reward
corpus: data/combined3             # configs/lm3.yaml's corpus: the texts and motions the round-3 LMs were trained on
output_dir: runs/grpo_lm3_gt
seed: 0
n_prompts: 2000                     # training-split clips turned into prompts
start_pose: any_frame               # first_last (configs/grpo.yaml) | any_frame: pose_sources has an any_frame share
pose_sources:                       # what fills the prompt's pose slot (fractions)
  first_frame: 0.2                  # the clip's own first frame
  other_last_frame: 0.2             # the last frame of another clip (a robot that finished a task)
  stand: 0.1                        # the standard standing pose
  any_frame: 0.5                    # a frame from anywhere in another clip (configs/lm2_pose.yaml: any_frame_rate 0.5)
# rewards (eq. 10): R = w_smooth*R_smooth (or R+) + w_skeleton*R_skeleton + w_consistency*R_cons + w_sft*R_SFT
smooth_variant: normalized          # plain: -s (eq. 5) | normalized: exp(-|s-mu|/sigma) (eq. 6)
# mu, sigma: mean and std of s over the 5,120 train clips of data/corpus (data/corpus2 has the same motions), from
# `python -m rewards.smooth_stats --corpus data/corpus --out eval/results/smooth_stats.json` (Real on the test
# split: Smooth 0.0486, eval/results/real.md)
mu: 0.083434
sigma: 0.093943
smooth_target: ground_truth        # mu = s of each prompt's ground-truth clip (mu above unused)
skeleton_profile: g1
k: 100.0
w_smooth: 1.0
w_skeleton: 1.0
w_consistency: 1.0
w_sft: 1.5
# GRPO
num_generations: 8                  # group size G
per_device_train_batch_size: 16     # completions per step per process (= 2 prompts x G)
gradient_accumulation_steps: 1
max_completion_length: 251          # 50 steps x 5 parts + end marker (10 s)
temperature: 1.0
constrained_sampling: true        # sample only well-formed motion (motiongen.lm.grammar); false = raw LM sampling
top_k: 5                            # the SFT's val-chosen top-k (it samples with guidance 3, which GRPO's generate has not)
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
max_steps: 100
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
