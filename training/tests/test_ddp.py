"""DDP: two processes under torchrun (gloo on CPU) train the tiny autoencoder on the test shards in step."""

import json
import os
import subprocess
import sys
from pathlib import Path

import torch

from topology_runs import TINY

HERE = Path(__file__).resolve().parent


def test_two_ranks_train_in_step_and_rank_0_writes_the_run(shards, tmp_path):
    out = tmp_path / "ae"
    sets = [x for s in [*TINY, "train.threads=1"] for x in ("--set", s)]
    env = os.environ | {"PYTHONPATH": os.pathsep.join([str(HERE.parent), str(HERE), os.environ.get("PYTHONPATH", "")]),
                        "OMP_NUM_THREADS": "1"}
    # `python -m torch.distributed.run` is `torchrun`, from the interpreter running the tests
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2",
           str(HERE / "ddp_worker.py"), "--stage", "autoencoder", "--data", str(shards), "--out", str(out),
           "--steps", "3", *sets]
    res = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr[-4000:]
    rows = [json.loads(line) for line in (out / "log.jsonl").read_text().splitlines()]
    assert rows[0]["event"] == "start" and rows[0]["world"] == 2
    assert [r["step"] for r in rows if "grad_norm" in r] == [1]  # one log row per step logged, not one per rank
    assert rows[-1]["event"] == "done" and rows[-1]["step"] == 3 and "face_f1" in rows[-1]["val"]
    ck = torch.load(out / "ckpt.pt", weights_only=False)
    assert ck["step"] == 3 and ck["world"] == 2 and ck["stage"] == "autoencoder"
    # each rank trained on its own meshes, yet both hold the same weights: the gradients were averaged
    ranks = [torch.load(out / f"model.rank{r}.pt", weights_only=False) for r in (0, 1)]
    assert all(torch.equal(ranks[0][k], ranks[1][k]) and torch.equal(ranks[0][k], ck["model"][k]) for k in ck["model"])
