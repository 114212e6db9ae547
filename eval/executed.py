"""Generated keypoint motions executed in physics, batched: mink IK (tracker.retarget) in worker processes, then one
MotionLibrary of all the motions tracked by the policy in one tracker.rollouts.run_clips call (record=True), and the
robot's simulated keypoints read back at the source frame times. Used by `python -m eval.t2m_table --executed`.

What counts as executed (`executed_keypoints`): the simulated keypoint sites, linearly interpolated from the control
rate (step i at time (i + 1) / rate, as tracker.track.track_motion reads them) to the source frame times k / fps
(frame 0 takes the first step's value). A motion that does not fall is executed over all its frames (its last frame
lies at most one control step after the last step, whose value it takes). A motion that falls is executed up to the
fall: the step on which the fall is detected (the robot already judged fallen, or diverged) is dropped, and only
the frames at or before the last step before it are kept -- nothing after the fall is scored, and nothing is
filled in.
"""
from __future__ import annotations

import multiprocessing as mp
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from motiongen.apps.references import init_retarget_worker, retarget_job
from motiongen.core.errors import MotionGenError
from motiongen.core.skeleton import FPS, NUM_KEYPOINTS


def executed_keypoints(sim_keypoints: np.ndarray, rate: float, n_frames: int, fps: float = FPS,
                       fell: bool = False) -> np.ndarray:
    """Recorded sim keypoints (S, 15, 3) at `rate` Hz (step i at (i + 1) / rate) -> (K, 15, 3) at the frame times
    k / fps, k < K: K = n_frames without a fall; with one, the last recorded step (the fall) is dropped and K is the
    number of frames at or before the step before it (0 when the robot fell on its first step)."""
    sim = np.asarray(sim_keypoints, dtype=np.float64)
    if sim.ndim != 3 or sim.shape[1:] != (NUM_KEYPOINTS, 3):
        raise MotionGenError(f"executed_keypoints: expected (S, {NUM_KEYPOINTS}, 3) sim keypoints, got {sim.shape}")
    if fell:
        sim = sim[:-1]
    if len(sim) == 0 or n_frames < 1:
        return np.zeros((0, NUM_KEYPOINTS, 3), dtype=np.float32)
    t_sim = (np.arange(len(sim)) + 1) / float(rate)
    t_frames = np.arange(int(n_frames)) / float(fps)
    if fell:
        t_frames = t_frames[t_frames <= t_sim[-1] + 1e-9]
    flat = sim.reshape(len(sim), -1)
    out = np.stack([np.interp(t_frames, t_sim, flat[:, j]) for j in range(flat.shape[1])], axis=1)
    return out.reshape(len(t_frames), NUM_KEYPOINTS, 3).astype(np.float32)


def tracking_error(executed: np.ndarray, generated: np.ndarray) -> float | None:
    """Mean keypoint distance (m) of the executed frames to the same frames of the generated motion (None: none)."""
    k = len(executed)
    if k == 0:
        return None
    return float(np.linalg.norm(np.asarray(executed, np.float64) - np.asarray(generated[:k], np.float64),
                                axis=-1).mean())


def retarget_pool(workers: int):
    """A pool of `workers` spawned IK processes (one Retargeter each, set up as `motiongen references` does), or
    None for `workers` <= 1 (retarget in this process). Use it as a context manager; None needs no closing. A
    concurrent.futures pool: a worker that dies or fails to start raises BrokenProcessPool instead of hanging."""
    if workers <= 1:
        return None

    return ProcessPoolExecutor(int(workers), mp_context=mp.get_context("spawn"), initializer=init_retarget_worker)


def retarget_motions(motions: list[np.ndarray], fps: float = FPS, pool=None, progress: bool = False,
                     desc: str = "retarget") -> list[tuple]:
    """Keypoint motions -> [(joint_pos, root_pos, root_quat, mean retarget error m)], in order; in `pool`
    (retarget_pool) when given, else here with one Retargeter."""
    from tqdm import tqdm

    jobs = [(np.asarray(m, dtype=np.float32), float(fps)) for m in motions]
    if pool is not None:
        it = pool.map(retarget_job, jobs)  # one motion per task: their lengths differ, so this balances
    else:
        from tracker.retarget import Retargeter

        rt = Retargeter()

        def one(job):  # what references.retarget_job returns, so that one process and a pool give the same
            r = rt(job[0], fps=job[1])
            return (r.joint_pos.astype(np.float32), r.root_pos.astype(np.float32), r.root_quat.astype(np.float32),
                    float(r.mean_error))

        it = map(one, jobs)
    return list(tqdm(it, total=len(jobs), desc=desc, unit="motion", disable=not progress))


def execute_motions(motions: list[np.ndarray], policy, fps: float = FPS, categories: list[str] | None = None,
                    pool=None, threads: int = 1, progress: bool = False, name: str = "") -> tuple[list[dict], dict]:
    """Retarget every motion, track them all in one run_clips call with `policy` (a TrackerPolicy; its env config is
    used), each from its first frame -> (one record per motion, timing). A record: fell, fall_time_s, frames,
    executed (K, 15, 3) float32 (executed_keypoints), executed_frames, tracking_error_m (executed vs generated, over
    the executed frames), reference_error_m (run_clips' error to the retargeted reference, 50 Hz, up to the fall),
    retarget_error_m."""
    from motiongen.core.robot import G1Kinematics
    from tracker.env import build_sim_spec
    from tracker.motion_lib import Clip, MotionLibrary
    from tracker.rollouts import run_clips

    if not motions:
        return [], {"retarget": 0.0, "physics": 0.0}
    t0 = time.time()
    rts = retarget_motions(motions, fps, pool, progress, f"retarget {name}".strip())
    t_rt = time.time() - t0
    cats = categories or [""] * len(motions)
    clips = [Clip(joint_pos=np.asarray(jp, np.float64), root_pos=np.asarray(rp, np.float64),
                  root_quat=np.asarray(rq, np.float64), keypoints=np.asarray(m, np.float32), fps=float(fps),
                  id=f"m{i:05d}", category=str(c)) for i, (m, (jp, rp, rq, _), c) in enumerate(zip(motions, rts, cats))]
    env_cfg = policy.config["env"]
    rate = 1.0 / env_cfg["ctrl_dt"]
    t1 = time.time()
    lib = MotionLibrary.from_clips(clips, rate, G1Kinematics(build_sim_spec(env_cfg["sim_dt"]).compile()))
    runs = run_clips(env_cfg, lib, policy=policy, record=True, threads=threads, progress=progress)
    t_ph = time.time() - t1
    out = []
    for m, (_, _, _, rerr), res in zip(motions, rts, runs):
        ex = executed_keypoints(res["sim_keypoints"], rate, len(m), fps, fell=res["fell"])
        out.append({"fell": bool(res["fell"]), "fall_time_s": res["fall_time_s"], "frames": int(len(m)),
                    "executed": ex, "executed_frames": int(len(ex)), "tracking_error_m": tracking_error(ex, m),
                    "reference_error_m": float(res["mean_keypoint_error"]), "retarget_error_m": float(rerr)})
    return out, {"retarget": round(t_rt, 1), "physics": round(t_ph, 1)}
