# Round 2 (issue 14): choose w_SFT, beta and the number of GRPO steps for lm2-r0, on the VAL split.
# Every run is configs/grpo_lm2.yaml (R+ with our mu/sigma, any-frame start poses) from checkpoints/lm2-pose-sft,
# with the overrides below. The issue's R0 targets are about staying close to the SFT model (FID <= 1.05x base,
# R-Precision >= base - 0.01, Smooth within 10% of Real) while the consistency error halves, so the grid leans to
# more SFT weight, more KL and fewer steps than round 1's 150-step recipe (w_SFT 0.8, beta 0.04).
#   choose:  python -m eval.ablation --config configs/ablation_lm2.yaml                       (val, this file)
#   Table 2: python -m eval.ablation --config configs/ablation_lm2.yaml --eval-only eval.split=test out=eval/results/table2
# The chosen run is then selected (surge guard) and exported as checkpoints/lm2-r0 (docs/RESULTS.md).
grpo:
  script: grpo_finetune.py
  config: configs/grpo_lm2.yaml
  output_key: output_dir
  model_subdir: final
  runs_dir: runs/ablation_lm2
  timeout_minutes: 30
  overrides:
    save_steps: 10
  note: "GRPO from lm2-pose-sft with configs/grpo_lm2.yaml; each run's w_SFT, beta and max_steps as named; train_s in the table JSON"
runs:
  - {name: n-w0.8-b0.04-s40, smooth_variant: normalized, w_sft: 0.8, beta: 0.04, max_steps: 40}
  - {name: n-w1.5-b0.04-s40, smooth_variant: normalized, w_sft: 1.5, beta: 0.04, max_steps: 40}
  - {name: n-w3-b0.04-s40, smooth_variant: normalized, w_sft: 3.0, beta: 0.04, max_steps: 40}
  - {name: n-w1.5-b0.2-s40, smooth_variant: normalized, w_sft: 1.5, beta: 0.2, max_steps: 40}
  - {name: n-w1.5-b0.04-s100, smooth_variant: normalized, w_sft: 1.5, beta: 0.04, max_steps: 100}
  - {name: n-w3-b0.2-s100, smooth_variant: normalized, w_sft: 3.0, beta: 0.2, max_steps: 100}
eval:
  evaluator: checkpoints/evaluator
  corpus: data/corpus2
  base_model: checkpoints/lm2-pose-sft
  reference_models: {lm2-base: checkpoints/lm2-base}   # the issue's R0 targets are relative to the base
  split: val
  repeats: 3
  max_clips: 320
  gen_batch_size: 64
  temperature: 1.0
  top_k: null
  top_p: null
  seed: 0
  threads: 1
out: eval/results/ablation_lm2_val
