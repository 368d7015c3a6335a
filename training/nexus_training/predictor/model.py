"""The topology predictor network: local attention over each vertex's nearest vertices, fed by the surface samples
around it and by geometric features of each vertex pair (`features.mesh_features`).

Tokens are flattened over a batch: N vertices of all meshes, `neighbours` (N,K) holding global indices, so no
padding is needed and a one-mesh export is the same graph.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from . import features as feat

POSITION_CHANNELS = 3  # each time part ends with gain * x (see TopologyPredictor)


@dataclass
class PredictorConfig:
    width: int = 96  # token width C
    heads: int = 4  # attention heads of the local attention
    layers: int = 4  # local attention blocks
    mlp_ratio: float = 2.0  # MLP hidden size / width
    edge_width: int = 96  # ce ([s, t] halves; the space half starts with the COLOURS colour channels)
    face_width: int = 96  # cf ([s, t] halves; likewise)
    neighbours: int = feat.NEIGHBOURS  # K, the vertex itself included
    surface: int = feat.SURFACE  # M surface samples per vertex
    position_gain: float = 1.0  # initial gain of the edge time half's position channels (positions in mesh spacings)
    face_position_gain: float = 1.0  # likewise for the face time half
    conditioned: bool = True  # read the surface samples (p(F | V, C)); False: the vertices alone (p(F | V))
    depth: int = 9  # octree depth of the vertex cells (recorded for the bundle)


def mlp(inp: int, hidden: int, out: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(inp, hidden), nn.GELU(approximate="tanh"), nn.Linear(hidden, out))


class LocalAttention(nn.Module):
    """Each token attends to its K neighbours; keys and values carry the pair embedding (relative geometry)."""

    def __init__(self, width: int, heads: int):
        super().__init__()
        self.heads = heads
        self.q = nn.Linear(width, width)
        self.kv = nn.Linear(width, 2 * width)
        self.pair_kv = nn.Linear(width, 2 * width)
        self.proj = nn.Linear(width, width)

    def forward(self, h, neighbours, mask, pair):
        # h (N,C), neighbours (N,K), mask (N,K) bool, pair (N,K,C)
        N, C = h.shape
        K = neighbours.shape[1]
        H, Dh = self.heads, C // self.heads
        q = self.q(h).reshape(N, 1, H, Dh)
        kv = self.kv(h)[neighbours] + self.pair_kv(pair)  # (N,K,2C)
        k, v = kv[..., :C].reshape(N, K, H, Dh), kv[..., C:].reshape(N, K, H, Dh)
        logits = (q * k).sum(-1) / math.sqrt(Dh)  # (N,K,H)
        logits = logits.masked_fill(~mask[..., None], -1e9)
        a = torch.softmax(logits, dim=1)
        return self.proj((a[..., None] * v).sum(1).reshape(N, C))


class Block(nn.Module):
    def __init__(self, width: int, heads: int, mlp_ratio: float):
        super().__init__()
        self.norm1 = nn.LayerNorm(width)
        self.attn = LocalAttention(width, heads)
        self.norm2 = nn.LayerNorm(width)
        self.mlp = mlp(width, int(width * mlp_ratio), width)

    def forward(self, h, neighbours, mask, pair):
        h = h + self.attn(self.norm1(h), neighbours, mask, pair)
        return h + self.mlp(self.norm2(h))


class TopologyPredictor(nn.Module):
    """positions (N,3) in units of the mesh's spacing, neighbours (N,K), neighbour_mask (N,K), scale (N,), pair (N,K,9), surface (N,M,6),
    colour (N,) -> embeddings (N, ce + cf): edge [s, t] then face [s, t].

    Each space half starts with `a * onehot(colour)` (a learned, one per half): every two neighbours start at the
    same interval, which the rest corrects (features.py says why). Each time half ends with `gain * x`, so the edge
    interval subtracts gain^2 |x_u - x_v|^2 and the face interval grows with the triangle's area: with x in mesh
    spacings and gain 1, the colours' 2 a^2 = 2 balances it at 1.4 spacings, and vertices 3 apart start at -7, so
    far vertices are never joined, an inductive bias that lets embeddings trained on nearby pairs decode all pairs (DESIGN.md
    section 3) without far false edges.
    """

    def __init__(self, cfg: PredictorConfig):
        super().__init__()
        for width in (cfg.edge_width, cfg.face_width):
            if width % 2 or width // 2 <= max(feat.COLOURS, POSITION_CHANNELS):
                raise ValueError(f"edge and face widths must be even, with halves wider than {feat.COLOURS}")
        self.cfg = cfg
        C = cfg.width
        self.surface_in = mlp(6, C, C)
        self.vertex_in = nn.Linear(C + 1, C)
        self.pair_in = mlp(feat.PAIR_FEATURES, C, C)
        self.blocks = nn.ModuleList(Block(C, cfg.heads, cfg.mlp_ratio) for _ in range(cfg.layers))
        self.norm = nn.LayerNorm(C)
        learned = cfg.edge_width + cfg.face_width - 2 * (feat.COLOURS + POSITION_CHANNELS)
        self.head = nn.Linear(C, learned)
        self.log_gain = nn.Parameter(torch.tensor(math.log(cfg.position_gain)))  # the edge time part's
        self.log_face_gain = nn.Parameter(torch.tensor(math.log(cfg.face_position_gain)))
        self.log_colour = nn.Parameter(torch.zeros(2))  # a of the edge and of the face space half

    def forward(self, positions, neighbours, neighbour_mask, scale, pair, surface, colour):
        if not self.cfg.conditioned:  # only what the vertices say: offsets and lengths
            surface = torch.zeros_like(surface)
            pair = torch.cat([pair[..., :feat.VERTEX_PAIR_FEATURES],
                              torch.zeros_like(pair[..., feat.VERTEX_PAIR_FEATURES:])], -1)
        s = self.surface_in(surface).amax(1)  # (N,C): max over the M samples
        h = self.vertex_in(torch.cat([s, torch.log(scale)[:, None]], -1))
        pe = self.pair_in(pair)  # (N,K,C)
        for block in self.blocks:
            h = block(h, neighbours, neighbour_mask, pe)
        z = self.head(self.norm(h))
        onehot = F.one_hot(colour, feat.COLOURS).to(z.dtype)
        a = torch.exp(self.log_colour)
        out, start = [], 0
        for width, gain, ai in ((self.cfg.edge_width, self.log_gain, a[0]), (self.cfg.face_width, self.log_face_gain,
                                                                            a[1])):
            half = width // 2
            n_s, n_t = half - feat.COLOURS, half - POSITION_CHANNELS
            out += [ai * onehot, z[:, start:start + n_s], z[:, start + n_s:start + n_s + n_t],
                    torch.exp(gain) * positions]
            start += n_s + n_t
        return torch.cat(out, -1)

    def split(self, z):
        ce = self.cfg.edge_width
        return z[..., :ce], z[..., ce:]


def batch_inputs(batch: dict) -> tuple:
    """The forward arguments from a collated batch (predictor.data.collate)."""
    return (batch["positions"], batch["neighbours"], batch["neighbour_mask"], batch["scale"], batch["pair"],
            batch["surface"], batch["colour"])
