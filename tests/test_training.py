"""motiongen.core.training: the one LR schedule (against the three formulas it replaced), the optimizer-state <->
safetensors pair, the config mechanism (YAML + key=value overrides, unknown keys rejected) and the resume check."""
import json
import math
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest
import torch

from motiongen.core.errors import MotionGenError
from motiongen.core.training import (
    build_config,
    check_same_model,
    config_help,
    config_to_dict,
    load_config,
    load_optimizer,
    lr_at,
    optimizer_from_flat,
    optimizer_to_flat,
    option,
    parse_overrides,
    parse_scalar,
    save_optimizer,
)

torch.set_num_threads(1)
REPO = Path(__file__).resolve().parents[1]


# --------------------------------------------------------------------------------------------------
# Schedule: the formulas of tokenizer_vqvae/train.py, motiongen/lm/train.py and eval/train_evaluator.py as they
# were before motiongen.core.training, copied verbatim.


def _old_vqvae(step, t):
    if step < t["warmup_steps"]:
        return t["lr"] * (step + 1) / t["warmup_steps"]
    progress = (step - t["warmup_steps"]) / max(1, t["max_steps"] - t["warmup_steps"])
    floor = t["min_lr_ratio"]
    return t["lr"] * (floor + (1 - floor) * 0.5 * (1 + math.cos(math.pi * min(1.0, progress))))


def _old_lm(step, t, time_progress=0.0):
    if step < t["warmup_steps"]:
        return t["lr"] * (step + 1) / t["warmup_steps"]
    progress = max((step - t["warmup_steps"]) / max(1, t["max_steps"] - t["warmup_steps"]), time_progress)
    floor = t["min_lr_ratio"]
    return t["lr"] * (floor + (1 - floor) * 0.5 * (1 + math.cos(math.pi * min(1.0, progress))))


def _old_evaluator(step, total, t):
    if step < t["warmup_steps"]:
        return t["lr"] * (step + 1) / t["warmup_steps"]
    frac = min(1.0, (step - t["warmup_steps"]) / max(1, total - t["warmup_steps"]))
    return t["lr"] * (t["min_lr_ratio"] + (1 - t["min_lr_ratio"]) * 0.5 * (1 + math.cos(math.pi * frac)))


@pytest.mark.parametrize("t", [
    {"lr": 1.0e-3, "warmup_steps": 200, "max_steps": 4500, "min_lr_ratio": 0.05},  # configs/vqvae.yaml
    {"lr": 3.0e-3, "warmup_steps": 5, "max_steps": 30, "min_lr_ratio": 0.1},  # configs/vqvae_tiny.yaml
    {"lr": 2.0e-3, "warmup_steps": 60, "max_steps": 2000, "min_lr_ratio": 0.05},  # configs/lm.yaml
    {"lr": 1, "warmup_steps": 0, "max_steps": 1, "min_lr_ratio": 0.0},  # degenerate: no warmup, one step
])
def test_schedule_reproduces_the_three_old_ones_exactly(t):
    kw = {"lr": t["lr"], "warmup_steps": t["warmup_steps"], "total_steps": t["max_steps"],
          "min_lr_ratio": t["min_lr_ratio"]}
    for step in sorted({0, 1, t["warmup_steps"] - 1, t["warmup_steps"], t["warmup_steps"] + 1, t["max_steps"] // 2,
                        t["max_steps"] - 1, t["max_steps"], t["max_steps"] + 7} - {-1}):
        new = lr_at(step, **kw)
        assert new == _old_vqvae(step, t) == _old_lm(step, t) == _old_evaluator(step, t["max_steps"], t)  # bitwise
        for tp in (0.0, 0.3, 0.9999, 1.5):  # the LM's wall-clock progress
            assert lr_at(step, **kw, time_progress=tp) == _old_lm(step, t, tp)


def test_schedule_values_at_known_steps():
    kw = {"lr": 1.0, "warmup_steps": 10, "total_steps": 110, "min_lr_ratio": 0.1}
    assert lr_at(0, **kw) == pytest.approx(0.1)  # first warmup step: lr / warmup
    assert lr_at(9, **kw) == pytest.approx(1.0)  # last warmup step: the peak
    assert lr_at(10, **kw) == pytest.approx(1.0)  # cosine starts at the peak
    assert lr_at(60, **kw) == pytest.approx(0.55)  # half way: (1 + 0.1) / 2
    assert lr_at(110, **kw) == pytest.approx(0.1) == lr_at(500, **kw)  # the floor, and it stays there
    assert lr_at(20, **kw, time_progress=0.5) == pytest.approx(0.55)  # time further along than steps wins
    assert lr_at(20, **kw, time_progress=2.0) == pytest.approx(0.1)


# --------------------------------------------------------------------------------------------------
# Optimizer state


def _trained_adam(seed=0, steps=3):
    torch.manual_seed(seed)
    model = torch.nn.Sequential(torch.nn.Linear(4, 8), torch.nn.Tanh(), torch.nn.Linear(8, 2))
    decay = [p for p in model.parameters() if p.dim() >= 2]
    no_decay = [p for p in model.parameters() if p.dim() < 2]
    opt = torch.optim.AdamW([{"params": decay, "weight_decay": 0.01}, {"params": no_decay, "weight_decay": 0.0}],
                            lr=1e-2, betas=(0.9, 0.95))
    x = torch.randn(16, 4)
    for _ in range(steps):
        opt.zero_grad()
        model(x).pow(2).mean().backward()
        opt.step()
    return model, opt, x


def test_optimizer_round_trip_keeps_adam_state_and_continues_bitwise(tmp_path):
    model, opt, x = _trained_adam()
    save_optimizer(tmp_path, opt)
    assert {p.name for p in tmp_path.iterdir()} == {"optimizer.safetensors", "optimizer.json"}
    meta = json.loads((tmp_path / "optimizer.json").read_text())
    assert meta["param_groups"] == json.loads(json.dumps(opt.state_dict()["param_groups"]))

    model2, opt2, _ = _trained_adam(seed=1, steps=1)  # other weights and moments, same shapes
    model2.load_state_dict(model.state_dict())
    load_optimizer(tmp_path, opt2)
    a, b = opt.state_dict(), opt2.state_dict()
    assert json.dumps(a["param_groups"]) == json.dumps(b["param_groups"])  # (betas come back as a list)
    assert a["state"].keys() == b["state"].keys()
    for pid in a["state"]:
        assert set(a["state"][pid]) == {"step", "exp_avg", "exp_avg_sq"}
        for k, v in a["state"][pid].items():
            assert torch.equal(v, b["state"][pid][k]), (pid, k)
    for m, o in ((model, opt), (model2, opt2)):  # one more step from each: the same weights, bit for bit
        o.zero_grad()
        m(x).pow(2).mean().backward()
        o.step()
    for p, q in zip(model.parameters(), model2.parameters()):
        assert torch.equal(p, q)


def test_flat_form_state_dicts_scalars_and_the_older_tracker_layout(tmp_path):
    sd = {"state": {0: {"step": torch.tensor(3.0), "exp_avg": torch.ones(2)}, 1: {"momentum_count": 5}},
          "param_groups": [{"lr": 0.1, "params": [0, 1]}]}
    tensors, meta = optimizer_to_flat(sd)  # a state dict (rsl_rl's PPO.save gives one) as well as an optimizer
    assert set(tensors) == {"0.step", "0.exp_avg"} and meta["scalars"] == {"1.momentum_count": 5}
    back = optimizer_from_flat(tensors, json.loads(json.dumps(meta)))
    assert back["state"][1] == {"momentum_count": 5} and torch.equal(back["state"][0]["exp_avg"], torch.ones(2))
    assert back["param_groups"] == sd["param_groups"]
    # what tracker/policy.py wrote before: the tensor keys of each parameter under "state", no scalars
    old = {"param_groups": sd["param_groups"], "state": {"0": ["step", "exp_avg"], "2": []}}
    back = optimizer_from_flat({"0.step": torch.tensor(3.0), "0.exp_avg": torch.ones(2)}, old)
    assert set(back["state"]) == {0, 2} and back["state"][2] == {} and set(back["state"][0]) == {"step", "exp_avg"}
    assert load_optimizer(tmp_path) is None  # a folder without optimizer state


# --------------------------------------------------------------------------------------------------
# Config


@dataclass
class _Model:
    width: int = option(32, "channels")
    dropout: float = option(0.1, "dropout")
    init_from: str | None = option(None, "a folder")


@dataclass
class _Train:
    lr: float = option(1.0e-3, "peak learning rate")
    steps: int = option(100, "optimizer steps")
    bf16: bool = option(False, "autocast")
    sizes: list = option([1, 2], "a list")
    weights: dict = option({"a": 1.0, "b": {"x": 1, "y": 2}}, "open keys")


@dataclass
class _Run:
    seed: int = option(0, "seed")
    model: _Model = option(_Model, "the model")
    train: _Train = option(_Train, "training")


def test_yaml_then_nested_overrides(tmp_path):
    path = tmp_path / "c.yaml"
    path.write_text("seed: 3\nmodel:\n  width: 64\ntrain:\n  lr: 2.0e-3\n  weights: {b: {y: 5}, c: 0.5}\n")
    cfg = load_config(_Run, path, ["train.steps=7", "model.dropout=0.25", "seed=4", "train.weights.a=2"])
    assert isinstance(cfg, _Run) and isinstance(cfg.model, _Model) and isinstance(cfg.train, _Train)
    d = config_to_dict(cfg)
    assert d == {"seed": 4, "model": {"width": 64, "dropout": 0.25, "init_from": None},
                 "train": {"lr": 2.0e-3, "steps": 7, "bf16": False, "sizes": [1, 2],
                           # an open mapping merges key by key, at every depth
                           "weights": {"a": 2, "b": {"x": 1, "y": 5}, "c": 0.5}}}
    # layers apply in order (YAML, overrides, then e.g. command-line options); defaults are never shared
    cfg = load_config(_Run, path, {"train": {"lr": 0.5}}, {"train": {"lr": 0.25}})
    assert cfg.train.lr == 0.25 and _Run().train.weights == {"a": 1.0, "b": {"x": 1, "y": 2}}
    # an empty section in YAML (`model:`) keeps its defaults
    (tmp_path / "e.yaml").write_text("model:\n")
    assert load_config(_Run, tmp_path / "e.yaml").model == _Model()


@pytest.mark.parametrize("text, value", [
    ("3", 3), ("-2", -2), ("0.5", 0.5), ("5e-4", 5e-4), ("1.0e-3", 1e-3), ("1E3", 1000.0), ("true", True),
    ("false", False), ("null", None), ("", None), ("[1, 2]", [1, 2]), ("{a: 1}", {"a": 1}), ("runs/x", "runs/x"),
    ("a=b", "a=b"), ("'3'", "3"),
])
def test_values_are_yaml_scalars(text, value):
    assert parse_scalar(text) == value and type(parse_scalar(text)) is type(value)


def test_override_parsing_and_number_fields():
    assert parse_overrides(["train.lr=5e-4", "seed=1", "a.b.c=x=y"]) == {"train": {"lr": 5e-4}, "seed": 1,
                                                                        "a": {"b": {"c": "x=y"}}}
    for bad in ("lr", "=3", "train.=3", ".lr=3"):
        with pytest.raises(MotionGenError, match="key=value"):
            parse_overrides([bad])
    with pytest.raises(MotionGenError, match="given a value and keys"):
        parse_overrides(["train=1", "train.lr=2"])
    # YAML 1.1 reads 1e-3 as a string: in a number field it is the number, other text there is an error
    assert build_config(_Run, {"train": {"lr": "1e-3", "steps": "20"}}).train.lr == 1e-3
    assert build_config(_Run, {"train": {"steps": "20"}}).train.steps == 20
    with pytest.raises(MotionGenError, match="train.lr: expected a number, got 'fast'"):
        build_config(_Run, {"train": {"lr": "fast"}})


def test_unknown_keys_are_one_line_errors_naming_the_key_and_the_allowed_ones(tmp_path):
    path = tmp_path / "c.yaml"
    path.write_text("model:\n  widht: 3\n")
    with pytest.raises(MotionGenError) as e:
        load_config(_Run, path)
    msg = str(e.value)
    assert "\n" not in msg and str(path) in msg
    assert "model: unknown keys widht (allowed: width, dropout, init_from)" in msg
    path.write_text("trian:\n  lr: 3\n")
    with pytest.raises(MotionGenError, match=r"unknown keys trian \(allowed: seed, model, train\)"):
        load_config(_Run, path)
    with pytest.raises(MotionGenError, match=r"command line: train: unknown keys learning_rate \(allowed: lr, "):
        load_config(_Run, None, ["train.learning_rate=3"])
    with pytest.raises(MotionGenError, match="unknown keys nope"):
        load_config(_Run, None, ["model.nope.deeper=1"])
    with pytest.raises(MotionGenError, match="expected a mapping"):
        load_config(_Run, None, ["model=3"])
    path.write_text("- a\n- b\n")
    with pytest.raises(MotionGenError, match="expected a mapping"):
        load_config(_Run, path)
    path.write_text("model: [\n")
    with pytest.raises(MotionGenError, match="invalid YAML"):
        load_config(_Run, path)
    with pytest.raises(MotionGenError, match="config file not found"):
        load_config(_Run, tmp_path / "missing.yaml")


def test_sections_only_config_hints_at_section_key_overrides():
    @dataclass
    class Sections:
        model: _Model = option(_Model)
        train: _Train = option(_Train)

    with pytest.raises(MotionGenError, match=r"section\.key=value"):
        load_config(Sections, None, ["lr=3"])


def test_help_lists_every_key_with_default_and_text():
    text = config_help(_Run)
    assert "seed = 0" in text and "train.lr = 0.001" in text and "peak learning rate" in text
    assert "model.init_from = null" in text
    assert "train.weights.<key>" in text and "train.weights.b.y = 2" in text  # an open mapping, key by key


def test_every_shipped_yaml_loads():
    from eval.ablation import load_config as ablation
    from eval.train_evaluator import load_config as evaluator
    from motiongen.lm.train import load_config as lm
    from tokenizer_vqvae.train import load_config as vqvae
    from tracker.train import load_config as tracker

    loaders = {"vqvae": vqvae, "lm": lm, "evaluator": evaluator, "tracker": tracker, "ablation": ablation}
    seen = 0
    for path in sorted((REPO / "configs").glob("*.yaml")):
        kind = next((k for k in loaders if path.stem.startswith(k)), None)
        if kind is None:
            continue  # grpo*.yaml: grpo_finetune.py's own config
        cfg = loaders[kind](path)
        raw = json.loads(json.dumps(__import__("yaml").safe_load(path.read_text()), default=str))
        for sec, values in raw.items():  # every key of the file made it in, with its value
            if isinstance(values, dict) and sec in cfg and isinstance(cfg[sec], dict):
                for k, v in values.items():
                    if not isinstance(v, dict):
                        assert cfg[sec][k] == v, (path.name, sec, k)
        seen += 1
    assert seen >= 10


def test_lm_model_defaults_are_build_models():
    from motiongen.lm.model import DEFAULT_MODEL
    from motiongen.lm.train import LMModelConfig

    assert config_to_dict(LMModelConfig()) == DEFAULT_MODEL


# --------------------------------------------------------------------------------------------------
# Resume check and layering


def test_different_model_config_is_an_error_naming_the_folder(tmp_path):
    saved = {"width": 32, "dropout": 0.1}  # written before init_from existed: its default completes it
    check_same_model(tmp_path, saved, {"width": 32, "dropout": 0.1, "init_from": None}, _Model)
    with pytest.raises(MotionGenError) as e:
        check_same_model(tmp_path / "last", saved, {"width": 48, "dropout": 0.1, "init_from": None}, _Model,
                         remedy="--fresh starts over")
    msg = str(e.value)
    assert msg.startswith(f"{tmp_path / 'last'}: checkpoint was trained with a different model config")
    assert "width: 32 -> 48" in msg and msg.endswith("--fresh starts over") and "\n" not in msg
    with pytest.raises(MotionGenError, match="different model config"):
        check_same_model(tmp_path, None, {"width": 32})


def test_base_layer_imports_no_stage_package():
    code = ("import sys, motiongen.core.training; "
            "print([m for m in sys.modules if m.split('.')[0] in ('tokenizer_vqvae', 'rewards', 'tracker', 'eval', "
            "'grpo_finetune') or m.startswith('motiongen.lm') or m in ('torch', 'safetensors', 'yaml')])")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, timeout=120)
    assert out.returncode == 0 and out.stdout.strip() == "[]", out.stdout + out.stderr


# --------------------------------------------------------------------------------------------------
# One shape for every trainer: the run config, the run flags and their old names

TRAINERS = {"train-vqvae": "tokenizer_vqvae.train", "train-lm": "motiongen.lm.train",
            "train-evaluator": "eval.train_evaluator", "train-tracker": "tracker.train"}


def _help(module: str) -> str:
    import argparse
    import importlib

    p = argparse.ArgumentParser(prog="x")
    importlib.import_module(module).add_arguments(p)
    return p.format_help()


def test_every_trainer_has_the_same_run_flags():
    from motiongen.core.training import RunConfig

    for name, module in TRAINERS.items():
        text = _help(module)
        for flag in ("--output-dir", "--max-steps", "--seed", "--save-every", "--fresh", "--config"):
            assert flag in text, (name, flag)
        for old in ("--run-dir", "--iterations", "--no-resume"):  # read, but not advertised
            assert old not in text, (name, old)
    grpo = subprocess.run([sys.executable, "grpo_finetune.py", "--help"], capture_output=True, text=True, cwd=REPO,
                          timeout=300)
    assert grpo.returncode == 0, grpo.stderr
    for flag in ("--output-dir", "--max-steps", "--seed", "--save-every", "--fresh"):
        assert flag in grpo.stdout, ("grpo_finetune.py", flag)
    # every trainer's config has RunConfig's keys (at the top for the tracker and GRPO, in train: otherwise)
    keys = {f for f in RunConfig.__dataclass_fields__}
    from eval.train_evaluator import EvaluatorTrainConfig
    from motiongen.lm.train import LMTrainConfig
    from tokenizer_vqvae.train import VQVAETrainConfig
    from tracker.train import TrackerConfig

    for schema in (VQVAETrainConfig, LMTrainConfig, EvaluatorTrainConfig, TrackerConfig):
        assert issubclass(schema, RunConfig) and keys <= set(schema.__dataclass_fields__)


def test_old_flag_and_key_names_are_read_with_a_note(tmp_path, capsys, monkeypatch):
    import argparse

    import yaml

    from tracker.train import load_config as tracker_config

    import motiongen.core.training as training
    from motiongen.core.training import add_run_arguments, run_arguments

    # each note is printed once a process; an earlier test (a docs command with the old flags) may have printed it
    monkeypatch.setattr(training, "_NOTED", set())
    p = argparse.ArgumentParser()
    add_run_arguments(p)
    args = p.parse_args(["--run-dir", "r", "--iterations", "7", "--no-resume", "--seed", "3"])
    assert run_arguments(args) == {"output_dir": "r", "max_steps": 7, "seed": 3, "resume": False}
    err = capsys.readouterr().err
    assert "--run-dir is now --output-dir" in err and "--no-resume is now --fresh" in err
    old = tmp_path / "tracker.yaml"
    old.write_text(yaml.safe_dump({"run_dir": "runs/x", "iterations": 5, "ppo": {"save_interval": 2}}))
    cfg = tracker_config(old)
    assert (cfg["output_dir"], cfg["max_steps"], cfg["save_every"]) == ("runs/x", 5, 2)
    assert "config key run_dir is now output_dir" in capsys.readouterr().err
    both = tmp_path / "both.yaml"
    both.write_text(yaml.safe_dump({"run_dir": "a", "output_dir": "b"}))
    with pytest.raises(MotionGenError, match="same key"):
        tracker_config(both)
    from eval.train_evaluator import load_config as evaluator_config

    cfg = evaluator_config(None, ["train.output_dir=ckpt", "train.work_dir=work"])  # the layout before the run config
    assert (cfg["train"]["output_dir"], cfg["train"]["export_dir"]) == ("work", "ckpt")


def test_run_folder_checked_before_any_work(tmp_path, capsys):
    from motiongen.apps.cli import main

    (tmp_path / "file").write_text("x")
    for name in TRAINERS:
        assert main([name, "--config", str(REPO / "configs" / f"{name.split('-')[1]}_tiny.yaml"),
                     "--output-dir", str(tmp_path / "file" / "run")]) == 2
        assert "not a writable folder" in capsys.readouterr().err
