"""Short topology training runs at a tiny size on the test shards, shared by the tests that train."""

import torch

from nexus_training.latent import train

TINY = ["autoencoder.width=24", "autoencoder.heads=2", "autoencoder.encoder_blocks=1", "autoencoder.decoder_layers=1",
        "autoencoder.edge_width=8", "autoencoder.face_width=8", "autoencoder.latent=4", "denoiser.width=24",
        "denoiser.heads=2", "denoiser.layers=1", "train.batch_size=2", "train.val_every=2", "train.ckpt_every=2",
        "train.sample_steps=1"]


def run_topology(shards, out, stage, steps, extra=(), args=()) -> dict:
    """`train.main` for `steps` steps with the TINY sizes plus `extra` overrides; returns the checkpoint."""
    sets = [x for s in [*TINY, *extra] for x in ("--set", s)]
    train.main(["--stage", stage, "--data", str(shards), "--out", str(out), "--steps", str(steps), *sets, *args])
    return torch.load(out / "ckpt.pt", weights_only=False)
