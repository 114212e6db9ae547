"""Tracker checkpoints (safetensors folders) and the inference policy.

A checkpoint folder holds config.json (the full tracker config + observation sizes), model.safetensors
(actor.* and critic.* state dicts of rsl_rl's MLPModels, observation normalisers included), optional
optimizer.safetensors/optimizer.json (motiongen.core.training.save_optimizer) and trainer_state.json (for resuming),
and MANIFEST.json.
Everything is written to a temporary folder and renamed into place; loading never unpickles.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch
from safetensors import SafetensorError
from safetensors.torch import load_file, save_file

from motiongen.core.errors import MotionGenError
from motiongen.core.io import git_commit, write_atomic_dir
from motiongen.core.training import load_optimizer, save_optimizer

CKPT_PREFIX = "ckpt_"


def save_checkpoint(path, config: dict, actor_state: dict, critic_state: dict | None = None,
                    optimizer_state: dict | None = None, run_state: dict | None = None,
                    trainer_state: dict | None = None, manifest: dict | None = None) -> Path:
    """State dicts (as rsl_rl's `PPO.save()` returns them) -> a checkpoint folder, written atomically.
    run_state: tensors that resume a training exactly (environment state, random generator state)."""
    path = Path(path)

    def write(tmp: Path):
        tensors = {f"actor.{k}": v.detach().cpu().contiguous() for k, v in actor_state.items()}
        if critic_state is not None:
            tensors.update({f"critic.{k}": v.detach().cpu().contiguous() for k, v in critic_state.items()})
        save_file(tensors, tmp / "model.safetensors")
        (tmp / "config.json").write_text(json.dumps(config, indent=1, default=_json_default))
        if optimizer_state is not None:
            save_optimizer(tmp, optimizer_state)
        if run_state is not None:
            save_file({k: v.contiguous() for k, v in run_state.items()}, tmp / "run_state.safetensors")
        if trainer_state is not None:
            (tmp / "trainer_state.json").write_text(json.dumps(trainer_state, default=_json_default))
        man = {"git_commit": git_commit(), **(manifest or {})}
        (tmp / "MANIFEST.json").write_text(json.dumps(man, indent=1, default=_json_default))

    return write_atomic_dir(path, write)


def _json_default(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    raise TypeError(f"not JSON serialisable: {type(o)}")


def list_checkpoints(run_dir) -> list[Path]:
    d = Path(run_dir) / "checkpoints"
    if not d.is_dir():
        return []
    return sorted((p for p in d.iterdir() if p.is_dir() and p.name.startswith(CKPT_PREFIX)
                   and (p / "model.safetensors").exists()), key=lambda p: int(p.name[len(CKPT_PREFIX):]))


def resolve_checkpoint(path) -> Path:
    """A checkpoint folder, or a run folder (-> its latest checkpoint)."""
    path = Path(path)
    if (path / "model.safetensors").exists() and (path / "config.json").exists():
        return path
    ck = list_checkpoints(path)
    if ck:
        return ck[-1]
    raise MotionGenError(f"{path}: no tracker checkpoint (expected config.json + model.safetensors, "
                         "or a training run folder with checkpoints/)")


def load_tensors(ckpt: Path) -> dict:
    try:
        return load_file(str(ckpt / "model.safetensors"))
    except (SafetensorError, OSError) as exc:
        raise MotionGenError(f"{ckpt}: cannot read model.safetensors ({exc})") from exc


def load_run_state(ckpt: Path) -> dict | None:
    f = ckpt / "run_state.safetensors"
    return load_file(str(f)) if f.exists() else None


def load_optimizer_state(ckpt: Path) -> dict | None:
    """The optimizer state dict saved in `ckpt` (None if it has none)."""
    return load_optimizer(ckpt)


def sub_state(tensors: dict, prefix: str) -> dict:
    return {k[len(prefix) + 1:]: v for k, v in tensors.items() if k.startswith(prefix + ".")}


def build_models(config: dict, obs_sizes: dict, num_actions: int):
    """rsl_rl MLPModels for the actor (and critic) from the PPO config, with dummy observations of the right size."""
    from rsl_rl.utils import resolve_class
    from tensordict import TensorDict

    obs = TensorDict({k: torch.zeros(1, v) for k, v in obs_sizes.items()}, batch_size=[1])
    groups = {"actor": ["actor"], "critic": ["critic"]}
    ppo = config["ppo"]
    a_cls, a_cfg = resolve_class(ppo["actor"])
    c_cls, c_cfg = resolve_class(ppo["critic"])
    return a_cls(obs, groups, "actor", num_actions, **a_cfg), c_cls(obs, groups, "critic", 1, **c_cfg)


class TrackerPolicy:
    """Deterministic actor (normaliser + MLP mean) loaded from a checkpoint folder: obs (N, D) -> actions (N, 29)."""

    def __init__(self, config: dict, actor: torch.nn.Module, path: Path):
        self.config, self.actor, self.path = config, actor.eval(), path

    @classmethod
    def from_pretrained(cls, path) -> "TrackerPolicy":
        ckpt = resolve_checkpoint(path)
        try:
            config = json.loads((ckpt / "config.json").read_text())
            obs_sizes, num_actions = config["obs_sizes"], int(config["num_actions"])
        except (json.JSONDecodeError, KeyError) as exc:
            raise MotionGenError(f"{ckpt}: config.json is not a tracker config ({exc})") from None
        actor, _ = build_models(config, obs_sizes, num_actions)
        try:
            actor.load_state_dict(sub_state(load_tensors(ckpt), "actor"), strict=True)
        except RuntimeError as exc:
            raise MotionGenError(f"{ckpt}: weights do not match the config ({str(exc).splitlines()[0]})") from None
        return cls(config, actor, ckpt)

    def check_layout(self, layout: list[dict]) -> None:
        """The environment's observation layout (TrackingEnv.observation_layout) must be the one this policy was
        trained with (its config's obs_layout; a checkpoint from before layouts were recorded is not checked)."""
        trained = self.config.get("obs_layout")
        if trained is None:
            return

        def named(lay):
            return [(d["name"], d["group"], int(d["size"])) for d in lay]

        if named(trained) != named(layout):
            diff = next(f"{a} -> {b}" for a, b in zip(named(trained) + [None] * len(layout),
                                                       named(layout) + [None] * len(trained)) if a != b)
            raise MotionGenError(f"{self.path}: trained on another observation layout (first difference: {diff})")

    @torch.inference_mode()
    def __call__(self, obs: dict) -> np.ndarray:
        from tensordict import TensorDict

        a = torch.from_numpy(np.ascontiguousarray(obs["actor"]))
        return self.actor(TensorDict({"actor": a}, batch_size=[a.shape[0]])).numpy()

    def action_std(self) -> np.ndarray:
        """(29,) the std training sampled its actions with (the Gaussian's std, within its std_range)."""
        d = self.actor.distribution
        std = d.std_param if d.std_type == "scalar" else d.log_std_param.exp()
        lo, hi = d.std_range
        return std.detach().clamp(lo, hi).numpy().astype(np.float64)

    def sampling(self, seed: int = 0):
        """A diagnostic policy that samples actions as training does (mean + std * noise, seeded), to measure how
        much of what training saw depends on the exploration noise; the release policy is the deterministic mean."""
        rng, std = np.random.default_rng(seed), self.action_std()

        def act(obs: dict) -> np.ndarray:
            a = self(obs)
            return a + std * rng.standard_normal(a.shape)
        return act


def export_policy(ckpt, out, metrics: dict, command: str = "") -> Path:
    """Write the release folder (config.json, actor-only model.safetensors, MANIFEST.json with the measured metrics)."""
    ckpt = resolve_checkpoint(ckpt)
    config = json.loads((ckpt / "config.json").read_text())
    actor, _ = build_models(config, config["obs_sizes"], int(config["num_actions"]))
    actor.load_state_dict(sub_state(load_tensors(ckpt), "actor"))
    src = json.loads((ckpt / "MANIFEST.json").read_text()) if (ckpt / "MANIFEST.json").exists() else {}
    trainer = json.loads((ckpt / "trainer_state.json").read_text()) if (ckpt / "trainer_state.json").exists() else {}
    return save_checkpoint(out, config, actor.state_dict(), manifest={
        "command": command, "source_checkpoint": str(ckpt), "training_command": src.get("command"),
        "seed": config.get("seed"), "config": config, "training": trainer.get("metrics"),
        "total_timesteps": trainer.get("total_timesteps"), "metrics": metrics})
