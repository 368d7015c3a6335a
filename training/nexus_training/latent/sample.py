"""Euler sampling of the topology denoiser (rectified flow, t = 1 noise -> t = 0 data)."""

from __future__ import annotations

import torch


@torch.no_grad()
def euler_sample(denoiser, positions, vertex_mask=None, steps: int = 8, generator=None, noise=None,
                 cond=None, cond_mask=None):
    """positions (B,V,3) -> latents x0 (B,V,L) by integrating dx/dt = v from t=1 to t=0 in `steps` steps."""
    B, V, _ = positions.shape
    L = denoiser.cfg.latent
    x = noise if noise is not None else torch.randn((B, V, L), generator=generator, device=positions.device)
    ts = torch.linspace(1.0, 0.0, steps + 1, device=positions.device)
    for i in range(steps):
        t = ts[i].expand(B)
        v = denoiser(x, t, positions, vertex_mask, cond, cond_mask)
        x = x + (ts[i + 1] - ts[i]) * v  # dt < 0
    return x
