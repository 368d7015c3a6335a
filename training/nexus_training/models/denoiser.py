"""Topology denoiser (paper, "Topology Generative Model"): rectified-flow velocity on per-vertex latents."""

from __future__ import annotations

from torch import nn

from ..config import DenoiserConfig
from .layers import AdaBlock, Rope3d, modulate, rope_coordinates, timestep_embedding

TIME_FREQ_DIM = 256  # width of the sinusoidal time features before the MLP


class TopologyDenoiser(nn.Module):
    """x_t (B,V,L), t (B,), positions (B,V,3) [, condition tokens (B,M,Cc)] -> velocity (B,V,L).

    Vertex positions enter through 3D RoPE only (relative; absolute features generated worse:
    training/experiments/0013-decoder-positions.md); the condition cross-attention exists only when
    `cfg.condition > 0` (the vertex issue switches it on).
    """

    def __init__(self, cfg: DenoiserConfig):
        super().__init__()
        self.cfg = cfg
        self.latent_in = nn.Linear(cfg.latent, cfg.width)
        self.time = nn.Sequential(nn.Linear(TIME_FREQ_DIM, cfg.width), nn.SiLU(), nn.Linear(cfg.width, cfg.width))
        self.blocks = nn.ModuleList(
            AdaBlock(cfg.width, cfg.heads, cfg.mlp_ratio, cfg.condition) for _ in range(cfg.layers))
        self.rope = Rope3d(cfg.width // cfg.heads)
        self.norm = nn.LayerNorm(cfg.width, elementwise_affine=False, eps=1e-6)
        self.final_ada = nn.Sequential(nn.SiLU(), nn.Linear(cfg.width, 2 * cfg.width))
        self.out = nn.Linear(cfg.width, cfg.latent)
        for layer in (self.final_ada[1], self.out):
            nn.init.zeros_(layer.weight)
            nn.init.zeros_(layer.bias)

    def forward(self, x, t, positions, vertex_mask=None, cond=None, cond_mask=None):
        c = self.time(timestep_embedding(t, TIME_FREQ_DIM))  # (B,C)
        h = self.latent_in(x)  # (B,V,C)
        rope = self.rope.angles(rope_coordinates(positions, self.cfg.depth))
        for block in self.blocks:
            h = block(h, c, rope, vertex_mask, cond, cond_mask)
        shift, scale = self.final_ada(c).chunk(2, dim=-1)
        return self.out(modulate(self.norm(h), shift, scale))  # (B,V,L)
