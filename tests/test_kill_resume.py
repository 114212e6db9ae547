"""Kill-and-resume of train-vqvae, train-lm and train-evaluator: each is SIGKILLed (tests/kill_driver.py) right
after a checkpoint and in the middle of writing one (and left as a kill between write_atomic_dir's two renames
leaves it), re-run with the same arguments, and must end with the very weights of an uninterrupted run
(bitwise: CPU, 1 thread), with no temporary folder left behind."""
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import torch
import yaml

from motiongen.core.io import recover_atomic_dir, trim_jsonl, write_atomic_dir

REPO = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "HF_HUB_OFFLINE": "1",
       "TRANSFORMERS_OFFLINE": "1", "TOKENIZERS_PARALLELISM": "false"}
TIME_KEYS = ("elapsed_s", "tokens_per_s", "train_seconds", "wall_s")


def _config(tmp_path, name, model=None, **train):
    cfg = yaml.safe_load((REPO / "configs" / f"{name}_tiny.yaml").read_text())
    cfg["model"].update(model or {})
    cfg["train"].update(train)
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(cfg))
    return path


def _run(cmd, at=10**6, when="after", target=None):
    """`cmd` under the kill driver (by default never killed); returns the CompletedProcess."""
    opts = ["--at", str(at), "--when", when] + (["--target", target] if target else [])
    return subprocess.run([sys.executable, str(REPO / "tests" / "kill_driver.py"), *opts, "--", *cmd], cwd=REPO,
                          env=ENV, capture_output=True, text=True, timeout=600)


def _killed(cmd, **kw):
    r = _run(cmd, **kw)
    assert r.returncode == -9, (r.stdout + r.stderr)[-3000:]
    return r


def _completes(cmd):
    r = _run(cmd)
    assert r.returncode == 0, (r.stdout + r.stderr)[-3000:]
    return r


def _park(folder: Path):
    """What a kill between write_atomic_dir's two renames leaves: the folder renamed away as `.<name>.old-<pid>`."""
    folder.rename(folder.with_name(f".{folder.name}.old-999999"))


def _tensors(root: Path) -> dict:
    from safetensors.torch import load_file

    return {str(f.relative_to(root)): load_file(str(f)) for f in sorted(root.rglob("*.safetensors"))}


def _assert_same_run(ref: Path, run: Path):
    """Every safetensors file (weights, optimizer, RNG states, counters) is bitwise equal; nothing hidden is left."""
    assert not list(run.rglob(".*")), "temporary folders left behind"
    a, b = _tensors(ref), _tensors(run)
    assert a.keys() == b.keys() and a
    for f in a:
        assert a[f].keys() == b[f].keys(), f
        for k in a[f]:
            assert torch.equal(a[f][k], b[f][k]), f"{f}: {k} differs from the uninterrupted run"


def _untimed(d):
    return {k: _untimed(v) if isinstance(v, dict) else v for k, v in d.items() if k not in TIME_KEYS}


def _log(path: Path) -> list[dict]:
    return [_untimed(json.loads(line)) for line in path.read_text().splitlines()]


def _state(path: Path, drop=TIME_KEYS) -> dict:
    return {k: v for k, v in json.loads(path.read_text()).items() if k not in drop}


@pytest.fixture(scope="module")
def vq_ref(tiny_corpus, tmp_path_factory):
    """An uninterrupted tiny tokenizer run: (command for an output dir, its output dir)."""
    root = tmp_path_factory.mktemp("vq")
    cfg = _config(root, "vqvae", max_steps=20, save_every=5, eval_every=10, log_every=3)

    def cmd(out):
        return ["motiongen", "train-vqvae", "--config", str(cfg), "--corpus", str(tiny_corpus), "--output-dir",
                str(out), "--threads", "1", "--no-progress"]

    _completes(cmd(root / "ref"))
    return cmd, root / "ref"


def test_vqvae_kill_resume_is_exact(vq_ref, tmp_path):
    cmd, ref = vq_ref
    run = tmp_path / "run"
    # checkpoints: last@5, best@10, last@10, last@15, (best@20), last@20
    _killed(cmd(run), at=2, when="after")  # right after best@10, before last@10: resumes at 5 with a newer best/
    r = _killed(cmd(run), at=3, when="during")  # best@10, last@10, then half of last@15
    assert "resuming from" in r.stdout and "at step 5" in r.stdout
    assert list(run.glob(".last.tmp-*"))
    _park(run / "last")  # and as if the next rewrite of last/ had been killed between its two renames
    r = _completes(cmd(run))
    assert "at step 10" in r.stdout
    _assert_same_run(ref, run)
    keep = TIME_KEYS + ("config",)  # the config differs in output_dir only
    assert _state(run / "last" / "trainer_state.json", keep) == _state(ref / "last" / "trainer_state.json", keep)
    assert _log(run / "log.jsonl") == _log(ref / "log.jsonl")  # logged once each, as uninterrupted


def test_lm_kill_resume_is_exact(vq_ref, tiny_corpus, tmp_path):
    _, vq_run = vq_ref
    cfg = _config(tmp_path, "lm", {"dropout": 0.1}, max_steps=20, save_every=5, eval_every=10, log_every=3,
                  cache_dir=str(tmp_path / "cache"))

    def cmd(root):
        return ["motiongen", "train-lm", "--config", str(cfg), "--corpus", str(tiny_corpus), "--vqvae",
                str(vq_run / "best"), "--output-dir", str(root / "run"), "--export-dir", str(root / "export"),
                "--threads", "1", "--no-progress"]

    ref, run = tmp_path / "ref", tmp_path / "killed"
    _completes(cmd(ref))  # also fills the token cache, so the killed runs write checkpoints only
    # checkpoints: last@5, best@10, last@10, last@15, (best@20), last@20, export
    _killed(cmd(run), at=3, when="after")  # right after last@10
    _killed(cmd(run), at=2, when="during")  # last@15, then half of the step-20 write
    assert list((run / "run").glob(".*.tmp-*"))
    _park(run / "run" / "last")  # and as if the next rewrite of last/ had been killed between its two renames
    r = _completes(cmd(run))
    assert "resuming from" in r.stdout and "at step 15" in r.stdout
    _assert_same_run(ref, run)
    keep = TIME_KEYS + ("config",)  # the config differs in output_dir only
    assert _state(run / "run/last/trainer_state.json", keep) == _state(ref / "run/last/trainer_state.json", keep)
    assert _log(run / "run" / "log.jsonl") == _log(ref / "run" / "log.jsonl")


def test_evaluator_kill_resume_is_exact(tiny_corpus, tmp_path):
    cfg = _config(tmp_path, "evaluator", {"dropout": 0.1}, max_epochs=4, patience=1)

    def cmd(root):
        return ["motiongen", "train-evaluator", "--config", str(cfg), "--corpus", str(tiny_corpus), "--output-dir",
                str(root / "work"), "--export-dir", str(root / "out"), "--no-progress"]

    ref, run = tmp_path / "ref", tmp_path / "killed"
    _completes(cmd(ref))
    (run / "work").mkdir(parents=True)  # the MiniLM cache, so the killed runs need not load MiniLM
    shutil.copy(ref / "work" / "minilm_cache.safetensors", run / "work")
    # checkpoints: work/last after each epoch, then out/. Here val top1 does not improve in epoch 2, so the run
    # stops early after it: a run resumed from that epoch must not train on.
    _killed(cmd(run), at=2, when="during")  # epoch 1, then half of epoch 2's
    assert list((run / "work").glob(".last.tmp-*"))
    _killed(cmd(run), at=1, when="after")  # right after epoch 2's
    _park(run / "work" / "last")  # and as if the next rewrite of last/ had been killed between its two renames
    r = _completes(cmd(run))
    assert "resuming after epoch 2" in r.stderr
    _assert_same_run(ref, run)
    a, b = (json.loads((d / "out" / "MANIFEST.json").read_text()) for d in (ref, run))
    assert [_untimed(h) for h in a["history"]] == [_untimed(h) for h in b["history"]]
    assert a["stop_reason"] == b["stop_reason"] and _untimed(a["metrics"]) == _untimed(b["metrics"])


def test_recover_atomic_dir(tmp_path, monkeypatch):
    """A kill between the two renames parks the previous folder; the reader puts it back and drops the rest."""
    ck = tmp_path / "last"
    write_atomic_dir(ck, lambda d: (d / "v").write_text("1"))
    rename, calls = Path.rename, []

    def dies_second(self, target):  # the old folder is moved away, then the process "dies"
        calls.append(self)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return rename(self, target)

    monkeypatch.setattr(Path, "rename", dies_second)
    with pytest.raises(KeyboardInterrupt):
        write_atomic_dir(ck, lambda d: (d / "v").write_text("2"))
    monkeypatch.undo()
    assert not ck.exists() and len(list(tmp_path.glob(".last.old-*"))) == 1
    (tmp_path / ".last.tmp-abc").mkdir()  # a half-written one from an earlier kill
    (tmp_path / ".last.tmp-abc" / "model.safetensors").write_bytes(b"\0" * 10)
    (tmp_path / ".lastly.tmp-x").mkdir()  # someone else's
    recover_atomic_dir(ck)
    assert (ck / "v").read_text() == "1"
    assert sorted(p.name for p in tmp_path.iterdir()) == [".lastly.tmp-x", "last"]
    recover_atomic_dir(tmp_path / "missing")  # nothing to do


def test_trim_jsonl(tmp_path):
    log = tmp_path / "log.jsonl"
    log.write_text("".join(json.dumps({"step": s}) + "\n" for s in range(1, 6)) + '{"step": 6, "lo')
    trim_jsonl(log, lambda r: r["step"] <= 3)
    assert _log(log) == [{"step": 1}, {"step": 2}, {"step": 3}]
