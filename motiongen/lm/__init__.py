"""Text-to-motion language model: vocabulary, prompt format, the completion repair rule, model and sampler.

    from motiongen.lm import build_prompt, parse_completion, motion_token, MotionVocab

Importing the package registers the text-conditioned model type (motiongen.lm.textlm) with transformers' Auto
classes, so `AutoModelForCausalLM.from_pretrained(dir)` (TRL, grpo_finetune.py) loads both kinds of checkpoint.
"""
from motiongen.lm import textlm  # noqa: F401  (registers the `motiongen_gpt2` model type)
from motiongen.lm.prompt import build_prompt, check_text, completion_string, parse_completion, split_command
from motiongen.lm.vocab import (END_MOTION, MOTION, PAD, POSE, UNK, MotionVocab, motion_token, normalize_text,
                                parse_motion_token)

__all__ = ["build_prompt", "check_text", "completion_string", "parse_completion", "split_command", "MotionVocab",
           "motion_token", "parse_motion_token", "normalize_text", "END_MOTION", "MOTION", "PAD", "POSE", "UNK"]
