"""Tracker environment throughput: environment (control) steps per second with the policy in the loop.

N environments of the training config (feet-only G1, 5 physics substeps per 50 Hz step, domain randomisation on,
automatic resets), stepped on --threads cores by --stepper (env.stepper: `rollout`, mujoco.rollout from the state
rows, or `batch`, a mujoco.batch.Batch holding them; the same physics bit for bit; or `warp`, MuJoCo Warp on
--warp-device, the GPU backend), with the share of the time the physics call takes and everything else (policy,
observations, rewards, terminations, resets) as a share of the physics time (issue 25: <= 0.15), actions from the config's MLP
actor batched over all environments (a trained checkpoint with --policy, else a freshly initialised one of the same
size), observation building, rewards and terminations included. Also reports physics-only steps/s (zero actions,
no policy). Prints JSON; several steppers (`--stepper rollout batch rollout batch`) run one after another in one
process, each on its own environment built alike, and the JSON then lists one result per run under "runs".
Target (issue 13): >= 10,000 env steps/s with the policy on the 2-core machine.

    python -m eval.benchmarks.sim_throughput [--num-envs 1024] [--threads 2] [--steps 100] [--policy DIR]
                                             [--stepper rollout|batch|warp ...] [--persistent]
                                             [--warp-device cuda]
"""
from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m eval.benchmarks.sim_throughput", description=__doc__.split("\n\n")[0])
    p.add_argument("--config", default="configs/tracker.yaml")
    p.add_argument("--corpus", default=None)
    p.add_argument("--num-envs", type=int, default=1024)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--steps", type=int, default=100)
    p.add_argument("--max-clips", type=int, default=200)
    p.add_argument("--policy", default=None)
    p.add_argument("--stepper", nargs="+", choices=("rollout", "batch", "warp"), default=["rollout"],
                   help="env.stepper; several run one after another (default %(default)s)")
    p.add_argument("--persistent", action="store_true", help="stepper batch: env.batch_persistent (an MjData per env)")
    p.add_argument("--warp-device", default="cuda", help="stepper warp: env.warp_device (default %(default)s)")
    args = p.parse_args(argv)

    runs = [_run(args, stepper) for stepper in args.stepper]
    print(json.dumps(runs[0] if len(runs) == 1 else {"benchmark": "tracker_sim_throughput", "runs": runs}, indent=1))
    return 0


TARGET = 10_000


def _run(args, stepper: str) -> dict:
    """One benchmark of env.stepper `stepper` -> its JSON record."""
    import torch
    from tensordict import TensorDict

    from tracker.policy import TrackerPolicy, build_models
    from tracker.train import build_env, load_config

    over = {"max_clips": args.max_clips, "env": {"num_envs": args.num_envs, "threads": args.threads,
                                                 "stepper": stepper, "batch_persistent": args.persistent,
                                                 "warp_device": args.warp_device}}
    if args.corpus:
        over["corpus"] = args.corpus
    cfg = load_config(args.config, over)
    # the policy forward runs while the physics threads wait, on the config's torch threads (as in training)
    torch.set_num_threads(int(cfg["torch_threads"]))
    env = build_env(cfg, randomize=True)
    obs = env.reset()
    torch.manual_seed(0)  # the same untrained actor for every run
    if args.policy:
        pol = TrackerPolicy.from_pretrained(args.policy)
        act = pol
        policy_desc = str(pol.path)
    else:
        actor, _ = build_models(cfg, {k: v.shape[1] for k, v in obs.items()}, env.action.shape[1])
        actor.eval()

        @torch.inference_mode()
        def act(o):
            a = torch.from_numpy(o["actor"])
            return actor(TensorDict({"actor": a}, batch_size=[a.shape[0]]), stochastic_output=True).numpy()

        policy_desc = f"untrained MLPModel {cfg['ppo']['actor']['hidden_dims']} (stochastic)"

    def run(with_policy: bool, steps: int):
        nonlocal obs
        zeros = np.zeros((env.num_envs, env.action.shape[1]))
        t_pol = 0.0
        t0 = time.perf_counter()
        for _ in range(steps):
            if with_policy:
                tp = time.perf_counter()
                a = act(obs)
                t_pol += time.perf_counter() - tp
            else:
                a = zeros
            obs, _, _, _ = env.step(a)
        return time.perf_counter() - t0, t_pol

    run(True, 5)  # warm-up
    env.physics_seconds = 0.0
    wall, t_pol = run(True, args.steps)
    t_phys = env.physics_seconds  # inside the stepper's physics call (TrackingEnv.step)
    wall_phys, _ = run(False, args.steps)
    n = env.num_envs * args.steps
    out = {
        "benchmark": "tracker_sim_throughput",
        "env_steps_per_s_with_policy": n / wall,
        "env_steps_per_s_no_policy": n / wall_phys,
        "physics_steps_per_s_with_policy": n * env.n_substeps / wall,
        "policy_share_of_time": t_pol / wall, "physics_share_of_time": t_phys / wall,
        # issue 25: the policy, observations, rewards and bookkeeping together, as a share of the physics time
        "overhead_vs_physics": (wall - t_phys) / t_phys, "overhead_target": 0.15,
        "target_env_steps_per_s": TARGET,
        "meets_target": n / wall >= TARGET,
        "stepper": stepper, "batch_persistent": bool(args.persistent and stepper == "batch"),
        "warp_device": args.warp_device if stepper == "warp" else None,
        "num_envs": env.num_envs, "threads": args.threads, "torch_threads": torch.get_num_threads(), "steps": args.steps, "substeps": env.n_substeps,
        "sim_dt": env.cfg["sim_dt"], "ctrl_dt": env.ctrl_dt, "policy": policy_desc,
        "cpu_count": os.cpu_count(), "load_average_1min_before": os.getloadavg()[0],
    }
    env.close()
    return out


if __name__ == "__main__":
    from motiongen.core.errors import run_script

    run_script(main, "python -m eval.benchmarks.sim_throughput")
