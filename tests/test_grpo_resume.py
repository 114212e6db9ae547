"""Kill-and-resume of grpo_finetune.py (issue 12): a run killed with SIGKILL and re-run with the same command ends
with bitwise the same weights, optimizer state and per-step log as an uninterrupted run (CPU, 1 thread).

The kills go through tests/kill_driver.py (SIGKILL of the process itself at a chosen write); the tiny config runs
4 steps with a checkpoint every 2.
"""
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
KILL = str(REPO / "tests" / "kill_driver.py")
# log fields that measure time, and train_loss (transformers averages it over the steps of the last process only)
NOT_COMPARED = {"time", "step_time", "train_runtime", "train_samples_per_second", "train_steps_per_second",
                "train_loss"}


@pytest.fixture(scope="module")
def tiny_models(tiny_corpus, tmp_path_factory):
    from lm_testing import train_tiny

    return train_tiny(tmp_path_factory.mktemp("resume_models"), tiny_corpus, lm_steps=20)


def _env():
    env = dict(os.environ, OMP_NUM_THREADS="1", TOKENIZERS_PARALLELISM="false")
    env.pop("ACCELERATE_USE_CPU", None)
    return env


@pytest.fixture(scope="module")
def grpo_args(tiny_corpus, tiny_models):
    vq_dir, lm_dir = tiny_models

    def args(out: Path) -> list[str]:
        return ["--config", str(REPO / "configs/grpo_tiny.yaml"), f"model={lm_dir}", f"vqvae={vq_dir}",
                f"corpus={tiny_corpus}", f"output_dir={out}", "max_steps=4", "save_steps=2", "--select-before-surge"]

    return args


def _run(cmd, expect_rc=0):
    r = subprocess.run(cmd, capture_output=True, text=True, cwd=REPO, env=_env(), timeout=600)
    assert r.returncode == expect_rc, (r.returncode, r.stderr[-3000:])
    return r


def _grpo(args):
    return _run([sys.executable, str(REPO / "grpo_finetune.py"), *args])


def _killed(kill_opts, args):
    return _run([sys.executable, KILL, *kill_opts, "--", "grpo", *args], expect_rc=-9)


@pytest.fixture(scope="module")
def baseline(grpo_args, tmp_path_factory):
    out = tmp_path_factory.mktemp("resume_baseline") / "run"
    _grpo(grpo_args(out))
    return out


def _tensors(path: Path) -> dict:
    from safetensors.torch import load_file

    return load_file(str(path))


def _step_rows(out: Path) -> list[dict]:
    rows = [json.loads(line) for line in (out / "log.jsonl").read_text().splitlines()]
    return [{k: v for k, v in row.items() if k not in NOT_COMPARED} for row in rows if "reward" in row]


def assert_same_run(out: Path, base: Path):
    import torch

    assert sorted(p.name for p in out.iterdir() if p.name.startswith(".")) == []  # no staging / temp leftovers
    assert sorted(p.name for p in out.glob("checkpoint-*")) == ["checkpoint-2", "checkpoint-4"]
    files = ["final/model.safetensors", "best/model.safetensors"]
    for ck in ("checkpoint-2", "checkpoint-4"):
        files += [f"{ck}/{p.name}" for p in (base / ck).glob("*.safetensors")]  # weights, optimizer, RNG
    for rel in files:
        a, b = _tensors(base / rel), _tensors(out / rel)
        assert a.keys() == b.keys(), rel
        diff = [k for k in a if not torch.equal(a[k], b[k])]
        assert not diff, f"{rel}: {len(diff)} tensors differ, e.g. {diff[:3]}"
    assert _step_rows(out) == _step_rows(base)
    assert [r["step"] for r in _step_rows(out)] == [1, 2, 3, 4]
    ma, mb = (json.loads((d / "final" / "MANIFEST.json").read_text()) for d in (base, out))
    for key in ("steps", "invalid_completions"):
        assert ma[key] == mb[key], key
    assert json.loads((out / "best" / "MANIFEST.json").read_text())["chosen"].startswith("final")


def test_kill_right_after_a_checkpoint_then_resume_is_bitwise(grpo_args, baseline, tmp_path):
    out = tmp_path / "run"
    # the first checkpoint (checkpoint-2) has just been renamed into place
    _killed(["--at", "1", "--when", "after", "--target", "motiongen.grpo.trainer:publish_checkpoint"], grpo_args(out))
    assert (out / "checkpoint-2" / "trainer_state.json").exists() and not (out / "checkpoint-4").exists()
    assert not (out / "final").exists()
    _grpo(grpo_args(out))
    assert_same_run(out, baseline)


def test_kill_in_the_middle_of_a_checkpoint_write_then_resume_is_bitwise(grpo_args, baseline, tmp_path):
    from motiongen.grpo.training_logs import checkpoint_complete, last_complete_checkpoint

    out = tmp_path / "run"
    # transformers writing checkpoint-4: weights, optimizer and RNG files written, trainer_state.json cut in half
    _killed(["--at", "2", "--when", "torn"], grpo_args(out))
    torn = out / ".checkpoint-4.partial" / "checkpoint-4"
    assert (torn / "model.safetensors").exists() and (torn / "trainer_state.json").exists()
    with pytest.raises(json.JSONDecodeError):
        json.loads((torn / "trainer_state.json").read_text())
    assert not checkpoint_complete(torn) and not (out / "checkpoint-4").exists()
    assert last_complete_checkpoint(out) == out / "checkpoint-2"
    # steps 3 and 4 were logged before the kill; the resumed run trains and logs them again, once
    assert [json.loads(line)["step"] for line in (out / "log.jsonl").read_text().splitlines()][-1] == 4
    _grpo(grpo_args(out))
    assert_same_run(out, baseline)


def test_kill_while_writing_best_then_rerun_trains_no_further(grpo_args, baseline, tmp_path):
    out = tmp_path / "run"
    # write_atomic_dir calls: 1 = final/, 2 = best/ (left half-written in its temp folder)
    _killed(["--at", "2", "--when", "during"], grpo_args(out))
    assert list(out.glob(".best.tmp-*")) and not (out / "best").exists() and (out / "checkpoint-4").exists()
    r = _grpo(grpo_args(out))
    assert not (out / "checkpoint-5").exists(), r.stderr[-2000:]  # transformers alone would train a 5th step
    assert_same_run(out, baseline)


def test_state_files_round_trip_without_pickle(tmp_path):
    """Optimizer and generation-buffer states survive their safetensors encoding exactly; a cut safetensors file
    makes a checkpoint incomplete."""
    import torch
    from safetensors.torch import save_file

    if str(REPO) not in sys.path:
        sys.path.insert(0, str(REPO))
    from motiongen.grpo import checkpoints as g
    from motiongen.grpo.training_logs import checkpoint_complete
    from motiongen.core.training import load_optimizer, save_optimizer

    torch.manual_seed(0)
    model = torch.nn.Linear(3, 2)
    opt = torch.optim.AdamW(model.parameters(), lr=1e-3, betas=(0.9, 0.99))
    model(torch.randn(4, 3)).sum().backward()
    opt.step()
    save_optimizer(tmp_path, opt)  # the format every trainer's checkpoints use (GRPO's included)
    back = load_optimizer(tmp_path)
    sd = opt.state_dict()
    assert json.loads(json.dumps(sd["param_groups"])) == back["param_groups"]
    for pid, st in sd["state"].items():
        assert st.keys() == back["state"][pid].keys()
        assert all(torch.equal(torch.as_tensor(st[k]), torch.as_tensor(back["state"][pid][k])) for k in st)
    model2 = torch.nn.Linear(3, 2)
    model2.load_state_dict(model.state_dict())
    opt2 = torch.optim.AdamW(model2.parameters(), lr=1e-3)
    opt2.load_state_dict(back)
    for m, o in ((model, opt), (model2, opt2)):  # the restored optimizer steps exactly like the original
        o.zero_grad()
        m(torch.ones(4, 3)).sum().backward()
        o.step()
    assert all(torch.equal(a, b) for a, b in zip(model.parameters(), model2.parameters()))

    big = torch.arange(24.0).reshape(4, 6)
    buf = [{"completion_ids": big[:2, :4], "advantages": big[2:, 0], "num_items_in_batch": 7, "x": None}]
    tensors, meta = g.generation_buffer_to_safetensors(buf)
    save_file(tensors, str(tmp_path / "buf.safetensors"), metadata=meta)
    back = g.generation_buffer_from_safetensors(tmp_path / "buf.safetensors", "cpu")
    assert back[0].keys() == buf[0].keys() and back[0]["num_items_in_batch"] == 7 and back[0]["x"] is None
    assert torch.equal(back[0]["completion_ids"], buf[0]["completion_ids"])

    ck = tmp_path / "checkpoint-3"
    ck.mkdir()
    (ck / "trainer_state.json").write_text(json.dumps({"global_step": 3}))
    save_file({"w": torch.ones(100)}, str(ck / "model.safetensors"))
    assert checkpoint_complete(ck)
    data = (ck / "model.safetensors").read_bytes()
    (ck / "model.safetensors").write_bytes(data[: len(data) - 10])
    assert not checkpoint_complete(ck)
