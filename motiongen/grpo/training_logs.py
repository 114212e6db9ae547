"""A GRPO run's logs and checkpoints (grpo_finetune.py): reading `log.jsonl`, detecting the reward-hacking surge
of Humanoid-R0 §4.3, telling complete checkpoints from cut ones, and plotting curves.

The paper observes that rewards first rise gently and then surge while KL to the reference and the completion
length jump: the model has found a shortcut. `detect_surge` finds the first step where the total reward jumps
far above its recent trend *and* KL or length jumps with it; `checkpoint_before` names the last checkpoint saved
before that step.

`checkpoint_complete` / `last_complete_checkpoint` tell a whole `checkpoint-N` folder from one cut short by a kill
(or one half deleted by checkpoint rotation).
"""
from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np


def read_jsonl(path: str | Path) -> list[dict]:
    rows = []
    p = Path(path)
    if not p.exists():
        return rows
    for line in p.read_text().splitlines():
        line = line.strip()
        if line:
            try:
                rows.append(json.loads(line))
            except json.JSONDecodeError:
                continue  # a line cut by a crash
    return rows


def series(rows: list[dict], key: str) -> tuple[np.ndarray, np.ndarray]:
    steps = [r["step"] for r in rows if key in r and r.get(key) is not None]
    vals = [r[key] for r in rows if key in r and r.get(key) is not None]
    return np.asarray(steps, dtype=np.int64), np.asarray(vals, dtype=np.float64)


@dataclass
class Surge:
    step: int | None
    reason: str


def _jump_score(x: np.ndarray, window: int) -> np.ndarray:
    """How many robust standard deviations each value sits above the median of the preceding window."""
    out = np.zeros(len(x))
    for i in range(window, len(x)):
        past = x[i - window:i]
        med = np.median(past)
        mad = np.median(np.abs(past - med)) * 1.4826 + 1e-8
        out[i] = (x[i] - med) / mad
    return out


def detect_surge(rows: list[dict], reward_key: str = "reward", kl_key: str = "kl",
                 length_key: str = "completions/mean_length", window: int = 10, z: float = 6.0,
                 persist: int = 3) -> Surge:
    """First step where the reward stays > z robust sigmas above its trailing median for `persist` logged steps
    while KL or completion length also jumps (|z| > z/2). Returns Surge(None, ...) when there is none."""
    s_r, r = series(rows, reward_key)
    if len(r) < window + persist:
        return Surge(None, f"too few logged steps ({len(r)}) to judge")
    jr = _jump_score(r, window)
    side = {}
    for key in (kl_key, length_key):
        s_k, k = series(rows, key)
        if len(k) == len(r):
            side[key] = np.abs(_jump_score(k, window))
    for i in range(window, len(r) - persist + 1):
        if np.all(jr[i:i + persist] > z):
            partners = [key for key, js in side.items() if np.any(js[i:i + persist] > z / 2)]
            if partners or not side:
                return Surge(int(s_r[i]), f"reward jumped {jr[i]:.1f} sigma at step {s_r[i]} with {', '.join(partners) or 'no side metric logged'}")
    return Surge(None, "no surge found")


def _safetensors_complete(path: Path) -> bool:
    """The file holds its whole safetensors header and every byte the header points to (no tensor is read)."""
    try:
        size = path.stat().st_size
        with path.open("rb") as f:
            head = f.read(8)
            if len(head) < 8:
                return False
            n = int.from_bytes(head, "little")
            if n > size - 8:
                return False
            header = json.loads(f.read(n))
        ends = [int(v["data_offsets"][1]) for k, v in header.items() if k != "__metadata__"]
        return size == 8 + n + max(ends, default=0)
    except (OSError, ValueError, KeyError, TypeError, IndexError, AttributeError):
        return False


# weights a checkpoint folder may hold: ours (safetensors, full model or LoRA adapter), else formats written by
# DeepSpeed / FSDP / older transformers, which are taken on trust
_WEIGHTS = ("model.safetensors", "adapter_model.safetensors", "model.safetensors.index.json")
_OTHER_WEIGHTS = ("pytorch_model*", "adapter_model.bin", "global_step*")


def checkpoint_complete(path: str | Path) -> bool:
    """Whether `path` is a whole Trainer checkpoint: `trainer_state.json` (written last) parses and names the
    folder's step, every JSON file parses, a weights file is there, and every safetensors file is whole."""
    p = Path(path)
    m = re.fullmatch(r"checkpoint-(\d+)", p.name)
    if not m or not p.is_dir():
        return False
    try:
        state = json.loads((p / "trainer_state.json").read_text())
        if int(state.get("global_step", -1)) != int(m.group(1)):
            return False
        for j in p.glob("*.json"):
            json.loads(j.read_text())
    except (OSError, ValueError, TypeError, AttributeError):
        return False
    if not any((p / n).is_file() for n in _WEIGHTS) and not any(any(p.glob(g)) for g in _OTHER_WEIGHTS):
        return False
    return all(_safetensors_complete(f) for f in p.glob("*.safetensors"))


def _checkpoints(output_dir: str | Path) -> list[tuple[int, Path]]:
    ckpts = []
    for p in Path(output_dir).glob("checkpoint-*"):
        m = re.fullmatch(r"checkpoint-(\d+)", p.name)
        if m and p.is_dir():
            ckpts.append((int(m.group(1)), p))
    return sorted(ckpts)


def last_complete_checkpoint(output_dir: str | Path) -> Path | None:
    """The `checkpoint-N` folder with the largest N that is complete (see `checkpoint_complete`), or None."""
    for _, p in reversed(_checkpoints(output_dir)):
        if checkpoint_complete(p):
            return p
    return None


def checkpoint_before(output_dir: str | Path, step: int | None, complete_only: bool = False) -> Path | None:
    """The last `checkpoint-N` folder with N < step (or the last one at all when step is None); with
    `complete_only`, only folders that pass `checkpoint_complete` count."""
    ckpts = [c for c in _checkpoints(output_dir) if not complete_only or checkpoint_complete(c[1])]
    if step is not None:
        ckpts = [c for c in ckpts if c[0] < step]
    return ckpts[-1][1] if ckpts else None


def _running_mean(v: np.ndarray, k: int) -> np.ndarray:
    """Centred moving average whose window shrinks at the ends (no zero-padding dips at the edges)."""
    c = np.concatenate([[0.0], np.cumsum(v)])
    i = np.arange(len(v))
    lo, hi = np.clip(i - k // 2, 0, len(v)), np.clip(i + k - k // 2, 0, len(v))
    return (c[hi] - c[lo]) / (hi - lo)


def plot_curves(rows: list[dict], keys: list[str], out: str | Path, title: str = "", mark_step: int | None = None) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    keys = [k for k in keys if len(series(rows, k)[0])]
    n = max(len(keys), 1)
    cols = min(n, 3)
    rows_n = int(np.ceil(n / cols))
    fig, axes = plt.subplots(rows_n, cols, figsize=(4.2 * cols, 2.8 * rows_n), squeeze=False)
    for ax, key in zip(axes.flat, keys):
        s, v = series(rows, key)
        ax.plot(s, v, lw=0.8, alpha=0.5)
        if len(v) >= 5:
            ax.plot(s, _running_mean(v, max(len(v) // 20, 1)), lw=1.6)
        if mark_step is not None:
            ax.axvline(mark_step, color="r", ls="--", lw=1)
        ax.set_title(key, fontsize=9)
        ax.set_xlabel("step", fontsize=8)
        ax.tick_params(labelsize=7)
    for ax in list(axes.flat)[len(keys):]:
        ax.axis("off")
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    out = Path(out)
    tmp = out.with_name(out.name + ".tmp.png")
    fig.savefig(tmp, dpi=90)
    plt.close(fig)
    tmp.replace(out)
    return out
