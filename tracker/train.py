"""`motiongen train-tracker`: PPO (rsl_rl's OnPolicyRunner) on the batched G1 tracking environment.

Writes TensorBoard logs to the run folder, a safetensors checkpoint every `save_interval` iterations under
run_dir/checkpoints/ckpt_<iteration>/ (the last few kept), and resumes from the latest one when restarted with
the same run folder. `--max-minutes` stops at the first checkpoint after that much wall time.
"""
from __future__ import annotations

import copy
import json
import shutil
import sys
import time
from pathlib import Path

import numpy as np
import torch
import yaml
from rsl_rl.runners import OnPolicyRunner

from motiongen.errors import MotionGenError
from motiongen.io import trim_jsonl, write_atomic_dir, write_atomic_file
from tracker.env import DEFAULT_ENV_CONFIG, TrackingEnv, build_sim_spec, merge_config
from tracker.motion_lib import MotionLibrary, clips_from_split
from tracker.policy import (CKPT_PREFIX, list_checkpoints, load_optimizer_state, load_run_state, load_tensors,
                            save_checkpoint, sub_state)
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
    # Success on a fixed subset of val clips (from their first frame, no randomisation) at every eval_interval-th
    # iteration (0: off), logged in progress.jsonl and TensorBoard (Val/...).
    "eval_interval": 0,
    "eval_split": "val",
    "eval_clips": 100,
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


def build_motions(cfg: dict, split: str | None = None, max_clips: int | None = None) -> MotionLibrary:
    from motiongen.data.schema import load_corpus
    from motiongen.robot import G1Kinematics

    dd = load_corpus(cfg["corpus"])
    clips = clips_from_split(dd[split or cfg["split"]], max_clips=max_clips if split else cfg.get("max_clips"),
                             seed=cfg["seed"])
    kin = G1Kinematics(build_sim_spec(cfg["env"]["sim_dt"]).compile())
    return MotionLibrary.from_clips(clips, 1.0 / cfg["env"]["ctrl_dt"], kin)


def build_env(cfg: dict, num_envs: int | None = None, randomize: bool | None = None, split: str | None = None,
              seed: int | None = None) -> TrackingEnv:
    return TrackingEnv(cfg["env"], build_motions(cfg, split), num_envs=num_envs,
                       seed=cfg["seed"] if seed is None else seed, randomize=randomize)


class _StopTraining(Exception):
    pass


def _clean_stale_writes(run_dir: Path) -> None:
    """Remove the temporary folders a run killed while writing a checkpoint leaves behind."""
    d = run_dir / "checkpoints"
    if d.is_dir():
        for p in d.iterdir():
            if p.name.startswith(f".{CKPT_PREFIX}") and (".tmp-" in p.name or ".old-" in p.name):
                shutil.rmtree(p, ignore_errors=True)


class TrackerRunner(OnPolicyRunner):
    """OnPolicyRunner whose checkpoints are safetensors folders holding the whole run state (PPO models and
    optimiser through rsl_rl's own `PPO.save`/`PPO.load`, the environments' physics and episode state, the SMILE
    sampling state and the random generators), so a resumed run continues bit for bit as if never stopped."""

    def __init__(self, vec: RslVecEnv, cfg: dict, run_dir: Path, command: str, max_seconds: float | None = None):
        self.full_cfg, self.vec, self.run_dir, self.command = cfg, vec, run_dir, command
        self.max_seconds, self.t_start = max_seconds, time.time()
        super().__init__(vec, copy.deepcopy(cfg["ppo"]), log_dir=str(run_dir), device="cpu")
        self.val_motions = None
        if int(cfg.get("eval_interval") or 0) > 0:
            self.val_motions = build_motions(cfg, split=cfg["eval_split"], max_clips=int(cfg["eval_clips"]))

    def checkpoint_config(self) -> dict:
        obs = self.vec.env.observations()
        return {**self.full_cfg, "obs_sizes": {k: int(v.shape[1]) for k, v in obs.items()},
                "num_actions": self.vec.num_actions}

    def validate(self) -> dict:
        """Success of the current (deterministic) policy on the fixed validation clips, from their first frame."""
        from tensordict import TensorDict

        from tracker.evaluate import category_table, run_clips

        actor = self.alg.get_policy()

        @torch.inference_mode()
        def policy(obs):
            a = torch.from_numpy(obs["actor"])
            return actor(TensorDict({"actor": a}, batch_size=[a.shape[0]])).numpy()

        t = time.time()
        table = category_table(run_clips(self.full_cfg["env"], self.val_motions, policy=policy))
        out = {f"val/success_{k}": table[k].get("success_rate") for k in ("non_jump", "jump", "all")}
        out["val/mean_keypoint_error_m"] = table["all"].get("mean_keypoint_error")
        out["val/seconds"] = time.time() - t
        return out

    def save(self, path: str, infos: dict | None = None) -> None:
        it = self.current_learning_iteration
        lb = self.logger.length_buffer
        rb = self.logger.step_buffers.get("Training/mean_reward", [])
        metrics = {"iteration": it, "samples": self.logger.tot_timesteps, "train_seconds": self.logger.tot_time,
                   "mean_episode_length": float(np.mean(lb)) if lb else None,
                   "mean_reward": float(np.mean(rb)) if rb else None, **self.vec.last_sampling_log}
        every = int(self.full_cfg.get("eval_interval") or 0)
        if self.val_motions is not None and (it % every == 0 or it == int(self.full_cfg["iterations"]) - 1):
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

    def resume(self) -> int | None:
        """Load the latest checkpoint of the run folder; -> its iteration, or None when there is none."""
        _clean_stale_writes(self.run_dir)
        ck = list_checkpoints(self.run_dir)
        if not ck:
            return None
        last = ck[-1]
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
        if run is not None:
            self.vec.env.set_run_state({k[4:]: v.numpy() for k, v in run.items() if k.startswith("env.")}, st["env"])
            torch.set_rng_state(run["torch_rng"])
            self.vec._steps = int(st["vec_steps"])
            self.vec._obs = self.vec.env.observations()
        self.logger.tot_timesteps = int(st.get("total_timesteps", 0))
        self.logger.tot_time = float(st.get("total_time_s", 0.0))
        self.current_learning_iteration = int(st["iteration"])
        # The progress log keeps only what the resumed state has seen.
        trim_jsonl(self.run_dir / "progress.jsonl", lambda rec: rec.get("iteration", -1) <= st["iteration"])
        return int(st["iteration"])


def train(cfg: dict, run_dir, resume: bool = True, max_minutes: float | None = None, command: str = "") -> Path:
    torch.set_num_threads(int(cfg["torch_threads"]))
    torch.manual_seed(cfg["seed"])
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    write_atomic_file(run_dir / "config.yaml", yaml.safe_dump(cfg, sort_keys=False))
    env = build_env(cfg)
    vec = RslVecEnv(env, round_steps=cfg["ppo"]["num_steps_per_env"])
    runner = TrackerRunner(vec, cfg, run_dir, command, max_seconds=None if max_minutes is None else 60 * max_minutes)
    start = runner.resume() if resume else None
    if start is not None:
        print(f"resuming from iteration {start} ({run_dir})", flush=True)
    done = 0 if runner.current_learning_iteration is None else runner.current_learning_iteration + 1
    remaining = int(cfg["iterations"]) - done
    try:
        if remaining > 0:
            runner.learn(remaining)
    except (_StopTraining, KeyboardInterrupt):
        print(f"stopped at iteration {runner.current_learning_iteration}; checkpoint saved", flush=True)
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


def add_arguments(p):
    p.add_argument("--config", default="configs/tracker.yaml", help="tracker YAML config (default %(default)s)")
    p.add_argument("--run-dir", default=None, help="output/resume folder (default: run_dir from the config)")
    p.add_argument("--corpus", default=None, help="corpus folder (default: from the config)")
    p.add_argument("--iterations", type=int, default=None, help="total PPO iterations (default: from the config)")
    p.add_argument("--num-envs", type=int, default=None, help="parallel environments (default: from the config)")
    p.add_argument("--max-minutes", type=float, default=None, help="stop at the first checkpoint after this long")
    p.add_argument("--no-resume", action="store_true", help="start fresh even if the run folder has checkpoints")
    p.add_argument("--resume-from", metavar="DIR", help="when the run folder has no checkpoint yet, start it from "
                   "this saved run state (e.g. state/tracker, committed at the end of a session) and go on exactly")
    p.add_argument("--save-state", metavar="DIR", help="copy the run's latest checkpoint (the whole run state, "
                   "~5 MB) and its progress log to DIR, then exit (no training)")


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
    if args.save_state:
        out = copy_run_state(run_dir, args.save_state)
        print(f"run state of {run_dir} copied to {out}")
        return 0
    if args.resume_from and not list_checkpoints(run_dir):
        copy_run_state(args.resume_from, run_dir)
        print(f"run folder {run_dir} started from the saved run state {args.resume_from}", flush=True)
    if args.no_resume and Path(run_dir).exists() and list_checkpoints(run_dir):
        raise MotionGenError(f"{run_dir} already has checkpoints; pick another --run-dir or drop --no-resume")
    train(cfg, run_dir, resume=not args.no_resume, max_minutes=args.max_minutes,
          command="motiongen train-tracker " + " ".join(sys.argv[2:]))
    return 0
