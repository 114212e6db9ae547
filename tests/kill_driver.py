"""Run a training command in this process and SIGKILL it at a chosen checkpoint write (kill-and-resume tests).

    python tests/kill_driver.py --at N --when after|during [--target MODULE:ATTR] -- motiongen ARGS...
    python tests/kill_driver.py --at N --when after|during [--target MODULE:ATTR] -- grpo ARGS...
    python tests/kill_driver.py --at N --when torn [--target MODULE:ATTR] -- grpo ARGS...

The target (default `motiongen.core.io:write_atomic_dir`, the atomic folder writer every checkpoint goes through) is
wrapped before anything else is imported, so modules that import it by name get the wrapper. On its N-th call
(1-based) the process kills itself with SIGKILL, as `kill -9` or an out-of-memory kill would:
- after:  right after the call returned (the checkpoint is complete);
- during: for write_atomic_dir, after the files were written into the temporary folder and the largest one was
  cut to half its size, before the rename (a kill in the middle of writing); for other targets, before the call;
- torn:   in the middle of a Hugging Face Trainer checkpoint write: inside the N-th call of the target (default
  `transformers.trainer:Trainer._save_checkpoint`), the first `trainer_state.json` written (the file transformers
  writes last, after the weights, optimizer, scheduler and RNG files) is cut to half its size, then the process dies.

Targets may live in the repository's top-level modules (e.g. `motiongen.grpo.trainer:publish_checkpoint`, where the caller looks it up).
"""
from __future__ import annotations

import importlib
import os
import signal
import sys
import tempfile
from pathlib import Path


def _die():
    sys.stdout.flush()
    sys.stderr.flush()
    os.kill(os.getpid(), signal.SIGKILL)


def _half_written(path, write_fn):
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.tmp-", dir=path.parent))
    write_fn(tmp)
    files = [p for p in tmp.rglob("*") if p.is_file()]
    if files:
        big = max(files, key=lambda p: p.stat().st_size)
        data = big.read_bytes()
        big.write_bytes(data[: len(data) // 2])
    _die()


_TORN = {"armed": False}


def _install_torn_state_write() -> None:
    """Make TrainerState.save_to_json leave a half file and die while `_TORN["armed"]` is set."""
    from transformers.trainer_callback import TrainerState

    original = TrainerState.save_to_json

    def torn(self, json_path):
        original(self, json_path)
        if _TORN["armed"]:
            data = Path(json_path).read_bytes()
            Path(json_path).write_bytes(data[: len(data) // 2])
            _die()

    TrainerState.save_to_json = torn


def install(target: str, at: int, when: str) -> None:
    if when == "torn":
        _install_torn_state_write()
    mod_name, attr = target.split(":")
    owner = importlib.import_module(mod_name)
    *path, name = attr.split(".")
    for p in path:
        owner = getattr(owner, p)
    original = getattr(owner, name)
    calls = {"n": 0}
    atomic = target == "motiongen.core.io:write_atomic_dir"

    def wrapper(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] == at and when == "torn":
            _TORN["armed"] = True
            original(*args, **kwargs)
            _die()  # the call wrote no trainer state (e.g. not the main process): die after it anyway
        if calls["n"] == at and when == "during":
            if atomic:
                _half_written(*args, **kwargs)
            _die()
        out = original(*args, **kwargs)
        if calls["n"] == at and when == "after":
            _die()
        return out

    setattr(owner, name, wrapper)


def main(argv: list[str]) -> int:
    sep = argv.index("--")
    opts, cmd = argv[:sep], argv[sep + 1:]
    at = int(opts[opts.index("--at") + 1])
    when = opts[opts.index("--when") + 1]
    if when not in ("after", "during", "torn"):
        raise SystemExit("--when must be after, during or torn")
    default = "transformers.trainer:Trainer._save_checkpoint" if when == "torn" else "motiongen.core.io:write_atomic_dir"
    target = opts[opts.index("--target") + 1] if "--target" in opts else default
    repo = Path(__file__).resolve().parents[1]
    if str(repo) not in sys.path:
        sys.path.insert(0, str(repo))  # targets in top-level modules such as grpo_finetune
    install(target, at, when)
    if cmd[0] == "grpo":
        import grpo_finetune

        sys.argv = ["grpo_finetune.py", *cmd[1:]]
        return grpo_finetune.main(cmd[1:]) or 0
    if cmd[0] == "motiongen":
        cmd = cmd[1:]
    sys.argv = ["motiongen", *cmd]  # the trainers record their command line from sys.argv in manifests
    from motiongen.apps.cli import main as cli_main

    return cli_main(cmd)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
