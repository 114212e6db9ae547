"""`stepper: warp`: the tracking environment's physics on MuJoCo Warp (GPU, or Warp's CPU device in tests).

Only the physics call moves: TrackingEnv keeps its state rows (mjSTATE_FULLPHYSICS: time, qpos, qvel, act) and
its observations, rewards, terminations, resets and sampling in NumPy, so the GPU run trains on the one definition
of the task that `python -m eval.tracker_eval` and `motiongen track` use on the CPU. A control step uploads the
rows and the PD targets, runs `n_substeps` of `mujoco_warp.step` for all environments at once (one CUDA graph on a
GPU) and downloads the rows and every substep's sensor data. Like `mujoco.rollout`, each control step starts from
the state alone (solver warm start cleared). Domain randomisation: the randomised model fields are batched per
world and set from the environment's pool model at each change of `model_idx`.

Warp computes in float32 (the CPU steppers in float64): the two agree closely for a few steps, not bit for bit,
so a run under `warp` does not resume bit for bit under `rollout`; under `warp` on the same device it does (tested
on Warp's CPU device; GPU kernels that accumulate with atomics may not be deterministic).
Needs the `gpu` extra: `pip install -e ".[gpu]"` (mujoco-warp, warp-lang).
"""
from __future__ import annotations

import numpy as np

from motiongen.core.errors import MotionGenError

# The model fields tracker.env's randomisation pool changes (see TrackingEnv._build_model_pool).
RANDOMIZED_FIELDS = ("pair_friction", "body_mass", "body_inertia", "actuator_gainprm", "actuator_biasprm")
# Constraint rows per world: MuJoCo Warp's own default (64 here) overflows when both feet are down with several
# joints at their limits (63 seen in the first steps of a jump clip); 69 was the most in 150 steps of 32 worlds
# under random actions, falls included, so 160 leaves room.
DEFAULT_NJMAX = 160


def import_warp():
    """-> (warp, mujoco_warp), or a one-line MotionGenError naming the missing extra."""
    try:
        import mujoco_warp
        import warp
    except ImportError as exc:
        raise MotionGenError(f"env.stepper warp needs the gpu extra ({exc.name} is missing): "
                             "pip install -e \".[gpu]\"") from None
    return warp, mujoco_warp


class WarpStepper:
    """N simulations of `pool[model_idx[i]]` on one Warp device."""

    def __init__(self, pool: list, num_envs: int, n_substeps: int, device: str = "cuda", nconmax: int = 0,
                 njmax: int = 0, graph: bool = True):
        wp, mjw = import_warp()
        self.wp, self.mjw = wp, mjw
        wp.config.quiet = True
        wp.init()
        try:
            self.device = wp.get_device(device)
        except (RuntimeError, ValueError) as exc:  # no such device (e.g. cuda on a machine without a GPU)
            raise MotionGenError(f"env.warp_device {device!r}: {exc} (use cpu, cuda or cuda:N)") from None
        m = pool[0]
        self.model, self.pool, self.N, self.n_substeps = m, pool, int(num_envs), int(n_substeps)
        self.nq, self.nv, self.na, self.nsens = m.nq, m.nv, m.na, m.nsensordata
        # a field is batched only when the pool varies it (one row per world; otherwise one shared row)
        varied = [f for f in RANDOMIZED_FIELDS if len(pool) > 1 and any(
            not np.array_equal(getattr(p, f), getattr(m, f)) for p in pool[1:])]
        self._pool_fields = {f: np.stack([getattr(p, f) for p in pool]) for f in varied}
        with wp.ScopedDevice(self.device):
            self.mw = mjw.put_model(m, batch_sizes={f: self.N for f in varied})
            self.dw = mjw.make_data(m, nworld=self.N, nconmax=nconmax or None, njmax=njmax or DEFAULT_NJMAX)
            # one buffer per substep: the env averages the foot contact forces over the substeps
            self._sens = [wp.zeros((self.N, self.nsens), dtype=float) for _ in range(self.n_substeps)]
        # Buffer overflows and a bad qacc make a world's result meaningless (the latter is what MuJoCo's own
        # instability warning catches); reaching the solver's iteration limit is not (the CPU steppers allow it).
        ot = mjw.OverflowType
        self._fatal = int(ot.ALL & ~(ot.ITERATIONS | ot.LS_ITERATIONS))
        self.mw.opt.warn_overflow = 0  # counted here (self.overflows) instead of printed every step
        self._model_idx = None
        self._graph = None
        # as mjlab's Simulation: a CUDA graph only where the device's memory pool lets a capture allocate
        self._use_graph = bool(graph) and self.device.is_cuda and wp.is_mempool_enabled(self.device)
        self.overflows = 0  # worlds that overflowed the contact / constraint buffers (counted as diverged)

    def set_models(self, model_idx: np.ndarray) -> None:
        """World i simulates pool[model_idx[i]] (uploaded only when model_idx changed)."""
        if not self._pool_fields or (self._model_idx is not None and np.array_equal(self._model_idx, model_idx)):
            return
        for f, rows in self._pool_fields.items():
            getattr(self.mw, f).assign(np.ascontiguousarray(rows[model_idx], dtype=np.float32))
        self._model_idx = np.array(model_idx, copy=True)

    def _substeps(self):
        for k in range(self.n_substeps):
            self.mjw.step(self.mw, self.dw)
            self.wp.copy(self._sens[k], self.dw.sensordata)

    def step(self, state: np.ndarray, ctrl: np.ndarray, model_idx: np.ndarray, sens_out: np.ndarray) -> None:
        """Advance the state rows `state` (N, 1+nq+nv+na) in place by n_substeps with constant controls `ctrl`
        (N, nu); `sens_out` (N, n_substeps, nsensordata) receives every substep's sensor data. A world that
        overflowed Warp's contact or constraint buffers comes back as NaN (the env counts it as diverged)."""
        wp, d, nq, nv = self.wp, self.dw, self.nq, self.nv
        self.set_models(model_idx)
        with wp.ScopedDevice(self.device):
            d.time.assign(state[:, 0].astype(np.float32))
            d.qpos.assign(np.ascontiguousarray(state[:, 1:1 + nq], dtype=np.float32))
            d.qvel.assign(np.ascontiguousarray(state[:, 1 + nq:1 + nq + nv], dtype=np.float32))
            if self.na:
                d.act.assign(np.ascontiguousarray(state[:, 1 + nq + nv:], dtype=np.float32))
            d.ctrl.assign(np.ascontiguousarray(ctrl, dtype=np.float32))
            d.qacc_warmstart.zero_()  # as mujoco.rollout: every control step starts from the state alone
            d.overflow.zero_()
            if self._use_graph:
                if self._graph is None:
                    with wp.ScopedCapture(device=self.device) as cap:
                        self._substeps()
                    self._graph = cap.graph
                wp.capture_launch(self._graph)
            else:
                self._substeps()
            state[:, 0] = d.time.numpy()
            state[:, 1:1 + nq] = d.qpos.numpy()
            state[:, 1 + nq:1 + nq + nv] = d.qvel.numpy()
            if self.na:
                state[:, 1 + nq + nv:] = d.act.numpy()
            for k in range(self.n_substeps):
                sens_out[:, k] = self._sens[k].numpy()
            bad = (d.overflow.numpy() & self._fatal) != 0
        if bad.any():
            self.overflows += int(bad.sum())
            state[bad] = np.nan
