#!/usr/bin/env python
"""Humanoid-R0: GRPO fine-tuning of the text-to-motion LM with physics-aware rewards (TRL GRPOTrainer).

    accelerate launch grpo_finetune.py --config configs/grpo.yaml [key=value ...] [--select-before-surge]
    python grpo_finetune.py --config configs/grpo.yaml max_steps=5            # one CPU process
    accelerate launch --multi_gpu --num_processes 2 grpo_finetune.py --config configs/grpo.yaml max_steps=5
        # two CPU processes (gloo, as the config says use_cpu: true); accelerate's --cpu starts only one

Config: one YAML (plus key=value overrides, YAML values) holding TRL's own `GRPOConfig` fields (learning_rate,
num_generations, beta, loss_type, ...; TRL's defaults apply to those left out) and our keys (`MotionArgs` below:
model, corpus, vqvae, prompts, LoRA; `rewards.config.GRPORewardConfig`: reward weights and settings), parsed with
transformers' HfArgumentParser; an unknown key is an error. `--help` lists our keys.

Rewards (paper eq. 10): R = R_smooth (or R+) + R_skeleton + R_cons + w_SFT * R_SFT, one TRL reward function per
term (`rewards.trl_adapters`), weighted by TRL's `reward_weights` and combined into advantages as
`rewards.functions.advantages` states (configs/grpo.yaml: normalize_then_sum). Completions are sampled within
the motion grammar (`motiongen.lm.grammar`, constrained_sampling). Prompts come from the training split with the
pose slot filled by real poses (a clip's own first frame, the last frame of another clip, or the stand pose;
with `start_pose: any_frame` also a frame from anywhere in another clip, as the pose-aware SFT draws them), so
the consistency reward has something to teach. Logs per step go to TensorBoard and `log.jsonl` in the output
folder; checkpoints every `save_steps`; re-running the same command resumes from the last checkpoint.

Kill-safe: a run killed at any moment (SIGKILL, OOM) and re-run with the same command ends with the same weights
as an uninterrupted one (bitwise on CPU). Each `checkpoint-N` is written into `.checkpoint-N.partial/` and renamed
into place when whole, so a checkpoint folder is either complete or absent; resume takes the last complete one
(`motiongen.grpo.training_logs.last_complete_checkpoint`). Optimizer, LR-scheduler and RNG states are stored as
safetensors / JSON (not pickles; legacy `.pt`/`.pth` checkpoints still resume through transformers' loader with
`weights_only=True`), together with our own counters (`motiongen_state.json`) and, for a checkpoint inside a
generation block (num_iterations > 1), TRL's buffered completions (`generation_buffer.safetensors`). `log.jsonl`
drops the rows of the steps a resumed run redoes; `final/` and `best/` are swapped in atomically
(`motiongen.io.write_atomic_dir`); a run resumed from a checkpoint at max_steps trains no further.

Multi-GPU: the same script under `accelerate launch --config_file <your accelerate/deepspeed yaml>`; set
`use_cpu: false` and `bf16: true` in the config (see configs/grpo.yaml).
"""
from __future__ import annotations

import argparse
import difflib
import functools
import json
import os
import shutil
import sys
import time
from dataclasses import MISSING, asdict, dataclass, field, fields
from pathlib import Path

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("TRANSFORMERS_OFFLINE", "1")

import numpy as np  # noqa: E402
import yaml  # noqa: E402

from motiongen.errors import MotionGenError  # noqa: E402
from motiongen.io import git_commit, write_atomic_dir, write_atomic_file  # noqa: E402

# ---- config: one YAML for our keys (MotionArgs), the reward settings (GRPORewardConfig) and TRL's GRPOConfig -------
def _pose_sources() -> dict:
    return {"first_frame": 0.4, "other_last_frame": 0.4, "stand": 0.2}


START_POSES = ("first_last", "any_frame")
ANY_FRAME_STREAM = 2029  # GRPO's own random stream for `motiongen.lm.start_poses.source_frame` (the SFT's is 1009)


@dataclass
class MotionArgs:
    """grpo_finetune.py's own config keys (the reward keys are `rewards.config.GRPORewardConfig`'s, every other key
    is a field of TRL's `GRPOConfig`)."""

    model: str = field(metadata={"help": "the SFT LM folder GRPO starts from (`motiongen train-lm`)"})
    corpus: str = field(metadata={"help": "corpus folder (`motiongen data build`); prompts come from its train split"})
    vqvae: str | None = field(default=None, metadata={
        "help": "VQ-VAE checkpoint decoding completions for the rewards (default: the model's motiongen.json vqvae_dir)"})
    n_prompts: int = field(default=2000, metadata={"help": "training-split clips turned into prompts"})
    start_pose: str = field(default="first_last", metadata={
        "help": "first_last: pose slots from first frames, last frames and the stand pose (pose_sources); any_frame: "
                "also (pose_sources' any_frame fraction) a frame from anywhere in another clip, drawn as the "
                "pose-aware SFT draws them (motiongen.lm.start_poses.source_frame, seeded by seed), with the SFT's "
                "transition from it into the clip as the SFT reward's ground truth"})
    pose_sources: dict = field(default_factory=_pose_sources, metadata={
        "help": "fractions of prompts whose pose slot holds the clip's first_frame, the last frame of another clip "
                "(other_last_frame: a robot mid-task) or the stand pose; with start_pose any_frame also any_frame"})
    constrained_sampling: bool = field(default=True, metadata={
        "help": "sample only well-formed motion (motiongen.lm.grammar); false: raw LM sampling"})
    lora: bool = field(default=False, metadata={"help": "train a LoRA (peft), merged into the weights when saved"})
    lora_r: int = field(default=16, metadata={"help": "LoRA rank"})
    lora_alpha: int = field(default=32, metadata={"help": "LoRA alpha"})
    lora_dropout: float = field(default=0.0, metadata={"help": "LoRA dropout"})
    lora_target_modules: list[str] = field(default_factory=lambda: ["c_attn", "c_proj"], metadata={
        "help": "modules LoRA adapts (GPT-2 names)"})
    num_threads: int = field(default=1, metadata={
        "help": "torch CPU threads per process (1 beats 2 on a shared 2-core CPU)"})

    def __post_init__(self):
        if self.start_pose not in START_POSES:
            raise MotionGenError(f"config: start_pose must be one of {', '.join(START_POSES)}, got {self.start_pose!r}")
        need = [*_pose_sources(), *(["any_frame"] if self.start_pose == "any_frame" else [])]
        if not isinstance(self.pose_sources, dict) or set(self.pose_sources) != set(need):
            extra = " (any_frame needs start_pose: any_frame)" if isinstance(self.pose_sources, dict) \
                and "any_frame" in self.pose_sources and self.start_pose != "any_frame" else ""
            raise MotionGenError(f"config: pose_sources needs the fractions {', '.join(need)}, "
                                 f"got {self.pose_sources!r}{extra}")
        try:
            fractions = [float(v) for v in self.pose_sources.values()]
        except (TypeError, ValueError):
            fractions = [-1.0]
        if min(fractions) < 0 or sum(fractions) <= 0:
            raise MotionGenError(f"config: pose_sources must be fractions >= 0 with a positive sum, "
                                 f"got {self.pose_sources!r}")


def _config_types():
    from trl import GRPOConfig

    from rewards.config import GRPORewardConfig

    return MotionArgs, GRPORewardConfig, GRPOConfig


def _keys(dc) -> set[str]:
    return {f.name for f in fields(dc) if f.init}


@functools.lru_cache(maxsize=1)
def _parser():
    from transformers import HfArgumentParser

    return HfArgumentParser(_config_types())


def parse_overrides(pairs: list[str]) -> dict:
    out = {}
    for p in pairs:
        if "=" not in p:
            raise MotionGenError(f"override {p!r} is not key=value")
        k, v = p.split("=", 1)
        out[k.strip()] = yaml.safe_load(v)
    return out


def load_config(path: str, overrides: list[str]) -> dict:
    """The YAML file with the key=value overrides (YAML values) applied: every key checked against the config
    dataclasses and typed as its field (YAML reads `1e-4` as a string), our defaults filled in. TRL's keys stay
    as given; `build_trainer` turns them into a GRPOConfig, whose defaults are TRL's."""
    from transformers.hf_argparser import string_to_bool

    p = Path(path)
    if not p.exists():
        raise MotionGenError(f"config {path} not found")
    cfg = yaml.safe_load(p.read_text()) or {}
    if not isinstance(cfg, dict):
        raise MotionGenError(f"config {path} is not a YAML mapping")
    cfg.update(parse_overrides(overrides))
    known = set().union(*map(_keys, _config_types()))
    unknown = [f"{k!r}" + (f" (did you mean {m[0]!r}?)" if (m := difflib.get_close_matches(k, known, n=1)) else "")
               for k in sorted(set(cfg) - known)]
    if unknown:
        raise MotionGenError(f"unknown config key(s) {', '.join(unknown)}: the keys are grpo_finetune.py's "
                             f"(see --help) and the fields of TRL's GRPOConfig")
    if "reward_weights" in cfg:  # a TRL field, but one value in two places would be one too many
        raise MotionGenError("config key 'reward_weights' cannot be set: it is set from w_smooth, w_skeleton, "
                             "w_consistency, w_sft")
    missing = [f.name for f in fields(MotionArgs) if f.default is MISSING and f.default_factory is MISSING
               and f.name not in cfg]
    if missing:
        raise MotionGenError(f"config {path}: missing key(s) {', '.join(missing)}")
    actions = _parser()._option_string_actions
    for key, value in cfg.items():
        typ = actions[f"--{key}"].type
        if isinstance(value, str) and typ in (int, float, string_to_bool):
            try:
                cfg[key] = typ(value)
            except (TypeError, ValueError):
                raise MotionGenError(f"config key {key}: {value!r} is not a {getattr(typ, '__name__', typ)}") from None
    ours = {k: v for t in _config_types()[:2] for k, v in asdict(t(**_pick(cfg, t))).items()}  # with defaults
    return {**ours, **cfg}


def _pick(cfg: dict, dc) -> dict:
    return {k: v for k, v in cfg.items() if k in _keys(dc)}


def _config_help() -> str:
    from rewards.config import GRPORewardConfig

    keys = [f"  {f.name}: {f.metadata['help']}" for t in (MotionArgs, GRPORewardConfig) for f in fields(t)]
    return "config keys besides the fields of TRL's GRPOConfig (YAML, or key=value overrides):\n" + "\n".join(keys)


def parse_config(cfg: dict):
    """(MotionArgs, GRPORewardConfig, GRPOConfig) from a `load_config` dict; a value TRL refuses is a MotionGenError."""
    from rewards.functions import AGGREGATIONS
    from rewards.trl_adapters import reward_weights

    margs_t, reward_t, grpo_t = _config_types()
    margs, reward_cfg = margs_t(**_pick(cfg, margs_t)), reward_t(**_pick(cfg, reward_t))
    try:
        args = grpo_t(**_pick(cfg, grpo_t), reward_weights=reward_weights(reward_cfg))
    except ValueError as exc:
        raise MotionGenError(f"config: {str(exc).strip().splitlines()[0]}") from None
    if args.multi_objective_aggregation not in AGGREGATIONS:  # TRL would only notice at the first step
        raise MotionGenError(f"config: multi_objective_aggregation must be one of {', '.join(AGGREGATIONS)}")
    return margs, reward_cfg, args


POSE_SOURCES = ("first_frame", "other_last_frame", "stand", "any_frame")  # the order of the draws


def build_prompts(margs: MotionArgs, vq, split, rng: np.random.Generator, seed: int = 0):
    """Rows (prompt, gt_index, clip, pose, pose_source, source_clip, source_frame) and the canonical ground-truth
    motions they point to. `clip` is the prompt's clip (its text, its motion), `source_clip`/`source_frame` the
    corpus frame the pose slot holds (indices in `split`; -1, -1 for the stand pose), canonicalised on its own
    (pelvis at the origin, heading +x).

    With `start_pose: any_frame`, an any_frame prompt's frame is `motiongen.lm.start_poses.source_frame(lengths,
    clip, 0, seed, ANY_FRAME_STREAM)`: anywhere in another clip, deterministic in (seed, clip) alone. Its ground
    truth, for the SFT reward, is what the pose-aware SFT trains on for such a start: the transition from that
    frame into the clip followed by the clip (`started_clip`), canonicalised at its first frame."""
    from motiongen.geometry import canonicalize
    from motiongen.lm.prompt import build_prompt
    from motiongen.robot import stand_keypoints

    n = min(margs.n_prompts, len(split))
    picked = rng.choice(len(split), size=n, replace=False)
    gts, rows = [], []
    stand = canonicalize(stand_keypoints()[None])[0][0]
    fr = margs.pose_sources
    any_frame = margs.start_pose == "any_frame"
    names = POSE_SOURCES if any_frame else POSE_SOURCES[:3]
    probs = np.array([fr[k] for k in names], dtype=np.float64)
    probs /= probs.sum()
    all_kp = split["keypoints"]
    if any_frame:
        from motiongen.lm.start_poses import source_frame, started_clip
        from motiongen.robot import g1_kinematics

        kin, lengths = g1_kinematics(), [len(k) for k in all_kp]
        robot = split.select_columns(["joint_pos", "root_pos", "root_quat"])

    def state(clip, k):  # (q, root_pos, root_quat) of frame k of a clip
        row = robot[clip]
        return tuple(np.asarray(row[c][k], dtype=np.float64) for c in ("joint_pos", "root_pos", "root_quat"))

    for j, i in enumerate(picked):
        i = int(i)
        raw = np.asarray(all_kp[i], dtype=np.float32)
        texts = list(split[i]["texts"])
        text = texts[int(rng.integers(len(texts)))]
        src = int(rng.choice(len(names), p=probs))
        kp, _ = canonicalize(raw)
        if src == 0:
            source, pose = (i, 0), kp[0]
        elif src == 2:
            source, pose = (-1, -1), stand
        else:
            if src == 1:
                other = int(rng.integers(len(split)))
                source = (other, len(all_kp[other]) - 1)
            else:  # any_frame: the target is the SFT's transition from that frame into the clip, then the clip
                source = source_frame(lengths, i, 0, seed, ANY_FRAME_STREAM)
                seq, _ = started_clip(kin, state(*source), state(i, 0), raw)
                kp, _ = canonicalize(seq)
            pose = canonicalize(np.asarray(all_kp[source[0]][source[1]], dtype=np.float32)[None])[0][0]
        gts.append(kp)
        tokens = vq.pose_tokens(pose)[0]
        rows.append({"prompt": build_prompt(text, tokens), "gt_index": j, "clip": i, "pose": pose.reshape(-1).tolist(),
                     "pose_source": names[src], "source_clip": int(source[0]), "source_frame": int(source[1])})
    return rows, gts


def _jsonl_callback(path: Path):
    from transformers import TrainerCallback

    from motiongen.io import trim_jsonl

    class JsonlLogger(TrainerCallback):
        """Every log event as one JSON line (main process only), appended so resumed runs keep their history.
        At the start of training the rows of steps after the starting step are dropped: a killed run logged them
        after its last checkpoint, and the resumed run trains and logs those steps again."""

        def on_train_begin(self, args, state, control, **kwargs):
            if state.is_world_process_zero:
                step = int(state.global_step)
                trim_jsonl(path, lambda row: isinstance(row, dict) and int(row.get("step", 0)) <= step)

        def on_log(self, args, state, control, logs=None, **kwargs):
            if not state.is_world_process_zero or not logs:
                return
            row = {"step": int(state.global_step), "time": time.time()}
            row.update({k: (float(v) if isinstance(v, (int, float, np.floating)) else v) for k, v in logs.items()})
            with path.open("a") as f:
                f.write(json.dumps(row) + "\n")

    return JsonlLogger()


def _timing_callback(trainer_ref: dict):
    from transformers import TrainerCallback

    class StepTimer(TrainerCallback):
        def on_step_begin(self, args, state, control, **kwargs):
            trainer_ref["t0"] = time.perf_counter()

        def on_step_end(self, args, state, control, **kwargs):
            trainer_ref.setdefault("steps", []).append(time.perf_counter() - trainer_ref.get("t0", time.perf_counter()))

    return StepTimer()


# ---- kill-safe checkpoints -----------------------------------------------------------------------------------
EXTRA_STATE = "motiongen_state.json"  # our own counters, saved in each checkpoint folder
OPTIMIZER_ST, SCHEDULER_JSON = "optimizer.safetensors", "scheduler.json"


def _staging_dir(run_dir: Path, step: int) -> Path:
    return Path(run_dir) / f".checkpoint-{step}.partial"


def _publish_checkpoint(staging: Path, final: Path) -> Path:
    """Rename the fully written `staging/<final.name>` into `final` (one rename: a kill leaves the previous state
    or the new one), then remove the staging folder."""
    old = final.with_name(f".{final.name}.old")
    if final.exists():  # an incomplete folder of the same step, skipped by the resume
        shutil.rmtree(old, ignore_errors=True)
        final.rename(old)
    (staging / final.name).rename(final)
    shutil.rmtree(old, ignore_errors=True)
    shutil.rmtree(staging, ignore_errors=True)
    return final


def _clean_leftovers(out: Path) -> None:
    """Undo what killed runs left: checkpoint staging folders (half-written, or parked incomplete ones) are removed;
    around final/ and best/, a folder parked by a kill between write_atomic_dir's two renames is put back and
    half-written temp folders are removed."""
    for pattern in (".checkpoint-*.partial", ".checkpoint-*.old"):
        for p in out.glob(pattern):
            shutil.rmtree(p, ignore_errors=True) if p.is_dir() else p.unlink(missing_ok=True)
    try:
        from motiongen.io import recover_atomic_dir
    except ImportError:  # the same for motiongen.io's `.<name>.tmp-*` / `.<name>.old-*` siblings
        def recover_atomic_dir(path: Path):
            olds = sorted(path.parent.glob(f".{path.name}.old-*"), key=lambda q: q.stat().st_mtime)
            if olds and not path.exists():
                olds.pop().rename(path)
            for q in olds + list(path.parent.glob(f".{path.name}.tmp-*")):
                shutil.rmtree(q, ignore_errors=True) if q.is_dir() else q.unlink(missing_ok=True)
    for name in ("final", "best"):
        recover_atomic_dir(out / name)


def _to_json(obj):
    """JSON-ready copy of a state dict's non-tensor part; tuples are tagged so they come back as tuples."""
    if isinstance(obj, tuple):
        return {"__tuple__": [_to_json(x) for x in obj]}
    if isinstance(obj, list):
        return [_to_json(x) for x in obj]
    if isinstance(obj, dict):
        if not all(isinstance(k, str) for k in obj):
            raise TypeError("non-string key")
        return {k: _to_json(v) for k, v in obj.items()}
    if obj is None or isinstance(obj, (bool, int, float, str)):
        return obj
    raise TypeError(f"{type(obj).__name__} is not JSON")


def _from_json(obj):
    if isinstance(obj, list):
        return [_from_json(x) for x in obj]
    if isinstance(obj, dict):
        if set(obj) == {"__tuple__"}:
            return tuple(_from_json(x) for x in obj["__tuple__"])
        return {k: _from_json(v) for k, v in obj.items()}
    return obj


def optimizer_state_to_safetensors(sd: dict) -> tuple[dict, dict]:
    """torch optimizer state_dict -> (tensors, metadata) for safetensors (raises TypeError when it can't)."""
    import torch

    if set(sd) != {"state", "param_groups"}:
        raise TypeError(f"unexpected optimizer state keys {sorted(sd)}")
    tensors, other = {}, {}
    for pid, st in sd["state"].items():
        if not isinstance(pid, int):
            raise TypeError("non-integer parameter id")
        for k, v in st.items():
            if torch.is_tensor(v):
                tensors[f"state.{pid}.{k}"] = v.detach().cpu().contiguous()
            else:
                other.setdefault(str(pid), {})[k] = _to_json(v)
    meta = {"format": "motiongen.optimizer/1", "param_groups": json.dumps(_to_json(sd["param_groups"])),
            "other_state": json.dumps(other), "state_ids": json.dumps(sorted(sd["state"]))}
    return tensors, meta


def optimizer_state_from_safetensors(path) -> dict:
    from safetensors import safe_open

    with safe_open(str(path), framework="pt", device="cpu") as f:
        meta = f.metadata()
        state: dict = {int(i): {} for i in json.loads(meta["state_ids"])}
        for key in f.keys():
            _, pid, name = key.split(".", 2)
            state[int(pid)][name] = f.get_tensor(key)
    for pid, d in json.loads(meta["other_state"]).items():
        state[int(pid)].update(_from_json(d))
    return {"state": state, "param_groups": _from_json(json.loads(meta["param_groups"]))}


def generation_buffer_to_safetensors(buf: list[dict]) -> tuple[dict, dict]:
    """TRL's buffered generation batches (a list of dicts of tensors) -> (tensors, metadata) for safetensors."""
    import torch

    tensors, other = {}, []
    for i, batch in enumerate(buf):
        o = {}
        for k, v in batch.items():
            if torch.is_tensor(v):  # a copy: the batches are views of one tensor, which safetensors refuses
                tensors[f"{i}.{k}"] = v.detach().cpu().clone(memory_format=torch.contiguous_format)
            elif v is None or isinstance(v, (bool, int, float)):
                o[k] = v
            else:
                raise TypeError(f"buffer entry {k!r} is a {type(v).__name__}")
        other.append(o)
    return tensors, {"format": "motiongen.grpo_buffer/1", "other": json.dumps(other)}


def generation_buffer_from_safetensors(path, device) -> list[dict]:
    from safetensors import safe_open

    with safe_open(str(path), framework="pt", device="cpu") as f:
        buf = [dict(o) for o in json.loads(f.metadata()["other"])]
        for key in f.keys():
            i, name = key.split(".", 1)
            buf[int(i)][name] = f.get_tensor(key).to(device)
    return buf


def _trainer_class():
    """GRPOTrainer sampling within the motion grammar, with atomic checkpoint folders and pickle-free optimizer /
    scheduler / RNG state."""
    import random

    import torch
    from safetensors import safe_open
    from safetensors.torch import save_file
    from transformers import LogitsProcessorList
    from transformers import utils as tu
    from transformers.trainer_utils import PREFIX_CHECKPOINT_DIR, rotate_checkpoints
    from transformers.training_args import ParallelMode
    from trl import GRPOTrainer

    def other_devices() -> bool:  # RNG / device states we don't serialise ourselves: leave them to transformers
        return any(f() for f in (tu.is_torch_xla_available, tu.is_torch_npu_available, tu.is_torch_hpu_available,
                                 tu.is_torch_mlu_available, tu.is_torch_musa_available))

    class KillSafeGRPOTrainer(GRPOTrainer):
        extra_state = None  # (get: () -> dict, set: dict -> None) for our own counters, see build_trainer
        motion_grammar = None  # a MotionGrammarLogitsProcessor for every sampling call, see _generate_single_turn
        _staging: Path | None = None

        # -- sampling within the motion grammar ----------------------------------------------------------------
        def _generate_single_turn(self, *args, **kwargs):
            """TRL 1.20 samples with `unwrapped_model.generate(**inputs, generation_config=...)`, and a
            GenerationConfig (hence `generation_kwargs`) refuses a logits processor; so the grammar goes to that
            `generate` call as its `logits_processor` argument, for the call only. Sampling that never reached
            the processor (a TRL path around `generate`) is an error, never silently raw sampling."""
            grammar = self.motion_grammar
            if grammar is None:
                return super()._generate_single_turn(*args, **kwargs)
            model = self.accelerator.unwrap_model(self.model_wrapped)  # the model TRL calls generate on
            plain = model.generate

            def generate(*a, logits_processor=None, **kw):
                return plain(*a, logits_processor=LogitsProcessorList([*(logits_processor or []), grammar]), **kw)

            calls = grammar.calls
            model.generate = generate
            try:
                out = super()._generate_single_turn(*args, **kwargs)
            finally:
                del model.generate  # the class's own method again
            if grammar.calls == calls:
                raise MotionGenError("TRL sampled without calling `generate`, so without the motion grammar "
                                     "(set constrained_sampling: false to allow that)")
            return out

        # -- checkpoint folder: written aside, renamed into place when whole ------------------------------------
        def _get_output_dir(self, trial):
            return str(self._staging) if self._staging is not None else super()._get_output_dir(trial)

        def _save_checkpoint(self, model, trial):
            run_dir = Path(super()._get_output_dir(trial))
            name = f"{PREFIX_CHECKPOINT_DIR}-{self.state.global_step}"
            staging = _staging_dir(run_dir, self.state.global_step)
            if self.args.should_save:
                shutil.rmtree(staging, ignore_errors=True)
                staging.mkdir(parents=True)
            self.accelerator.wait_for_everyone()
            self._staging = staging  # transformers and TRL write into staging/checkpoint-N
            try:
                super()._save_checkpoint(model, trial)
                self._save_generation_buffer(staging / name)
                if self.args.should_save and self.extra_state is not None:
                    (staging / name / EXTRA_STATE).write_text(json.dumps(self.extra_state[0]()) + "\n")
            finally:
                self._staging = None
            self.accelerator.wait_for_everyone()  # every process wrote its RNG state
            if self.args.should_save:
                _publish_checkpoint(staging, run_dir / name)
                rotate_checkpoints(output_dir=str(run_dir), save_total_limit=self.args.save_total_limit,
                                   best_model_checkpoint=self.state.best_model_checkpoint, use_mtime=False)
            self.accelerator.wait_for_everyone()

        # -- TRL's generation buffer: with num_iterations > 1 a checkpoint can fall inside a generation block -----
        def _buffer_file(self, folder) -> Path:
            name = "generation_buffer.safetensors" if self.args.world_size <= 1 else \
                f"generation_buffer_{self.args.process_index}.safetensors"
            return Path(folder, name)

        def _mid_block(self) -> bool:
            every = self.args.steps_per_generation * self.num_iterations
            return (self.state.global_step * self.args.gradient_accumulation_steps) % every != 0

        def _save_generation_buffer(self, folder: Path) -> None:
            """Save the completions the next steps will train on, which TRL would otherwise re-generate (with other
            samples) on resume."""
            if self._buffered_inputs is None or not self._mid_block():
                return
            try:
                tensors, meta = generation_buffer_to_safetensors(self._buffered_inputs)
            except TypeError as exc:
                print(f"grpo_finetune: warning: generation buffer not saved ({exc}); resuming from "
                      f"{folder.name} re-generates its completions", file=sys.stderr)
                return
            save_file(tensors, str(self._buffer_file(folder)), metadata=meta)

        def _load_generation_buffer(self, checkpoint) -> None:
            path = self._buffer_file(checkpoint)
            if path.is_file() and self._mid_block():
                self._buffered_inputs = generation_buffer_from_safetensors(path, self.accelerator.device)
                self._step = self.state.global_step * self.args.gradient_accumulation_steps

        # -- optimizer + scheduler: safetensors + JSON ------------------------------------------------------------
        def _plain(self) -> bool:
            return not (self.is_deepspeed_enabled or self.is_fsdp_enabled or tu.is_torch_xla_available()
                        or tu.is_sagemaker_mp_enabled())

        def _save_optimizer_and_scheduler(self, output_dir):
            if not self._plain():
                return super()._save_optimizer_and_scheduler(output_dir)
            if not self.args.should_save:
                return None
            try:
                tensors, meta = optimizer_state_to_safetensors(self.optimizer.state_dict())
                sched = json.dumps(_to_json(self.lr_scheduler.state_dict()))
            except TypeError:  # a state we can't store without pickle: transformers' torch.save
                return super()._save_optimizer_and_scheduler(output_dir)
            os.makedirs(output_dir, exist_ok=True)
            save_file(tensors, os.path.join(output_dir, OPTIMIZER_ST), metadata=meta)
            Path(output_dir, SCHEDULER_JSON).write_text(sched + "\n")
            return None

        def _load_optimizer_and_scheduler(self, checkpoint):
            super()._load_optimizer_and_scheduler(checkpoint)  # legacy optimizer.pt / scheduler.pt; TRL's own state
            if checkpoint is None:
                return
            self._load_generation_buffer(checkpoint)  # called once per resume, after the trainer state is loaded
            if not self._plain():
                return
            opt, sched = Path(checkpoint, OPTIMIZER_ST), Path(checkpoint, SCHEDULER_JSON)
            if opt.is_file() and sched.is_file():
                self.optimizer.load_state_dict(optimizer_state_from_safetensors(opt))
                self.lr_scheduler.load_state_dict(_from_json(json.loads(sched.read_text())))

        # -- RNG state: safetensors -------------------------------------------------------------------------------
        def _rng_file(self, folder) -> Path:
            name = "rng_state.safetensors" if self.args.world_size <= 1 else \
                f"rng_state_{self.args.process_index}.safetensors"
            return Path(folder, name)

        def _save_rng_state(self, output_dir):
            if other_devices():
                return super()._save_rng_state(output_dir)
            distributed = self.args.parallel_mode == ParallelMode.DISTRIBUTED
            py, npst = random.getstate(), np.random.get_state()
            tensors = {"python": torch.tensor(py[1], dtype=torch.int64),
                       "numpy": torch.from_numpy(np.asarray(npst[1], dtype=np.int64)),
                       "cpu": torch.random.get_rng_state()}
            meta = {"format": "motiongen.rng/1", "python": json.dumps([py[0], py[2]]),
                    "numpy": json.dumps([npst[0], int(npst[2]), int(npst[3]), float(npst[4])])}
            if torch.cuda.is_available():
                states = torch.cuda.random.get_rng_state_all() if distributed else [torch.cuda.random.get_rng_state()]
                tensors.update({f"cuda.{i}": s for i, s in enumerate(states)})
                meta["cuda"] = "all" if distributed else "current"
            os.makedirs(output_dir, exist_ok=True)
            save_file(tensors, str(self._rng_file(output_dir)), metadata=meta)
            return None

        def _load_rng_state(self, checkpoint):
            if checkpoint is None:
                return None
            path = self._rng_file(checkpoint)
            if not path.is_file():  # legacy rng_state*.pth (transformers loads it with weights_only=True)
                return super()._load_rng_state(checkpoint)
            with safe_open(str(path), framework="pt", device="cpu") as f:
                meta = f.metadata()
                t = {k: f.get_tensor(k) for k in f.keys()}
            version, gauss = json.loads(meta["python"])
            random.setstate((version, tuple(int(x) for x in t["python"].tolist()), gauss))
            kind, pos, has_gauss, cached = json.loads(meta["numpy"])
            np.random.set_state((kind, t["numpy"].numpy().astype(np.uint32), pos, has_gauss, cached))
            torch.random.set_rng_state(t["cpu"])
            if torch.cuda.is_available() and "cuda.0" in t:
                cuda = [t[f"cuda.{i}"] for i in range(sum(k.startswith("cuda.") for k in t))]
                try:
                    if meta.get("cuda") == "all" and self.args.parallel_mode == ParallelMode.DISTRIBUTED:
                        torch.cuda.random.set_rng_state_all(cuda)
                    else:
                        torch.cuda.random.set_rng_state(cuda[0])
                except Exception as exc:  # as transformers: go on, but the continuation is no longer exact
                    print(f"grpo_finetune: warning: CUDA RNG state not restored ({exc})", file=sys.stderr)
            return None

    return KillSafeGRPOTrainer


def build_trainer(cfg: dict, output_dir: Path):
    """The GRPO trainer of a `load_config` dict, writing into `output_dir`; returns (trainer, reward suite,
    tokenizer, step timer)."""
    import torch
    from datasets import Dataset
    from transformers import AutoModelForCausalLM, AutoTokenizer

    from motiongen.data.schema import load_corpus
    from motiongen.lm.grammar import MotionGrammarLogitsProcessor
    from motiongen.lm.vocab import MotionVocab
    from motiongen.skeleton import NUM_PARTS
    from rewards.trl_adapters import MotionRewardSuite
    from tokenizer_vqvae import MotionVQVAE

    margs, reward_cfg, args = parse_config({**cfg, "output_dir": str(output_dir)})
    if margs.constrained_sampling and (args.use_vllm or args.use_transformers_continuous_batching):
        # those samplers take no logits processor from us: their completions would silently ignore the grammar
        raise MotionGenError("constrained_sampling needs TRL's transformers `generate` sampling: set use_vllm and "
                             "use_transformers_continuous_batching to false (or constrained_sampling to false)")
    torch.set_num_threads(margs.num_threads)
    model_dir = Path(margs.model)
    if not (model_dir / "config.json").exists():
        raise MotionGenError(f"model folder {model_dir} has no config.json (train one with `motiongen train-lm`)")
    tok = AutoTokenizer.from_pretrained(str(model_dir))
    vocab = MotionVocab.from_tokenizer(tok)
    vq_dir = margs.vqvae
    if not vq_dir:
        meta = json.loads((model_dir / "motiongen.json").read_text()) if (model_dir / "motiongen.json").exists() else {}
        vq_dir = meta.get("vqvae_dir")
        if not vq_dir:
            raise MotionGenError(f"{model_dir}/motiongen.json names no vqvae_dir: set the config key vqvae")
    vq = MotionVQVAE.from_pretrained(vq_dir)
    dd = load_corpus(margs.corpus)
    rng = np.random.default_rng(args.seed)
    rows, gts = build_prompts(margs, vq, dd["train"], rng, seed=args.seed)
    dataset = Dataset.from_list(rows)

    model = AutoModelForCausalLM.from_pretrained(str(model_dir), dtype=torch.float32)
    # TRL stops generation at the model's eos; ours is the end-of-motion marker
    model.generation_config.eos_token_id = vocab.end_id
    model.generation_config.pad_token_id = vocab.pad_id
    max_steps_motion = args.max_completion_length // NUM_PARTS
    suite = MotionRewardSuite(vq, vocab, gts, reward_cfg, max_steps=max_steps_motion)

    peft_config = None
    if margs.lora:
        from peft import LoraConfig

        peft_config = LoraConfig(r=margs.lora_r, lora_alpha=margs.lora_alpha, lora_dropout=margs.lora_dropout,
                                 target_modules=margs.lora_target_modules, task_type="CAUSAL_LM")
    timer: dict = {}
    trainer = _trainer_class()(model=model, reward_funcs=suite.reward_funcs(), args=args, train_dataset=dataset,
                               processing_class=tok, peft_config=peft_config,
                               callbacks=[_jsonl_callback(output_dir / "log.jsonl"), _timing_callback(timer)])

    def get_extra() -> dict:
        return {"n_seen": suite.n_seen, "n_invalid": suite.n_invalid, "step_seconds": list(timer.get("steps", []))}

    def set_extra(d: dict) -> None:
        suite.n_seen, suite.n_invalid = int(d["n_seen"]), int(d["n_invalid"])
        timer["steps"] = [float(x) for x in d.get("step_seconds", [])]

    trainer.extra_state = (get_extra, set_extra)
    if margs.constrained_sampling:
        # sample within the motion grammar; the rewards still parse every completion
        trainer.motion_grammar = MotionGrammarLogitsProcessor(vocab, min_steps=1, max_steps=max_steps_motion)
    return trainer, suite, tok, timer


def _lm_folder_writer(files_from: Path, model_dir: Path, manifest: dict, save_model=None):
    def write(tmp: Path):
        if save_model is not None:
            save_model(tmp)
        else:
            for name in ("config.json", "generation_config.json", "model.safetensors", "tokenizer.json",
                         "tokenizer_config.json", "special_tokens_map.json"):
                if (files_from / name).exists():
                    shutil.copy(files_from / name, tmp / name)
        if (model_dir / "motiongen.json").exists():
            shutil.copy(model_dir / "motiongen.json", tmp / "motiongen.json")
        (tmp / "MANIFEST.json").write_text(json.dumps(manifest, indent=1) + "\n")
    return write


def save_final(trainer, tok, model_dir: Path, out: Path, manifest: dict):
    """Write a loadable LM folder (model + tokenizer + motiongen.json + MANIFEST.json) atomically."""
    model = trainer.model
    if hasattr(model, "merge_and_unload"):  # LoRA: ship the merged weights (same format as the base model)
        model = model.merge_and_unload()

    def save_model(tmp: Path):
        model.save_pretrained(str(tmp), safe_serialization=True)
        tok.save_pretrained(str(tmp))

    return write_atomic_dir(out, _lm_folder_writer(out, model_dir, manifest, save_model))


def copy_checkpoint_as_model(ckpt: Path, model_dir: Path, out: Path, manifest: dict):
    """A Trainer checkpoint folder -> a clean LM folder (weights, config, tokenizer, motiongen.json)."""
    return write_atomic_dir(out, _lm_folder_writer(ckpt, model_dir, manifest))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter,
                                 epilog=_config_help())
    ap.add_argument("--config", default="configs/grpo.yaml")
    ap.add_argument("overrides", nargs="*", help="key=value overrides of the config (YAML values)")
    ap.add_argument("--select-before-surge", action="store_true",
                    help="after training, copy the last checkpoint before a reward-hacking surge to OUTPUT/best")
    ap.add_argument("--no-train", action="store_true", help="only analyse an existing run's logs (with --select-before-surge)")
    args = ap.parse_args(argv)
    try:
        cfg = load_config(args.config, args.overrides)
        if not cfg.get("output_dir"):
            raise MotionGenError(f"config {args.config}: set output_dir")
        out = Path(cfg["output_dir"])
        out.mkdir(parents=True, exist_ok=True)
        return _run(cfg, out, args)
    except MotionGenError as exc:
        print(f"grpo_finetune: error: {exc}", file=sys.stderr)
        return 2
    finally:
        _close_process_group()


def _close_process_group():
    """Tear the gloo group down before the interpreter exits: a rank leaving with the group alive aborts in C++
    ("terminate called without an active exception") when its worker threads are destroyed unjoined."""
    import torch.distributed as dist

    if dist.is_available() and dist.is_initialized():
        dist.destroy_process_group()


def _run(cfg: dict, out: Path, args) -> int:
    from motiongen.grpo.training_logs import checkpoint_before, detect_surge, last_complete_checkpoint, plot_curves, read_jsonl

    model_dir = Path(cfg["model"])
    # `accelerate launch` sets ACCELERATE_* variables (and WORLD_SIZE) for its workers
    launcher = "accelerate launch" if any(k.startswith("ACCELERATE_") for k in os.environ) or "WORLD_SIZE" in os.environ \
        else "python"
    command = f"{launcher} grpo_finetune.py " + " ".join(sys.argv[1:])
    trainer = None
    if not args.no_train:
        trainer, suite, tok, timer = build_trainer(cfg, out)
        if trainer.accelerator.is_main_process:
            _clean_leftovers(out)
            write_atomic_file(out / "resolved_config.yaml", yaml.safe_dump(cfg, sort_keys=True))
        # the last *complete* checkpoint (transformers' own pick, the highest number, may be one cut short by a kill)
        resume = last_complete_checkpoint(out)
        resume_step = int(json.loads((resume / "trainer_state.json").read_text())["global_step"]) if resume else 0
        if resume is not None and (resume / EXTRA_STATE).exists():
            trainer.extra_state[1](json.loads((resume / EXTRA_STATE).read_text()))
        if resume is not None and 0 < trainer.args.max_steps <= resume_step:
            # killed after its last checkpoint (or re-run when finished): transformers would train one step past
            # max_steps from there, so only load the checkpoint's weights (safetensors) and write the outputs
            trainer._load_from_checkpoint(str(resume))
            trainer.state.global_step = resume_step
        else:
            trainer.train(resume_from_checkpoint=str(resume) if resume is not None else None)
        if not trainer.accelerator.is_main_process:
            trainer.accelerator.wait_for_everyone()  # stay in the group until rank 0 has written the outputs
            return 0
        manifest = {
            "command": command, "config": cfg, "seed": trainer.args.seed, "git_commit": git_commit(),
            "base_model": str(model_dir), "w_sft": cfg["w_sft"], "smooth_variant": cfg["smooth_variant"],
            "steps": int(trainer.state.global_step), "world_size": trainer.args.world_size,
            "invalid_completions": {"seen": suite.n_seen, "invalid": suite.n_invalid},
            "mean_step_seconds": float(np.mean(timer["steps"][1:])) if len(timer.get("steps", [])) > 1 else None,
        }
        save_final(trainer, tok, model_dir, out / "final", manifest)
        print(f"final model written to {out / 'final'}")
        trainer.accelerator.wait_for_everyone()
    rows = read_jsonl(out / "log.jsonl")
    surge = detect_surge(rows)
    keys = ["reward", "rewards/smooth/mean", "rewards/skeleton/mean", "rewards/consistency/mean", "rewards/sft/mean",
            "kl", "completions/mean_length", "invalid_rate"]
    if rows:
        plot_curves(rows, keys, out / "curves.png", title=f"GRPO {out.name}", mark_step=surge.step)
    print(f"reward-hacking check: {surge.reason}")
    if args.select_before_surge:
        ckpt = checkpoint_before(out, surge.step, complete_only=True)
        manifest = {"command": command, "config": cfg, "seed": cfg.get("seed"), "git_commit": git_commit(),
                    "w_sft": cfg["w_sft"], "smooth_variant": cfg["smooth_variant"], "surge": surge.reason,
                    "surge_step": surge.step}
        if surge.step is None and (out / "final").exists():
            src = out / "final"
            manifest["chosen"] = "final (no surge detected)"
            manifest["step_chosen"] = int(rows[-1]["step"]) if rows else None
            merged = {**json.loads((src / "MANIFEST.json").read_text()), **manifest}

            def write_best(tmp: Path):
                shutil.copytree(src, tmp, dirs_exist_ok=True)
                (tmp / "MANIFEST.json").write_text(json.dumps(merged, indent=1) + "\n")

            write_atomic_dir(out / "best", write_best)
        elif ckpt is not None:
            manifest["chosen"] = f"{ckpt.name} (last checkpoint before the surge)"
            manifest["step_chosen"] = int(ckpt.name.split("-")[1])
            copy_checkpoint_as_model(ckpt, model_dir, out / "best", manifest)
        else:
            print("no checkpoint to select", file=sys.stderr)
            return 1
        print(f"selected {manifest['chosen']} -> {out / 'best'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
