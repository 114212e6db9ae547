"""The motion-token grammar as a `transformers` logits processor, for sampling through HF `generate`
(TRL's GRPOTrainer samples this way).

After the prompt's `<|motion|>` marker a completion is: steps of five motion tokens, one per part in PART order,
then `<|endmotion|>`. The processor masks every other token, so sampled completions are always well formed
(`motiongen.generate` uses its own faster constrained sampler with the same rule). Under GRPO this makes the
sampling distribution the grammar-renormalised policy while TRL's importance ratios use the plain policy
log-probs of the sampled tokens -- a standard constrained-decoding approximation; no sampled token is ever
outside the grammar, so no reward is wasted on unparseable output.
"""
from __future__ import annotations

import torch
from transformers import LogitsProcessor, LogitsProcessorList

from motiongen.lm.vocab import MotionVocab
from motiongen.skeleton import NUM_PARTS


class MotionGrammarLogitsProcessor(LogitsProcessor):
    def __init__(self, vocab: MotionVocab, prompt_length: int, min_steps: int = 1, max_steps: int | None = None):
        self.vocab, self.prompt_length = vocab, int(prompt_length)
        self.min_steps, self.max_steps = int(min_steps), max_steps
        self._masks: dict[tuple[int, bool, bool], torch.Tensor] = {}

    def _mask(self, part: int, may_end: bool, must_end: bool, size: int, device) -> torch.Tensor:
        key = (part, may_end, must_end)
        m = self._masks.get(key)
        if m is None or m.shape[0] != size:
            m = torch.full((size,), float("-inf"))
            v = self.vocab
            if not must_end:
                lo = v.motion_offset + part * v.code_num
                m[lo:lo + v.code_num] = 0.0
            if may_end or must_end:
                m[v.end_id] = 0.0
            self._masks[key] = m
        return m.to(device)

    def __call__(self, input_ids: torch.LongTensor, scores: torch.FloatTensor) -> torch.FloatTensor:
        k = input_ids.shape[1] - self.prompt_length  # tokens generated so far (prompts are left-padded)
        step, part = divmod(max(k, 0), NUM_PARTS)
        may_end = part == 0 and step >= self.min_steps
        must_end = self.max_steps is not None and part == 0 and step >= self.max_steps
        return scores + self._mask(part, may_end, must_end, scores.shape[-1], scores.device)


def constrain_generate(model, vocab: MotionVocab, min_steps: int = 1, max_steps: int | None = None):
    """Patch `model.generate` (this instance only) so every call samples within the motion grammar."""
    original = model.generate

    def generate(*args, **kwargs):
        ids = kwargs.get("input_ids", args[0] if args else None)
        procs = kwargs.pop("logits_processor", None) or LogitsProcessorList()
        procs.append(MotionGrammarLogitsProcessor(vocab, ids.shape[1], min_steps, max_steps))
        return original(*args, logits_processor=procs, **kwargs)

    model.generate = generate
    return model
