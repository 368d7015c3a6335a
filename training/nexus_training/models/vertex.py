"""The vertex stage: the point-cloud condition encoder (VecSet) and the octree vertex denoiser.

Shapes: B meshes, P points, M condition tokens (queries), N tokens (the occupied parents of
level d-1, Morton order), C width. Masks are bool with True for real tokens.
"""

from __future__ import annotations

import math

import torch
from torch import nn

from ..config import VertexConfig
from .layers import AdaBlock, Block, CrossAttention, Rope3d, fourier_features, mlp, rope_coordinates, \
    squared_distances, timestep_embedding

FACES_LOG_MEAN = 6.0  # log(faces) is fed as (log(faces) - 6) / 2: about [-2, 2] for 20..20000 faces
FACES_LOG_SCALE = 2.0
T_MIN = 1e-3  # velocity = (x_t - x0_hat) / max(t, T_MIN); Euler never evaluates t = 0
ENCODER_RADIUS = 0.1  # initial radius of the queries' locality bias over the points
CONDITION_RADIUS = 0.15  # smallest initial radius of the parents' locality bias over the condition tokens
NEAR_MAX = 16.0  # `near` (child distance to the points, in child cells) is clipped here
NEAR_SCALES = (4.0, 1.0, 0.25)  # exp(-s * near) features: sharp at the cell, and one and four cells out


def locality_bias(a, b, log_gain):
    """-|a_i - b_j|^2 * exp(log_gain) as attention logits: a (B,N,3), b (B,M,3), log_gain (B,H) -> (B,H,N,M)."""
    return -squared_distances(a, b).unsqueeze(1) * torch.exp(log_gain)[:, :, None, None]


class PointEmbed(nn.Module):
    """(…,6) xyz + normal -> (…,C): Fourier features of xyz, the normal, one linear layer."""

    def __init__(self, width: int, fourier: int):
        super().__init__()
        self.fourier = fourier
        self.lin = nn.Linear(3 + 6 * fourier + 3, width)

    def forward(self, x):
        return self.lin(torch.cat([fourier_features(x[..., :3], self.fourier), x[..., 3:6]], dim=-1))


class ConditionEncoder(nn.Module):
    """VecSet encoder: queries (an FPS subset of the points) cross-attend to all points, then self-attention.

    The output token = C-3 features and the query's xyz (3 channels, passed through), so the
    denoiser can apply 3D RoPE between its parents and the condition tokens. The cross-attention
    from queries to points uses 3D RoPE on their xyz too, and a learned Gaussian locality bias
    -|q - p|^2 / (2 r_h^2) per head (r_h starts at ENCODER_RADIUS): a VecSet query summarizes its
    neighbourhood from the first step instead of having to learn locality through RoPE.
    """

    def __init__(self, cfg: VertexConfig):
        super().__init__()
        w = cfg.condition_width - 3
        self.depth = cfg.depth
        self.rope = Rope3d(w // cfg.heads)
        self.log_gain = nn.Parameter(torch.full((cfg.heads,), -math.log(2 * ENCODER_RADIUS ** 2)))
        self.embed = PointEmbed(w, cfg.fourier)
        self.norm_q = nn.LayerNorm(w)
        self.norm_kv = nn.LayerNorm(w)
        self.cross = CrossAttention(w, w, cfg.heads)
        self.norm_mlp = nn.LayerNorm(w)
        self.mlp = mlp(w, cfg.mlp_ratio)
        self.blocks = nn.ModuleList(Block(w, cfg.heads, cfg.mlp_ratio) for _ in range(cfg.encoder_layers))
        self.norm_out = nn.LayerNorm(w)

    def forward(self, points, queries, query_mask=None):
        """points (B,P,6), queries (B,M,6) -> condition (B,M,C): features (C-3) then the queries' xyz."""
        kv = self.norm_kv(self.embed(points))
        x = self.embed(queries)
        q_rope = self.rope.angles(rope_coordinates(queries[..., :3], self.depth))
        p_rope = self.rope.angles(rope_coordinates(points[..., :3], self.depth))
        bias = locality_bias(queries[..., :3], points[..., :3], self.log_gain.expand(len(points), -1))
        x = x + self.cross(self.norm_q(x), kv, None, (q_rope, p_rope), bias)
        x = x + self.mlp(self.norm_mlp(x))
        for blk in self.blocks:
            x = blk(x, rope=q_rope, mask=query_mask)
        return torch.cat([self.norm_out(x), queries[..., :3]], dim=-1)


def near_features(near: torch.Tensor) -> torch.Tensor:
    """(…,8) child distances in child cells -> (…,32): exp(-s * d) for each scale and d / NEAR_MAX."""
    d = near.clamp(0.0, NEAR_MAX)
    return torch.cat([torch.exp(-s * d) for s in NEAR_SCALES] + [d / NEAR_MAX], dim=-1)


def faces_feature(faces: torch.Tensor) -> torch.Tensor:
    """Face budget (B,) -> normalized log (B,)."""
    return (torch.log(faces.float().clamp(min=1.0)) - FACES_LOG_MEAN) / FACES_LOG_SCALE


class VertexDenoiser(nn.Module):
    """Velocity of the 8 analog child bits of every occupied parent, for one level at a time.

    The network predicts the clean bits x0_hat (as Bit Diffusion does: a classification-like target,
    where a velocity network would first have to learn to copy the noise through); the output is the
    rectified-flow velocity of that prediction, v = (x_t - x0_hat) / t, so the contract stays "velocity".

    Conditioning: adaLN on time + learned level embedding + face-budget embedding; each child's
    distance to the nearest input point (`near`, in child cells) as a token feature, a local view of
    the point cloud at every level that the coarse levels can read directly; the parents'
    centres through 3D RoPE (common frame, `rope_coordinates` at depth D) and Fourier features;
    the condition tokens by cross-attention in every block, with 3D RoPE between the parents and the
    condition tokens' positions (their last 3 channels), and a Gaussian locality bias per level
    and head (radius init max(parent cell size, CONDITION_RADIUS), learned).
    """

    def __init__(self, cfg: VertexConfig):
        super().__init__()
        self.cfg = cfg
        w = cfg.width
        self.inp = nn.Linear(8, w)
        self.pos = nn.Linear(3 + 6 * cfg.fourier, w)
        self.near = nn.Linear(8 * (len(NEAR_SCALES) + 1), w)
        self.time = nn.Sequential(nn.Linear(w, w), nn.SiLU(), nn.Linear(w, w))
        self.level = nn.Embedding(cfg.depth + 1, w)  # index d = the level being created (0 unused)
        self.faces = nn.Sequential(nn.Linear(16, w), nn.SiLU(), nn.Linear(w, w))
        self.rope = Rope3d(w // cfg.heads)
        radius = [max(2.0 / 2 ** max(d - 1, 0), CONDITION_RADIUS) for d in range(cfg.depth + 1)]
        self.log_gain = nn.Embedding(cfg.depth + 1, cfg.heads)  # per level d created, per head
        with torch.no_grad():
            self.log_gain.weight.copy_(-torch.log(2 * torch.tensor(radius) ** 2)[:, None].expand(-1, cfg.heads))
        self.blocks = nn.ModuleList(AdaBlock(w, cfg.heads, cfg.mlp_ratio, cfg.condition_width - 3)
                                    for _ in range(cfg.layers))
        self.norm_out = nn.LayerNorm(w, elementwise_affine=False, eps=1e-6)
        self.ada_out = nn.Sequential(nn.SiLU(), nn.Linear(w, 2 * w))
        self.out = nn.Linear(w, 8)
        for layer in (self.ada_out[1], self.out):
            nn.init.zeros_(layer.weight)
            nn.init.zeros_(layer.bias)

    def forward(self, bits, t, level, parents, near, condition, faces, mask=None, cond_mask=None):
        """bits (B,N,8), t (B,), level (B,) int64, parents (B,N,3), near (B,N,8), condition (B,M,Cc),
        faces (B,) -> velocity (B,N,8)."""
        x0 = self.predict_x0(bits, t, level, parents, near, condition, faces, mask, cond_mask)
        return (bits - x0) / t.clamp(min=T_MIN)[:, None, None]

    def predict_x0(self, bits, t, level, parents, near, condition, faces, mask=None, cond_mask=None):
        """The clean analog bits x0_hat (B,N,8)."""
        w = self.cfg.width
        x = self.inp(bits) + self.pos(fourier_features(parents, self.cfg.fourier)) + self.near(near_features(near))
        f = faces_feature(faces)
        freqs = torch.exp((torch.arange(8, dtype=torch.float32, device=f.device) - 3.0) * math.log(2.0))  # 1/8..16
        fe = torch.cat([torch.sin(f[:, None] * freqs), torch.cos(f[:, None] * freqs)], dim=-1)
        c = self.time(timestep_embedding(t, w)) + self.level(level) + self.faces(fe)
        rope = self.rope.angles(rope_coordinates(parents, self.cfg.depth))
        feats, cond_pos = condition[..., :-3], condition[..., -3:]
        cond_rope = (rope, self.rope.angles(rope_coordinates(cond_pos, self.cfg.depth)))
        bias = locality_bias(parents, cond_pos, self.log_gain(level))
        for blk in self.blocks:
            x = blk(x, c, rope, mask, feats, cond_mask, cond_rope, bias)
        shift, scale = self.ada_out(c).chunk(2, dim=-1)
        x = self.norm_out(x) * (1.0 + scale.unsqueeze(1)) + shift.unsqueeze(1)
        return self.out(x)


class VertexModel(nn.Module):
    """Condition encoder + vertex denoiser, trained jointly."""

    def __init__(self, cfg: VertexConfig):
        super().__init__()
        self.cfg = cfg
        self.encoder = ConditionEncoder(cfg)
        self.denoiser = VertexDenoiser(cfg)

    def forward(self, batch, bits, t):
        """x0_hat (B,N,8) for the noisy bits at times t (B,)."""
        cond = self.encoder(batch["points"], batch["queries"])
        return self.denoiser.predict_x0(bits, t, batch["level"], batch["parents"], batch["near"], cond,
                                        batch["faces"], batch["token_mask"])
