#!/usr/bin/env python
"""Humanoid-R0: GRPO fine-tuning of the text-to-motion LM with physics-aware rewards (TRL GRPOTrainer).

    accelerate launch grpo_finetune.py --config configs/grpo.yaml [key=value ...] [--select-before-surge]
    python grpo_finetune.py --config configs/grpo.yaml max_steps=5            # one CPU process
    accelerate launch --multi_gpu --num_processes 2 grpo_finetune.py --config configs/grpo.yaml max_steps=5
        # two CPU processes (gloo, as the config says use_cpu: true); accelerate's --cpu starts only one

The entry point `accelerate launch` runs; the stage itself is the package motiongen.grpo:
- config (motiongen.grpo.config): one YAML (plus key=value overrides, YAML values) holding TRL's own
  `GRPOConfig` fields (learning_rate, num_generations, beta, loss_type, ...; TRL's defaults apply to those left
  out), our keys (`MotionArgs`: model, corpus, vqvae, prompts, LoRA, resume) and the reward keys
  (`rewards.config.GRPORewardConfig`); an unknown key is an error. The run flags --output-dir --max-steps --seed
  --save-every --fresh are every trainer's (motiongen.core.training). `--help` lists our keys.
- rewards (paper eq. 10): R = R_smooth (or R+) + R_skeleton + R_cons + w_SFT * R_SFT, one TRL reward function per
  term (`rewards.trl_adapters`), weighted by TRL's `reward_weights` and combined into advantages as
  `rewards.functions.advantages` states (configs/grpo.yaml: normalize_then_sum).
- sampling within the motion grammar (`motiongen.lm.grammar`, constrained_sampling) on every path: the LM's own
  `generate` applies the grammar's logits processor, vLLM gets it as a structured-outputs regex
  (motiongen.grpo.trainer).
- prompts (motiongen.grpo.prompts): the training split with the pose slot filled by real poses (a clip's own
  first frame, the last frame of another clip, or the stand pose; with `start_pose: any_frame` also a frame from
  anywhere in another clip, as the pose-aware SFT draws them), so the consistency reward has something to teach.
- logs per step go to TensorBoard and `log.jsonl` in the output folder; checkpoints every `save_steps`
  (--save-every); re-running the same command resumes from the last complete checkpoint.

Kill-safe (motiongen.grpo.checkpoints): a run killed at any moment (SIGKILL, OOM) and re-run with the same command
ends with the same weights as an uninterrupted one (bitwise on CPU). Each `checkpoint-N` is written aside and
renamed into place when whole; optimizer, LR-scheduler and RNG states are safetensors / JSON (not pickles),
together with our own counters (`motiongen_state.json`) and, for a checkpoint inside a generation block
(num_iterations > 1), TRL's buffered completions. `log.jsonl` drops the rows of the steps a resumed run redoes;
`final/` and `best/` are swapped in atomically; a run resumed from a checkpoint at max_steps trains no further.

Multi-GPU: the same script under `accelerate launch --config_file <your accelerate/deepspeed yaml>`; set
`use_cpu: false` and `bf16: true` in the config (see configs/grpo.yaml).
"""
import sys

from motiongen.grpo.run import main

if __name__ == "__main__":
    sys.exit(main(description=__doc__))
