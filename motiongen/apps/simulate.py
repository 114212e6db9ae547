"""Closed loop: commands executed one after another in physics (`motiongen generate "..." --simulate`).

Each step of the command is generated with the pose slot holding the robot's *simulated* pose at that moment
(forward kinematics of the MuJoCo state the previous step ended in, not the kinematic end of the previous
motion), retargeted to G1 joints with mink, tracked by the policy (or by PD replay) starting from that very
state, and the next step continues from where the robot actually is. A fall ends the sequence: the steps after
it are not executed.

Per step it reports: fell, fall_time_s (within the step), the tracking error (mean keypoint error, m), and the
transition error (first-four-frame error of the new motion to the robot's pose, mm, as the consistency reward
measures it).
"""
from __future__ import annotations

from functools import lru_cache

import numpy as np

from motiongen.core.errors import MotionGenError
from motiongen.core.skeleton import FPS
# MuJoCo and torch (tracker), transformers (motiongen.lm) only inside the functions: importing this module is cheap.

# A fall this soon after a command starts counts as a fall at the transition.
TRANSITION_WINDOW_S = 1.0


@lru_cache(maxsize=1)
def _sim_kinematics():
    from motiongen.core.robot import G1Kinematics
    from tracker.env import build_sim_spec

    return G1Kinematics(build_sim_spec(0.004).compile())  # kinematics do not depend on the timestep


def robot_pose_keypoints(state: np.ndarray) -> np.ndarray:
    """(15, 3) keypoints of the G1 in a MuJoCo state of the tracker's simulation model (mjSTATE_FULLPHYSICS:
    time, qpos, qvel, ...): what the next command's pose slot holds."""
    kin = _sim_kinematics()
    m = kin.model
    state = np.asarray(state, dtype=np.float64)
    if state.ndim != 1 or len(state) < 1 + m.nq or not np.isfinite(state[:1 + m.nq]).all():
        raise MotionGenError(f"robot state must be a finite vector of at least {1 + m.nq} values, got {state.shape}")
    qpos = state[1:1 + m.nq]
    return kin.keypoints(qpos[kin.qpos_adr][None], qpos[0:3][None], qpos[3:7][None])[0]


def simulate_command(generator, text: str, policy_dir=None, replay: bool = False, seed: int = 0,
                     threads: int = 1, progress: bool = True, **sample_kwargs) -> tuple[dict, dict]:
    """-> (JSON-able result, extras for the video: keypoints, sim_qpos, captions, rate).

    generator: a MotionGenerator (its `generate(step, start_pose=..., seed=...)` is called once per step, with
    the same per-step seeds as a kinematic `generate` of the whole command)."""
    from motiongen.lm.prompt import split_command
    from rewards.functions import consistency_error_mm
    from tracker.track import track_motion

    if not isinstance(text, str) or not text.strip():
        raise MotionGenError("empty prompt: describe a motion, e.g. \"wave then squat\"")
    steps = split_command(text)
    if not steps:
        raise MotionGenError(f"no motion found in the prompt {text!r}")
    state = action = None
    pose = None  # the first step starts from the generator's default (the stand pose)
    out_steps, kps, qs, caps = [], [], [], []
    t0, fell_at, mode, policy, rate = 0.0, None, None, None, None
    for k, step in enumerate(steps):
        if state is not None:
            pose = robot_pose_keypoints(state)
        res = generator.generate(step, start_pose=pose, seed=seed + 1000003 * k, **sample_kwargs)
        kp = res.keypoints
        transition = None if pose is None else consistency_error_mm(kp, pose)
        tr, ex = track_motion({"keypoints": kp, "fps": float(FPS)}, policy_dir=policy_dir, replay=replay,
                              record=True, threads=threads, progress=progress, init_state=state, init_action=action)
        mode, policy = tr["mode"], tr["policy"]
        duration = (len(kp) - 1) / FPS
        rec = {"step": k, "text": step, "start_time_s": round(t0, 4), "frames": int(len(kp)),
               "duration_s": duration, "fell": tr["fell"], "fall_time_s": tr["fall_time_s"],
               "fell_at_transition": bool(tr["fell"] and tr["fall_time_s"] is not None
                                          and tr["fall_time_s"] <= TRANSITION_WINDOW_S),
               "tracking_error_m": tr["mpjpe_mean_m"], "transition_error_mm": transition,
               "retarget_error_m": tr.get("retarget_error_mean_m")}
        out_steps.append(rec)
        kps.append(kp)
        qs.append(ex["sim_qpos"])
        caps += [f"{k + 1}/{len(steps)}: {step}"] * len(kp)
        state, action, rate = ex["final_state"], ex["final_action"], ex["rate"]
        if tr["fell"]:
            fell_at = {"step": k, "text": step, "time_in_step_s": tr["fall_time_s"],
                       "time_s": round(t0 + (tr["fall_time_s"] or 0.0), 4)}
            break
        t0 += duration
    result = {"command": text, "steps_planned": steps, "mode": mode, "policy": policy, "seed": seed,
              "fell": fell_at is not None, "fell_at": fell_at, "steps": out_steps,
              "steps_executed": len(out_steps) if fell_at is None else len(out_steps) - 1}
    extras = {"keypoints": np.concatenate(kps), "sim_qpos": np.concatenate(qs), "captions": caps, "rate": rate,
              "lead_frames": 0}
    return result, extras


def summary_line(result: dict) -> str:
    """One line: whether the robot fell, and where."""
    n = len(result["steps_planned"])
    if not result["fell"]:
        return f"the robot executed all {n} step(s) without falling"
    f = result["fell_at"]
    return (f"the robot fell in step {f['step'] + 1}/{n} ({f['text']!r}), {f['time_in_step_s']:.2f} s into it "
            f"({f['time_s']:.2f} s from the start)")
