"""`latent.train.main` under torchrun for test_ddp.py: every rank also writes its weights (model.rank<R>.pt) when the
run checkpoints, so that the test can compare the ranks."""

import sys

import torch

from nexus_training import run
from nexus_training.latent import train

_save = run.Run.save


def save_every_rank(self, state: dict, name: str = "ckpt.pt") -> None:
    _save(self, state, name)
    self.out.mkdir(parents=True, exist_ok=True)
    torch.save(state["model"], self.out / f"model.rank{self.rank}.pt")


run.Run.save = save_every_rank

if __name__ == "__main__":
    train.main(sys.argv[1:])
