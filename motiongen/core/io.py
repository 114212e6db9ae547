"""Small shared I/O helpers: atomic folder and file writes (and their recovery after a kill), RNG states and log
trimming for exact resumes, JSON files and results, and the git commit recorded in manifests."""
from __future__ import annotations

import contextlib
import glob
import json
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

from motiongen.core.errors import MotionGenError

REPO_ROOT = Path(__file__).resolve().parents[2]


def check_output_path(path, suffixes: tuple[str, ...] = (), what: str = "output") -> Path:
    """Fail before any work on an output file that could not be written afterwards: a wrong extension (the
    message names the allowed ones), a format with no writer installed (.mp4 without ffmpeg), a path that is a
    folder, or a parent that is not (and cannot be made) a writable folder. A parent that does not exist yet is
    fine when it can be made: every writer here makes it (`atomic_path`, `write_atomic_dir`)."""
    path = Path(path)
    if suffixes and path.suffix.lower() not in suffixes:
        raise MotionGenError(f"{path}: the {what} must be a {' or '.join(suffixes)} file")
    if path.is_dir():
        raise MotionGenError(f"{path}: is a folder; the {what} must be a file path")
    _check_writable_folder(path.parent, path, what)
    if path.exists() and not os.access(path, os.W_OK):
        raise MotionGenError(f"{path}: exists and is not writable")
    if path.suffix.lower() == ".mp4":
        _check_mp4_writer(path)
    return path


def _check_mp4_writer(path: Path) -> None:
    """imageio writes MP4 through imageio-ffmpeg's ffmpeg: the package and an ffmpeg executable must be there."""
    try:
        import imageio_ffmpeg  # only an .mp4 output needs it: not loaded by every command that imports io

        imageio_ffmpeg.get_ffmpeg_exe()
    except (ImportError, RuntimeError) as exc:
        raise MotionGenError(f"{path}: writing .mp4 needs an ffmpeg writer (pip install imageio-ffmpeg; "
                             f"{str(exc).splitlines()[0] if str(exc) else type(exc).__name__}); "
                             "use a .gif path instead") from None


def check_output_dir(path, what: str = "output folder") -> Path:
    """`check_output_path` for a folder a command will fill (a run folder, a corpus): not a file, and inside a
    folder that is (or can be made) writable. Checked before any work."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise MotionGenError(f"{path}: is a file; the {what} must be a folder")
    _check_writable_folder(path, path, what)
    return path


def _check_writable_folder(folder: Path, path: Path, what: str) -> None:
    """`folder` exists as a writable folder, or its nearest existing ancestor is one (the writers make the rest)."""
    existing = folder.absolute()
    while not existing.exists():
        existing = existing.parent
    if not existing.is_dir() or not os.access(existing, os.W_OK | os.X_OK):
        raise MotionGenError(f"{path}: cannot write the {what} there ({existing} is not a writable folder)")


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


def recover_atomic_dir(path) -> Path:
    """Undo what a kill inside `write_atomic_dir` can leave beside `path`: if it came between the two renames
    (`path` gone, the previous folder parked as `.<name>.old-*`), put the previous folder back; then delete the
    stale `.<name>.tmp-*` (half-written) and `.<name>.old-*` siblings. Only for folders that no live process is
    writing, e.g. a trainer's own checkpoints at start-up."""

    path = Path(path)
    if not path.parent.is_dir():
        return path
    name = glob.escape(path.name)
    olds = sorted(path.parent.glob(f".{name}.old-*"), key=lambda p: p.stat().st_mtime)
    if olds and not path.exists():
        olds.pop().rename(path)  # the newest parked folder was complete when it was renamed away
    for p in olds + list(path.parent.glob(f".{name}.tmp-*")):
        if p.is_dir() and not p.is_symlink():
            shutil.rmtree(p, ignore_errors=True)
        else:
            p.unlink(missing_ok=True)
    return path


RNG_TENSORS, RNG_JSON = "rng_state.safetensors", "rng_state.json"


def save_rng_state(folder, generators: dict | None = None) -> None:
    """Write torch's RNG state (CPU, and the current CUDA device's) to `rng_state.safetensors` and the numpy
    Generators' bit-generator states to `rng_state.json`, so a resumed run draws what an uninterrupted one would."""

    import torch
    from safetensors.torch import save_file

    tensors = {"torch": torch.get_rng_state()}
    if torch.cuda.is_available() and torch.cuda.is_initialized():
        tensors["cuda"] = torch.cuda.get_rng_state()
    save_file(tensors, str(Path(folder) / RNG_TENSORS))
    (Path(folder) / RNG_JSON).write_text(json.dumps({k: g.bit_generator.state for k, g in (generators or {}).items()}))


def load_rng_state(folder, generators: dict | None = None) -> bool:
    """Restore what `save_rng_state` wrote into `folder` (torch's RNG and each of `generators`, in place). False,
    changing nothing, if the folder has no such state (a checkpoint from before these files)."""

    import torch
    from safetensors.torch import load_file

    folder = Path(folder)
    if not (folder / RNG_TENSORS).is_file() or not (folder / RNG_JSON).is_file():
        return False
    tensors, states = load_file(str(folder / RNG_TENSORS)), json.loads((folder / RNG_JSON).read_text())
    if any(k not in states for k in generators or {}):
        return False
    torch.set_rng_state(tensors["torch"])
    if "cuda" in tensors and torch.cuda.is_available():
        torch.cuda.set_rng_state(tensors["cuda"])
    for k, g in (generators or {}).items():
        g.bit_generator.state = states[k]
    return True


def trim_jsonl(path, keep) -> None:
    """Rewrite a JSON-lines log keeping only the records `keep(record)` accepts, and dropping a half-written
    line: a resumed run first removes what it will log again (the steps after its checkpoint)."""

    path = Path(path)
    if not path.is_file():
        return
    kept = []
    for line in path.read_text().splitlines():
        try:
            rec = json.loads(line)
        except json.JSONDecodeError:
            continue
        if keep(rec):
            kept.append(line + "\n")
    write_atomic_file(path, "".join(kept))


@contextlib.contextmanager
def atomic_path(path):
    """Yield a temporary path beside `path` (same suffix, so a writer that goes by the extension picks the same
    format) and rename it over `path` when the block ends without an error (readers see the old file or the new
    one, never half of it); on an error it is removed. The parent folder is made if needed."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.tmp-", suffix=path.suffix, dir=path.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        os.chmod(tmp, 0o644)  # mkstemp makes it owner-only
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def write_atomic_file(path, text: str) -> Path:
    """Write `text` to `path` atomically (`atomic_path`)."""
    with atomic_path(path) as tmp:
        tmp.write_text(text)
    return Path(path)


def read_json(path, unreadable: str = "unreadable"):
    """A JSON file -> its value; a file that is not valid JSON -> MotionGenError `<path>: <unreadable> (<why>)`
    (the checkpoint loaders' config and meta files)."""

    path = Path(path)
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise MotionGenError(f"{path}: {unreadable} ({exc})") from None


def print_json(result, out=None, indent: int = 2) -> str:
    """The scripts' JSON result: printed to stdout and, with `out`, written there atomically."""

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
    except (OSError, subprocess.CalledProcessError):  # no git, or not a checkout
        return "unknown"
