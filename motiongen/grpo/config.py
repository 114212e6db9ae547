"""GRPO's config: one YAML (plus key=value overrides) holding TRL's own `GRPOConfig` fields (learning_rate,
num_generations, beta, loss_type, ...; TRL's defaults apply to those left out), our keys (`MotionArgs`: model,
corpus, vqvae, prompts, LoRA, resume) and the reward keys (`rewards.config.GRPORewardConfig`), parsed with
transformers' HfArgumentParser types; an unknown key is an error. The run keys every trainer shares
(motiongen.core.training.RunConfig: output_dir, seed, max_steps, save_every, resume) are GRPOConfig's output_dir, seed,
max_steps and save_steps, and MotionArgs.resume (`RUN_KEYS`)."""
from __future__ import annotations

import difflib
import functools
from dataclasses import MISSING, asdict, dataclass, field, fields
from pathlib import Path

import yaml

from motiongen.core.errors import MotionGenError
from motiongen.core.training import parse_overrides


def _pose_sources() -> dict:
    return {"first_frame": 0.4, "other_last_frame": 0.4, "stand": 0.2}


START_POSES = ("first_last", "any_frame")
ANY_FRAME_STREAM = 2029  # GRPO's own random stream for `motiongen.lm.start_poses.source_frame` (the SFT's is 1009)


@dataclass
class MotionArgs:
    """GRPO's own config keys (the reward keys are `rewards.config.GRPORewardConfig`'s, every other key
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
    resume: bool = field(default=True, metadata={
        "help": "re-running resumes from the last complete checkpoint; false (--fresh): start over, ignoring them"})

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


# The run keys of motiongen.core.training.RunConfig -> the GRPOConfig field that holds them (resume is our own key).
RUN_KEYS = {"output_dir": "output_dir", "seed": "seed", "max_steps": "max_steps", "save_every": "save_steps"}


def load_config(path: str, overrides: list[str], extra: dict | None = None) -> dict:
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
    cfg.update(extra or {})  # the run flags (--output-dir ...), already as GRPOConfig / MotionArgs keys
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


def config_help() -> str:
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
