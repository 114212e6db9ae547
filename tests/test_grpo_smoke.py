"""GRPO end to end on a tiny VQ-VAE + LM trained here: one CPU process and `accelerate launch` with 2 processes."""
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def tiny_models(tiny_corpus, tmp_path_factory):
    from motiongen.lm.testing import train_tiny

    root = tmp_path_factory.mktemp("grpo_models")
    vq_dir, lm_dir = train_tiny(root, tiny_corpus, lm_steps=20)
    return vq_dir, lm_dir


def _overrides(tiny_corpus, vq_dir, lm_dir, out, **extra):
    kv = {"model": lm_dir, "vqvae": vq_dir, "corpus": tiny_corpus, "output_dir": out, **extra}
    return [f"{k}={v}" for k, v in kv.items()]


def _env():
    env = dict(os.environ, OMP_NUM_THREADS="1", TOKENIZERS_PARALLELISM="false")
    env.pop("ACCELERATE_USE_CPU", None)
    return env


def test_grpo_one_process_then_resume_and_select(tiny_corpus, tiny_models, tmp_path):
    vq_dir, lm_dir = tiny_models
    out = tmp_path / "run"
    cmd = [sys.executable, str(REPO / "grpo_finetune.py"), "--config", str(REPO / "configs/grpo_tiny.yaml"),
           *_overrides(tiny_corpus, vq_dir, lm_dir, out), "--select-before-surge"]
    r = subprocess.run(cmd, capture_output=True, text=True, cwd=REPO, env=_env(), timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    rows = [json.loads(l) for l in (out / "log.jsonl").read_text().splitlines()]
    steps = [row for row in rows if "reward" in row]
    assert len(steps) == 2
    for key in ("kl", "completions/mean_length", "rewards/smooth/mean", "rewards/skeleton/mean",
                "rewards/consistency/mean", "rewards/sft/mean", "invalid_rate"):
        assert key in steps[-1], key
    assert steps[-1]["invalid_rate"] == 0.0  # grammar-constrained sampling
    assert (out / "checkpoint-2").is_dir() and (out / "final" / "model.safetensors").exists()
    assert (out / "best" / "MANIFEST.json").exists() and (out / "curves.png").exists()
    # re-running with more steps resumes from checkpoint-2 instead of starting over
    r = subprocess.run(cmd[:-1] + ["max_steps=3"], capture_output=True, text=True, cwd=REPO, env=_env(), timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    rows = [json.loads(l) for l in (out / "log.jsonl").read_text().splitlines()]
    assert [row["step"] for row in rows if "reward" in row] == [1, 2, 3]
    # the saved model loads as a plain transformers causal LM
    from transformers import AutoModelForCausalLM
    assert AutoModelForCausalLM.from_pretrained(str(out / "final")) is not None


def test_grpo_accelerate_two_processes(tiny_corpus, tiny_models, tmp_path):
    vq_dir, lm_dir = tiny_models
    out = tmp_path / "ddp"
    cmd = [sys.executable, "-m", "accelerate.commands.launch", "--cpu", "--num_processes", "2",
           "--num_machines", "1", "--mixed_precision", "no", "--dynamo_backend", "no",
           str(REPO / "grpo_finetune.py"), "--config", str(REPO / "configs/grpo_tiny.yaml"),
           *_overrides(tiny_corpus, vq_dir, lm_dir, out, max_steps=2)]
    r = subprocess.run(cmd, capture_output=True, text=True, cwd=REPO, env=_env(), timeout=900)
    assert r.returncode == 0, r.stderr[-3000:]
    rows = [json.loads(l) for l in (out / "log.jsonl").read_text().splitlines()]
    assert len([row for row in rows if "reward" in row]) == 2
    assert (out / "final" / "model.safetensors").exists()


def test_bad_config_is_one_line(tmp_path):
    r = subprocess.run([sys.executable, str(REPO / "grpo_finetune.py"), "--config", str(REPO / "configs/grpo_tiny.yaml"),
                        "nonsense_key=1"], capture_output=True, text=True, cwd=REPO)
    assert r.returncode == 2 and "unknown config key" in r.stderr and "Traceback" not in r.stderr
    r = subprocess.run([sys.executable, str(REPO / "grpo_finetune.py"), "--config", str(REPO / "configs/grpo_tiny.yaml"),
                        f"model={tmp_path}", f"output_dir={tmp_path / 'o'}"], capture_output=True, text=True, cwd=REPO)
    assert r.returncode == 2 and "config.json" in r.stderr
