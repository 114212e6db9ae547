"""TRL GRPOTrainer reward callables over motion-token completions.

TRL calls each reward function as `f(prompts=..., completions=..., completion_ids=..., **columns)`, every dataset
column except `prompt` arriving as a keyword argument, and expects one float per completion. Ours read
`completion_ids` (never the decoded text: motion tokens must not depend on detokenisation), repair or reject
them with the LM's one rule (`motiongen.lm.prompt.parse_completion`), decode the codes with the VQ-VAE into
canonical keypoints (first frame at the origin, heading +x), and score them with the pure functions of
`rewards.functions`. Decoding happens once per batch and is shared by all components.

Dataset columns used: `gt_index` (int, index of the prompt's ground-truth clip in the motion store) and `pose`
(45 floats, the canonical pose written in the prompt's pose slot).

Unparseable completions (rejected by `parse_completion`) get a fixed, documented penalty per component
(`INVALID_PENALTY`): the worst value each component takes on ordinary motions or beyond it, so an invalid
completion never beats a valid one. Their count is logged as `invalid_rate` each batch.
"""
from __future__ import annotations

import numpy as np

from motiongen.core.errors import MotionGenError
from rewards import functions as F
from rewards.config import GRPORewardConfig

# Per-component reward given to a completion that cannot be parsed into motion.
INVALID_PENALTY = {
    "smooth": -1.0,  # R_smooth = -s; ordinary motions have s ~ 0.05-0.2 m/frame
    "normalized_smooth": 0.0,  # R+ in (0, 1]
    "skeleton": 0.0,  # R_skeleton in [0, 1]
    "consistency": -1.0,  # metres: far worse than any start pose mismatch on the floor
    "sft": -1.0,  # m^2 per frame
}
MIN_FRAMES_FOR_REWARD = 4  # consistency needs 4 frames (one VQ step)
REWARD_NAMES = ("smooth", "skeleton", "consistency", "sft")  # eq. 10's order: TRL's reward_funcs and reward_weights


def reward_weights(config: GRPORewardConfig) -> list[float]:
    """TRL's `reward_weights`: the config's w_* in REWARD_NAMES order."""
    return [float(getattr(config, f"w_{name}")) for name in REWARD_NAMES]


class MotionRewardSuite:
    """Holds the decoder, the ground-truth motions and the reward settings; exposes TRL reward callables."""

    def __init__(self, vqvae, vocab, gt_motions: list[np.ndarray], config: GRPORewardConfig | None = None,
                 max_steps: int | None = None):
        self.vq = vqvae
        self.vocab = vocab
        self.gt = gt_motions
        self.config = config or GRPORewardConfig()
        self.max_steps = max_steps
        self._cache_key = None
        self._cache: list[np.ndarray | None] = []
        self.n_seen = 0
        self.n_invalid = 0
        self._gt_s: dict[int, float] = {}  # smoothness of the ground-truth clips (smooth_target ground_truth)

    # -- decoding -------------------------------------------------------------------------------------------
    def decode(self, completion_ids, log_metric=None) -> list[np.ndarray | None]:
        key = tuple(tuple(int(t) for t in ids) for ids in completion_ids)
        if key == self._cache_key:
            return self._cache
        from motiongen.lm.prompt import parse_completion

        codes, idx = [], []
        for i, ids in enumerate(completion_ids):
            c, status = parse_completion(ids, self.vocab, max_steps=self.max_steps)
            if c is not None:
                codes.append(c)
                idx.append(i)
        out: list[np.ndarray | None] = [None] * len(completion_ids)
        if codes:
            for i, kp in zip(idx, self.vq.decode_batch(codes)):
                out[i] = np.asarray(kp, dtype=np.float32)
        n_bad = sum(o is None for o in out)
        self.n_seen += len(out)
        self.n_invalid += n_bad
        if log_metric is not None:
            log_metric("invalid_rate", n_bad / max(len(out), 1))
            lengths = [len(o) for o in out if o is not None]
            if lengths:
                log_metric("motion_frames", float(np.mean(lengths)))
        self._cache_key, self._cache = key, out
        return out

    def _score(self, name, fn, completion_ids, log_metric=None):
        motions = self.decode(completion_ids, log_metric)
        scores = []
        for i, P in enumerate(motions):
            if P is None or len(P) < MIN_FRAMES_FOR_REWARD:
                scores.append(INVALID_PENALTY[name])
                continue
            try:
                scores.append(float(fn(i, P)))
            except MotionGenError:
                scores.append(INVALID_PENALTY[name])
        return scores

    # -- TRL reward callables (names appear in TRL's logs as rewards/<name>/mean) ---------------------------
    def smooth(self, prompts=None, completions=None, completion_ids=None, gt_index=None, log_metric=None, **kwargs):
        """R_smooth = -s (eq. 5), or R+ = exp(-|s - mu| / sigma) when smooth_variant == "normalized" (eq. 6); with
        smooth_target == "ground_truth", mu is the smoothness of each prompt's ground-truth clip."""
        cfg = self.config
        if cfg.smooth_variant == "normalized":
            if cfg.smooth_target == "ground_truth":
                if gt_index is None:
                    raise MotionGenError("smooth_target ground_truth needs the dataset column 'gt_index'")
                mus = [self._gt_smoothness(int(g)) for g in gt_index]
                return self._score("normalized_smooth", lambda i, P: F.normalized_smoothness(P, mus[i], cfg.sigma),
                                   completion_ids, log_metric)
            return self._score("normalized_smooth", lambda i, P: F.normalized_smoothness(P, cfg.mu, cfg.sigma),
                               completion_ids, log_metric)
        return self._score("smooth", lambda i, P: F.smooth_reward(P), completion_ids, log_metric)

    def _gt_smoothness(self, index: int) -> float:
        if index not in self._gt_s:
            self._gt_s[index] = F.smoothness(self.gt[index])
        return self._gt_s[index]

    def skeleton(self, prompts=None, completions=None, completion_ids=None, log_metric=None, **kwargs):
        cfg = self.config
        return self._score("skeleton", lambda i, P: F.skeleton(P, cfg.skeleton_profile, cfg.k), completion_ids, log_metric)

    def consistency(self, prompts=None, completions=None, completion_ids=None, pose=None, log_metric=None, **kwargs):
        if pose is None:
            raise MotionGenError("consistency reward needs the dataset column 'pose'")
        targets = [np.asarray(p, dtype=np.float32).reshape(15, 3) for p in pose]
        return self._score("consistency", lambda i, P: F.consistency(P, targets[i]), completion_ids, log_metric)

    def sft(self, prompts=None, completions=None, completion_ids=None, gt_index=None, log_metric=None, **kwargs):
        if gt_index is None:
            raise MotionGenError("SFT reward needs the dataset column 'gt_index'")
        return self._score("sft", lambda i, P: F.sft(P, self.gt[int(gt_index[i])]), completion_ids, log_metric)

    def reward_funcs(self):
        """The four callables in eq. 10's order, with TRL-friendly names."""
        funcs = []
        for name in REWARD_NAMES:
            f = getattr(self, name)

            def wrapped(*args, _f=f, **kw):
                return _f(*args, **kw)

            wrapped.__name__ = name
            funcs.append(wrapped)
        return funcs

