"""Prompt format, the completion repair/reject rule, and command splitting.

Prompt (a plain string; its tokenization is stable because markers and motion tokens are added tokens and
the text is lowercased with single spaces):

    "<text> <|pose|> <to_a> <ll_b> <rl_c> <la_d> <ra_e> <|motion|>"

where the five pose tokens are the VQ-VAE tokens of a 4-frame window holding the robot's current pose.
Completion: the motion tokens, step by step, each step the five parts in PART order, then `<|endmotion|>`:

    "<to_.> <ll_.> <rl_.> <la_.> <ra_.> <to_.> ... <ra_.> <|endmotion|>"
"""
from __future__ import annotations

import re

import numpy as np

from motiongen.core.errors import MotionGenError
from motiongen.data.texts import split_steps
from motiongen.lm.vocab import (END_MOTION, MARKERS, MOTION, PAD, POSE, RESERVED_RE, MotionVocab, motion_token,
                                normalize_text, parse_motion_token)
from motiongen.core.skeleton import NUM_PARTS

MAX_PROMPT_CHARS = 300  # longer single commands are refused (the corpus texts are < 150 characters)


def check_text(text) -> str:
    """Validate and normalise one command text; MotionGenError with one line on bad input."""
    if not isinstance(text, str):
        raise MotionGenError(f"prompt must be a string, got {type(text).__name__}")
    norm = normalize_text(text)
    if not norm:
        raise MotionGenError("empty prompt: describe a motion, e.g. \"wave then squat\"")
    if len(norm) > MAX_PROMPT_CHARS:
        raise MotionGenError(f"prompt too long ({len(norm)} characters, at most {MAX_PROMPT_CHARS} per command)")
    m = RESERVED_RE.search(norm)
    if m:
        raise MotionGenError(f"prompt contains the reserved token {m.group(0)!r}")
    return norm


def pose_string(pose_tokens) -> str:
    codes = np.asarray(pose_tokens).reshape(-1)
    if codes.shape != (NUM_PARTS,):
        raise MotionGenError(f"pose tokens: expected {NUM_PARTS} codes, got shape {np.asarray(pose_tokens).shape}")
    return " ".join(motion_token(p, int(c)) for p, c in enumerate(codes))


def build_prompt(text: str, pose_tokens) -> str:
    """Command text + pose slot (five codes, e.g. `vq.pose_tokens(pose)[0]`) + start-of-motion marker."""
    return f"{check_text(text)} {POSE} {pose_string(pose_tokens)} {MOTION}"


def completion_string(codes, end: bool = True) -> str:
    """(n, 5) codes -> "<to_.> <ll_.> ... <|endmotion|>" (the SFT target)."""
    codes = np.asarray(codes)
    toks = [motion_token(p, int(c)) for step in codes for p, c in enumerate(step)]
    return " ".join(toks + ([END_MOTION] if end else []))


def completion_ids(codes, vocab: MotionVocab, end: bool = True) -> list[int]:
    codes = np.asarray(codes, dtype=np.int64)
    ids = (vocab.motion_offset + np.arange(NUM_PARTS) * vocab.code_num + codes).reshape(-1).tolist()
    return ids + ([vocab.end_id] if end else [])


_TOKEN_RE = re.compile(r"<\|[a-z]+\|>|<[a-z]+_\d+>|\S+")


def _to_items(completion, vocab: MotionVocab | None):
    """Normalise ids / token strings / one string into a list of ("m", part, code) | ("end",) | ("pad",) |
    ("start",) | ("other", repr)."""
    if isinstance(completion, str):
        completion = _TOKEN_RE.findall(completion)
    if hasattr(completion, "tolist"):  # numpy / torch
        completion = completion.tolist()
    items = []
    for t in completion:
        if isinstance(t, str):
            pc = parse_motion_token(t)
            if pc is not None:
                items.append(("m", *pc))
            elif t == END_MOTION:
                items.append(("end",))
            elif t == PAD:
                items.append(("pad",))
            elif t == MOTION:
                items.append(("start",))
            else:
                items.append(("other", t))
        else:
            if vocab is None:
                raise MotionGenError("parse_completion: token ids need the MotionVocab of their tokenizer")
            t = int(t)
            pc = vocab.part_code(t)
            if pc is not None:
                items.append(("m", *pc))
            elif t == vocab.end_id:
                items.append(("end",))
            elif t == vocab.pad_id:
                items.append(("pad",))
            elif t == vocab.motion_id:
                items.append(("start",))
            else:
                items.append(("other", t))
    return items


def parse_completion(completion, vocab: MotionVocab | None = None, max_steps: int | None = None,
                     min_steps: int = 1) -> tuple[np.ndarray | None, str]:
    """The one repair/reject rule for generated completions (used by `generate` and by the GRPO rewards).

    `completion`: token ids (list / numpy / torch; needs `vocab`), token strings, or one string of tokens.
    Returns (codes (n, 5) int64, status) or (None, "rejected:<reason>"). Rules, in order:

    1. Everything after the first `<|endmotion|>` is ignored; pad tokens are ignored anywhere; one leading
       `<|motion|>` (a completion that repeats the prompt's last marker) is skipped.
    2. Any other non-motion token before the end (text, `<|pose|>`, a second `<|motion|>`) -> rejected:foreign_token.
    3. Motion tokens are read in groups of five (one step). A step whose five tokens hold each part exactly
       once but out of PART order is put back in order (repaired:reordered); a step with a part twice ->
       rejected:part_order (its codes cannot be assigned to parts).
    4. A trailing incomplete step (1-4 tokens) is dropped (repaired:partial_step).
    5. No `<|endmotion|>` at all (e.g. cut off by a length limit) -> repaired:no_end, if rule 6 passes.
    6. Fewer than `min_steps` complete steps -> rejected:empty.
    7. More than `max_steps` steps -> the first `max_steps` are kept (repaired:truncated).
    8. A code outside [0, vocab.code_num) (token strings only) -> rejected:bad_code.

    status is "ok" when nothing had to be repaired, else "repaired:" + comma-separated reasons.
    """
    items = _to_items(completion, vocab)
    repairs: list[str] = []
    body, ended = [], False
    for k, it in enumerate(items):
        kind = it[0]
        if kind == "end":
            ended = True
            break
        if kind == "pad" or (kind == "start" and not body and all(i[0] == "pad" for i in items[:k])):
            continue
        if kind != "m":
            return None, "rejected:foreign_token"
        body.append((it[1], it[2]))
    if vocab is not None and any(c >= vocab.code_num for _, c in body):
        return None, "rejected:bad_code"
    n_full = len(body) // NUM_PARTS
    if len(body) % NUM_PARTS:
        repairs.append("partial_step")
    steps = []
    for s in range(n_full):
        chunk = body[s * NUM_PARTS:(s + 1) * NUM_PARTS]
        parts = [p for p, _ in chunk]
        if parts != list(range(NUM_PARTS)):
            if sorted(parts) != list(range(NUM_PARTS)):
                return None, "rejected:part_order"
            chunk = sorted(chunk)
            if "reordered" not in repairs:
                repairs.append("reordered")
        steps.append([c for _, c in chunk])
    if not ended:
        repairs.append("no_end")
    if len(steps) < max(1, min_steps):
        return None, "rejected:empty"
    if max_steps is not None and len(steps) > max_steps:
        steps = steps[:max_steps]
        repairs.append("truncated")
    codes = np.asarray(steps, dtype=np.int64).reshape(-1, NUM_PARTS)
    return codes, ("repaired:" + ",".join(repairs)) if repairs else "ok"


# ---------------------------------------------------------------------------------------- command splitting
def split_command(command: str) -> list[str]:
    """Split a multi-step command into steps, as people write sequences: at "then", "and then", "after that",
    "afterwards", "finally", "lastly", "followed by" (with or without a comma), sentence ends and ";"; at commas
    ("wave, squat, bow"); at "and" ("wave and squat", "wave, squat and bow", "wave, squat, and bow"). A leading
    "first" is dropped. What stays one step: a fragment that only qualifies its neighbour ("waving, left hand";
    "boxes, punching with the left fist"; "with the left arm, point up"), a piece that only says how a step ends
    ("arms up, then down"; "squat and stand back up"; "raise your arm and lower it"), "X and Y" where the corpus
    templates use that verb pair for one motion ("raise your hand and wave"), and simultaneous phrasings ("clap
    while walking", "walk and wave at the same time"): the corpus has no simultaneous compositions, so such a step
    is generated from its whole text. The full rule is in `motiongen.data.texts` (shared with the corpus, whose
    composition texts are written only with connectors this function splits back into their parts)."""
    return split_steps(command)


__all__ = ["build_prompt", "check_text", "completion_string", "completion_ids", "parse_completion", "pose_string",
           "split_command", "MARKERS", "MAX_PROMPT_CHARS"]
