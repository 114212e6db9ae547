"""rsl_rl's VecEnv interface around TrackingEnv: torch TensorDicts in and out, per-term logging, SMILE rounds."""
from __future__ import annotations


import numpy as np
import torch
from rsl_rl.env import VecEnv
from tensordict import TensorDict

from tracker.env import TrackingEnv
from tracker.motion_lib import is_jump


def _category_group(cat: str) -> str:
    return "composition" if "+" in cat else cat


class RslVecEnv(VecEnv):
    def __init__(self, env: TrackingEnv, round_steps: int):
        self.env = env
        self.num_envs = env.num_envs
        self.num_actions = env.action.shape[1]
        self.max_episode_length = env.max_episode_length
        self.device = "cpu"
        self.cfg = env.cfg
        self.round_steps = int(round_steps)
        self._steps = 0
        self._obs = env.observations()
        cats = [_category_group(c) for c in env.motions.categories]
        self._cat_names = sorted(set(cats))
        self._cat_index = np.array([self._cat_names.index(c) for c in cats])
        self._jump = np.array([is_jump(c) for c in env.motions.categories])
        self.last_sampling_log: dict = {}

    @property
    def episode_length_buf(self):
        return torch.from_numpy(self.env.episode_length_buf)

    @episode_length_buf.setter
    def episode_length_buf(self, value):
        self.env.episode_length_buf[:] = np.asarray(value)

    def _td(self, obs):
        return TensorDict({k: torch.from_numpy(v) for k, v in obs.items()}, batch_size=[self.num_envs])

    def get_observations(self) -> TensorDict:
        return self._td(self._obs)

    def step(self, actions: torch.Tensor):
        obs, rew, done, info = self.env.step(actions.detach().cpu().numpy())
        self._obs = obs
        log = {f"Reward/{k}": float(np.mean(v)) for k, v in info["terms"].items()}
        n_done = max(int(done.sum()), 1)
        log["Termination/fell_per_step"] = float(info["fell"].mean())
        log["Termination/keypoint_per_step"] = float(info["keypoint_fail"].mean())
        log["Tracking/keypoint_error_m"] = float(info["keypoint_error"].mean())
        if done.any():
            log["Termination/fell_share_of_ends"] = float(info["fell"].sum() / n_done)
        self._steps += 1
        if self._steps % self.round_steps == 0:
            self.env.end_round()
            log.update(self.sampling_log())
        extras = {"time_outs": torch.from_numpy(info["time_out"].astype(np.float32)), "log": log}
        return (self._td(obs), torch.from_numpy(rew.astype(np.float32)), torch.from_numpy(done.astype(np.int64)), extras)

    def sampling_log(self) -> dict:
        """The SMILE clip-sampling weights, summarised: share of probability mass per category (summed over its
        clips), the share on jump clips, the largest single weight x number of clips, and the entropy ratio."""
        w = self.env.sampling_weights()
        share = np.bincount(self._cat_index, weights=w, minlength=len(self._cat_names))
        log = {f"Sampling/{c}": float(s) for c, s in zip(self._cat_names, share)}
        log["Sampling/jump_share"] = float(w[self._jump].sum())
        if len(self.env.source_names) > 1:
            src = np.bincount(self.env._source_index, weights=w, minlength=len(self.env.source_names))
            log.update({f"Sampling/source/{n}": float(v) for n, v in zip(self.env.source_names, src)})
        log["Sampling/max_weight_x_clips"] = float(w.max() * len(w))
        log["Sampling/entropy_ratio"] = float(-(w * np.log(w + 1e-12)).sum() / np.log(len(w))) if len(w) > 1 else 1.0
        self.last_sampling_log = log
        return log
