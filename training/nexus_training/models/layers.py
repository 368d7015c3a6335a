"""Shared layers: 3D RoPE, pre-LN attention blocks, SAGE convolution on dense incidence, adaLN.

Shapes: B meshes, N tokens (vertices or faces), C width, H heads, Dh = C / H.
Masks are bool with True for real tokens; padded tokens never change real ones.
Everything here exports to ONNX opset 17 with the legacy exporter.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

ROPE_BASE = 10000.0  # frequency base of the rotary embedding, as in RoFormer


def rope_coordinates(positions: torch.Tensor, depth: int) -> torch.Tensor:
    """Cell centres in [-1,1] (B,N,3) -> integer-like coordinates (pos+1)*2^(D-1) in 0..2^D."""
    return (positions + 1.0) * float(2 ** (depth - 1))


class Rope3d(nn.Module):
    """Rotary embedding with the head dimension split evenly across x, y, z."""

    def __init__(self, head_dim: int):
        super().__init__()
        if head_dim % 6 != 0:
            raise ValueError(f"head_dim {head_dim} must be divisible by 6 for 3D RoPE")
        pairs = head_dim // 6  # rotation pairs per axis
        freqs = ROPE_BASE ** (-torch.arange(pairs, dtype=torch.float32) / pairs)
        self.register_buffer("freqs", freqs, persistent=False)  # (pairs,)

    def angles(self, coords: torch.Tensor):
        """coords (B,N,3) -> cos, sin (B,1,N,Dh/2)."""
        ang = coords.unsqueeze(-1) * self.freqs  # (B,N,3,pairs)
        ang = ang.flatten(-2).unsqueeze(1)  # (B,1,N,3*pairs)
        return torch.cos(ang), torch.sin(ang)


def apply_rope(x: torch.Tensor, cos: torch.Tensor, sin: torch.Tensor) -> torch.Tensor:
    """Rotates halves of x (B,H,N,Dh) by the angles (B,1,N,Dh/2)."""
    half = x.shape[-1] // 2
    x1, x2 = x[..., :half], x[..., half:]
    return torch.cat([x1 * cos - x2 * sin, x1 * sin + x2 * cos], dim=-1)


def key_mask(mask: torch.Tensor | None):
    """(B,N) bool -> (B,1,1,N) attention mask, or None."""
    return None if mask is None else mask[:, None, None, :]


class Attention(nn.Module):
    def __init__(self, width: int, heads: int):
        super().__init__()
        self.heads = heads
        self.qkv = nn.Linear(width, 3 * width)
        self.proj = nn.Linear(width, width)

    def forward(self, x, rope=None, mask=None):
        B, N, C = x.shape
        qkv = self.qkv(x).reshape(B, N, 3, self.heads, C // self.heads).permute(2, 0, 3, 1, 4)
        q, k, v = qkv[0], qkv[1], qkv[2]  # (B,H,N,Dh)
        if rope is not None:
            q, k = apply_rope(q, *rope), apply_rope(k, *rope)
        y = F.scaled_dot_product_attention(q, k, v, attn_mask=key_mask(mask))  # (B,H,N,Dh)
        return self.proj(y.transpose(1, 2).reshape(B, N, C))


class CrossAttention(nn.Module):
    """Queries from the tokens, keys and values from condition tokens (B,M,Cc)."""

    def __init__(self, width: int, cond_width: int, heads: int):
        super().__init__()
        self.heads = heads
        self.q = nn.Linear(width, width)
        self.kv = nn.Linear(cond_width, 2 * width)
        self.proj = nn.Linear(width, width)

    def forward(self, x, cond, cond_mask=None, rope=None, bias=None):
        """rope: optional (query angles, key angles), each a (cos, sin) pair of `Rope3d.angles`;
        bias: optional additive attention logits (B,H,N,M) (used without `cond_mask`)."""
        B, N, C = x.shape
        M = cond.shape[1]
        q = self.q(x).reshape(B, N, self.heads, C // self.heads).transpose(1, 2)
        kv = self.kv(cond).reshape(B, M, 2, self.heads, C // self.heads).permute(2, 0, 3, 1, 4)
        k = kv[0]
        if rope is not None:
            q, k = apply_rope(q, *rope[0]), apply_rope(k, *rope[1])
        mask = key_mask(cond_mask) if bias is None else bias
        y = F.scaled_dot_product_attention(q, k, kv[1], attn_mask=mask)
        return self.proj(y.transpose(1, 2).reshape(B, N, C))


def squared_distances(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """a (B,N,3), b (B,M,3) -> (B,N,M) squared Euclidean distances (matmul form, exports to ONNX)."""
    ab = torch.matmul(a, b.transpose(1, 2))
    return ((a * a).sum(-1, keepdim=True) - 2.0 * ab + (b * b).sum(-1).unsqueeze(1)).clamp(min=0.0)


def mlp(width: int, ratio: float) -> nn.Sequential:
    hidden = int(width * ratio)
    return nn.Sequential(nn.Linear(width, hidden), nn.GELU(approximate="tanh"), nn.Linear(hidden, width))


class Block(nn.Module):
    """Pre-LN transformer block: x + attn(LN x), then x + mlp(LN x)."""

    def __init__(self, width: int, heads: int, mlp_ratio: float = 4.0):
        super().__init__()
        self.norm1 = nn.LayerNorm(width)
        self.attn = Attention(width, heads)
        self.norm2 = nn.LayerNorm(width)
        self.mlp = mlp(width, mlp_ratio)

    def forward(self, x, rope=None, mask=None):
        x = x + self.attn(self.norm1(x), rope, mask)
        return x + self.mlp(self.norm2(x))


def modulate(x, shift, scale):
    """adaLN: x (B,N,C) * (1 + scale) + shift, with shift/scale (B,C)."""
    return x * (1.0 + scale.unsqueeze(1)) + shift.unsqueeze(1)


class AdaBlock(nn.Module):
    """DiT block with adaLN-Zero time conditioning and an optional cross-attention."""

    def __init__(self, width: int, heads: int, mlp_ratio: float = 4.0, cond_width: int = 0):
        super().__init__()
        self.norm1 = nn.LayerNorm(width, elementwise_affine=False, eps=1e-6)
        self.attn = Attention(width, heads)
        self.norm2 = nn.LayerNorm(width, elementwise_affine=False, eps=1e-6)
        self.mlp = mlp(width, mlp_ratio)
        self.cross = None
        if cond_width > 0:
            self.norm_cross = nn.LayerNorm(width)
            self.cross = CrossAttention(width, cond_width, heads)
        self.ada = nn.Sequential(nn.SiLU(), nn.Linear(width, 6 * width))
        nn.init.zeros_(self.ada[1].weight)
        nn.init.zeros_(self.ada[1].bias)

    def forward(self, x, c, rope=None, mask=None, cond=None, cond_mask=None, cond_rope=None, cond_bias=None):
        # c (B,C) time embedding; cond (B,M,Cc) condition tokens; cond_rope (token, condition) RoPE angles;
        # cond_bias (B,H,N,M) additive cross-attention logits
        s1, g1, a1, s2, g2, a2 = self.ada(c).chunk(6, dim=-1)
        x = x + a1.unsqueeze(1) * self.attn(modulate(self.norm1(x), s1, g1), rope, mask)
        if self.cross is not None and cond is not None:
            x = x + self.cross(self.norm_cross(x), cond, cond_mask, cond_rope, cond_bias)
        return x + a2.unsqueeze(1) * self.mlp(modulate(self.norm2(x), s2, g2))


class SageConv(nn.Module):
    """GraphSAGE with mean aggregation as a dense matmul: dst + GELU(W_s LN(dst) + W_n (A @ LN(src))).

    A (B,Nd,Ns) is the row-normalized incidence (`vertex_from_face` or `face_from_vertex`),
    so padded rows and columns are zero and export is a plain MatMul.
    """

    def __init__(self, width: int):
        super().__init__()
        self.norm_dst = nn.LayerNorm(width)
        self.norm_src = nn.LayerNorm(width)
        self.lin_self = nn.Linear(width, width)
        self.lin_neigh = nn.Linear(width, width, bias=False)

    def forward(self, dst, src, agg):
        neigh = torch.matmul(agg, self.norm_src(src))  # (B,Nd,C)
        return dst + F.gelu(self.lin_self(self.norm_dst(dst)) + self.lin_neigh(neigh), approximate="tanh")


def fourier_features(x: torch.Tensor, freqs: int) -> torch.Tensor:
    """(…,3) in [-1,1] -> (…,3 + 6*freqs): x, sin(2^k pi x), cos(2^k pi x)."""
    scales = (2.0 ** torch.arange(freqs, dtype=x.dtype, device=x.device)) * math.pi  # (freqs,)
    ang = (x.unsqueeze(-1) * scales).flatten(-2)  # (…,3*freqs)
    return torch.cat([x, torch.sin(ang), torch.cos(ang)], dim=-1)


def timestep_embedding(t: torch.Tensor, dim: int, max_period: float = 10000.0) -> torch.Tensor:
    """t (B,) in [0,1] -> (B,dim) sinusoidal embedding of 1000 t."""
    half = dim // 2
    freqs = torch.exp(-math.log(max_period) * torch.arange(half, dtype=torch.float32, device=t.device) / half)
    args = (t.float() * 1000.0).unsqueeze(-1) * freqs  # (B,half)
    return torch.cat([torch.cos(args), torch.sin(args)], dim=-1)
