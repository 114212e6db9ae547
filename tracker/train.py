"""`motiongen train-tracker`: PPO (rsl_rl's OnPolicyRunner) on the batched G1 tracking environment.

Writes TensorBoard logs to the run folder, a safetensors checkpoint every `save_interval` iterations under
run_dir/checkpoints/ckpt_<iteration>/ (the last few kept), and resumes from the latest one when restarted with
the same run folder. `--max-minutes` stops at the first checkpoint after that much wall time.
"""
from __future__ import annotations

import copy
import json
import os
import shutil
import sys
import time
from pathlib import Path

import numpy as np
import torch
import yaml
from rsl_rl.runners import OnPolicyRunner

from motiongen.errors import MotionGenError
from tracker.env import DEFAULT_ENV_CONFIG, TrackingEnv, build_sim_spec, merge_config
from tracker.motion_lib import MotionLibrary, clips_from_split
from tracker.policy import (CKPT_PREFIX, list_checkpoints, load_optimizer_state, load_tensors, save_checkpoint,
                            sub_state)
from tracker.vecenv import RslVecEnv

DEFAULT_CONFIG: dict = {
    "seed": 0,
    "corpus": "data/corpus",
    "split": "train",
    "max_clips": None,
    "run_dir": "runs/tracker",
    "iterations": 20000,
    "keep_checkpoints": 3,
    "torch_threads": 1,
    "env": DEFAULT_ENV_CONFIG,
    "ppo": {
        "num_steps_per_env": 24,
        "save_interval": 50,
        "obs_groups": {"actor": ["actor"], "critic": ["critic"]},
        "logger": "tensorboard",
        "algorithm": {"class_name": "PPO", "num_learning_epochs": 5, "num_mini_batches": 4, "clip_param": 0.2,
                      "gamma": 0.99, "lam": 0.95, "value_loss_coef": 1.0, "entropy_coef": 0.005,
                      "learning_rate": 1.0e-3, "max_grad_norm": 1.0, "schedule": "adaptive", "desired_kl": 0.01},
        "actor": {"class_name": "MLPModel", "hidden_dims": [512, 256, 128], "activation": "elu",
                  "obs_normalization": True,
                  "distribution_cfg": {"class_name": "GaussianDistribution", "init_std": 1.0, "std_type": "scalar"}},
        "critic": {"class_name": "MLPModel", "hidden_dims": [512, 256, 128], "activation": "elu",
                   "obs_normalization": True},
    },
}


def load_config(path=None, overrides: dict | None = None) -> dict:
    cfg = copy.deepcopy(DEFAULT_CONFIG)
    if path is not None:
        path = Path(path)
        if not path.exists():
            raise MotionGenError(f"{path}: config not found")
        try:
            cfg = merge_config(cfg, yaml.safe_load(path.read_text()) or {})
        except yaml.YAMLError as exc:
            raise MotionGenError(f"{path}: invalid YAML ({exc})") from None
    return merge_config(cfg, overrides)


def build_env(cfg: dict, num_envs: int | None = None, randomize: bool | None = None, split: str | None = None,
              seed: int | None = None) -> TrackingEnv:
    from motiongen.data.schema import load_corpus
    from motiongen.robot import G1Kinematics

    dd = load_corpus(cfg["corpus"])
    clips = clips_from_split(dd[split or cfg["split"]], max_clips=cfg.get("max_clips"), seed=cfg["seed"])
    kin = G1Kinematics(build_sim_spec(cfg["env"]["sim_dt"]).compile())
    motions = MotionLibrary.from_clips(clips, 1.0 / cfg["env"]["ctrl_dt"], kin)
    return TrackingEnv(cfg["env"], motions, num_envs=num_envs, seed=cfg["seed"] if seed is None else seed,
                       randomize=randomize)


class _StopTraining(Exception):
    pass


class TrackerRunner(OnPolicyRunner):
    """OnPolicyRunner whose checkpoints are safetensors folders (with the SMILE sampling state) instead of pickles."""

    def __init__(self, vec: RslVecEnv, cfg: dict, run_dir: Path, command: str, max_seconds: float | None = None):
        self.full_cfg, self.vec, self.run_dir, self.command = cfg, vec, run_dir, command
        self.max_seconds, self.t_start = max_seconds, time.time()
        super().__init__(vec, copy.deepcopy(cfg["ppo"]), log_dir=str(run_dir), device="cpu")

    def checkpoint_config(self) -> dict:
        obs = self.vec.env.observations()
        return {**self.full_cfg, "obs_sizes": {k: int(v.shape[1]) for k, v in obs.items()},
                "num_actions": self.vec.num_actions}

    def save(self, path: str, infos: dict | None = None) -> None:
        it = self.current_learning_iteration
        lb, rb = self.logger.lenbuffer, self.logger.rewbuffer
        metrics = {"iteration": it, "mean_episode_length": float(np.mean(lb)) if lb else None,
                   "mean_reward": float(np.mean(rb)) if rb else None, **self.vec.last_sampling_log}
        state = {"iteration": it, "rho": self.vec.env.rho, "total_timesteps": self.logger.tot_timesteps,
                 "total_time_s": self.logger.tot_time, "metrics": metrics}
        out = self.run_dir / "checkpoints" / f"{CKPT_PREFIX}{it:06d}"
        save_checkpoint(out, self.checkpoint_config(), self.alg._raw_actor, self.alg._raw_critic, self.alg.optimizer,
                        trainer_state=state, manifest={"command": self.command, "seed": self.full_cfg["seed"],
                                                       "config": self.full_cfg, "metrics": metrics,
                                                       "note": "training checkpoint (not an evaluated release)"})
        with open(self.run_dir / "progress.jsonl", "a") as f:
            f.write(json.dumps({"time": time.time(), **metrics}) + "\n")
        for old in list_checkpoints(self.run_dir)[:-int(self.full_cfg["keep_checkpoints"])]:
            shutil.rmtree(old, ignore_errors=True)
        if self.max_seconds is not None and time.time() - self.t_start > self.max_seconds:
            raise _StopTraining

    def resume(self) -> int | None:
        ck = list_checkpoints(self.run_dir)
        if not ck:
            return None
        last = ck[-1]
        tensors = load_tensors(last)
        self.alg._raw_actor.load_state_dict(sub_state(tensors, "actor"))
        self.alg._raw_critic.load_state_dict(sub_state(tensors, "critic"))
        opt = load_optimizer_state(last)
        if opt is not None:
            self.alg.optimizer.load_state_dict(opt)
            self.alg.learning_rate = self.alg.optimizer.param_groups[0]["lr"]
        st = json.loads((last / "trainer_state.json").read_text())
        rho = np.asarray(st["rho"], dtype=np.float64)
        if rho.shape == self.vec.env.rho.shape:
            self.vec.env.rho[:] = rho
        self.current_learning_iteration = int(st["iteration"]) + 1
        return int(st["iteration"])


def train(cfg: dict, run_dir, resume: bool = True, max_minutes: float | None = None, command: str = "") -> Path:
    torch.set_num_threads(int(cfg["torch_threads"]))
    torch.manual_seed(cfg["seed"])
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "config.yaml").write_text(yaml.safe_dump(cfg, sort_keys=False))
    env = build_env(cfg)
    vec = RslVecEnv(env, round_steps=cfg["ppo"]["num_steps_per_env"])
    runner = TrackerRunner(vec, cfg, run_dir, command, max_seconds=None if max_minutes is None else 60 * max_minutes)
    start = runner.resume() if resume else None
    if start is not None:
        print(f"resuming from iteration {start} ({run_dir})", flush=True)
    remaining = int(cfg["iterations"]) - runner.current_learning_iteration
    try:
        if remaining > 0:
            runner.learn(remaining)
    except (_StopTraining, KeyboardInterrupt):
        print(f"stopped at iteration {runner.current_learning_iteration}; checkpoint saved", flush=True)
        if runner.logger.writer is not None:
            runner.logger.stop_logging_writer()
    finally:
        env.close()
    return run_dir


def add_arguments(p):
    p.add_argument("--config", default="configs/tracker.yaml", help="tracker YAML config (default %(default)s)")
    p.add_argument("--run-dir", default=None, help="output/resume folder (default: run_dir from the config)")
    p.add_argument("--corpus", default=None, help="corpus folder (default: from the config)")
    p.add_argument("--iterations", type=int, default=None, help="total PPO iterations (default: from the config)")
    p.add_argument("--num-envs", type=int, default=None, help="parallel environments (default: from the config)")
    p.add_argument("--max-minutes", type=float, default=None, help="stop at the first checkpoint after this long")
    p.add_argument("--no-resume", action="store_true", help="start fresh even if the run folder has checkpoints")


def run(args) -> int:
    over: dict = {}
    if args.corpus:
        over["corpus"] = args.corpus
    if args.iterations is not None:
        over["iterations"] = args.iterations
    if args.num_envs is not None:
        over["env"] = {"num_envs": args.num_envs}
    cfg = load_config(args.config, over)
    run_dir = args.run_dir or cfg["run_dir"]
    if args.no_resume and Path(run_dir).exists() and list_checkpoints(run_dir):
        raise MotionGenError(f"{run_dir} already has checkpoints; pick another --run-dir or drop --no-resume")
    train(cfg, run_dir, resume=not args.no_resume, max_minutes=args.max_minutes,
          command="motiongen train-tracker " + " ".join(sys.argv[2:]))
    return 0
