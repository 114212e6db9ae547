"""GRPO's kill-safe checkpoints: each `checkpoint-N` is written into `.checkpoint-N.partial/` and renamed into place
when whole (`publish_checkpoint`), so a checkpoint folder is either complete or absent; what killed runs left is
cleaned up (`clean_leftovers`). The optimizer state is motiongen.core.training's (optimizer.safetensors +
optimizer.json), the LR scheduler's a JSON file, TRL's buffered completions (a checkpoint inside a generation
block) a safetensors file: nothing is pickled."""
from __future__ import annotations

import json
import shutil
from pathlib import Path

from motiongen.core.io import recover_atomic_dir

EXTRA_STATE = "motiongen_state.json"  # our own counters, saved in each checkpoint folder
OPTIMIZER_ST, SCHEDULER_JSON = "optimizer.safetensors", "scheduler.json"


def staging_dir(run_dir: Path, step: int) -> Path:
    return Path(run_dir) / f".checkpoint-{step}.partial"


def publish_checkpoint(staging: Path, final: Path) -> Path:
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


def clean_leftovers(out: Path) -> None:
    """Undo what killed runs left: checkpoint staging folders (half-written, or parked incomplete ones) are removed;
    around final/ and best/, a folder parked by a kill between write_atomic_dir's two renames is put back and
    half-written temp folders are removed."""
    for pattern in (".checkpoint-*.partial", ".checkpoint-*.old"):
        for p in out.glob(pattern):
            shutil.rmtree(p, ignore_errors=True) if p.is_dir() else p.unlink(missing_ok=True)
    for name in ("final", "best"):
        recover_atomic_dir(out / name)


def to_json(obj):
    """JSON-ready copy of a state dict's non-tensor part; tuples are tagged so they come back as tuples."""
    if isinstance(obj, tuple):
        return {"__tuple__": [to_json(x) for x in obj]}
    if isinstance(obj, list):
        return [to_json(x) for x in obj]
    if isinstance(obj, dict):
        if not all(isinstance(k, str) for k in obj):
            raise TypeError("non-string key")
        return {k: to_json(v) for k, v in obj.items()}
    if obj is None or isinstance(obj, (bool, int, float, str)):
        return obj
    raise TypeError(f"{type(obj).__name__} is not JSON")


def from_json(obj):
    if isinstance(obj, list):
        return [from_json(x) for x in obj]
    if isinstance(obj, dict):
        if set(obj) == {"__tuple__"}:
            return tuple(from_json(x) for x in obj["__tuple__"])
        return {k: from_json(v) for k, v in obj.items()}
    return obj


def legacy_optimizer_state(path) -> dict:
    """The optimizer state of a checkpoint written before GRPO used motiongen.core.training.save_optimizer (one
    safetensors file with the JSON parts in its metadata, format motiongen.optimizer/1)."""
    from safetensors import safe_open

    with safe_open(str(path), framework="pt", device="cpu") as f:
        meta = f.metadata()
        state: dict = {int(i): {} for i in json.loads(meta["state_ids"])}
        for key in f.keys():
            _, pid, name = key.split(".", 2)
            state[int(pid)][name] = f.get_tensor(key)
    for pid, d in json.loads(meta["other_state"]).items():
        state[int(pid)].update(from_json(d))
    return {"state": state, "param_groups": from_json(json.loads(meta["param_groups"]))}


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
