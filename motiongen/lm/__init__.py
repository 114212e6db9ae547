"""Text-to-motion language model: vocabulary, prompt format, the completion repair rule, model and sampler.

    from motiongen.lm import build_prompt, parse_completion, motion_token, MotionVocab
"""
from motiongen.lm.prompt import build_prompt, check_text, completion_string, parse_completion, split_command
from motiongen.lm.vocab import (END_MOTION, MOTION, PAD, POSE, UNK, MotionVocab, motion_token, normalize_text,
                                parse_motion_token)

__all__ = ["build_prompt", "check_text", "completion_string", "parse_completion", "split_command", "MotionVocab",
           "motion_token", "parse_motion_token", "normalize_text", "END_MOTION", "MOTION", "PAD", "POSE", "UNK"]
