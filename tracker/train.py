"""`motiongen train-tracker`: PPO (rsl_rl's OnPolicyRunner) on the batched G1 tracking environment.

Writes TensorBoard logs to the run folder `output_dir`, a safetensors checkpoint every `save_every` iterations
under <output_dir>/checkpoints/ckpt_<iteration>/ (the last few kept), and resumes from the latest one when
restarted with the same run folder (the resume rule of motiongen.core.training: a checkpoint of other networks or
observation sizes is an error). `max_steps` is the total number of PPO iterations; `--max-minutes` stops at the
first checkpoint after that much wall time. Config: `TrackerConfig` (the run keys of motiongen.core.training.RunConfig,
env: tracker.env.EnvConfig, ppo: rsl_rl's runner config) from the YAML file plus `key=value` /
`section.key=value` overrides; the old key names run_dir, iterations and ppo.save_interval are still read.
"""
from __future__ import annotations

import copy
import inspect
import json
import os
import shutil
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
import yaml
from rsl_rl.runners import OnPolicyRunner

from motiongen.core.errors import MotionGenError
from motiongen.core.io import trim_jsonl, write_atomic_dir, write_atomic_file
from motiongen.core.training import (
    RunConfig,
    TrainerCLI,
    check_same_model,
    deprecation_note,
    option,
    rename_keys,
    with_defaults,
)
from motiongen.core.robot import G1Kinematics, joint_mirror
from tracker.env import EnvConfig, TrackingEnv, build_sim_spec
from tracker.motion_lib import MotionLibrary, clips_from_split, mirror_clip
from tracker.policy import (
    CKPT_PREFIX,
    list_checkpoints,
    load_optimizer_state,
    load_run_state,
    load_tensors,
    save_checkpoint,
    sub_state,
)
from tracker.vecenv import RslVecEnv


@dataclass
class PPOConfig:
    """rsl_rl's OnPolicyRunner config. algorithm / actor / critic: `class_name` and that class's constructor
    arguments (checked against its signature when the config is loaded); sub-keys merge key by key."""

    num_steps_per_env: int = option(24, "environment steps per PPO iteration")
    obs_groups: dict = option({"actor": ["actor"], "critic": ["critic"]}, "observation sets of each model")
    logger: str = option("tensorboard", "rsl_rl logger")
    algorithm: dict = option({"class_name": "PPO", "num_learning_epochs": 5, "num_mini_batches": 4,
                              "clip_param": 0.2, "gamma": 0.99, "lam": 0.95, "value_loss_coef": 1.0,
                              "entropy_coef": 0.005, "learning_rate": 1.0e-3, "max_grad_norm": 1.0,
                              "schedule": "adaptive", "desired_kl": 0.01}, "rsl_rl algorithm and its arguments")
    actor: dict = option({"class_name": "MLPModel", "hidden_dims": [512, 256, 128], "activation": "elu",
                          "obs_normalization": True,
                          "distribution_cfg": {"class_name": "GaussianDistribution", "init_std": 1.0,
                                               "std_type": "scalar"}}, "rsl_rl actor model and its arguments")
    critic: dict = option({"class_name": "MLPModel", "hidden_dims": [512, 256, 128], "activation": "elu",
                           "obs_normalization": True}, "rsl_rl critic model and its arguments")


@dataclass
class TrackerConfig(with_defaults(
        RunConfig, output_dir=("runs/tracker", "run folder: checkpoints/, progress.jsonl, TensorBoard logs"),
        seed=(0, "environment, sampling and torch seed"), max_steps=(20000, "total PPO iterations"),
        save_every=(50, "iterations between checkpoints (rsl_rl's save_interval)"),
        resume=(True, "re-running resumes from the newest checkpoint; false (--fresh): a new run, refused when the "
                      "run folder already has checkpoints"))):
    corpus: str | None = option("data/corpus", "corpus folder (motiongen data build)")
    split: str = option("train", "corpus split the policy trains on")
    extra_corpora: list = option([], "more corpus folders whose `split` clips are added to the training clips "
                                     "(e.g. data/references from `motiongen references`: IK-retargeted references)")
    max_clips: int | None = option(None, "limit the clips (smoke runs)")
    # A specialist run (issue 25's walking pilot): only clips of these categories, in every training corpus.
    categories: list | None = option(None, "train only on clips of these categories (exact names, every corpus; "
                                           "None: all)")
    # Left-right mirror augmentation (issue 25): every training clip is added once more mirrored through the x-z
    # plane (joints by motiongen.core.robot.joint_mirror), so that left and right see the same motions.
    mirror: bool = option(False, "add the mirrored copy of every training clip")
    # Warm start (issue 25): a new run may start from another run's networks although the observation changed:
    # columns of observation terms both layouts name are copied, new terms start with zero input weights (the
    # policy acts as before until it learns to use them); the normalisers keep the source's statistics (capping their
    # sample count lets them follow the new data, which cost 12 points of scripted val in 300 iterations: issue 25).
    init_from: str | None = option(None, "checkpoint or run folder whose actor and critic start a new run (ignored "
                                         "when the run folder has a checkpoint to resume)")
    init_normalizer_count: int | None = option(None, "init_from: cap of the observation normalisers' sample count, so "
                                                     "that they follow the new data (None: the source's count kept)")
    eval_corpora: list = option([], "validation corpora, eval_clips of each (default: the training corpus only); "
                                    "each is logged on its own (val/<folder name>/...) and all together")
    keep_checkpoints: int = option(3, "newest checkpoints kept")
    torch_threads: int = option(1, "torch CPU threads")
    # The GPU backend (issue 26): env.stepper warp steps the physics on MuJoCo Warp, and PPO runs on `device`.
    # Under torchrun (WORLD_SIZE > 1) each process takes cuda:LOCAL_RANK for both and its own environment seed.
    device: str = option("cpu", "torch device of PPO: cpu, cuda or cuda:N (torchrun: cuda:LOCAL_RANK)")
    # Success on a fixed subset of val clips (from their first frame, no randomisation) at every eval_interval-th
    # iteration (0: off), logged in progress.jsonl and TensorBoard (Val/...).
    eval_interval: int = option(0, "iterations between validations on fixed val clips (0: off)")
    eval_split: str = option("val", "split of the validation clips")
    eval_clips: int = option(100, "validation clips")
    eval_categories: list | None = option(None, "validate only on clips of these categories (None: all)")
    # PPO's std grows where noise pays (stepping got easier with it), and then the deterministic mean the release
    # uses is not what training learned: bound it from given iterations on.
    std_schedule: list = option([], "[[iteration, max_std], ...]: from each iteration on, the actor's action std is "
                                    "bounded by max_std (the upper end of its distribution's std_range)")
    # An assistive-force curriculum (tracker.env.AssistConfig): the scale of a virtual pelvis force toward the
    # reference, linear between the given points and held after the last; validation runs without it.
    assist_schedule: list = option([], "[[iteration, scale], ...]: the assistive force's scale, linear in between "
                                       "(empty: no assist)")
    env: EnvConfig = option(EnvConfig, "the batched MuJoCo environment (tracker.env.EnvConfig)")
    ppo: PPOConfig = option(PPOConfig, "PPO (rsl_rl)")

    @classmethod
    def upgrade(cls, layers):
        """The key names before the shared run config: run_dir, iterations, ppo.save_interval."""
        layers = rename_keys(layers, {"run_dir": "output_dir", "iterations": "max_steps"})
        for layer, where in layers:
            ppo = layer.get("ppo") if isinstance(layer, dict) else None
            if isinstance(ppo, dict) and "save_interval" in ppo:
                if "save_every" in layer:
                    raise MotionGenError(f"{where}: ppo.save_interval and save_every are the same key: give "
                                         "save_every only")
                layer["save_every"] = ppo.pop("save_interval")
                deprecation_note(f"{where}: config key ppo.save_interval is now save_every")
        return layers


def _check_rsl_rl_arguments(cfg: dict, source: str) -> None:
    """ppo.algorithm / actor / critic: each key must be an argument of the rsl_rl class its class_name names."""

    from rsl_rl.utils import resolve_callable

    for name in ("algorithm", "actor", "critic"):
        sec = cfg["ppo"][name]
        try:
            params = inspect.signature(resolve_callable(sec["class_name"])).parameters
        except (KeyError, ValueError, TypeError, ImportError, AttributeError) as exc:  # missing or unknown class_name
            raise MotionGenError(f"{source}: ppo.{name}.class_name: {exc}") from exc
        if any(p.kind == p.VAR_KEYWORD for p in params.values()):
            continue
        allowed = ["class_name", *params, *(["share_cnn_encoders"] if name == "algorithm" else [])]
        bad = [k for k in sec if k not in allowed]
        if bad:
            raise MotionGenError(f"{source}: ppo.{name}: unknown keys {', '.join(bad)} "
                                 f"(allowed: {', '.join(allowed)})")


def build_motions(cfg: dict, split: str | None = None, max_clips: int | None = None,
                  categories=None) -> MotionLibrary:
    """The training library (split None: the corpus, its extra corpora, mirrored copies) or one split of the corpus
    (at most max_clips, only `categories` if given)."""
    from motiongen.data.schema import load_corpus

    model = build_sim_spec(cfg["env"]["sim_dt"]).compile()
    dd = load_corpus(cfg["corpus"])
    clips = clips_from_split(dd[split or cfg["split"]], max_clips=max_clips if split else cfg.get("max_clips"),
                             seed=cfg["seed"], source=Path(cfg["corpus"]).name,
                             categories=categories if split else cfg.get("categories"))
    if split is None:  # the training clips: the extra corpora come after the main one (their order is the run's)
        mirror = joint_mirror(model) if cfg.get("mirror") else None
        groups = [clips]
        for extra in cfg.get("extra_corpora") or []:
            if not Path(extra).exists():
                raise MotionGenError(f"extra corpus {extra} not found: build it first (data/references: "
                                     f"`motiongen references --out {extra}`; a real corpus: `motiongen data "
                                     "import-bvh`; see configs/tracker.yaml), or leave it out of extra_corpora")
            groups.append(clips_from_split(load_corpus(extra)[cfg["split"]], max_clips=cfg.get("max_clips"),
                                           seed=cfg["seed"], source=Path(extra).name,
                                           categories=cfg.get("categories")))
        # each corpus followed by its mirrored copy: a corpus added to extra_corpora later appends clips, which a
        # resumed run takes (tracker.env.TrackingEnv.set_run_state)
        clips = [c for g in groups for c in (g + [mirror_clip(x, *mirror) for x in g] if mirror else g)]
    return MotionLibrary.from_clips(clips, 1.0 / cfg["env"]["ctrl_dt"], G1Kinematics(model))


def build_eval_motions(cfg: dict) -> dict[str, MotionLibrary]:
    """The validation libraries: {name: library} of eval_clips clips of each eval_corpora folder's eval_split
    (default: the training corpus), never mirrored."""
    folders = cfg.get("eval_corpora") or [cfg["corpus"]]
    out = {}
    for folder in folders:
        if not Path(folder).exists():
            raise MotionGenError(f"validation corpus {folder} not found (eval_corpora)")
        out[Path(folder).name] = build_motions({**cfg, "corpus": folder}, split=cfg["eval_split"],
                                               max_clips=int(cfg["eval_clips"]),
                                               categories=cfg.get("eval_categories"))
    return out


def build_env(cfg: dict, num_envs: int | None = None, randomize: bool | None = None, split: str | None = None,
              seed: int | None = None) -> TrackingEnv:
    return TrackingEnv(cfg["env"], build_motions(cfg, split), num_envs=num_envs,
                       seed=cfg["seed"] if seed is None else seed, randomize=randomize)


def _model_config(config: dict) -> dict:
    """What the checkpointed networks depend on: the actor and critic configs and the observation/action sizes."""
    ppo = config.get("ppo") or {}
    actor = copy.deepcopy(ppo.get("actor"))
    if isinstance(actor, dict) and isinstance(actor.get("distribution_cfg"), dict):
        # the std bounds shape exploration, not the weights: a resumed run may tighten them
        actor["distribution_cfg"].pop("std_range", None)
    out = {"actor": actor, "critic": ppo.get("critic"), "obs_sizes": config.get("obs_sizes"),
           "num_actions": config.get("num_actions")}
    if config.get("obs_layout") is not None:  # recorded since the observation terms have names
        out["obs_layout"] = config["obs_layout"]
    return out


def _layout_columns(layout: list[dict], groups) -> dict[str, tuple[int, int]]:
    """{term name: (first column, size)} of the observation terms of `groups` in layout order."""
    out, col = {}, 0
    for d in layout:
        if d["group"] in groups:
            out[d["name"]] = (col, int(d["size"]))
            col += int(d["size"])
    return out


class _StopTraining(Exception):
    pass


def _clean_stale_writes(run_dir: Path) -> None:
    """Remove the temporary folders a run killed while writing a checkpoint leaves behind."""
    d = run_dir / "checkpoints"
    if d.is_dir():
        for p in d.iterdir():
            if p.name.startswith(f".{CKPT_PREFIX}") and (".tmp-" in p.name or ".old-" in p.name):
                shutil.rmtree(p, ignore_errors=True)


def assist_scale_at(schedule, iteration: int) -> float:
    """assist_schedule [[iteration, scale], ...] at `iteration`: linear between points, the end values outside."""
    if any(not isinstance(p, (list, tuple)) or len(p) != 2 for p in schedule):
        raise MotionGenError(f"assist_schedule: expected [[iteration, scale], ...], got {schedule}")
    pts = sorted((int(i), float(v)) for i, v in schedule)
    if any(v < 0 for _, v in pts):
        raise MotionGenError(f"assist_schedule: scales must be >= 0, got {schedule}")
    return float(np.interp(iteration, [i for i, _ in pts], [v for _, v in pts])) if pts else 0.0


class TrackerRunner(OnPolicyRunner):
    """OnPolicyRunner whose checkpoints are safetensors folders holding the whole run state (PPO models and
    optimiser through rsl_rl's own `PPO.save`/`PPO.load`, the environments' physics and episode state, the SMILE
    sampling state and the random generators), so a resumed run continues bit for bit as if never stopped."""

    def __init__(self, vec: RslVecEnv, cfg: dict, run_dir: Path, command: str, max_seconds: float | None = None):
        self.full_cfg, self.vec, self.run_dir, self.command = cfg, vec, run_dir, command
        self.max_seconds, self.t_start = max_seconds, time.time()
        super().__init__(vec, {**copy.deepcopy(cfg["ppo"]), "save_interval": int(cfg["save_every"])},
                         log_dir=str(run_dir), device=str(cfg.get("device") or "cpu"))
        self.val_motions = None
        if int(cfg.get("eval_interval") or 0) > 0:
            self.val_motions = build_eval_motions(cfg)
        self._std_hi = float(self.alg.actor.distribution.std_range[1])
        self.set_std_bound(0)
        self.set_assist(0)
        self.set_alg_iteration(0)
        self.iteration_callbacks.append(lambda runner, it, *_: runner.set_std_bound(it + 1))
        self.iteration_callbacks.append(lambda runner, it, *_: runner.set_assist(it + 1))
        self.iteration_callbacks.append(lambda runner, it, *_: runner.set_alg_iteration(it + 1))

    def set_alg_iteration(self, iteration: int) -> None:
        """An algorithm with a schedule of its own (tracker.distill.KickstartPPO) learns the iteration it is at."""
        if hasattr(self.alg, "set_iteration"):
            self.alg.set_iteration(iteration)

    def set_assist(self, iteration: int) -> float:
        """The assistive force's scale for the rollouts of `iteration` (assist_schedule; 0 without one)."""
        scale = assist_scale_at(self.full_cfg.get("assist_schedule") or [], iteration)
        self.vec.env.assist_scale = scale
        return scale

    def set_std_bound(self, iteration: int) -> float:
        """Bound the action std of the rollouts of `iteration` by std_schedule (else the actor's own std_range)."""
        hi = self._std_hi
        for start, bound in sorted(self.full_cfg.get("std_schedule") or []):
            if iteration >= int(start):
                hi = min(self._std_hi, float(bound))
        dist = self.alg.actor.distribution
        dist.std_range[1] = hi
        if hasattr(dist, "log_std_range"):
            dist.log_std_range[1] = float(np.log(hi))
        return hi

    def checkpoint_config(self) -> dict:
        obs = self.vec.env.observations()
        cfg = copy.deepcopy(self.full_cfg)
        # the std bound the next rollouts use (std_schedule's), so a loaded policy knows the std it was trained with
        if isinstance(cfg["ppo"]["actor"].get("distribution_cfg"), dict):
            cfg["ppo"]["actor"]["distribution_cfg"]["std_range"] = [float(x) for x in
                                                                     self.alg.actor.distribution.std_range]
        return {**cfg, "obs_sizes": {k: int(v.shape[1]) for k, v in obs.items()},
                "obs_layout": self.vec.env.observation_layout(), "num_actions": self.vec.num_actions}

    def validate(self) -> dict:
        """Success of the current (deterministic) policy on the fixed validation clips, from their first frame."""
        from tensordict import TensorDict

        from tracker.rollouts import category_table, run_clips

        actor = self.alg.get_policy()

        @torch.inference_mode()
        def policy(obs):
            a = torch.from_numpy(obs["actor"]).to(self.device)
            return actor(TensorDict({"actor": a}, batch_size=[a.shape[0]])).cpu().numpy()

        t = time.time()
        out, every = {}, []
        for name, motions in self.val_motions.items():
            results = run_clips(self.full_cfg["env"], motions, policy=policy)
            every += results
            table = category_table(results)
            if len(self.val_motions) > 1:
                out.update({f"val/{name}/success_{k}": table[k].get("success_rate") for k in ("non_jump", "all")})
                out[f"val/{name}/fall_rate"] = table["all"].get("fall_rate")
        table = category_table(every)
        out.update({f"val/success_{k}": table[k].get("success_rate") for k in ("non_jump", "jump", "all")})
        out["val/fall_rate"] = table["all"].get("fall_rate")
        out["val/mean_keypoint_error_m"] = table["all"].get("mean_keypoint_error")
        out["val/mean_keypoint_error_root_relative_m"] = table["all"].get("mean_keypoint_error_root_relative")
        out["val/seconds"] = time.time() - t
        return out

    def save(self, path: str, infos: dict | None = None) -> None:
        it = self.current_learning_iteration
        lb = self.logger.length_buffer
        rb = self.logger.step_buffers.get("Training/mean_reward", [])
        metrics = {"iteration": it, "samples": self.logger.tot_timesteps, "train_seconds": self.logger.tot_time,
                   "mean_episode_length": float(np.mean(lb)) if lb else None,
                   "mean_reward": float(np.mean(rb)) if rb else None, "assist_scale": self.vec.env.assist_scale,
                   **self.vec.last_sampling_log}
        every = int(self.full_cfg.get("eval_interval") or 0)
        if self.val_motions is not None and (it % every == 0 or it == int(self.full_cfg["max_steps"]) - 1):
            val = self.validate()
            metrics.update(val)
            if self.logger.writer is not None:
                for k, v in val.items():
                    if v is not None:
                        self.logger.writer.add_scalar(k.replace("val/", "Val/"), v, it)
        # The progress line goes first: a resume drops the lines past its checkpoint, so a kill between the two
        # can neither lose this line nor keep one for a checkpoint that was never written.
        with open(self.run_dir / "progress.jsonl", "a") as f:
            f.write(json.dumps({"time": time.time(), **metrics}) + "\n")
        saved = self.alg.save()
        env_arrays, env_meta = self.vec.env.get_run_state()
        run_state = {f"env.{k}": torch.from_numpy(v) for k, v in env_arrays.items()}
        run_state["torch_rng"] = torch.get_rng_state()
        state = {"iteration": it, "vec_steps": self.vec._steps, "env": env_meta,
                 "total_timesteps": self.logger.tot_timesteps, "total_time_s": self.logger.tot_time,
                 "metrics": metrics}
        out = self.run_dir / "checkpoints" / f"{CKPT_PREFIX}{it:06d}"
        save_checkpoint(out, self.checkpoint_config(), saved["actor_state_dict"], saved["critic_state_dict"],
                        saved["optimizer_state_dict"], run_state=run_state, trainer_state=state,
                        manifest={"command": self.command, "seed": self.full_cfg["seed"], "config": self.full_cfg,
                                  "metrics": metrics, "note": "training checkpoint (not an evaluated release)"})
        for old in list_checkpoints(self.run_dir)[:-int(self.full_cfg["keep_checkpoints"])]:
            shutil.rmtree(old, ignore_errors=True)
        if self.max_seconds is not None and time.time() - self.t_start > self.max_seconds:
            raise _StopTraining

    def init_from(self, source) -> Path:
        """Start this (new) run's actor and critic from the checkpoint or run folder `source` (see TrackerConfig
        init_from): weights mapped by observation term names; the optimiser starts fresh. -> the checkpoint used."""
        from tracker.policy import resolve_checkpoint

        ck = resolve_checkpoint(source)
        saved = json.loads((ck / "config.json").read_text())
        old_layout = saved.get("obs_layout")
        if old_layout is None:  # a checkpoint from before layouts were recorded: its env config's layout
            old_layout = TrackingEnv(saved["env"], self.vec.env.motions, num_envs=1, randomize=False).observation_layout()
        new_layout = self.vec.env.observation_layout()
        tensors = load_tensors(ck)
        cap = self.full_cfg["init_normalizer_count"]
        for net, groups in (("actor", ("actor",)), ("critic", ("actor", "critic"))):
            old_cols, new_cols = _layout_columns(old_layout, groups), _layout_columns(new_layout, groups)
            src = sub_state(tensors, net)
            if not src:
                raise MotionGenError(f"init_from {ck}: it has no {net} weights (a release folder has the actor only; "
                                     "use a training checkpoint, e.g. state/tracker)")
            model = getattr(self.alg, net)
            dst = {k: v.clone() for k, v in model.state_dict().items()}
            d_old = sum(n for _, n in old_cols.values())
            first = next(k for k, v in src.items() if v.ndim == 2 and v.shape[1] == d_old and k.endswith("weight"))
            for k, v in src.items():
                if k not in dst:
                    raise MotionGenError(f"init_from {ck}: {net}.{k} is not in the new network (another architecture)")
                if k == first or (v.ndim == 2 and v.shape[-1] == d_old and "normalizer" in k):
                    out = torch.zeros_like(dst[k]) if k == first else dst[k]
                    for name, (a, n) in new_cols.items():
                        if name in old_cols and old_cols[name][1] == n:
                            b = old_cols[name][0]
                            out[..., a:a + n] = v[..., b:b + n]
                    dst[k] = out
                elif k.endswith("normalizer.count"):
                    dst[k] = v if cap is None else torch.clamp(v, max=int(cap))
                elif v.shape != dst[k].shape:
                    raise MotionGenError(f"init_from {ck}: {net}.{k} has shape {tuple(v.shape)}, the new network "
                                         f"{tuple(dst[k].shape)} (another architecture)")
                else:
                    dst[k] = v
            model.load_state_dict(dst, strict=True)
        # per network: a term new to it (e.g. a critic term the actor now reads) starts at zero weight there
        added = [f"{net}.{name}" for net, groups in (("actor", ("actor",)), ("critic", ("actor", "critic")))
                 for name in _layout_columns(new_layout, groups) if name not in _layout_columns(old_layout, groups)]
        print(f"started from {ck}: observation terms carried over by name"
              + (f"; {', '.join(added)} start at zero weight" if added else ""), flush=True)
        return ck

    def resume(self) -> int | None:
        """Load the latest checkpoint of the run folder; -> its iteration, or None when there is none."""
        if self.gpu_global_rank == 0:  # the run folder is rank 0's
            _clean_stale_writes(self.run_dir)
        ck = list_checkpoints(self.run_dir)
        if not ck:
            return None
        last = ck[-1]
        saved = json.loads((last / "config.json").read_text())
        current = self.checkpoint_config()
        if saved.get("obs_layout") is None:  # a checkpoint from before the layout was recorded: sizes only
            current.pop("obs_layout")
        check_same_model(last, _model_config(saved), _model_config(current),
                         remedy="use another --output-dir, or delete its checkpoints/ to start over")
        tensors = load_tensors(last)
        loaded = {"actor_state_dict": sub_state(tensors, "actor"), "critic_state_dict": sub_state(tensors, "critic")}
        opt = load_optimizer_state(last)
        if opt is not None:
            loaded["optimizer_state_dict"] = opt
        try:
            self.alg.load(loaded, {"actor": True, "critic": True, "optimizer": opt is not None}, strict=True)
        except RuntimeError as exc:
            raise MotionGenError(f"{last}: weights do not match the config ({str(exc).splitlines()[0]})") from None
        st = json.loads((last / "trainer_state.json").read_text())
        run = load_run_state(last)
        if run is not None and self.gpu_global_rank == 0:  # other ranks keep their own (differently seeded) envs
            self.vec.env.set_run_state({k[4:]: v.numpy() for k, v in run.items() if k.startswith("env.")}, st["env"])
            torch.set_rng_state(run["torch_rng"])
            self.vec._steps = int(st["vec_steps"])
            self.vec._obs = self.vec.env.observations()
        self.logger.tot_timesteps = int(st.get("total_timesteps", 0))
        self.logger.tot_time = float(st.get("total_time_s", 0.0))
        self.current_learning_iteration = int(st["iteration"])
        self.set_std_bound(self.current_learning_iteration + 1)
        self.set_assist(self.current_learning_iteration + 1)
        self.set_alg_iteration(self.current_learning_iteration + 1)
        # The progress log keeps only what the resumed state has seen.
        if self.gpu_global_rank == 0:
            trim_jsonl(self.run_dir / "progress.jsonl", lambda rec: rec.get("iteration", -1) <= st["iteration"])
        return int(st["iteration"])


def distributed_config(cfg: dict) -> tuple[dict, int]:
    """Under torchrun (WORLD_SIZE > 1): `cfg` with PPO and the Warp physics on cuda:LOCAL_RANK, and the rank
    (its environments are seeded seed + rank, so the GPUs collect different episodes). -> (config, rank)."""
    world, rank = int(os.getenv("WORLD_SIZE", "1")), int(os.getenv("RANK", "0"))
    if world <= 1:
        return cfg, 0
    local = int(os.getenv("LOCAL_RANK", "0"))
    cfg = copy.deepcopy(cfg)
    cfg["device"] = f"cuda:{local}"  # rsl_rl's multi-GPU runner requires exactly this device
    if cfg["env"]["stepper"] == "warp":
        cfg["env"]["warp_device"] = f"cuda:{local}"
    return cfg, rank


def train(cfg: dict, run_dir=None, resume: bool | None = None, max_minutes: float | None = None,
          command: str = "") -> Path:
    """Train (or resume) per `cfg` (from load_config) in `run_dir` (default cfg output_dir); resume: default
    cfg's. Under torchrun, one process per GPU (see distributed_config)."""
    cfg, rank = distributed_config(cfg)
    dev = str(cfg.get("device") or "cpu")
    if dev.startswith("cuda") and not torch.cuda.is_available():
        raise MotionGenError(f"device {dev}: this torch ({torch.__version__}) sees no CUDA GPU; install a CUDA build "
                             "of torch on a GPU machine, or set device=cpu")
    if int(os.getenv("WORLD_SIZE", "1")) > 1 and max_minutes is not None:
        raise MotionGenError("--max-minutes is not supported under torchrun (rank 0 alone would stop)")
    torch.set_num_threads(int(cfg["torch_threads"]))
    torch.manual_seed(cfg["seed"] + rank)
    run_dir = Path(cfg["output_dir"] if run_dir is None else run_dir)
    resume = cfg["resume"] if resume is None else resume
    run_dir.mkdir(parents=True, exist_ok=True)
    if rank == 0:  # rsl_rl logs and saves on rank 0 only
        write_atomic_file(run_dir / "config.yaml", yaml.safe_dump(cfg, sort_keys=False))
    env = build_env(cfg, seed=cfg["seed"] + rank)
    vec = RslVecEnv(env, round_steps=cfg["ppo"]["num_steps_per_env"])
    runner = TrackerRunner(vec, cfg, run_dir, command, max_seconds=None if max_minutes is None else 60 * max_minutes)
    start = runner.resume() if resume else None
    if start is not None:
        print(f"resuming from iteration {start} ({run_dir})", flush=True)
    elif cfg.get("init_from"):
        runner.init_from(cfg["init_from"])
    done = 0 if runner.current_learning_iteration is None else runner.current_learning_iteration + 1
    remaining = int(cfg["max_steps"]) - done
    try:
        if remaining > 0:
            runner.learn(remaining)
    except _StopTraining:  # raised by save(), right after the checkpoint was written
        print(f"stopped at iteration {runner.current_learning_iteration}; checkpoint saved", flush=True)
    except KeyboardInterrupt:  # between checkpoints: the iterations since the last one are not kept
        last = list_checkpoints(run_dir)
        print(f"interrupted at iteration {runner.current_learning_iteration}; a resume continues from "
              f"{last[-1].name if last else 'the start'}", flush=True)
    finally:
        env.close()
    return run_dir


def copy_run_state(src, dst) -> Path:
    """Copy the latest checkpoint of a run folder `src` (or the checkpoint folder `src` itself) into
    dst/checkpoints/, with src's progress log, so that training in `dst` resumes exactly where `src` stopped."""
    from tracker.policy import resolve_checkpoint

    src, dst = Path(src), Path(dst)
    ck = resolve_checkpoint(src)
    if not (ck / "trainer_state.json").exists() or not (ck / "run_state.safetensors").exists():
        raise MotionGenError(f"{ck}: not a training checkpoint with its run state (a release folder cannot resume)")
    for old in list_checkpoints(dst):
        shutil.rmtree(old)  # the saved state replaces what was there
    write_atomic_dir(dst / "checkpoints" / ck.name, lambda tmp: shutil.copytree(ck, tmp, dirs_exist_ok=True))
    prog = (src if (src / "progress.jsonl").exists() else ck.parent.parent) / "progress.jsonl"
    if prog.exists():
        write_atomic_file(dst / "progress.jsonl", prog.read_text())
    return dst


def _run(cfg: dict, command: str, progress: bool, args) -> int:
    run_dir = cfg["output_dir"]
    if args.save_state:
        out = copy_run_state(run_dir, args.save_state)
        print(f"run state of {run_dir} copied to {out}")
        return 0
    if args.resume_from and not list_checkpoints(run_dir):
        copy_run_state(args.resume_from, run_dir)
        print(f"run folder {run_dir} started from the saved run state {args.resume_from}", flush=True)
    if not cfg["resume"] and Path(run_dir).exists() and list_checkpoints(run_dir):
        raise MotionGenError(f"{run_dir} already has checkpoints; pick another --output-dir or drop --fresh")
    train(cfg, run_dir, max_minutes=args.max_minutes, command=command)
    return 0


class _TrackerCLI(TrainerCLI):
    """train-tracker: the shared trainer arguments (the run keys are top-level keys here) plus its own."""

    def add_arguments(self, p) -> None:
        super().add_arguments(p)
        p.add_argument("--num-envs", type=int, default=None, help="parallel environments (config key env.num_envs)")
        p.add_argument("--max-minutes", type=float, default=None, help="stop at the first checkpoint after this long")
        p.add_argument("--resume-from", metavar="DIR", help="when the run folder has no checkpoint yet, start it "
                       "from this saved run state (e.g. state/tracker, committed at the end of a session) and go "
                       "on exactly")
        p.add_argument("--save-state", metavar="DIR", help="copy the run's latest checkpoint (the whole run state, "
                       "~5 MB) and its progress log to DIR, then exit (no training)")

    def load_config(self, path=None, overrides=None, extra: dict | None = None) -> dict:
        """configs/tracker*.yaml (optional) + `overrides` (["env.num_envs=64", ...] or a nested dict) + `extra` ->
        the full config dict (TrackerConfig's defaults filled in), rsl_rl's class arguments checked."""
        cfg = super().load_config(path, overrides, extra)
        _check_rsl_rl_arguments(cfg, str(path) if path is not None else "tracker config")
        return cfg

    def run(self, args) -> int:
        if args.num_envs is not None:
            args.overrides = [*(args.overrides or []), f"env.num_envs={args.num_envs}"]
        return super().run(args)


CLI = _TrackerCLI("train-tracker", TrackerConfig, ("corpus",), "env.num_envs=64 ppo.algorithm.learning_rate=5e-4",
                  _run, config_default="configs/tracker.yaml", section=None,
                  resume="Re-running the same command resumes from the run folder's newest checkpoint (a different "
                         "network or observation config there is an error).")
add_arguments, run, load_config = CLI.add_arguments, CLI.run, CLI.load_config  # the motiongen CLI's entry points
