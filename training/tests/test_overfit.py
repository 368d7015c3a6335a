"""The autoencoder memorizes one small mesh: edge F1 reaches 1.0 within a few hundred steps."""

import numpy as np
import torch

from nexus_training.config import AutoencoderConfig
from nexus_training.data import MeshCollate
from nexus_training.geometry import cell_centres, quantize_mesh
from nexus_training.losses import autoencoder_loss, f1_from_counts, topology_counts
from nexus_training.models.autoencoder import TopologyAutoencoder
from shardwriter import icosphere, normalize

MAX_STEPS = 800
EVAL_EVERY = 25


def test_autoencoder_overfits_one_mesh():
    torch.manual_seed(0)
    v, f = icosphere(1)
    cells, _, _, faces = quantize_mesh(normalize(v), f, 9)
    mesh = {"id": "ico", "positions": cell_centres(cells, 9), "faces": faces, "cells": cells}
    cfg = AutoencoderConfig(width=48, heads=2, encoder_blocks=1, decoder_layers=2, edge_width=16, face_width=16)
    model = TopologyAutoencoder(cfg)
    opt = torch.optim.AdamW(model.parameters(), lr=1e-3)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, MAX_STEPS, eta_min=1e-4)
    collate = MeshCollate(seed=0)
    best = {"edge_f1": 0.0, "face_f1": 0.0}
    for step in range(1, MAX_STEPS + 1):
        loss, _ = autoencoder_loss(model, collate([mesh]), kl_weight=1e-4)
        opt.zero_grad()
        loss.backward()
        opt.step()
        sched.step()
        if step % EVAL_EVERY == 0:
            model.eval()
            with torch.no_grad():
                b = collate([mesh])
                z = model.decoder(model.encode(b)[0], b["positions"])[0]
            m = f1_from_counts(topology_counts(*model.decoder.split(z), faces))
            model.train()
            best = {k: max(best[k], m[k]) for k in best}
            if m["edge_f1"] == 1.0:
                break
    assert best["edge_f1"] == 1.0, (step, best)
    assert np.isfinite(loss.item())
