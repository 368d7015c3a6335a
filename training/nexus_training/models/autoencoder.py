"""Topology autoencoder (paper, "Topology Autoencoder"): mesh graph -> per-vertex latents -> spacetime embeddings."""

from __future__ import annotations

import torch
from torch import nn

from ..config import AutoencoderConfig
from .layers import Block, Rope3d, SageConv, fourier_features, rope_coordinates

LOGVAR_RANGE = (-20.0, 10.0)  # clamp of the bottleneck log-variance, for numerical safety
LOGVAR_INIT = -6.0  # initial log-variance: start nearly deterministic so the decoder is not drowned in noise


class TopologyEncoder(nn.Module):
    """Vertex and face nodes with interleaved SAGE convolutions and vertex attention; KL head -> mean, logvar (B,V,L)."""

    def __init__(self, cfg: AutoencoderConfig):
        super().__init__()
        self.cfg = cfg
        feat = 3 + 6 * cfg.fourier
        self.vertex_in = nn.Linear(feat, cfg.width)
        self.face_in = nn.Linear(feat, cfg.width)
        self.face_convs = nn.ModuleList(SageConv(cfg.width) for _ in range(cfg.encoder_blocks))
        self.vertex_convs = nn.ModuleList(SageConv(cfg.width) for _ in range(cfg.encoder_blocks))
        self.blocks = nn.ModuleList(Block(cfg.width, cfg.heads, cfg.mlp_ratio) for _ in range(cfg.encoder_blocks))
        self.rope = Rope3d(cfg.width // cfg.heads)
        self.norm = nn.LayerNorm(cfg.width)
        self.head = nn.Linear(cfg.width, 2 * cfg.latent)
        with torch.no_grad():
            self.head.bias[cfg.latent:] = LOGVAR_INIT

    def forward(self, positions, face_centroids, vertex_from_face, face_from_vertex, vertex_mask=None):
        # positions (B,V,3), face_centroids (B,F,3), vertex_from_face (B,V,F), face_from_vertex (B,F,V)
        v = self.vertex_in(fourier_features(positions, self.cfg.fourier))  # (B,V,C)
        f = self.face_in(fourier_features(face_centroids, self.cfg.fourier))  # (B,F,C)
        rope = self.rope.angles(rope_coordinates(positions, self.cfg.depth))
        for face_conv, vertex_conv, block in zip(self.face_convs, self.vertex_convs, self.blocks):
            f = face_conv(f, v, face_from_vertex)
            v = vertex_conv(v, f, vertex_from_face)
            v = block(v, rope, vertex_mask)
        mean, logvar = self.head(self.norm(v)).chunk(2, dim=-1)  # (B,V,L) each
        return mean, logvar.clamp(*LOGVAR_RANGE)


class TopologyDecoder(nn.Module):
    """Transformer over vertices (3D RoPE) -> embeddings (B,V,ce+cf): edge [s,t] first, then face [s,t]."""

    def __init__(self, cfg: AutoencoderConfig):
        super().__init__()
        self.cfg = cfg
        self.latent_in = nn.Linear(cfg.latent, cfg.width)
        self.blocks = nn.ModuleList(Block(cfg.width, cfg.heads, cfg.mlp_ratio) for _ in range(cfg.decoder_layers))
        self.rope = Rope3d(cfg.width // cfg.heads)
        self.norm = nn.LayerNorm(cfg.width)
        out = cfg.edge_width if cfg.shared else cfg.edge_width + cfg.face_width
        self.head = nn.Linear(cfg.width, out)

    def forward(self, latents, positions, vertex_mask=None):
        # latents (B,V,L), positions (B,V,3)
        x = self.latent_in(latents)
        rope = self.rope.angles(rope_coordinates(positions, self.cfg.depth))
        for block in self.blocks:
            x = block(x, rope, vertex_mask)
        z = self.head(self.norm(x))  # (B,V,ce[+cf])
        if self.cfg.shared:
            z = torch.cat([z, z], dim=-1)  # the face embedding is the edge embedding
        return z

    def split(self, z):
        """(…,ce+cf) -> edge (…,ce), face (…,cf)."""
        ce = self.cfg.edge_width
        return z[..., :ce], z[..., ce:]


class TopologyAutoencoder(nn.Module):
    """Encoder + KL bottleneck + decoder; holds the learned thresholds of the Euclidean ablation."""

    def __init__(self, cfg: AutoencoderConfig):
        super().__init__()
        if cfg.shared and cfg.face_width != cfg.edge_width:
            raise ValueError("shared embeddings need face_width == edge_width")
        self.cfg = cfg
        self.encoder = TopologyEncoder(cfg)
        self.decoder = TopologyDecoder(cfg)
        # logit = threshold - distance for the Euclidean variant; unused by the spacetime interval
        self.edge_threshold = nn.Parameter(torch.tensor(1.0))
        self.face_threshold = nn.Parameter(torch.tensor(1.0))

    def encode(self, batch):
        return self.encoder(batch["positions"], batch["face_centroids"], batch["vertex_from_face"],
                            batch["face_from_vertex"], batch["vertex_mask"])

    def forward(self, batch, sample: bool = True):
        """Returns mean, logvar (B,V,L) and embeddings (B,V,ce+cf)."""
        mean, logvar = self.encode(batch)
        h = mean + torch.exp(0.5 * logvar) * torch.randn_like(mean) if sample else mean
        z = self.decoder(h, batch["positions"], batch["vertex_mask"])
        return mean, logvar, z
