"""Five-part VQ-VAE motion tokenizer (T2M-GPT style), in one readable file.

    features (B, T, 46) --split--> 5 part streams --5 conv encoders (T -> T/4)--> 5 codebooks (EMA + reset)
        --concat codes--> one whole-body conv decoder (T/4 -> T) --> features (B, T, 46) --integrate--> keypoints

Each body part has its own encoder and codebook; the single decoder sees all five code streams so the
reconstructed parts stay coordinated. The numpy-facing API (encode/decode/from_pretrained) lives in
`tokenizer_vqvae.api.MotionVQVAE`, which wraps this module.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import torch
import torch.distributed as dist
import torch.nn as nn
import torch.nn.functional as F

from motiongen.core.skeleton import NUM_PARTS, SEGMENT_INDEX
from motiongen.core.training import dataclass_from_dict
from tokenizer_vqvae.features import FEATURE_DIM, PART_DIMS, PART_SLICES, features_to_keypoints

DOWNSAMPLE = 4  # frames per token (two stride-2 stages)


@dataclass
class VQVAEConfig:
    code_num: int = 512  # codes per part codebook
    code_dim: int = 64
    enc_width: int = 96  # channels of each part encoder
    dec_width: int = 256  # channels of the decoder at token rate (halved at full frame rate)
    depth: int = 2  # residual blocks per resolution
    dilation_growth: int = 3
    ema_decay: float = 0.99
    reset_threshold: float = 1.0  # a code whose EMA usage count falls below this is re-seeded
    beta: float = 0.02  # commitment weight

    @classmethod
    def from_dict(cls, d: dict) -> "VQVAEConfig":
        return dataclass_from_dict(cls, d, "VQ-VAE config")

    def to_dict(self) -> dict:
        return asdict(self)


class ResBlock(nn.Module):
    """Pre-activation dilated residual block (as in T2M-GPT's Resnet1D)."""

    def __init__(self, width: int, dilation: int):
        super().__init__()
        self.conv1 = nn.Conv1d(width, width, 3, padding=dilation, dilation=dilation)
        self.conv2 = nn.Conv1d(width, width, 1)

    def forward(self, x):
        return x + self.conv2(F.relu(self.conv1(F.relu(x))))


def res_stack(width: int, depth: int, growth: int) -> nn.Sequential:
    # Reversed dilations (largest first), as T2M-GPT does in its decoder-friendly ordering.
    return nn.Sequential(*[ResBlock(width, growth**d) for d in reversed(range(depth))])


class PartEncoder(nn.Module):
    """(B, C_in, T) -> (B, code_dim, T/4): two stride-2 convolutions with residual stacks."""

    def __init__(self, in_dim: int, cfg: VQVAEConfig):
        super().__init__()
        w = cfg.enc_width
        self.net = nn.Sequential(
            nn.Conv1d(in_dim, w, 3, padding=1),
            nn.ReLU(),
            nn.Conv1d(w, w, 4, stride=2, padding=1),
            res_stack(w, cfg.depth, cfg.dilation_growth),
            nn.Conv1d(w, w, 4, stride=2, padding=1),
            res_stack(w, cfg.depth, cfg.dilation_growth),
            nn.Conv1d(w, cfg.code_dim, 3, padding=1),
        )

    def forward(self, x):
        return self.net(x)


class Decoder(nn.Module):
    """(B, 5 * code_dim, T/4) -> (B, 46, T). Most work is done at token rate, where it is cheap."""

    def __init__(self, cfg: VQVAEConfig):
        super().__init__()
        w, h = cfg.dec_width, cfg.dec_width // 2
        self.net = nn.Sequential(
            nn.Conv1d(NUM_PARTS * cfg.code_dim, w, 3, padding=1),
            nn.ReLU(),
            res_stack(w, cfg.depth, cfg.dilation_growth),
            nn.Upsample(scale_factor=2, mode="nearest"),
            nn.Conv1d(w, h, 3, padding=1),
            res_stack(h, cfg.depth, cfg.dilation_growth),
            nn.Upsample(scale_factor=2, mode="nearest"),
            nn.Conv1d(h, h, 3, padding=1),
            nn.ReLU(),
            nn.Conv1d(h, FEATURE_DIM, 3, padding=1),
        )

    def forward(self, x):
        return self.net(x)


class Quantizer(nn.Module):
    """Nearest-code quantiser with an EMA-updated codebook and reset of dead codes to random encoder
    outputs (T2M-GPT's QuantizeEMAReset). The EMA update takes the place of the codebook (embedding) loss;
    the commitment loss and the straight-through gradient are as in VQ-VAE."""

    def __init__(self, code_num: int, code_dim: int, decay: float, reset_threshold: float):
        super().__init__()
        self.code_num, self.code_dim = code_num, code_dim
        self.decay, self.reset_threshold = decay, reset_threshold
        self.register_buffer("codebook", torch.zeros(code_num, code_dim))
        self.register_buffer("code_sum", torch.zeros(code_num, code_dim))
        self.register_buffer("code_count", torch.zeros(code_num))
        self.register_buffer("initialized", torch.zeros((), dtype=torch.bool))

    def nearest(self, z: torch.Tensor) -> torch.Tensor:
        """(N, D) -> (N,) index of the nearest code (squared Euclidean distance). Computed in float64: the
        expanded form |z|^2 - 2 z.e + |e|^2 cancels badly in float32, and near-ties between two codes are
        then decided by rounding (which would break exact placement invariance more often)."""
        z, cb = z.double(), self.codebook.double()
        dist_ = (z * z).sum(1, keepdim=True) - 2 * z @ cb.t() + (cb * cb).sum(1)[None]
        return dist_.argmin(1)

    @torch.no_grad()
    def _random_rows(self, z: torch.Tensor) -> torch.Tensor:
        """code_num rows drawn from z (with a little noise if z has fewer rows than codes)."""
        n = z.shape[0]
        if n < self.code_num:
            reps = (self.code_num + n - 1) // n
            z = z.repeat(reps, 1) + 0.01 * z.std() * torch.randn(n * reps, z.shape[1], device=z.device)
        return z[torch.randperm(z.shape[0], device=z.device)[: self.code_num]]

    @torch.no_grad()
    def _ema_update(self, z: torch.Tensor, idx: torch.Tensor):
        onehot = F.one_hot(idx, self.code_num).to(z.dtype)  # (N, K)
        count, total = onehot.sum(0), onehot.t() @ z
        rand = self._random_rows(z)
        if dist.is_available() and dist.is_initialized() and dist.get_world_size() > 1:
            dist.all_reduce(count)
            dist.all_reduce(total)
            dist.broadcast(rand, 0)  # every rank re-seeds dead codes with the same rows
        self.code_count.mul_(self.decay).add_(count, alpha=1 - self.decay)
        self.code_sum.mul_(self.decay).add_(total, alpha=1 - self.decay)
        alive = (self.code_count >= self.reset_threshold)[:, None]
        updated = self.code_sum / self.code_count.clamp_min(1e-6)[:, None]
        self.codebook.copy_(torch.where(alive, updated, rand))
        # A re-seeded code starts with the count that keeps it alive for a while.
        self.code_sum.copy_(torch.where(alive, self.code_sum, rand))
        self.code_count.copy_(torch.where(alive[:, 0], self.code_count, torch.ones_like(self.code_count)))

    @torch.no_grad()
    def _init_codebook(self, z: torch.Tensor):
        rand = self._random_rows(z)
        if dist.is_available() and dist.is_initialized() and dist.get_world_size() > 1:
            dist.broadcast(rand, 0)
        self.codebook.copy_(rand)
        self.code_sum.copy_(rand)
        self.code_count.fill_(1.0)
        self.initialized.fill_(True)

    def forward(self, z: torch.Tensor):
        """z (B, D, L) -> (quantised z with straight-through gradient, indices (B, L), commitment loss,
        perplexity of this batch's code usage)."""
        B, D, L = z.shape
        flat = z.permute(0, 2, 1).reshape(-1, D)
        if self.training and not bool(self.initialized):
            self._init_codebook(flat.detach())
        idx = self.nearest(flat)
        if self.training:
            self._ema_update(flat.detach(), idx)
            idx = self.nearest(flat)  # codes may have moved or been re-seeded
        zq = self.codebook[idx]
        commit = F.mse_loss(flat, zq.detach())
        zq = flat + (zq - flat).detach()  # straight-through estimator
        probs = torch.bincount(idx, minlength=self.code_num).float() / idx.numel()
        perplexity = torch.exp(-(probs * torch.log(probs + 1e-10)).sum())
        return zq.reshape(B, L, D).permute(0, 2, 1), idx.reshape(B, L), commit, perplexity

    def lookup(self, idx: torch.Tensor) -> torch.Tensor:
        """(B, L) indices -> (B, D, L) codes."""
        return self.codebook[idx].permute(0, 2, 1)


class VQVAE(nn.Module):
    """Features in normalised units are handled inside: `feat_mean`/`feat_std` (buffers, set from the
    training split) standardise the input and de-standardise the decoder's output."""

    def __init__(self, cfg: VQVAEConfig):
        super().__init__()
        self.cfg = cfg
        self.encoders = nn.ModuleList([PartEncoder(d, cfg) for d in PART_DIMS])
        self.quantizers = nn.ModuleList(
            [Quantizer(cfg.code_num, cfg.code_dim, cfg.ema_decay, cfg.reset_threshold) for _ in PART_DIMS]
        )
        self.decoder = Decoder(cfg)
        self.register_buffer("feat_mean", torch.zeros(FEATURE_DIM))
        self.register_buffer("feat_std", torch.ones(FEATURE_DIM))

    def encode_latents(self, feat: torch.Tensor) -> list[torch.Tensor]:
        """(B, T, 46) raw features -> five (B, code_dim, T/4) encoder outputs."""
        x = ((feat - self.feat_mean) / self.feat_std).transpose(1, 2)
        return [enc(x[:, sl]) for enc, sl in zip(self.encoders, PART_SLICES)]

    def encode(self, feat: torch.Tensor) -> torch.Tensor:
        """(B, T, 46) raw features, T divisible by 4 -> (B, T/4, 5) token indices."""
        zs = self.encode_latents(feat)
        idx = [q.nearest(z.permute(0, 2, 1).reshape(-1, z.shape[1])).reshape(z.shape[0], -1)
               for q, z in zip(self.quantizers, zs)]
        return torch.stack(idx, -1)

    def decode_codes(self, codes: list[torch.Tensor]) -> torch.Tensor:
        """Five (B, code_dim, L) code streams -> (B, 4L, 46) raw features."""
        out = self.decoder(torch.cat(codes, 1)).transpose(1, 2)
        return out * self.feat_std + self.feat_mean

    def decode(self, tokens: torch.Tensor) -> torch.Tensor:
        """(B, L, 5) tokens -> (B, 4L, 46) raw features."""
        return self.decode_codes([q.lookup(tokens[..., p]) for p, q in enumerate(self.quantizers)])

    def forward(self, feat: torch.Tensor):
        """Training pass: (B, T, 46) -> (reconstructed features, tokens (B, T/4, 5), commitment loss summed
        over parts, per-part perplexities (5,))."""
        zs = self.encode_latents(feat)
        quantised, tokens, commit, ppl = [], [], 0.0, []
        for q, z in zip(self.quantizers, zs):
            zq, idx, c, p = q(z)
            quantised.append(zq)
            tokens.append(idx)
            commit = commit + c
            ppl.append(p)
        return self.decode_codes(quantised), torch.stack(tokens, -1), commit, torch.stack(ppl)


@dataclass
class LossWeights:
    feat: float = 1.0  # smooth-L1 on standardised features
    pos: float = 1.0  # L1 on integrated canonical keypoints (metres, x pos_scale)
    vel: float = 0.5  # L1 on frame-to-frame keypoint displacement (metres, x pos_scale)
    bone: float = 1.0  # L1 on the six checked bone-segment lengths (metres, x pos_scale)
    pos_scale: float = 10.0  # metres -> decimetres so position terms weigh like the feature term


def reconstruction_loss(model: VQVAE, pred_feat, target_feat, mask, w: LossWeights) -> dict:
    """All terms are means over valid frames (`mask` (B, T), 1 = real frame, 0 = padding)."""
    m = mask[..., None]
    denom = m.sum().clamp_min(1.0)
    std = model.feat_std
    feat = (F.smooth_l1_loss(pred_feat / std, target_feat / std, reduction="none") * m).sum() / (denom * FEATURE_DIM)
    # Integrate in float32 (already the training dtype); windows are short, so accumulation error is tiny.
    pred_kp, tgt_kp = features_to_keypoints(pred_feat), features_to_keypoints(target_feat)
    pos = ((pred_kp - tgt_kp).abs().mean((-1, -2)) * mask).sum() / denom
    dm = mask[:, 1:] * mask[:, :-1]
    dpred, dtgt = pred_kp[:, 1:] - pred_kp[:, :-1], tgt_kp[:, 1:] - tgt_kp[:, :-1]
    vel = ((dpred - dtgt).abs().mean((-1, -2)) * dm).sum() / dm.sum().clamp_min(1.0)
    i, j = SEGMENT_INDEX[:, 0], SEGMENT_INDEX[:, 1]
    bone_pred = (pred_kp[..., i, :] - pred_kp[..., j, :]).norm(dim=-1)
    bone_tgt = (tgt_kp[..., i, :] - tgt_kp[..., j, :]).norm(dim=-1)
    bone = ((bone_pred - bone_tgt).abs().mean(-1) * mask).sum() / denom
    s = w.pos_scale
    total = w.feat * feat + s * (w.pos * pos + w.vel * vel + w.bone * bone)
    with torch.no_grad():
        mpjpe = ((pred_kp - tgt_kp).norm(dim=-1).mean(-1) * mask).sum() / denom
    return {"recon": total, "feat": feat, "pos": pos, "vel": vel, "bone": bone, "mpjpe_m": mpjpe}
