"""`motiongen generate "wave then squat"`: text in, a 15-keypoint G1 motion out (and the Python API).

    from motiongen.apps.generate import MotionGenerator
    gen = MotionGenerator.from_pretrained()                    # checkpoints/lm-r0 + the VQ-VAE it names
    res = gen.generate("wave then squat", seed=0)              # GenerationResult(keypoints, texts, segments, tokens)
    motions = gen.generate_batch(["squat", "bow"], seed=0)     # one step each, canonical frame (see there)

A command is split into steps (`motiongen.lm.prompt.split_command`); each step is generated with the pose slot
holding the last pose of the previous step (the first: the start pose, by default the G1 stand pose), decoded
by the VQ-VAE and placed where the previous step ended (same position and heading); the first step starts at
the start pose's position and heading. Sampling is constrained so every completion is well-formed.
"""
from __future__ import annotations

import argparse
import contextlib
import json
import sys
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from motiongen.apps.simulate import simulate_command, summary_line
from motiongen.core.errors import MotionGenError
from motiongen.core.geometry import apply_placement, placement_of
from motiongen.core.io import atomic_path, check_output_path, write_atomic_file
from motiongen.core.render import check_animation_path, render_stick_figures
from motiongen.core.skeleton import FPS, check_keypoints, check_plausible_keypoints
# torch and transformers (motiongen.lm, tokenizer_vqvae) and MuJoCo (tracker) are imported inside the functions that
# use them: `motiongen generate --help`, and the scripts that take only the sampling flags from here, load none.

DEFAULT_MODEL_DIR = Path(__file__).resolve().parents[2] / "checkpoints" / "lm-r0"  # Humanoid-R0: pose-aware + GRPO
MAX_COMMAND_STEPS = 8
MAX_COMMAND_CHARS = 1000
# The sampling arguments of sample_codes / generate_batch / generate (and the flags of add_sampling_arguments).
SAMPLING_FLAGS = ("temperature", "top_k", "top_p", "guidance", "guidance_start", "side_guidance", "blank_unseen",
                  "text_snap", "snap_k")


@dataclass
class GenerationResult:
    keypoints: np.ndarray  # (T, 15, 3) float32, world frame
    texts: list[str]  # one per step
    segments: np.ndarray  # (n_steps, 2) int64: [start, end) frame of each step
    tokens: np.ndarray  # (sum L_i, 5) int64 VQ codes of all steps, in order
    token_segments: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), np.int64))  # [start, end) rows

    def save_npz(self, path) -> Path:
        """Write keypoints, fps, texts, segments, tokens (atomically: temporary file then rename)."""
        path = Path(path)
        if path.suffix != ".npz":
            raise MotionGenError(f"{path}: the output must be a .npz file")
        with atomic_path(path) as tmp:
            np.savez(tmp, keypoints=self.keypoints.astype(np.float32), fps=np.int32(FPS),
                     texts=np.array(self.texts, dtype=str), segments=self.segments.astype(np.int64),
                     tokens=self.tokens.astype(np.int64), token_segments=self.token_segments.astype(np.int64))
        return path


def load_start_pose(path) -> np.ndarray:
    """The last frame of `keypoints` in an .npz file (e.g. an earlier `generate` output), as (15, 3)."""
    path = Path(path)
    if not path.is_file():
        raise MotionGenError(f"{path}: start-pose file not found")
    try:
        with np.load(path, allow_pickle=False) as z:
            if "keypoints" not in z:
                raise MotionGenError(f"{path}: no 'keypoints' array in this file (has: {', '.join(z.files)})")
            kp = z["keypoints"]
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:  # what np.load raises for a bad file
        raise MotionGenError(f"{path}: not a readable .npz file ({type(exc).__name__})") from exc
    if kp.ndim == 2:
        kp = kp[None]
    return check_plausible_keypoints(kp, f"{path}: keypoints")[-1]


class MotionGenerator:
    """Text -> motion with a trained LM checkpoint and its VQ-VAE."""

    def __init__(self, model, tokenizer, vocab, meta: dict, vq, model_dir=None, sampler_threads: int | None = 1):
        import torch

        from motiongen.lm.data import PromptEncoder
        from motiongen.lm.model import MotionSampler

        self.model, self.tokenizer, self.vocab, self.meta, self.vq = model, tokenizer, vocab, meta, vq
        self._pose_tokens: dict[bytes, list[int]] = {}  # pose bytes -> its 5 pose-slot tokens
        self.model_dir = model_dir
        if vq.code_num != vocab.code_num:
            raise MotionGenError(f"the LM has {vocab.code_num} codes per part but the VQ-VAE {vq.code_num}")
        self.max_steps = int(meta.get("max_steps", 50))
        self.sampler = MotionSampler(model, vocab, threads=sampler_threads)
        self.encoder = PromptEncoder(tokenizer, vocab)
        self.stand_pose = np.asarray(meta["stand_pose"], dtype=np.float32) if "stand_pose" in meta else None
        self._torch = torch
        self.text_bank = None  # motiongen.lm.textbank.TextBank: the checkpoint's text_bank.safetensors, or set_text_bank
        if model_dir is not None and vocab.text_offset is not None:
            from motiongen.lm.textbank import BANK_FILE, TextBank

            if (Path(model_dir) / BANK_FILE).is_file():
                self.text_bank = TextBank.load(model_dir)

    def set_text_bank(self, bank) -> None:
        """Use `bank` (a motiongen.lm.textbank.TextBank, e.g. of the LM's training corpus) for text_snap."""
        if self.vocab.text_offset is None:
            raise MotionGenError("a text bank needs a minilm LM (a sentence embedding to snap)")
        self.text_bank = bank

    @classmethod
    def from_pretrained(cls, model_dir=None, vqvae_dir=None, threads: int | None = None,
                        sampler_threads: int | None = 1) -> "MotionGenerator":
        """Load an LM folder (default: the shipped checkpoints/lm-r0) and the VQ-VAE recorded in its
        motiongen.json (or `vqvae_dir`). `threads` sets torch's thread count (None: unchanged); the token
        loop itself runs on `sampler_threads` (default 1, see MotionSampler)."""
        import torch

        from motiongen.lm.checkpoint import load_lm, resolve_path
        from tokenizer_vqvae import MotionVQVAE

        if threads:
            torch.set_num_threads(int(threads))
        model_dir = Path(model_dir) if model_dir is not None else DEFAULT_MODEL_DIR
        model, tok, vocab, meta = load_lm(model_dir)
        if vqvae_dir is None:
            if "vqvae_dir" not in meta:
                raise MotionGenError(f"{model_dir}: motiongen.json names no VQ-VAE; pass vqvae_dir")
            vqvae_dir = resolve_path(meta["vqvae_dir"], model_dir)
        vq = MotionVQVAE.from_pretrained(vqvae_dir)
        return cls(model, tok, vocab, meta, vq, model_dir, sampler_threads=sampler_threads)

    # ------------------------------------------------------------------ helpers
    def _stand(self) -> np.ndarray:
        if self.stand_pose is None:
            from motiongen.core.robot import stand_keypoints

            self.stand_pose = np.asarray(stand_keypoints(), dtype=np.float32)
        return self.stand_pose

    def unknown_words(self, text: str) -> list[str]:
        """Words the text tokens cannot represent: not in a word-level vocabulary (read as `<|unk|>`), or, with
        the pretrained text encoder (minilm), holding characters outside its vocabulary (read as [UNK])."""
        from motiongen.lm.vocab import unknown_words

        return unknown_words(self.tokenizer, text)

    def unseen_words(self, text: str) -> list[str]:
        """With the pretrained text encoder: readable words that never occur in the LM's training texts
        (motiongen.json "train_words"); the motion follows what MiniLM makes of them. [] for a word-level LM
        (its unseen words are its unknown words) or a checkpoint that did not record its training words."""
        from motiongen.lm.vocab import unseen_words

        seen = self.meta.get("train_words")
        if self.vocab.text_offset is None or not seen:
            return []
        unknown = set(self.unknown_words(text))
        return [w for w in unseen_words(self.tokenizer, text, seen) if w not in unknown]

    def _pose_codes(self, poses: np.ndarray) -> list[np.ndarray]:
        """(N, 15, 3) checked poses -> their 5 pose-slot codes each. Cached by pose: a chained command and the
        guidance twin reuse them, and encoding costs more than a tenth of a short generation."""
        cache = self._pose_tokens
        keys = [np.ascontiguousarray(p, dtype=np.float32).tobytes() for p in poses]
        missing = [i for i, k in enumerate(keys) if k not in cache]
        fresh = {}
        if missing:
            coded = self.vq.encode_batch([np.repeat(poses[i][None], 4, 0) for i in missing])
            fresh = {keys[i]: c[0] for i, c in zip(missing, coded)}
        out = [fresh[k] if k in fresh else cache[k] for k in keys]
        # bounded: cleared only after this call's codes are read (a full cache once dropped this batch's hits)
        if len(cache) + len(fresh) > 256:
            cache.clear()
        cache.update(fresh)
        return out

    def _limits(self, max_steps, min_steps):
        max_steps = self.max_steps if max_steps is None else int(max_steps)
        if not 1 <= max_steps <= self.max_steps:
            raise MotionGenError(f"max_steps must be in 1..{self.max_steps}, got {max_steps}")
        min_steps = 1 if min_steps is None else int(min_steps)
        if not 1 <= min_steps <= max_steps:
            raise MotionGenError(f"min_steps must be in 1..{max_steps}, got {min_steps}")
        return max_steps, min_steps

    @staticmethod
    def _check_sampling(temperature, top_k, top_p):
        if not np.isfinite(temperature) or temperature <= 0:
            raise MotionGenError(f"temperature must be > 0, got {temperature}")
        if top_k is not None and int(top_k) < 1:
            raise MotionGenError(f"top-k must be >= 1, got {top_k}")
        if top_p is not None and not 0 < float(top_p) <= 1:
            raise MotionGenError(f"top-p must be in (0, 1], got {top_p}")

    # ------------------------------------------------------------------ API
    def sampling_defaults(self) -> dict:
        """The checkpoint's recommended sampling (motiongen.json "generation"): used for every argument left
        at None. Plain sampling is temperature=1, top_k=None, top_p=None, guidance=1. guidance_start: the motion
        steps sampled before guidance starts (0 = guide from the first step). side_guidance: the weight of the
        side-swapped text as a second negative prompt (0 = off; only texts that name a side). blank_unseen: the
        word pieces of words the LM never saw in training embed as blanks (MiniLM still reads them into the
        sentence embedding and the other pieces' states; minilm LMs that recorded their training words). text_snap:
        the weight (0 = off, 1 = all the way) by which the sentence embedding of a prompt holding a word the LM never
        saw in training moves toward the mean of the snap_k nearest training texts that name the same sides
        (motiongen.lm.textbank; needs a text bank)."""
        d = {"temperature": 1.0, "top_k": None, "top_p": None, "guidance": 1.0, "guidance_start": 0,
             "side_guidance": 0.0, "blank_unseen": False, "text_snap": 0.0, "snap_k": 1}
        d.update({k: v for k, v in (self.meta.get("generation") or {}).items() if k in d})
        return d

    def resolve_sampling(self, **given) -> dict:
        """The sampling a call with these arguments uses: each of SAMPLING_FLAGS left at None (or not given) takes
        the checkpoint's value (`sampling_defaults`); top_k 0 and top_p 1 mean off (None). Checked: a bad value
        is a MotionGenError."""
        unknown = set(given) - set(SAMPLING_FLAGS)
        if unknown:
            raise MotionGenError(f"unknown sampling arguments {', '.join(sorted(unknown))}")
        dflt = self.sampling_defaults()
        temperature, top_k, top_p, guidance, guidance_start, side_guidance, blank_unseen, text_snap, snap_k = (
            given.get(k) for k in SAMPLING_FLAGS)
        temperature = dflt["temperature"] if temperature is None else temperature
        top_k = dflt["top_k"] if top_k is None else (None if int(top_k) == 0 else top_k)
        top_p = dflt["top_p"] if top_p is None else (None if float(top_p) == 1.0 else top_p)
        guidance = float(dflt["guidance"] or 1.0) if guidance is None else float(guidance)
        guidance_start = int(dflt["guidance_start"] or 0) if guidance_start is None else int(guidance_start)
        if guidance_start < 0:
            raise MotionGenError(f"guidance_start must be >= 0, got {guidance_start}")
        self._check_sampling(temperature, top_k, top_p)
        if not np.isfinite(guidance) or guidance < 0:
            raise MotionGenError(f"guidance must be >= 0, got {guidance}")
        side_guidance = float(dflt["side_guidance"] or 0.0) if side_guidance is None else float(side_guidance)
        if not np.isfinite(side_guidance) or side_guidance < 0:
            raise MotionGenError(f"side guidance must be >= 0, got {side_guidance}")
        blank_unseen = bool(dflt["blank_unseen"]) if blank_unseen is None else bool(blank_unseen)
        if blank_unseen and (self.vocab.text_offset is None or not self.meta.get("train_words")):
            raise MotionGenError("blank_unseen needs a minilm LM that recorded its training words (motiongen.json "
                                 "\"train_words\")")
        from motiongen.lm.textbank import check_snap

        text_snap, snap_k = check_snap(dflt["text_snap"] if text_snap is None else text_snap,
                                       dflt["snap_k"] if snap_k is None else snap_k)
        if text_snap > 0 and (self.text_bank is None or not self.meta.get("train_words")):
            raise MotionGenError("text_snap needs a text bank (text_bank.safetensors in the LM folder, or --text-bank) "
                                 "and a minilm LM that recorded its training words (motiongen.json \"train_words\")")
        return {"temperature": temperature, "top_k": top_k, "top_p": top_p, "guidance": guidance,
                "guidance_start": guidance_start, "side_guidance": side_guidance, "blank_unseen": blank_unseen,
                "text_snap": text_snap, "snap_k": snap_k}

    def _prompt(self, text: str, pose_codes, blank_unseen: bool) -> list[int]:
        """The prompt ids of `text`; with blank_unseen, the pieces of words outside the training texts marked as
        blanks (motiongen.lm.textlm.blank_piece_ids)."""
        ids = self.encoder.prompt_ids(text, pose_codes)
        if not blank_unseen:
            return ids
        import torch

        from motiongen.lm.textlm import blank_piece_ids
        from motiongen.lm.vocab import unseen_piece_mask

        mask = unseen_piece_mask(self.tokenizer, text, self.meta["train_words"])
        if not any(mask):
            return ids
        mask = torch.tensor(mask + [False] * (len(ids) - len(mask)))
        return blank_piece_ids(torch.tensor(ids), mask, self.vocab).tolist()

    def sample_codes(self, texts: list[str], start_poses=None, seed: int = 0, temperature: float | None = None,
                     top_k=None, top_p=None, greedy: bool = False, max_steps=None, min_steps=None,
                     guidance: float | None = None, guidance_start: int | None = None,
                     side_guidance: float | None = None, blank_unseen: bool | None = None,
                     text_snap: float | None = None, snap_k: int | None = None) -> list[np.ndarray]:
        """Batched constrained sampling: one (L_i, 5) code array per text (single steps, no splitting).
        guidance (default: the checkpoint's motiongen.json, else 1 = none) > 1 contrasts each prompt with the
        same pose slot under a content-free text (`<|unk|>`; no text for the minilm LM), see MotionSampler.sample.
        side_guidance > 0 also contrasts each text that names a side with the same text, sides swapped. text_snap > 0
        moves the sentence embeddings of texts with unseen words toward the text bank (see sampling_defaults)."""
        used = self.resolve_sampling(temperature=temperature, top_k=top_k, top_p=top_p, guidance=guidance,
                                     guidance_start=guidance_start, side_guidance=side_guidance,
                                     blank_unseen=blank_unseen, text_snap=text_snap, snap_k=snap_k)
        temperature, top_k, top_p, guidance, guidance_start, side_guidance, blank_unseen, text_snap, snap_k = (
            used[k] for k in SAMPLING_FLAGS)
        max_steps, min_steps = self._limits(max_steps, min_steps)
        if isinstance(texts, str):
            texts = [texts]
        if not texts:
            return []
        if start_poses is None:
            start_poses = [self._stand()] * len(texts)
        if len(start_poses) != len(texts):
            raise MotionGenError(f"got {len(start_poses)} start poses for {len(texts)} texts")
        poses = check_keypoints(np.stack([np.asarray(p, dtype=np.float32).reshape(15, 3) for p in start_poses]), "start poses")
        pose_codes = self._pose_codes(poses)
        from motiongen.lm.prompt import check_text

        prompts = [self._prompt(check_text(t), pc, blank_unseen) for t, pc in zip(texts, pose_codes)]
        uncond = None
        if guidance != 1.0:  # the same pose slot, content-free text (<|unk|>, or no text for the minilm LM)
            uncond = [self.encoder.uncond_prompt_ids(pc) for pc in pose_codes]
        side = None
        if side_guidance > 0:
            from motiongen.data.mirror import mirror_text

            swapped = [mirror_text(t) for t in texts]
            if any(s != t for s, t in zip(swapped, texts)):  # a batch with no side word costs nothing more
                # a text without a side is its own negative: its side contrast is zero
                side = [self._prompt(s, pc, blank_unseen) if s != t else p
                        for s, t, pc, p in zip(swapped, texts, pose_codes, prompts)]
        snap_texts = [check_text(t) for t in texts] + ([check_text(t) for t in swapped] if side is not None else [])
        with self._snapping(text_snap, snap_k, snap_texts):
            return self.sampler.sample(prompts, max_steps=max_steps, min_steps=min_steps, temperature=temperature,
                                       top_k=top_k, top_p=top_p, greedy=greedy, seed=seed, uncond_prompts=uncond,
                                       guidance=guidance, guidance_start=guidance_start, side_prompts=side,
                                       side_guidance=side_guidance)

    @contextlib.contextmanager
    def _snapping(self, weight: float, k: int, texts: list[str]):
        """For the duration, the LM's text embedding snaps the sentence embeddings of those of `texts` that hold a word
        outside its training texts toward the text bank (weight 0, or no such text: nothing changes)."""
        wte = self.model.get_input_embeddings()
        if weight <= 0 or not hasattr(wte, "sentence_snap"):
            yield
            return
        from motiongen.lm.textbank import side_code, snapper

        offset = self.vocab.text_offset
        sides = {tuple(i - offset for i in self.encoder.text_ids(t)): side_code(t) for t in texts if self.unseen_words(t)}
        if not sides:
            yield
            return
        wte.sentence_snap = snapper(self.text_bank, k, weight, sides)
        try:
            yield
        finally:
            wte.sentence_snap = None

    def generate_batch(self, texts: list[str], start_poses=None, seed: int = 0, temperature: float | None = None,
                       top_k=None, top_p=None, greedy: bool = False, return_tokens: bool = False,
                       max_steps=None, min_steps=None, guidance: float | None = None,
                       guidance_start: int | None = None, side_guidance: float | None = None,
                       blank_unseen: bool | None = None, text_snap: float | None = None, snap_k: int | None = None):
        """Single-step texts (no splitting) -> list of (4 L_i, 15, 3) float32 motions.

        Frame: the VQ-VAE's canonical frame, i.e. frame 0's pelvis at x = y = 0 facing +x -- which is also the
        canonical frame of the start pose (`motiongen.core.geometry.canonicalize(start_pose[None])[0][0]`), since
        each motion is placed where its start pose stands and then expressed relative to it. Start poses
        default to the stand pose. With return_tokens, returns (motions, list of (L_i, 5) codes)."""
        codes = self.sample_codes(texts, start_poses, seed, temperature, top_k, top_p, greedy, max_steps, min_steps,
                                  guidance, guidance_start, side_guidance, blank_unseen, text_snap, snap_k)
        motions = self.vq.decode_batch(codes) if codes else []
        return (motions, codes) if return_tokens else motions

    def generate(self, text: str, start_pose=None, seed: int = 0, temperature: float | None = None, top_k=None,
                 top_p=None, greedy: bool = False, max_steps=None, min_steps=None,
                 guidance: float | None = None, guidance_start: int | None = None,
                 side_guidance: float | None = None, blank_unseen: bool | None = None,
                 text_snap: float | None = None, snap_k: int | None = None) -> GenerationResult:
        """A possibly multi-step command -> one world-frame motion (see the module docstring)."""
        from motiongen.lm.prompt import check_text, split_command

        if not isinstance(text, str) or not text.strip():
            raise MotionGenError("empty prompt: describe a motion, e.g. \"wave then squat\"")
        if len(text) > MAX_COMMAND_CHARS:
            raise MotionGenError(f"prompt too long ({len(text)} characters, at most {MAX_COMMAND_CHARS})")
        steps = split_command(text)
        if not steps:
            raise MotionGenError(f"no motion found in the prompt {text!r}")
        if len(steps) > MAX_COMMAND_STEPS:
            raise MotionGenError(f"prompt has {len(steps)} steps, at most {MAX_COMMAND_STEPS}")
        for s in steps:
            check_text(s)
        pose = self._stand() if start_pose is None else check_keypoints(np.asarray(start_pose, np.float32).reshape(1, 15, 3), "start pose")[0]
        pieces, segs, toks, tsegs = [], [], [], []
        frame, row = 0, 0
        for k, step_text in enumerate(steps):
            codes = self.sample_codes([step_text], [pose], seed=seed + 1000003 * k, temperature=temperature,
                                      top_k=top_k, top_p=top_p, greedy=greedy, max_steps=max_steps,
                                      min_steps=min_steps, guidance=guidance,
                                      guidance_start=guidance_start, side_guidance=side_guidance,
                                      blank_unseen=blank_unseen, text_snap=text_snap, snap_k=snap_k)[0]
            canon = self.vq.decode(codes)
            world = apply_placement(canon, placement_of(pose[None]))
            pieces.append(world)
            segs.append((frame, frame + len(world)))
            toks.append(codes)
            tsegs.append((row, row + len(codes)))
            frame, row = frame + len(world), row + len(codes)
            pose = world[-1]
        return GenerationResult(np.concatenate(pieces, 0).astype(np.float32), steps, np.array(segs, np.int64),
                                np.concatenate(toks, 0).astype(np.int64), np.array(tsegs, np.int64))


# ---------------------------------------------------------------------------------------------------- CLI
def add_sampling_arguments(parser):
    """The sampling flags of every command that generates (motiongen generate, eval.t2m_table, eval.r0_compare,
    eval.lm_category_check, eval.paraphrase_check, ...), in one argument group. Each defaults to the checkpoint's
    (motiongen.json "generation", `MotionGenerator.sampling_defaults`); read them with `sampling_kwargs(args)`."""
    g = parser.add_argument_group("sampling (each flag defaults to the checkpoint's, motiongen.json \"generation\")")
    g.add_argument("--temperature", type=float, help="sampling temperature (plain: 1)")
    g.add_argument("--top-k", type=int, help="sample only among the k most likely tokens (0 = no limit)")
    g.add_argument("--top-p", type=float, help="nucleus sampling: smallest token set with this probability (1 = off)")
    g.add_argument("--guidance", type=float, help="contrast with a content-free prompt: logits_u + g (logits_c - "
                   "logits_u); 1 = off")
    g.add_argument("--guidance-start", type=int, help="motion steps sampled before guidance starts, so the start "
                   "follows the given pose")
    g.add_argument("--side-guidance", type=float, help="contrast a text that names a side with the same text, sides "
                   "swapped: + w (logits_c - logits_swapped); 0 = off")
    g.add_argument("--blank-unseen", action=argparse.BooleanOptionalAction, default=None,
                   help="words the LM never saw in training reach it through the sentence embedding only (their "
                        "own pieces embed as blanks; minilm LMs)")
    g.add_argument("--text-snap", type=float, help="a prompt with words the LM never saw in training: move its sentence "
                   "embedding this far (0 = off, 1 = all the way) toward its --snap-k nearest training texts naming the "
                   "same sides (needs a text bank)")
    g.add_argument("--snap-k", type=int, help="training texts a text snap averages")
    g.add_argument("--text-bank", metavar="PATH", help="the text bank of --text-snap: a text_bank.safetensors (or a "
                   "folder with one), or a corpus folder whose training texts make it (default: the LM folder's)")
    g.add_argument("--greedy", action="store_true", help="always take the most likely token")
    g.add_argument("--plain", action="store_true", help="plain sampling instead of the checkpoint's: temperature 1, "
                   "no top-k or top-p, no guidance (the flags above still apply)")
    return g


def use_text_bank(gen, args, cache_dir=None) -> None:
    """Give `gen` the text bank that `--text-bank` names (add_sampling_arguments), if any: a bank file or folder, or a
    corpus folder whose training texts make one (built once, cached under `cache_dir`, default runs/lm_cache)."""
    path = getattr(args, "text_bank", None)
    if not path:
        return
    from motiongen.lm.textbank import BANK_FILE, TextBank, bank_for

    path = Path(path)
    if path.is_file() or (path / BANK_FILE).is_file():
        gen.set_text_bank(TextBank.load(path))
    elif (path / "dataset_dict.json").is_file():
        from motiongen.lm.textlm import text_encoder

        if gen.vocab.text_offset is None:
            raise MotionGenError("a text bank needs a minilm LM (a sentence embedding to snap)")
        cache_dir = cache_dir or getattr(args, "cache_dir", None) or Path(__file__).resolve().parents[2] / "runs" / "lm_cache"
        gen.set_text_bank(bank_for(path, gen.tokenizer, text_encoder(), cache_dir))
    else:
        raise MotionGenError(f"--text-bank {path}: neither a text bank (text_bank.safetensors) nor a corpus folder")


def sampling_kwargs(args) -> dict:
    """The sampling arguments the flags of `add_sampling_arguments` ask for (only those given: the rest stay the
    checkpoint's), for MotionGenerator.generate / generate_batch / sample_codes."""
    kw = ({"temperature": 1.0, "top_k": 0, "top_p": 1.0, "guidance": 1.0, "side_guidance": 0.0}
          if getattr(args, "plain", False) else {})
    kw.update({k: getattr(args, k) for k in SAMPLING_FLAGS if getattr(args, k, None) is not None})
    if getattr(args, "greedy", False):
        kw["greedy"] = True
    return kw


def add_arguments(parser):
    parser.add_argument("text", help='the command, e.g. "wave then squat" (steps split at then / and then / after that / '
                        'finally / and / , / ; -- "raise your hand and wave" or "clap while walking" stay one step; '
                        'see motiongen.data.texts)')
    parser.add_argument("--out", default="motion.npz", help="output .npz (keypoints, fps, texts, segments, tokens); "
                        "default motion.npz")
    parser.add_argument("--render", metavar="FILE", help="also write a stick-figure animation (.gif or .mp4)")
    parser.add_argument("--model", metavar="DIR", help=f"LM checkpoint folder (default {DEFAULT_MODEL_DIR})")
    parser.add_argument("--vqvae", metavar="DIR", help="VQ-VAE folder (default: the one the LM names)")
    parser.add_argument("--start-pose", metavar="NPZ", help="start from the last frame of this file's keypoints "
                        "(default: the G1 stand pose at the origin facing +x)")
    parser.add_argument("--seed", type=int, default=0, help="random seed (same seed, same motion); default 0")
    parser.add_argument("--max-steps", type=int, help="at most this many 4-frame steps per command step")
    parser.add_argument("--threads", type=int, default=1,
                        help="torch CPU threads (default 1: generation is a chain of tiny ops)")
    add_sampling_arguments(parser)
    sim = parser.add_argument_group("closed loop (physics)")
    sim.add_argument("--simulate", action="store_true", help="execute the steps one after another in MuJoCo: each "
                     "step starts from the robot's simulated pose, and is tracked by the policy from that state")
    sim.add_argument("--policy", metavar="DIR", help="tracker policy (default checkpoints/tracker)")
    sim.add_argument("--replay", action="store_true", help="no policy: PD tracking of the references (baseline)")
    sim.add_argument("--video", metavar="FILE", help="with --simulate: the G1 beside the reference (.mp4 or .gif)")
    sim.add_argument("--json", metavar="FILE", help="with --simulate: per-step result JSON")


def run(args):
    # Fail on an output that could not be written before loading or generating anything, not after.
    check_output_path(args.out, (".npz",), "motion")

    if args.render:
        check_animation_path(args.render)
    if (args.video or args.json or args.policy or args.replay) and not args.simulate:
        raise MotionGenError("--video, --json, --policy and --replay go with --simulate")
    if args.video:
        from tracker.track import check_video_output

        check_video_output(args.video)
    if args.json:
        check_output_path(args.json, (".json",), "result")
    gen = MotionGenerator.from_pretrained(args.model, args.vqvae, threads=args.threads, sampler_threads=args.threads)
    use_text_bank(gen, args)
    _text_notes(gen, args.text)
    start = load_start_pose(args.start_pose) if args.start_pose else None
    if args.simulate:
        return _run_simulated(gen, args, start)
    res = gen.generate(args.text, start_pose=start, seed=args.seed, max_steps=args.max_steps, **sampling_kwargs(args))
    res.save_npz(args.out)
    secs = len(res.keypoints) / FPS
    print(f"wrote {args.out}: {len(res.keypoints)} frames ({secs:.1f} s) in {len(res.texts)} step(s): "
          + "; ".join(f"{t!r} frames {a}-{b}" for t, (a, b) in zip(res.texts, res.segments)))
    if args.render:
        captions = [""] * len(res.keypoints)
        for t, (a, b) in zip(res.texts, res.segments):
            captions[a:b] = [t] * (b - a)
        render_stick_figures([res.keypoints], [args.text], args.render, fps=FPS, frame_captions=[captions])
        print(f"wrote {args.render}")
    return 0


def _text_notes(gen, text: str):
    """Tell the user which words the model cannot read (word-level LM: not in its vocabulary; minilm LM: characters
    outside MiniLM's vocabulary) and, for the minilm LM, which words it never saw in training (it reads them
    through the pretrained encoder, so the motion follows what was understood). A prompt with no readable word at
    all is an error."""
    from motiongen.lm.vocab import text_words

    unknown = gen.unknown_words(text)
    words = set(text_words(gen.tokenizer, text.lower()))
    if gen.vocab.text_offset is None:
        if unknown:
            print(f"motiongen generate: note: not in the model's vocabulary (read as <|unk|>): {', '.join(unknown)}",
                  file=sys.stderr)
            if len(unknown) == len(words):
                raise MotionGenError("none of the prompt's words is in the model's vocabulary: " + ", ".join(unknown))
        return
    if unknown:
        print(f"motiongen generate: note: characters the text encoder cannot read (read as [UNK]): "
              f"{', '.join(unknown)}", file=sys.stderr)
        if len(unknown) == len(words):
            raise MotionGenError("none of the prompt's words can be read by the text encoder: " + ", ".join(unknown))
    unseen = gen.unseen_words(text)
    if unseen:
        print(f"motiongen generate: note: not in the training texts (read through the pretrained text encoder): "
              f"{', '.join(unseen)}", file=sys.stderr)


def _run_simulated(gen, args, start) -> int:
    if start is not None:
        raise MotionGenError("--start-pose does not go with --simulate (the robot starts standing)")
    result, extras = simulate_command(gen, args.text, policy_dir=args.policy, replay=args.replay, seed=args.seed,
                                      threads=args.threads, max_steps=args.max_steps, **sampling_kwargs(args))
    segs, a = [], 0
    for st in result["steps"]:
        segs.append((a, a + st["frames"]))
        a += st["frames"]
    GenerationResult(extras["keypoints"], [st["text"] for st in result["steps"]], np.array(segs, np.int64),
                     np.zeros((0, 5), np.int64)).save_npz(args.out)
    if args.json:
        write_atomic_file(args.json, json.dumps(result, indent=1) + "\n")
    for st in result["steps"]:
        tr = "-" if st["transition_error_mm"] is None else f"{st['transition_error_mm']:.0f} mm"
        err = "-" if st["tracking_error_m"] is None else f"{st['tracking_error_m'] * 1000:.0f} mm"
        print(f"step {st['step'] + 1}: {st['text']!r}: {'FELL' if st['fell'] else 'ok'}, tracking error {err}, "
              f"transition error {tr}")
    print(summary_line(result))
    if args.video:
        from tracker.track import render_video

        motion = {"keypoints": extras["keypoints"], "fps": float(FPS)}
        try:
            render_video(args.video, motion, extras, captions=extras["captions"])
        except (MotionGenError, OSError, RuntimeError) as exc:  # as motiongen track: one line, the rest is kept
            why = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            print(f"motiongen generate: error: video not written: {why} ({args.out}"
                  f"{' and ' + args.json if args.json else ''} written)", file=sys.stderr)
            return 2
        print(f"wrote {args.video}")
    return 0
