"""The trainers' small shared toolkit: one learning-rate schedule, one optimizer-state <-> safetensors pair, one
config mechanism and one resume rule, used by train-vqvae, train-lm, train-evaluator and train-tracker (and the
config loading of eval/ablation.py), and the run config, run flags and checkpoint/resume skeleton they all share.
A base-layer module: it imports only the standard library, `motiongen.core.errors`, `motiongen.core.io` and (inside
functions, so that a config can be read without them) yaml, torch and safetensors.

Schedule
    `lr_at(step, lr=..., warmup_steps=..., total_steps=..., min_lr_ratio=..., time_progress=0.0)`: linear warmup
    over `warmup_steps`, then cosine decay to `min_lr_ratio * lr` at `total_steps`; with `time_progress` (the LM's
    wall-clock budget) the cosine follows whichever of step and time is further along.

Optimizer state
    `save_optimizer(folder, opt)` writes `optimizer.safetensors` (every tensor as `<param id>.<key>`) and
    `optimizer.json` (param groups + non-tensor values); `load_optimizer(folder, opt)` reads them back. Nothing is
    pickled. `optimizer_to_flat` / `optimizer_from_flat` are the same conversion without files.

Config
    A config is a tree of dataclasses: each field has a type, a default and a help text (`option(default, help)`),
    a dataclass-typed field is a nested section (`model:`, `train:` in YAML), a dict-typed field is a mapping whose
    keys are open by nature (e.g. reward weights) and is merged key by key. `load_config(Schema, path, overrides)`
    reads the YAML file, then applies command-line overrides

        key=value            a top-level key
        section.key=value    a key of a section (any depth: env.reward.weights.slip=-0.2)

    where each value is parsed as a YAML scalar (3, 0.5, 5e-4, true, null, [1, 2], {a: 1}, text). An unknown key,
    in the YAML file or in an override, is a one-line MotionGenError naming the key and the allowed ones. The
    trainers keep the result as a plain nested dict (`config_to_dict`), which is what their checkpoints and
    MANIFEST.json record.

Run config and run flags (every trainer: train-vqvae, train-lm, train-evaluator, train-tracker, grpo_finetune.py)
    `RunConfig` holds the keys every run has: output_dir (the run folder), seed, max_steps, save_every, resume;
    a trainer's config extends it (its `train:` section, or the top level for the tracker and GRPO).
    `add_trainer_arguments` gives every trainer the same flags for them (--output-dir --max-steps --seed
    --save-every --fresh), and `DEPRECATED_FLAGS` still reads the old names (--run-dir, --iterations,
    --no-resume) with a note on stderr, for one release. A schema's `upgrade(layers)` classmethod reads a config
    written with the old key names the same way (e.g. the tracker's run_dir / iterations).

Resume rule (every trainer)
    - Re-running the same command resumes from the run's last complete checkpoint (`<output_dir>/last`, the
      tracker's newest `checkpoints/ckpt_*`, GRPO's newest complete `checkpoint-N`) and continues exactly as an
      uninterrupted run would (model, optimizer, RNG states and bookkeeping are restored; what a kill in the
      middle of a write left behind is cleaned up first, `RunFolder`, `motiongen.core.io.recover_atomic_dir`).
      Training settings (steps, time budget, paths) may change between invocations.
    - A checkpoint written with a different model config is an error naming its folder (`check_same_model`),
      never a silent fresh start.
    - Starting over: `--fresh` (config key resume: false) ignores the saved state, which the new run's
      checkpoints then replace (train-tracker refuses a run folder that already has checkpoints instead, since
      rsl_rl's numbered checkpoints would mix two runs).
"""
from __future__ import annotations

import argparse
import copy
import dataclasses
import json
import math
import re
import sys
import types
import typing
from pathlib import Path

from motiongen.core.errors import MotionGenError
from motiongen.core.io import check_output_dir, recover_atomic_dir, trim_jsonl

# --------------------------------------------------------------------------------------------------
# Learning-rate schedule


def lr_at(step: int, *, lr: float, warmup_steps: int, total_steps: int, min_lr_ratio: float,
          time_progress: float = 0.0) -> float:
    """The learning rate for optimizer step `step` (0-based): `lr * (step + 1) / warmup_steps` during warmup, then
    `lr * (r + (1 - r) * (1 + cos(pi * p)) / 2)` with r = min_lr_ratio and p = the fraction of the steps after
    warmup done (or `time_progress` when larger), capped at 1."""
    if step < warmup_steps:
        return lr * (step + 1) / warmup_steps
    progress = max((step - warmup_steps) / max(1, total_steps - warmup_steps), time_progress)
    return lr * (min_lr_ratio + (1 - min_lr_ratio) * 0.5 * (1 + math.cos(math.pi * min(1.0, progress))))


def optimizer_step(optimizer, loss, lr: float, model, grad_clip: float = 0.0, accelerator=None) -> None:
    """One update of the supervised trainers: the scheduled learning rate, the gradients of `loss` (through
    `accelerator` when given), the gradient-norm clip (0: off), the step."""
    import torch

    for group in optimizer.param_groups:
        group["lr"] = lr
    optimizer.zero_grad(set_to_none=True)
    if accelerator is not None:
        accelerator.backward(loss)
    else:
        loss.backward()
    if grad_clip:
        clip = accelerator.clip_grad_norm_ if accelerator is not None else torch.nn.utils.clip_grad_norm_
        clip(model.parameters(), grad_clip)
    optimizer.step()


# --------------------------------------------------------------------------------------------------
# Optimizer state <-> safetensors

OPTIMIZER_TENSORS, OPTIMIZER_JSON = "optimizer.safetensors", "optimizer.json"


def optimizer_to_flat(optimizer) -> tuple[dict, dict]:
    """A torch optimizer (or its `state_dict()`) -> (tensors named `<param id>.<key>` for safetensors, JSON-able
    rest: {"param_groups": ..., "scalars": {"<param id>.<key>": value}})."""
    import torch

    sd = optimizer if isinstance(optimizer, dict) else optimizer.state_dict()
    tensors, scalars = {}, {}
    for pid, st in sd["state"].items():
        for k, v in st.items():
            if torch.is_tensor(v):
                tensors[f"{pid}.{k}"] = v.detach().cpu().contiguous().clone()
            else:
                scalars[f"{pid}.{k}"] = v
    return tensors, {"param_groups": sd["param_groups"], "scalars": scalars}


def optimizer_from_flat(tensors: dict, meta: dict) -> dict:
    """The inverse of `optimizer_to_flat`: -> a state dict for `optimizer.load_state_dict`. Also reads the older
    tracker layout (`meta["state"]`: the tensor keys of each parameter, no scalars)."""
    state: dict = {int(pid): {} for pid in meta.get("state") or {}}
    for key, v in list(tensors.items()) + list((meta.get("scalars") or {}).items()):
        pid, k = key.split(".", 1)
        state.setdefault(int(pid), {})[k] = v
    return {"state": state, "param_groups": meta["param_groups"]}


def save_optimizer(folder, optimizer) -> None:
    """Write `optimizer` (a torch optimizer or its state dict) as optimizer.safetensors + optimizer.json in `folder`."""
    from safetensors.torch import save_file

    tensors, meta = optimizer_to_flat(optimizer)
    save_file(tensors, str(Path(folder) / OPTIMIZER_TENSORS))
    (Path(folder) / OPTIMIZER_JSON).write_text(json.dumps(meta, indent=1))


def load_optimizer(folder, optimizer=None, meta: dict | None = None) -> dict | None:
    """Read what `save_optimizer` wrote in `folder` -> the state dict (None when the folder has none), loaded into
    `optimizer` when given. `meta` replaces optimizer.json (a layout that kept it elsewhere)."""
    from safetensors.torch import load_file

    folder = Path(folder)
    if not (folder / OPTIMIZER_TENSORS).is_file() or (meta is None and not (folder / OPTIMIZER_JSON).is_file()):
        return None
    if meta is None:
        meta = json.loads((folder / OPTIMIZER_JSON).read_text())
    sd = optimizer_from_flat(load_file(str(folder / OPTIMIZER_TENSORS)), meta)
    if optimizer is not None:
        optimizer.load_state_dict(sd)
    return sd


# --------------------------------------------------------------------------------------------------
# Config


def option(default, help: str = ""):  # noqa: A002  (argparse's word)
    """A config field with its default and help text (mutable defaults are copied per instance)."""
    if isinstance(default, type) and dataclasses.is_dataclass(default):
        return dataclasses.field(default_factory=default, metadata={"help": help})
    if isinstance(default, (list, dict)):
        return dataclasses.field(default_factory=lambda: copy.deepcopy(default), metadata={"help": help})
    return dataclasses.field(default=default, metadata={"help": help})


def _hints(schema) -> dict:
    return typing.get_type_hints(schema)


def _section(hint):
    """The dataclass a field's type names (a nested section), or None."""
    return hint if isinstance(hint, type) and dataclasses.is_dataclass(hint) else None


def _scalar_types(hint) -> set:
    args = typing.get_args(hint) if typing.get_origin(hint) in (typing.Union, types.UnionType) else (hint,)
    return {a for a in args if a is not type(None)}


_FLOAT = re.compile(r"^[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$")


def parse_scalar(text: str):
    """A command-line value as YAML reads it (3 -> int, 0.5 -> float, true, null, [1, 2], text), and also the
    exponent floats YAML 1.1 leaves as strings (5e-4, 1e3)."""
    import yaml

    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError:
        return text
    if isinstance(value, str) and _FLOAT.match(text.strip()):  # unquoted only: '3' stays text
        return float(value)
    return value


def _coerce(value, hint, where: str):
    """Numbers written as strings in a number field (YAML 1.1 reads 1e-3 as a string) become numbers."""
    types = _scalar_types(hint)
    if isinstance(value, str) and types and types <= {int, float}:
        if _FLOAT.match(value.strip()):
            return float(value) if float in types else int(float(value))
        raise MotionGenError(f"{where}: expected a number, got {value!r}")
    return value


def _merge_open(base, layer):
    """Deep merge of open mappings: nested dicts key by key, anything else replaced."""
    if not isinstance(base, dict) or not isinstance(layer, dict):
        return copy.deepcopy(layer)
    out = copy.deepcopy(base)
    for k, v in layer.items():
        out[k] = _merge_open(out.get(k), v) if k in out else copy.deepcopy(v)
    return out


def _merge(schema, base: dict, layer, source: str, path: str = "") -> dict:
    label = f"{source}: {path}" if path else source
    if not isinstance(layer, dict):
        raise MotionGenError(f"{label}: expected a mapping of keys, got {layer!r}")
    hints = _hints(schema)
    names = [f.name for f in dataclasses.fields(schema)]
    bad = [k for k in layer if k not in names]
    if bad:
        hint = ""
        if source == "command line" and not path and names and all(_section(hints[n]) for n in names):
            hint = f"; overrides are section.key=value, e.g. {names[-1]}.<key>=<value>"
        prefix = f"{source}: {path.rstrip('.')}: " if path else f"{source}: "
        raise MotionGenError(f"{prefix}unknown keys {', '.join(map(str, bad))} (allowed: {', '.join(names)}{hint})")
    out = dict(base)
    for k, v in layer.items():
        sub = _section(hints[k])
        if sub is not None:
            out[k] = _merge(sub, out[k], {} if v is None else v, source, f"{path}{k}.")
        elif isinstance(out.get(k), dict) and isinstance(v, dict):
            out[k] = _merge_open(out[k], v)
        else:
            out[k] = _coerce(copy.deepcopy(v), hints[k], f"{source}: {path}{k}")
    return out


def _build(schema, data: dict):
    hints = _hints(schema)
    kw = {k: _build(_section(hints[k]), v) if _section(hints[k]) else v for k, v in data.items()}
    return schema(**kw)


def config_to_dict(cfg) -> dict:
    """A config dataclass -> a plain nested dict (what checkpoints and manifests record)."""
    return dataclasses.asdict(cfg)


def dataclass_from_dict(cls, d: dict, what: str):
    """`cls(**d)` for a config a checkpoint saved (its `to_dict()`): an unknown key is a MotionGenError
    `<what>: unknown keys ...`, a missing one takes its default."""
    unknown = sorted(set(d) - {f.name for f in dataclasses.fields(cls)})
    if unknown:
        raise MotionGenError(f"{what}: unknown keys {', '.join(unknown)}")
    return cls(**d)


def build_config(schema, *layers, source: str = "config"):
    """`schema`'s defaults with each layer (a nested dict, e.g. parsed YAML or `parse_overrides` output) merged in
    order, every key checked -> a `schema` instance. A layer may be a (dict, source) pair, `source` naming it in
    error messages (a file, "command line")."""
    data = config_to_dict(schema())
    layers = [layer if isinstance(layer, tuple) else (layer, source) for layer in layers]
    upgrade = getattr(schema, "upgrade", None)
    if upgrade is not None:  # a config written with the old key names, read for one release
        layers = upgrade([(copy.deepcopy(layer), where) for layer, where in layers])
    for layer, where in layers:
        if layer is not None:
            data = _merge(schema, data, layer, where)
    return _build(schema, data)


_NOTED: set[str] = set()


def deprecation_note(text: str) -> None:
    """One line on stderr, once per process: an old flag or key name that is still read."""
    if text not in _NOTED:
        _NOTED.add(text)
        print(f"note: {text} (the old name is read until the next release)", file=sys.stderr)


def rename_keys(layers, renames: dict[str, str], section: str | None = None):
    """The `upgrade` of a schema whose keys were renamed: in every layer (`section`: in that sub-mapping), each
    old key of `renames` becomes its new one, with a deprecation note; old and new together are an error."""
    out = []
    for layer, where in layers:
        node = layer.get(section) if section and isinstance(layer, dict) else layer
        if isinstance(node, dict):
            for old, new in renames.items():
                if old in node:
                    if new in node:
                        raise MotionGenError(f"{where}: {old} and {new} are the same key (old and new name): "
                                             f"give {new} only")
                    node[new] = node.pop(old)
                    deprecation_note(f"{where}: config key {(section + '.') if section else ''}{old} is now {new}")
        out.append((layer, where))
    return out


def parse_overrides(items) -> dict:
    """["train.lr=5e-4", "seed=1"] -> {"train": {"lr": 0.0005}, "seed": 1} (values parsed as YAML scalars)."""
    out: dict = {}
    for item in items or ():
        key, sep, text = str(item).partition("=")
        parts = key.strip().split(".")
        if not sep or not all(parts):
            raise MotionGenError(f"override {item!r}: expected key=value or section.key=value, e.g. train.lr=5e-4")
        node = out
        for p in parts[:-1]:
            node = node.setdefault(p, {})
            if not isinstance(node, dict):
                raise MotionGenError(f"override {item!r}: {p} was given a value and keys")
        node[parts[-1]] = parse_scalar(text)
    return out


def read_yaml(path) -> dict:
    """A YAML config file -> its mapping ({} when empty); missing file or bad YAML -> MotionGenError."""
    import yaml

    path = Path(path)
    if not path.is_file():
        raise MotionGenError(f"{path}: config file not found")
    try:
        raw = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise MotionGenError(f"{path}: invalid YAML ({str(exc).splitlines()[0]})") from None
    if raw is None:
        return {}
    if not isinstance(raw, dict):
        raise MotionGenError(f"{path}: expected a mapping of keys at the top")
    return raw


def yaml_layers(path, seen=()) -> list:
    """A YAML config file -> its config layers: a top-level `base: other.yaml` (relative to the file) is loaded
    first, so a variant (e.g. configs/tracker_gpu.yaml) states only what differs from the run it scales."""
    path = Path(path)
    raw = read_yaml(path)
    base = raw.pop("base", None) if isinstance(raw, dict) else None
    if base is None:
        return [(raw, str(path))]
    parent = (path.parent / str(base)).resolve()
    if parent in seen or parent == path.resolve():
        raise MotionGenError(f"{path}: base {base} includes itself")
    return yaml_layers(parent, (*seen, path.resolve())) + [(raw, str(path))]


def load_config(schema, path=None, overrides=None, extra: dict | None = None):
    """`schema` from a YAML file (optional), then `overrides` (["section.key=value", ...] or a nested dict), then
    `extra` (a nested dict, e.g. from command-line options) -> a `schema` instance. Unknown keys are errors."""
    layers = yaml_layers(path) if path is not None else []
    if overrides:
        layers.append((overrides if isinstance(overrides, dict) else parse_overrides(overrides), "command line"))
    if extra:
        layers.append((extra, "options"))
    return build_config(schema, *layers)


def _fmt(v) -> str:
    return json.dumps(v) if not isinstance(v, str) else v


def config_help(schema, prefix: str = "") -> str:
    """One line per key: `section.key = default  help`, for `--help`."""
    lines = []
    inst = schema()
    hints = _hints(schema)
    for f in dataclasses.fields(schema):
        sub = _section(hints[f.name])
        if sub is not None:
            lines.append(config_help(sub, f"{prefix}{f.name}."))
            continue
        text, value = f.metadata.get("help", ""), getattr(inst, f.name)
        if isinstance(value, dict) and value:  # an open mapping: one line per (nested) key
            lines.append(f"  {prefix + f.name + '.<key>':<40} {text}".rstrip())
            lines += [f"    {k} = {_fmt(v)}" for k, v in _flat_items(value, f"{prefix}{f.name}.")]
        else:
            lines.append(f"  {prefix + f.name + ' = ' + _fmt(value):<40} {text}".rstrip())
    return "\n".join(lines)


def _flat_items(d: dict, prefix: str):
    for k, v in d.items():
        if isinstance(v, dict) and v:
            yield from _flat_items(v, f"{prefix}{k}.")
        else:
            yield f"{prefix}{k}", v


OVERRIDE_HELP = ("Overrides: KEY=VALUE arguments, all together after the options: key=value for a top-level key, "
                 "section.key=value for a key of a section (e.g. {example}); each value is read as YAML (3, 0.5, "
                 "5e-4, true, null, [1, 2], text); an unknown key is an error. They apply after the YAML file; the "
                 "options above apply last.")


def add_config_arguments(parser, schema, example: str) -> None:
    """The `overrides` positional (KEY=VALUE ...) and an epilog listing every config key with its default."""
    parser.add_argument("overrides", nargs="*", metavar="KEY=VALUE",
                        help=f"config overrides, e.g. {example} (values parsed as YAML)")
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.epilog = (OVERRIDE_HELP.format(example=example) + "\n\nConfig keys (defaults; the YAML file sets "
                     "its own):\n" + config_help(schema))


@dataclasses.dataclass
class RunConfig:
    """The run keys of every trainer (each trainer's config extends it and sets its own defaults and help)."""

    output_dir: str = option("runs/run", "run folder: the resume state (last/), logs and outputs")
    seed: int = option(0, "random seed")
    max_steps: int = option(1000, "total optimizer steps")
    save_every: int = option(100, "steps between resume checkpoints")
    resume: bool = option(True, "re-running resumes from the run folder's last checkpoint; false (--fresh): start "
                                "over")


@dataclasses.dataclass
class SupervisedConfig(RunConfig):
    """RunConfig plus the corpus, optimizer schedule and budget keys of the three supervised trainers (VQ-VAE, LM,
    evaluator): AdamW with warmup and cosine decay (`lr_at`)."""

    corpus: str = option("data/corpus", "corpus folder (motiongen data build)")
    lr: float = option(1.0e-3, "peak AdamW learning rate")
    min_lr_ratio: float = option(0.05, "final learning rate / lr")
    weight_decay: float = option(0.0, "AdamW weight decay")
    warmup_steps: int = option(100, "linear warmup steps")
    grad_clip: float = option(1.0, "gradient-norm clip (0: off)")
    num_threads: int = option(1, "torch CPU threads")
    max_minutes: float | None = option(None, "stop (and save) after this much wall time in this invocation")


@dataclasses.dataclass
class SteppedConfig(SupervisedConfig):
    """SupervisedConfig plus the step-loop keys of the trainers that log and validate every so many optimizer
    steps (VQ-VAE, LM)."""

    batch_size: int = option(32, "examples per step")
    log_every: int = option(20, "steps between log.jsonl records")
    eval_every: int = option(250, "steps between validations (and best/ checks)")
    val_clips: int | None = option(None, "val clips scored (null: all)")
    train_clips: int | None = option(None, "limit the train clips (smoke runs)")


def with_defaults(base, **defaults):
    """`base` (a config dataclass) with other defaults for some of its keys, each `value` or `(value, help)`: a
    trainer's config states only what differs, every key is declared once."""
    fields = []
    for f in dataclasses.fields(base):
        if f.name in defaults:
            value, help_ = defaults.pop(f.name) if isinstance(defaults[f.name], tuple) else \
                (defaults.pop(f.name), f.metadata.get("help", ""))
            fields.append((f.name, f.type, option(value, help_)))
    if defaults:
        raise TypeError(f"with_defaults: {base.__name__} has no keys {', '.join(defaults)}")
    return dataclasses.make_dataclass(base.__name__, fields, bases=(base,))


# The run flags every trainer has, for RunConfig's keys: flag -> (config key, type, help).
RUN_FLAGS = {
    "output_dir": ("output_dir", str, "run folder (config key output_dir)"),
    "max_steps": ("max_steps", int, "total optimizer steps (config key max_steps)"),
    "seed": ("seed", int, "random seed (config key seed)"),
    "save_every": ("save_every", int, "steps between resume checkpoints (config key save_every)"),
}
# Old flag names still read, for one release: old flag -> the flag it is now.
DEPRECATED_FLAGS = {"--run-dir": "--output-dir", "--iterations": "--max-steps", "--no-resume": "--fresh"}

# Other shared command-line options a trainer may choose: flag -> (config key, type, help).
TRAINER_FLAGS = {
    "corpus": ("corpus", str, "corpus folder (config key corpus)"),
    "vqvae": ("vqvae_dir", str, "VQ-VAE checkpoint (config key vqvae_dir)"),
    "export_dir": ("export_dir", str, "where the result is also written at the end (config key export_dir)"),
    "threads": ("num_threads", int, "torch CPU threads (config key num_threads)"),
    "max_minutes": ("max_minutes", float, "stop and save after this many minutes (config key max_minutes)"),
}


RESUME_FROM_LAST = ("Re-running the same command resumes from <output_dir>/last (a different model config there "
                    "is an error); --fresh starts over.")


def command_line(name: str) -> str:
    """The command as the user typed it, for manifests ("motiongen train-lm --config ...")."""
    args = sys.argv[2:] if sys.argv[1:2] == [name] else sys.argv[1:]
    return " ".join(["motiongen", name, *args])


class _DeprecatedFlag(argparse.Action):
    """An old flag name: stores like the new one and says so on stderr."""

    def __init__(self, option_strings, dest, new_flag: str, **kw):
        self.new_flag = new_flag
        super().__init__(option_strings, dest, **kw)

    def __call__(self, parser, namespace, values, option_string=None):
        deprecation_note(f"{option_string} is now {self.new_flag}")
        setattr(namespace, self.dest, True if self.nargs == 0 else values)


def add_run_arguments(parser) -> None:
    """--output-dir --max-steps --seed --save-every --fresh (and the old names of DEPRECATED_FLAGS, hidden)."""
    g = parser.add_argument_group("run (the same flags on every trainer)")
    for name, (_, typ, help_) in RUN_FLAGS.items():
        g.add_argument("--" + name.replace("_", "-"), dest=name, type=typ, help=help_)
    g.add_argument("--fresh", action="store_true", help="start over: ignore the run folder's saved state "
                   "(config key resume: false)")
    for old, new in DEPRECATED_FLAGS.items():
        dest = new.lstrip("-").replace("-", "_")
        nargs = 0 if new == "--fresh" else None
        g.add_argument(old, dest=dest, action=_DeprecatedFlag, new_flag=new, nargs=nargs, help=argparse.SUPPRESS,
                       **({} if nargs == 0 else {"type": RUN_FLAGS[dest][1]}))


def run_arguments(args) -> dict:
    """The RunConfig keys the run flags gave (only those given)."""
    out = {RUN_FLAGS[f][0]: getattr(args, f) for f in RUN_FLAGS if getattr(args, f, None) is not None}
    if getattr(args, "fresh", False):
        out["resume"] = False
    return out


def add_trainer_arguments(parser, schema, flags: tuple[str, ...], example: str, resume: str = RESUME_FROM_LAST,
                          config_default: str | None = None) -> None:
    """--config, the run flags (add_run_arguments), the chosen TRAINER_FLAGS, --no-progress and the KEY=VALUE
    overrides; `resume` (how a re-run resumes, how to start over) goes into the description."""
    parser.add_argument("--config", required=config_default is None, default=config_default,
                        help="YAML config" + (" (default %(default)s)" if config_default else ""))
    add_run_arguments(parser)
    for name in flags:
        _, typ, help_ = TRAINER_FLAGS[name]
        parser.add_argument("--" + name.replace("_", "-"), type=typ, help=help_)
    parser.add_argument("--no-progress", action="store_true", help="disable the progress bars")
    add_config_arguments(parser, schema, example)
    parser.description = (parser.description or "") + ". " + resume


def trainer_config(schema, args, flags: tuple[str, ...], section: str | None = "train") -> dict:
    """The config a trainer's CLI asked for (YAML, then overrides, then flags), as plain dicts; the run flags and
    `flags` set keys of `section` (None: the top level)."""
    keys = {**run_arguments(args),
            **{TRAINER_FLAGS[f][0]: getattr(args, f) for f in flags if getattr(args, f, None) is not None}}
    extra = {section: keys} if section else keys
    return config_to_dict(load_config(schema, args.config, getattr(args, "overrides", None), extra))


class TrainerCLI:
    """A trainer's command (`motiongen train-...`): `add_arguments(parser)` (add_trainer_arguments), `run(args)`
    (the config from the YAML file, the overrides and the flags; the run folder checked before any work; then
    `train_fn(cfg, command, progress, args)`) and `load_config(path, overrides, extra)` -> the config dict."""

    def __init__(self, name: str, schema, flags: tuple[str, ...], example: str, train_fn,
                 resume: str = RESUME_FROM_LAST, config_default: str | None = None, section: str | None = "train"):
        self.name, self.schema, self.flags, self.example, self.train_fn = name, schema, flags, example, train_fn
        self.resume, self.config_default, self.section = resume, config_default, section

    def add_arguments(self, parser) -> None:
        add_trainer_arguments(parser, self.schema, self.flags, self.example, self.resume, self.config_default)

    def load_config(self, path=None, overrides=(), extra: dict | None = None) -> dict:
        return config_to_dict(load_config(self.schema, path, overrides, extra))

    def run(self, args) -> int:
        cfg = trainer_config(self.schema, args, self.flags, self.section)
        run_cfg = cfg[self.section] if self.section else cfg
        check_output_dir(run_cfg["output_dir"], "run folder")
        if run_cfg.get("export_dir"):  # written at the end of the run: checked now, not after the training
            check_output_dir(run_cfg["export_dir"], "export folder")
        rc = self.train_fn(cfg, command_line(self.name), not args.no_progress, args)
        return rc if isinstance(rc, int) else 0


# --------------------------------------------------------------------------------------------------
# Resume


def _json(d):
    return json.loads(json.dumps(d, default=str))


def check_same_model(folder, saved, current, schema=None, remedy: str = "") -> None:
    """The resume rule's check: the model config a checkpoint in `folder` was trained with (`saved`) must equal
    the configured one (`current`), both completed with `schema`'s defaults when given (a checkpoint written before
    a key had a default still matches); otherwise a MotionGenError naming the folder and the differing keys."""
    def norm(d):
        if schema is not None and isinstance(d, dict):
            try:
                return _json(config_to_dict(build_config(schema, d)))
            except (MotionGenError, TypeError):
                pass
        return _json(d)

    a, b = norm(saved), norm(current)
    if a == b:
        return
    if isinstance(a, dict) and isinstance(b, dict):
        keys = list(a) + [k for k in b if k not in a]
        diff = [f"{k}: {a.get(k, '<unset>')!r} -> {b.get(k, '<unset>')!r}" for k in keys
                if a.get(k, "<unset>") != b.get(k, "<unset>")]
    else:
        diff = [f"{a!r} -> {b!r}"]
    raise MotionGenError(f"{folder}: checkpoint was trained with a different model config "
                         f"({'; '.join(diff)[:300]}); {remedy or 'use another output folder or delete this one'}")


class RunFolder:
    """The checkpoint/resume skeleton of a trainer's run folder `output_dir`: `last/` (the resume state, written
    atomically), `best/`, `log.jsonl`.

    Opening it removes what a kill in the middle of a write left (`recover_atomic_dir`, main process only);
    `resume_state` reads `last/<state_file>` (None with resume=False or without one) and checks that its model
    config is the configured one; `trim_log(step)` drops the log records a resumed run will write again;
    `log(record)` appends one."""

    def __init__(self, output_dir, resume: bool = True, also_recover=(), main_process: bool = True):
        self.path = Path(output_dir)
        self.last, self.best, self.log_path = self.path / "last", self.path / "best", self.path / "log.jsonl"
        self.resume, self.main_process = bool(resume), main_process
        if main_process:
            for d in (self.last, self.best, self.log_path, *also_recover):
                if d:
                    recover_atomic_dir(d)

    def resume_state(self, model_config, schema=None, state_file: str = "trainer_state.json") -> dict | None:
        """The saved trainer state of `last/` (its "config"."model" must equal `model_config`), or None."""
        f = self.last / state_file
        if not self.resume or not f.is_file():
            return None
        state = json.loads(f.read_text())
        check_same_model(self.last, (state.get("config") or {}).get("model"), model_config, schema,
                         remedy=f"--fresh starts over (or use another --output-dir than {self.path})")
        return state

    def trim_log(self, step: int, key: str = "step") -> None:
        """Keep the log records up to `step` (a resumed run logs the steps after its checkpoint again)."""
        if self.main_process:
            self.path.mkdir(parents=True, exist_ok=True)
            trim_jsonl(self.log_path, lambda r: r.get(key, 0) <= step)

    def log(self, record: dict) -> None:
        if self.main_process:
            with self.log_path.open("a") as f:
                f.write(json.dumps(record) + "\n")
