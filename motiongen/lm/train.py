"""`motiongen train-lm --config configs/lm.yaml`: supervised fine-tuning of the text-to-motion LM.

Each epoch every training clip gives one example with one of its texts picked at random:
prompt = text + pose slot + <|motion|>, completion = the clip's VQ codes step by step + <|endmotion|>; the loss
is eq. 3 of the paper (next-token NLL of the completion given the text and pose). The pose slot holds the
standard standing pose for every example (the base model, as in the paper) or, with
`train.pose_conditioning: true`, the clip's own first pose (the pose-aware variant). With
`train.start_pose: any_frame` as well, a fraction `any_frame_rate` of each epoch's examples instead starts from a
frame anywhere in another clip (mid-squat, mid-lunge, mid-step), the target being a transition from that pose into
the clip followed by the clip (motiongen.lm.start_poses). `train.cond_drop` replaces a fraction of the texts by
the content-free one, so the model also learns the unconditional distribution that guidance contrasts with.

Text conditioning (`model.text_encoder`): `words` (a word-level vocabulary trained on the corpus texts, the
first-round checkpoints) or `minilm` (the frozen pretrained MiniLM, motiongen.lm.textlm).

accelerate + AdamW with warmup and cosine decay, length-bucketed batches, validation loss on the val split
(one fixed text per clip), an atomic `last/` checkpoint (model + tokenizer + optimizer + trainer and RNG state)
every `save_every` steps and `best/` by validation loss; re-running the same command resumes from `last/` exactly
(a killed run ends with the same weights as an uninterrupted one). At the
end `best/` is exported to `train.export_dir` (if set) with its MANIFEST. Logs: `<output_dir>/log.jsonl`.
Config: `LMRunConfig` (model/train sections) from the YAML file plus `section.key=value` overrides; the resume rule
is motiongen.core.training's.
"""
from __future__ import annotations

import contextlib
import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from accelerate import Accelerator
from tqdm.auto import tqdm

from motiongen.core.errors import MotionGenError
from motiongen.core.io import git_commit, load_rng_state, save_rng_state
from motiongen.lm.checkpoint import META_FILE, load_lm, portable_path, quiet_transformers, save_lm
from motiongen.lm.data import PromptEncoder, encode_corpus, length_batches, pad_batch
from motiongen.data.mirror import mirror_text
from motiongen.lm.model import DEFAULT_MODEL, build_model, motion_loss, motion_nll_rows, side_contrast_loss
from motiongen.core.robot import stand_keypoints
from motiongen.core.training import (
    RunFolder, SteppedConfig, TrainerCLI, load_optimizer, lr_at, optimizer_step, option, save_optimizer, with_defaults,
)
from motiongen.lm.start_poses import transition_set
from motiongen.lm.textlm import text_encoder
from motiongen.lm.vocab import (MotionVocab, extend_pretrained_tokenizer, minilm_tokenizer, text_words,
                                train_text_tokenizer)
from tokenizer_vqvae.api import MotionVQVAE


def native_bf16(device) -> bool:
    """Whether `device` runs bfloat16 matmuls natively (CUDA with bf16; a CPU with AVX512-BF16 or AMX)."""
    if torch.device(device).type == "cuda":
        return torch.cuda.is_bf16_supported()
    try:
        return bool(torch.ops.mkldnn._is_mkldnn_bf16_supported())
    except (AttributeError, RuntimeError):  # a torch build without oneDNN
        return False


def resolve_bf16(value, device) -> bool:
    """train.bf16 (true, false or "auto") -> whether to autocast."""
    if isinstance(value, bool):
        return value
    if value == "auto":
        return native_bf16(device)
    raise MotionGenError(f"train.bf16 must be true, false or auto, got {value!r}")


@dataclass
class LMModelConfig:
    """motiongen.lm.model.build_model's settings (its DEFAULT_MODEL are the defaults)."""

    n_layer: int = option(DEFAULT_MODEL["n_layer"], "GPT-2 blocks")
    n_embd: int = option(DEFAULT_MODEL["n_embd"], "embedding width")
    n_head: int = option(DEFAULT_MODEL["n_head"], "attention heads")
    n_positions: int = option(DEFAULT_MODEL["n_positions"], "context length (text + pose + motion tokens)")
    dropout: float = option(DEFAULT_MODEL["dropout"], "residual, embedding and attention dropout")
    init_from: str | None = option(DEFAULT_MODEL["init_from"],
                                   "a local HF causal-LM folder to start from instead of a fresh GPT-2")
    text_encoder: str = option(DEFAULT_MODEL["text_encoder"],
                               "words: word-level text vocabulary trained on the corpus; minilm: the frozen "
                               "pretrained MiniLM reads the text (motiongen.lm.textlm)")
    text_word_embeddings: bool = option(DEFAULT_MODEL["text_word_embeddings"],
                                        "minilm: add a learned projection of MiniLM's frozen word-piece (input) "
                                        "embeddings to its contextual states at the text positions")


@dataclass
class LMTrainConfig(with_defaults(
        SteppedConfig, output_dir=("runs/lm-base", "run folder: last/ (resume state), best/ (by val loss), log.jsonl"),
        seed=(0, "torch seed and the epochs' order / text picks"),
        max_steps=(2000, "total optimizer steps (the cosine ends here)"), save_every=(100, "steps between last/ checkpoints"),
        weight_decay=(0.01, "AdamW weight decay (matrices only)"),
        batch_size=(32, "examples per step (length-bucketed)"))):
    vqvae_dir: str = option("checkpoints/vqvae", "the VQ-VAE checkpoint that tokenizes the motions")
    cache_dir: str = option("runs/lm_cache", "cache of the corpus's VQ codes")
    export_dir: str | None = option(None, "where best/ is copied at the end (e.g. checkpoints/lm-base)")
    export_fp16: bool = option(False, "export the weights in float16")
    pose_conditioning: bool = option(False, "pose slot = each clip's first pose (else the stand pose)")
    start_pose: str = option("first_frame", "with pose_conditioning: first_frame (the clip's own first pose) or "
                                            "any_frame (also starts from any frame of other clips, see "
                                            "motiongen.lm.start_poses)")
    any_frame_rate: float = option(0.5, "start_pose any_frame: fraction of each epoch's examples that start from "
                                        "another clip's frame")
    any_frame_variants: int = option(2, "start_pose any_frame: precomputed (source frame, transition) pairs per clip")
    cond_drop: float = option(0.0, "fraction of training texts replaced by the content-free text (for guidance)")
    text_piece_drop: float = option(0.0, "minilm: fraction of training examples whose text pieces are blanked, "
                                         "leaving the sentence embedding alone (textlm.TextConditionedEmbedding)")
    # Paraphrases (issue 27): an unseen phrasing's sentence embedding lies far from every training text's, and its
    # unseen words' pieces carry states the LM never learnt to read (textlm.TextConditionedEmbedding).
    piece_drop: float = option(0.0, "minilm: probability that each text piece of a training example is blanked "
                                    "(its position embeds as zero; MiniLM still reads it)")
    sentence_noise: float = option(0.0, "minilm: the sentence embedding of each training example gets Gaussian "
                                        "noise of norm ~U(0, this) before re-normalising (0: off; 1 = cosine ~0.7)")
    # Sides (issue 27): the same motion tokens are also scored under the text with left and right swapped, and a
    # hinge asks the true text to explain them by side_contrast_margin nats more (motiongen.lm.model).
    side_contrast: float = option(0.0, "weight of the side-contrast hinge (0: off); examples whose text names a "
                                       "side (motiongen.data.mirror.mirror_text changes it)")
    side_contrast_margin: float = option(2.0, "side contrast: nats (summed over a clip's tokens) by which the "
                                              "true text must beat the swapped one")
    side_contrast_max: int = option(8, "side contrast: at most this many examples of a batch are also scored "
                                       "swapped (the cost of the extra rows)")
    max_steps_per_motion: int = option(50, "motion steps kept per clip (50 = 200 frames); longer clips are cut")
    # Emulated bfloat16 is slow: on an AVX2-only CPU a step took 16 s with it and 2 s without (issue 27).
    bf16: bool | str = option(False, "autocast matmuls to bfloat16: true, false, or auto (only where the hardware "
                                     "has it: CUDA with bf16, a CPU with AVX512-BF16/AMX)")
    # The cosine schedule follows whichever of step / max_steps and time / budget is further along, and training
    # ends when either reaches 1, so a slow or shared CPU still gets a fully decayed learning rate.
    time_budget_minutes: float | None = option(None, "wall-clock budget of the whole run (all invocations): "
                                                     "the cosine follows step or time, whichever is further")


@dataclass
class LMRunConfig:
    model: LMModelConfig = option(LMModelConfig, "the LM")
    train: LMTrainConfig = option(LMTrainConfig, "training")


CLI = TrainerCLI("train-lm", LMRunConfig, ("corpus", "vqvae", "export_dir", "threads", "max_minutes"),
                 "train.lr=5e-4 train.cache_dir=/tmp/lm_cache",
                 lambda cfg, command, progress, args: train(cfg, command=command, progress=progress))
add_arguments, run, load_config = CLI.add_arguments, CLI.run, CLI.load_config  # the motiongen CLI's entry points


def stand_pose():
    return np.asarray(stand_keypoints(), dtype=np.float32)


def _tokenizer_and_model(cfg: dict, texts: list[str], code_num: int):
    """Fresh word-level tokenizer + GPT-2, or (model.init_from) a local HF folder: a motiongen LM (its own
    tokenizer, e.g. fine-tuning the pose-aware variant from the base model) or any causal LM (its tokenizer
    extended with our tokens)."""
    from transformers import AutoTokenizer

    src = cfg["model"].get("init_from")
    if not src:
        tok = minilm_tokenizer(code_num) if cfg["model"].get("text_encoder") == "minilm" else \
            train_text_tokenizer(texts, code_num)
    else:
        src = Path(src)
        if not src.is_dir():
            raise MotionGenError(f"{src}: model.init_from folder not found")
        tok = AutoTokenizer.from_pretrained(str(src))
        if (src / META_FILE).is_file():
            if MotionVocab.from_tokenizer(tok).code_num != code_num:
                raise MotionGenError(f"{src}: its motion vocabulary does not match the VQ-VAE ({code_num} codes)")
        else:
            if cfg["model"].get("text_encoder") == "minilm":
                raise MotionGenError(f"{src}: text_encoder minilm starts fresh or from a minilm motiongen LM")
            tok = extend_pretrained_tokenizer(tok, code_num)
    vocab = MotionVocab.from_tokenizer(tok)
    return tok, vocab, build_model(cfg["model"], tok, vocab)


@contextlib.contextmanager
def blanked_text(model, rows, sentence_noise=None):
    """Within the block, the text positions of batch rows `rows` (bool per row, or None: none) embed as zeros
    (TextConditionedEmbedding.blank_rows), and each row's sentence embedding gets `sentence_noise` (rows, dim)
    added (None: none)."""
    wte = getattr(model, "module", model).get_input_embeddings()  # (a DDP-wrapped model holds it in .module)
    if not hasattr(wte, "blank_rows"):
        yield
        return
    wte.blank_rows = None if rows is None else torch.as_tensor(np.asarray(rows, dtype=bool))
    wte.sentence_noise = None if sentence_noise is None else torch.as_tensor(sentence_noise, dtype=torch.float32)
    try:
        yield
    finally:
        wte.blank_rows = wte.sentence_noise = None


def text_augmentation(ids: torch.Tensor, n_plain: int, pair_rows: list[int], vocab, text_dim: int, piece_drop: float,
                      sentence_noise: float, rng: np.random.Generator):
    """The training batch's text augmentation (issue 27, paraphrases): (ids with random text pieces blanked, the
    sentence-embedding noise per row or None). Rows >= n_plain are the side contrast's swapped copies of rows
    `pair_rows`: neither they nor their originals lose pieces (the hinge needs both texts whole), and each gets
    its original's noise, so the two differ by the side word only."""
    from motiongen.lm.textlm import blank_piece_ids

    noise = None
    if sentence_noise > 0:
        g = rng.standard_normal((n_plain, text_dim)) / np.sqrt(text_dim)
        g *= rng.uniform(0.0, sentence_noise, size=(n_plain, 1))
        noise = np.concatenate([g, g[pair_rows]]) if pair_rows else g
    if piece_drop > 0:
        mask = torch.from_numpy(rng.random(tuple(ids.shape)) < piece_drop)
        mask[pair_rows] = False
        mask[n_plain:] = False
        ids = blank_piece_ids(ids, mask.to(ids.device), vocab)
    return ids, noise


def train(cfg: dict, command: str = "", progress: bool = True) -> dict:
    """Train (or resume) according to `cfg` (as returned by load_config); returns the best validation
    metrics. Importable so tests can train a tiny model in-process."""
    from transformers import AutoModelForCausalLM, AutoTokenizer

    t = cfg["train"]
    if t["start_pose"] not in ("first_frame", "any_frame"):
        raise MotionGenError(f"train.start_pose must be first_frame or any_frame, got {t['start_pose']!r}")
    if t["start_pose"] == "any_frame" and not t["pose_conditioning"]:
        raise MotionGenError("train.start_pose any_frame needs train.pose_conditioning: true")
    if not 0.0 <= float(t["cond_drop"]) < 1.0 or not 0.0 <= float(t["any_frame_rate"]) <= 1.0:
        raise MotionGenError("train.cond_drop must be in [0, 1) and train.any_frame_rate in [0, 1]")
    if not 0.0 <= float(t["text_piece_drop"]) < 1.0:
        raise MotionGenError(f"train.text_piece_drop must be in [0, 1), got {t['text_piece_drop']}")
    if float(t["side_contrast"]) < 0 or float(t["side_contrast_margin"]) <= 0 or int(t["side_contrast_max"]) < 1:
        raise MotionGenError("train.side_contrast must be >= 0, side_contrast_margin > 0 and side_contrast_max >= 1")
    if float(t["text_piece_drop"]) > 0 and cfg["model"].get("text_encoder") != "minilm":
        raise MotionGenError("train.text_piece_drop needs model.text_encoder: minilm (a sentence embedding to keep)")
    if not 0.0 <= float(t["piece_drop"]) < 1.0 or not 0.0 <= float(t["sentence_noise"]) <= 10.0:
        raise MotionGenError(f"train.piece_drop must be in [0, 1) and train.sentence_noise in [0, 10], got "
                             f"{t['piece_drop']} and {t['sentence_noise']}")
    if (float(t["piece_drop"]) > 0 or float(t["sentence_noise"]) > 0) and cfg["model"].get("text_encoder") != "minilm":
        raise MotionGenError("train.piece_drop and train.sentence_noise need model.text_encoder: minilm")
    if int(t["any_frame_variants"]) < 1:
        raise MotionGenError("train.any_frame_variants must be >= 1")
    torch.set_num_threads(int(t["num_threads"]))
    quiet_transformers()
    accelerator = Accelerator(cpu=not torch.cuda.is_available())
    use_bf16 = resolve_bf16(t["bf16"], accelerator.device)
    accelerator.print(f"bfloat16 autocast: {'on' if use_bf16 else 'off'} (train.bf16: {t['bf16']})")
    folder = RunFolder(t["output_dir"], t["resume"], also_recover=(t["export_dir"],),
                       main_process=accelerator.is_main_process)
    last, best = folder.last, folder.best
    accelerator.wait_for_everyone()
    torch.manual_seed(t["seed"])
    vqvae_dir = Path(t["vqvae_dir"])
    vq = MotionVQVAE.from_pretrained(vqvae_dir)
    data = encode_corpus(t["corpus"], vqvae_dir, t["cache_dir"], progress=progress)
    train_split, val_split = data["train"], data["val"]
    n_train = len(train_split) if not t["train_clips"] else min(len(train_split), int(t["train_clips"]))
    n_val = len(val_split) if not t["val_clips"] else min(len(val_split), int(t["val_clips"]))
    max_len = int(t["max_steps_per_motion"])
    stand = stand_pose()
    stand_tokens = vq.pose_tokens(stand)[0]

    step, epoch, batch_in_epoch, best_val, history, prior_s = 0, 0, 0, float("inf"), [], 0.0
    state = folder.resume_state(cfg["model"], LMModelConfig)
    if state is not None:
        tok = AutoTokenizer.from_pretrained(str(last))
        vocab = MotionVocab.from_tokenizer(tok)
        model = AutoModelForCausalLM.from_pretrained(str(last), dtype=torch.float32, use_safetensors=True)
        step, epoch, batch_in_epoch = int(state["step"]), int(state["epoch"]), int(state["batch_in_epoch"])
        best_val = float(state.get("best_val_loss", float("inf")))
        prior_s = float(state.get("train_seconds", 0.0))
        accelerator.print(f"resuming from {last} at step {step}")
    else:
        texts = [x for ts in train_split.texts[:n_train] for x in ts]
        tok, vocab, model = _tokenizer_and_model(cfg, texts, vq.code_num)
    if vocab.code_num != vq.code_num:
        raise MotionGenError(f"tokenizer has {vocab.code_num} codes per part, the VQ-VAE {vq.code_num}")
    enc = PromptEncoder(tok, vocab)
    n_pos = getattr(model.config, "n_positions", None) or getattr(model.config, "max_position_embeddings", None)
    decay = [p for n, p in model.named_parameters() if p.dim() >= 2]
    no_decay = [p for n, p in model.named_parameters() if p.dim() < 2]
    optimizer = torch.optim.AdamW([{"params": decay, "weight_decay": t["weight_decay"]},
                                   {"params": no_decay, "weight_decay": 0.0}], lr=t["lr"], betas=(0.9, 0.95))
    if state is not None:
        load_optimizer(last, optimizer)
    model, optimizer = accelerator.prepare(model, optimizer)
    raw = accelerator.unwrap_model(model)
    metrics: dict = {}
    best_metrics: dict = {}
    run_loss, run_n, tok_count = 0.0, 0, 0  # loss and tokens since the last log record; tokens this invocation
    if state is not None:
        # continue exactly: torch's RNG (dropout) where the checkpoint left it, and the running bookkeeping
        load_rng_state(last)
        metrics, best_metrics = state.get("metrics") or {}, state.get("best_metrics") or {}
        run_loss, run_n = float(state.get("run_loss", 0.0)), int(state.get("run_n", 0))

    def pose_for(split, i):
        return split.first_pose[i] if t["pose_conditioning"] else stand_tokens

    # validation examples: one fixed text per clip (text index = clip index mod #texts)
    val_examples = [enc.example(val_split.texts[i][i % len(val_split.texts[i])], pose_for(val_split, i),
                                val_split.tokens[i][:max_len], n_pos) for i in range(n_val)]
    train_lengths = np.array([len(train_split.tokens[i][:max_len]) for i in range(n_train)])
    if vocab.text_offset is not None:
        # the frozen MiniLM's outputs for every train/val text, computed once in large batches and kept in memory
        # (~25 KB per text) instead of once per step
        distinct = {x for split_, n in ((train_split, n_train), (val_split, n_val)) for ts in split_.texts[:n] for x in ts}
        text_encoder().preload([()] + [tuple(i - vocab.text_offset for i in enc.text_ids(x)) for x in sorted(distinct)])
    any_frame = t["start_pose"] == "any_frame"
    train_starts = val_any = None
    if any_frame:
        train_starts = transition_set(t["corpus"], vqvae_dir, t["cache_dir"], "train", n_train,
                                      int(t["any_frame_variants"]), seed=0, progress=progress)
        vs = transition_set(t["corpus"], vqvae_dir, t["cache_dir"], "val", n_val, 1, seed=0, progress=progress)
        # the same val texts, every clip started from a frame of another val clip (reported, not used for best/)
        val_any = [enc.example(val_split.texts[i][i % len(val_split.texts[i])], vs.pose[i, 0], vs.tokens[i][0][:max_len],
                               n_pos) for i in range(n_val)]

    def meta():
        extra = {}
        if vocab.text_offset is not None:
            # the words of the training texts: `motiongen generate` notes the words it reads only through MiniLM

            extra["train_words"] = sorted({w for ts in train_split.texts[:n_train] for x in ts
                                           for w in text_words(tok, x.lower()) if w.isalpha()})
        return {"vqvae_dir": portable_path(vqvae_dir), "vocab": vocab.to_dict(), "max_steps": max_len,
                "text_encoder": "minilm" if vocab.text_offset is not None else "words", **extra,
                "pose_conditioning": bool(t["pose_conditioning"]), "train_start_pose": t["start_pose"] if t["pose_conditioning"] else "stand",
                "stand_pose": stand.round(6).tolist(),
                "stand_pose_tokens": [int(c) for c in stand_tokens], "fps": 20, "frames_per_step": 4,
                "prompt_format": "<text> <|pose|> <to_a> <ll_b> <rl_c> <la_d> <ra_e> <|motion|>",
                # plain sampling until `python -m eval.select_sampling --model DIR --write` picks top-k and
                # guidance on the val split
                "generation": {"temperature": 1.0, "top_k": None, "top_p": None, "guidance": 1.0}}

    init_from = cfg["model"].get("init_from")
    init_manifest = None
    if init_from and (Path(init_from) / "MANIFEST.json").is_file():
        # the model this run starts from: keep its history, since `init_from` may later be overwritten
        init_manifest = json.loads((Path(init_from) / "MANIFEST.json").read_text())

    def manifest(metrics):
        return {"command": command, "config": cfg, "seed": t["seed"], "git_commit": git_commit(), "step": step,
                "metrics": {"val": metrics}, "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
                **({"init_from_manifest": init_manifest} if init_manifest else {})}

    def save(path, metrics, with_state: bool):
        if not accelerator.is_main_process:
            return

        def extra(tmp: Path):
            if with_state:
                save_optimizer(tmp, optimizer)
                (tmp / "trainer_state.json").write_text(json.dumps(
                    {"step": step, "epoch": epoch, "batch_in_epoch": batch_in_epoch, "best_val_loss": best_val,
                     "metrics": metrics, "best_metrics": best_metrics, "run_loss": run_loss, "run_n": run_n,
                     "train_seconds": prior_s + time.time() - started, "config": cfg}, indent=2))
                save_rng_state(tmp)

        save_lm(path, raw, tok, meta(), manifest=manifest(metrics), extra=extra)

    @torch.inference_mode()
    def validate(examples=None) -> dict:
        if examples is None:
            out = validate(val_examples)
            if val_any is not None:
                out.update({k.replace("val_", "val_any_frame_"): v for k, v in validate(val_any).items()})
            return out
        raw.eval()
        tot, n, correct = 0.0, 0, 0
        order = np.argsort([len(e[0]) for e in examples])
        for s in range(0, len(order), t["batch_size"]):
            ids, labels = pad_batch([examples[i] for i in order[s:s + t["batch_size"]]], vocab.pad_id)
            ids, labels = ids.to(accelerator.device), labels.to(accelerator.device)
            with torch.autocast(accelerator.device.type, dtype=torch.bfloat16, enabled=use_bf16):
                hidden = raw.base_model(input_ids=ids).last_hidden_state[:, :-1]
            target = labels[:, 1:]
            keep = target != -100
            logits = raw.get_output_embeddings()(hidden[keep].float())
            tot += float(torch.nn.functional.cross_entropy(logits, target[keep], reduction="sum"))
            correct += int((logits.argmax(-1) == target[keep]).sum())
            n += int(keep.sum())
        raw.train()
        return {"val_loss": tot / max(n, 1), "val_token_acc": correct / max(n, 1), "val_tokens": n}

    folder.trim_log(step)  # records past the checkpoint are logged again
    started = time.time()
    deadline = started + 60 * float(t["max_minutes"]) if t["max_minutes"] else None
    budget_s = 60 * float(t["time_budget_minutes"]) if t["time_budget_minutes"] else None

    def time_progress() -> float:
        return (prior_s + time.time() - started) / budget_s if budget_s else 0.0

    def finished() -> bool:
        return step >= t["max_steps"] or time_progress() >= 1.0

    def example(i, text_index, from_other_frame, variant, drop_text, swap_sides=False):
        """Training pair of clip i: its text `text_index` (or the content-free text), from its own first pose (or
        the stand pose), or from another clip's frame through precomputed transition `variant`; swap_sides: the
        text with left and right swapped (the side contrast's second reading of the same motion)."""
        text = train_split.texts[i][text_index]
        if swap_sides:
            text = mirror_text(text)
        if from_other_frame:
            return enc.example(text, train_starts.pose[i, variant], train_starts.tokens[i][variant][:max_len], n_pos,
                               drop_text=bool(drop_text))
        return enc.example(text, pose_for(train_split, i), train_split.tokens[i][:max_len], n_pos,
                           drop_text=bool(drop_text))

    side_w, side_log = float(t["side_contrast"]), (0.0, 0)
    augment_text = float(t["piece_drop"]) > 0 or float(t["sentence_noise"]) > 0
    text_dim = getattr(model, "module", model).config.text_dim if augment_text else 0  # (validated: minilm)

    def side_pairs(idx, ex, picks):
        """(row, side-swapped example) for at most side_contrast_max rows of the batch whose text names a side and
        whose swapped text leaves the completion as it is (a longer text can cut whole steps from the end)."""
        out = []
        for k, i in enumerate(idx):
            text_index, from_other, variant, drop_text = picks[i]
            if drop_text or mirror_text(train_split.texts[i][text_index]) == train_split.texts[i][text_index]:
                continue
            swapped = example(i, text_index, from_other, variant, drop_text, swap_sides=True)
            if [y for y in swapped[1] if y != -100] == [y for y in ex[k][1] if y != -100]:
                out.append((k, swapped))
            if len(out) >= int(t["side_contrast_max"]):
                break
        return out

    bar = tqdm(total=t["max_steps"], initial=step, desc="train-lm", disable=not progress or not accelerator.is_main_process)
    model.train()
    while not finished():
        rng = np.random.default_rng([t["seed"], epoch])  # the epoch's order and text picks, same on resume
        text_pick = [int(rng.integers(len(train_split.texts[i]))) for i in range(n_train)]
        batches = length_batches(train_lengths, t["batch_size"], rng)
        # any-frame starts and text dropout draw from their own stream (the one above stays as it always was)
        xrng = np.random.default_rng([t["seed"], epoch, 104729])
        drop = xrng.random(n_train) < float(t["cond_drop"])
        use_start = xrng.random(n_train) < float(t["any_frame_rate"]) if any_frame else np.zeros(n_train, bool)
        start_pick = xrng.integers(int(t["any_frame_variants"]), size=n_train)
        picks = list(zip(text_pick, use_start, start_pick, drop))
        # text-piece blanking draws from a stream of its own (the draws above stay as they were)
        blank = np.random.default_rng([t["seed"], epoch, 7919]).random(n_train) < float(t["text_piece_drop"])
        while batch_in_epoch < len(batches) and not finished():
            idx = batches[batch_in_epoch]
            batch_in_epoch += 1
            ex = [example(i, *picks[i]) for i in idx]
            # the side contrast scores some rows once more under their side-swapped text, in the same forward
            pairs = side_pairs(idx, ex, picks) if side_w > 0 else []
            rows = [k for k, _ in pairs]
            ids, labels = pad_batch(ex + [e for _, e in pairs], vocab.pad_id)
            ids, labels = ids.to(accelerator.device), labels.to(accelerator.device)
            lr = lr_at(step, lr=t["lr"], warmup_steps=t["warmup_steps"], total_steps=t["max_steps"],
                       min_lr_ratio=t["min_lr_ratio"], time_progress=time_progress())
            blank_rows = np.concatenate([blank[idx], blank[idx][rows]]) if blank.any() else None
            noise = None
            if augment_text:
                ids, noise = text_augmentation(ids, len(ex), rows, vocab, text_dim, float(t["piece_drop"]),
                                               float(t["sentence_noise"]),
                                               np.random.default_rng([t["seed"], epoch, batch_in_epoch, 15485863]))
            with torch.autocast(accelerator.device.type, dtype=torch.bfloat16, enabled=use_bf16), \
                    blanked_text(model, blank_rows, noise):
                if not pairs:
                    loss, total, n = motion_loss(model, ids, labels)
                else:
                    sums, counts = motion_nll_rows(model, ids, labels)
                    b = len(ex)
                    total, n = sums[:b].sum(), counts[:b].sum()
                    side = side_contrast_loss(sums[:b][rows], sums[b:], counts[:b][rows],
                                              float(t["side_contrast_margin"]))
                    loss, total = total / n.clamp(min=1) + side_w * side, total.detach()
                    side_log = (side_log[0] + float(side.detach()) * len(rows), side_log[1] + len(rows))
            optimizer_step(optimizer, loss, lr, model, t["grad_clip"], accelerator)
            step += 1
            run_loss, run_n, tok_count = run_loss + float(total), run_n + int(n), tok_count + ids.numel()
            bar.update(1)
            done_now = finished()
            if step % t["log_every"] == 0 or done_now:
                rec = {"step": step, "epoch": epoch, "lr": lr, "loss": run_loss / max(run_n, 1),
                       **({"side_contrast": side_log[0] / max(side_log[1], 1)} if side_w > 0 else {}),
                       "tokens_per_s": round(tok_count / max(time.time() - started, 1e-6), 1),
                       "elapsed_s": round(time.time() - started, 1)}
                run_loss, run_n, side_log = 0.0, 0, (0.0, 0)
                bar.set_postfix(loss=f"{rec['loss']:.3f}", ep=epoch)
                folder.log(rec)
            out_of_time = deadline is not None and time.time() > deadline
            if step % t["eval_every"] == 0 or done_now or out_of_time:
                metrics = validate()
                metrics["epoch"] = epoch + batch_in_epoch / len(batches)
                if accelerator.is_main_process:
                    folder.log({"step": step, "val": metrics})
                    history.append({"step": step, **metrics})
                    bar.write(f"step {step} (epoch {metrics['epoch']:.2f}): val loss {metrics['val_loss']:.4f}, "
                              f"token acc {100 * metrics['val_token_acc']:.1f}%"
                              + (f", any-frame starts {metrics['val_any_frame_loss']:.4f}"
                                 if "val_any_frame_loss" in metrics else ""))
                    if metrics["val_loss"] < best_val:
                        best_val, best_metrics = metrics["val_loss"], dict(metrics)
                        save(best, metrics, with_state=False)
                save(last, metrics, with_state=True)
            elif step % t["save_every"] == 0:
                save(last, metrics or None, with_state=True)
            if out_of_time:
                break
        if deadline is not None and time.time() > deadline:
            accelerator.print(f"stopping at step {step}: max_minutes reached (re-run to resume)")
            break
        if batch_in_epoch >= len(batches):
            epoch, batch_in_epoch = epoch + 1, 0
    bar.close()
    if finished() and t["export_dir"] and accelerator.is_main_process and (best / "motiongen.json").is_file():
        export(best, Path(t["export_dir"]), fp16=bool(t["export_fp16"]))
        accelerator.print(f"exported {best} -> {t['export_dir']}")
    return best_metrics or metrics


def export(src: Path, dst: Path, fp16: bool = False):
    """Copy a checkpoint folder (model, tokenizer, motiongen.json, MANIFEST) to `dst`, optionally in fp16."""
    model, tok, _, meta = load_lm(src)
    manifest = json.loads((src / "MANIFEST.json").read_text()) if (src / "MANIFEST.json").is_file() else {}
    manifest["exported_from"] = str(src)
    manifest["weights_dtype"] = "float16" if fp16 else "float32"
    meta = {k: v for k, v in meta.items() if k != "format"}
    save_lm(dst, model, tok, meta, manifest=manifest, fp16=fp16)
