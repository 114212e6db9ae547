# Table 2 / Fig. 4: GRPO w_SFT ablation, `python -m eval.ablation`.
# Short runs sized for this 2-core CPU: each GRPO run is `max_steps` optimizer steps from the SFT model;
# the overrides below are passed to grpo_finetune.py as key=value after `--config`.
grpo:
  script: grpo_finetune.py
  config: configs/grpo.yaml
  output_key: output_dir        # the override that names each run's output folder
  model_subdir: final           # grpo_finetune.py writes the fine-tuned model to <output_dir>/final
  runs_dir: runs/ablation       # run folders + <name>.done.json markers (reruns skip finished runs)
  timeout_minutes: 30           # per run
  overrides:
    max_steps: 30
    save_steps: 10
    corpus: data/corpus
  note: "30 GRPO steps per run from the SFT model (the paper trains far longer); measured wall time per run is in the table JSON (train_s)"
runs:
  # plain smooth reward R_smooth = -s (paper eq. 5)
  - {w_sft: 0.3, smooth_variant: plain}
  - {w_sft: 0.5, smooth_variant: plain}
  - {w_sft: 0.8, smooth_variant: plain}
  - {w_sft: 1.0, smooth_variant: plain}
  # normalized smooth reward R+_smooth = exp(-|s - mu| / sigma) (paper eq. 6)
  - {w_sft: 0.25, smooth_variant: normalized}
  - {w_sft: 0.5, smooth_variant: normalized}
  - {w_sft: 0.8, smooth_variant: normalized}
  - {w_sft: 1.25, smooth_variant: normalized}
  - {w_sft: 1.5, smooth_variant: normalized}
eval:
  evaluator: checkpoints/evaluator
  corpus: data/corpus
  base_model: checkpoints/lm-pose-sft   # the SFT model the runs start from (configs/grpo.yaml model) (a reference row); null to skip
  repeats: 3                        # repetitions per run (sized for this CPU; Table 1 uses more); the table says how many
  max_clips: 320                    # the first 320 test clips (sized for this CPU; Table 1 uses all 2,560)
  gen_batch_size: 64
  temperature: 1.0
  top_k: null
  top_p: null
  seed: 0
  threads: 1
out: eval/results/table2
