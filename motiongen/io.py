"""Small shared I/O helpers: atomic folder and file writes, JSON results, and the git commit recorded in manifests."""
from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[1]


def write_atomic_dir(path, write_fn) -> Path:
    """Call `write_fn(tmp_folder)`, then swap the folder into `path`, so a reader never sees a half-written
    checkpoint or dataset (the previous folder is removed only after the rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.tmp-", dir=path.parent))
    try:
        os.chmod(tmp, 0o755)  # mkdtemp makes it owner-only; a checkpoint is meant to be shared
        write_fn(tmp)
        if path.exists():
            old = path.with_name(f".{path.name}.old-{os.getpid()}")
            shutil.rmtree(old, ignore_errors=True)
            path.rename(old)
            tmp.rename(path)
            shutil.rmtree(old, ignore_errors=True)
        else:
            tmp.rename(path)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return path


def write_atomic_file(path, text: str) -> Path:
    """Write `text` to a temp file beside `path`, then rename it over `path` (readers see old or new, never half)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.tmp-", dir=path.parent)
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path


def print_json(result, out=None, indent: int = 2) -> str:
    """The scripts' JSON result: printed to stdout and, with `out`, written there atomically."""
    import json

    text = json.dumps(result, indent=indent)
    print(text)
    if out:
        write_atomic_file(out, text + "\n")
    return text


def git_commit() -> str:
    """HEAD of the repository this package runs from ("unknown" outside a git checkout)."""
    try:
        return subprocess.run(["git", "rev-parse", "HEAD"], cwd=REPO_ROOT, capture_output=True, text=True,
                              check=True).stdout.strip()
    except Exception:
        return "unknown"
