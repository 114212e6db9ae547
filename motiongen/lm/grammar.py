"""The motion-token grammar as a `transformers` logits processor, for sampling through HF `generate`
(`generate(..., logits_processor=LogitsProcessorList([MotionGrammarLogitsProcessor(vocab)]))`; TRL's
GRPOTrainer samples this way, see motiongen.grpo.trainer), and as a regular expression over the token strings
(`motion_regex`, for samplers that take one: vLLM's structured outputs).

After the prompt's `<|motion|>` marker a completion is: steps of five motion tokens, one per part in PART order,
then `<|endmotion|>`. The processor masks every other token, so sampled completions are always well formed
(`motiongen.apps.generate` uses its own faster constrained sampler with the same rule). Under GRPO this makes the
sampling distribution the grammar-renormalised policy while TRL's importance ratios use the plain policy
log-probs of the sampled tokens -- a standard constrained-decoding approximation; no sampled token is ever
outside the grammar, so no reward is wasted on unparseable output.
"""
from __future__ import annotations

import torch
from transformers import LogitsProcessor

from motiongen.core.errors import MotionGenError
from motiongen.lm.vocab import END_MOTION, MotionVocab
from motiongen.core.skeleton import NUM_PARTS, PART_NAMES, PART_PREFIX


def motion_regex(vocab: MotionVocab, min_steps: int = 1, max_steps: int | None = None) -> str:
    """The grammar of `MotionGrammarLogitsProcessor` as a regex over the completion's text: min..max steps of one
    token per part in PART order (codes 0..code_num-1), then `<|endmotion|>`."""
    code = "(?:" + "|".join(str(c) for c in range(vocab.code_num)) + ")"  # exactly the codes that have a token
    step = "".join(f"<{PART_PREFIX[p]}_{code}>" for p in PART_NAMES)
    return f"(?:{step}){{{int(min_steps)},{'' if max_steps is None else int(max_steps)}}}" + \
        END_MOTION.replace("|", r"\|")


class MotionGrammarLogitsProcessor(LogitsProcessor):
    """Each row's position in the grammar is counted from its last `<|motion|>` marker (a completion never holds
    one), so one instance serves any number of `generate` calls, prompt lengths and paddings. `calls` counts the
    generation steps it masked, for callers to check that it was applied."""

    def __init__(self, vocab: MotionVocab, min_steps: int = 1, max_steps: int | None = None):
        self.vocab, self.min_steps, self.max_steps = vocab, int(min_steps), max_steps
        self.calls = 0
        self._allowed: torch.Tensor | None = None

    def _allowed_table(self, size: int, device) -> torch.Tensor:
        """(NUM_PARTS + 1, vocab) bool: row p = the codes of part p, row NUM_PARTS = the end marker."""
        t = self._allowed
        if t is None or t.shape[1] != size or t.device != device:
            v = self.vocab
            t = torch.zeros(NUM_PARTS + 1, size, dtype=torch.bool)
            for part in range(NUM_PARTS):
                lo = v.motion_offset + part * v.code_num
                t[part, lo:lo + v.code_num] = True
            t[NUM_PARTS, v.end_id] = True
            self._allowed = t = t.to(device)
        return t

    def __call__(self, input_ids: torch.LongTensor, scores: torch.FloatTensor) -> torch.FloatTensor:
        self.calls += 1
        marker = input_ids == self.vocab.motion_id
        if not bool(marker.any(dim=1).all()):
            raise MotionGenError("motion grammar: a prompt has no <|motion|> marker")
        k = marker.flip(1).int().argmax(dim=1)  # tokens generated after each row's last marker
        step, part = k // NUM_PARTS, k % NUM_PARTS
        may_end = (part == 0) & (step >= self.min_steps)
        must_end = (part == 0) & (step >= self.max_steps) if self.max_steps is not None else torch.zeros_like(may_end)
        table = self._allowed_table(scores.shape[-1], scores.device)
        keep = (table[part] & ~must_end[:, None]) | (table[NUM_PARTS] & (may_end | must_end)[:, None])
        return scores.masked_fill(~keep, float("-inf"))
