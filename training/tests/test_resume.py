"""Checkpoints written before the training package was split into `run.py` and one subpackage per stage resume
under the new modules with the same contents.

`checkpoints/autoencoder.pt`, `denoiser.pt` and `teacher.pt` were written at commit 7b4792d (the last with
`nexus_training/train.py` and `vertex_train.py`) by two steps of `train.main` / `vertex_train.main` on the test
shards (`conftest.shards`), with `topology_runs.TINY` and test_vertex's sizes; `--autoencoder` named the
autoencoder's checkpoint. The predictor's is the run committed under `../checkpoints/predictor-*/`.
"""

import json
import shutil
from pathlib import Path

import pytest
import torch

HERE = Path(__file__).resolve().parent
OLD = HERE / "checkpoints"
# the predictor run in progress, committed between sessions (training/checkpoints/README.md)
PREDICTOR = next(iter(sorted((HERE.parents[0] / "checkpoints").glob("predictor-*/ckpt.pt"))), HERE / "none")


def resume(main, old: Path, out: Path, shards, args=()) -> tuple[dict, dict, list[dict]]:
    """(the old checkpoint, the one written one step later, the log rows) of `main` resumed from `old`."""
    out.mkdir(parents=True)
    shutil.copy(old, out / "ckpt.pt")
    before = torch.load(old, weights_only=False)
    main(["--data", str(shards), "--out", str(out), "--resume", "--steps", str(before["step"] + 1), *args])
    rows = [json.loads(line) for line in (out / "log.jsonl").read_text().splitlines()]
    return before, torch.load(out / "ckpt.pt", weights_only=False), rows


def check(before: dict, after: dict, rows: list[dict]) -> None:
    assert list(after) == list(before) and after["stage"] == before["stage"]
    assert after["step"] == before["step"] + 1 and after["seconds"] >= before["seconds"]
    assert rows[0]["event"] == "start" and rows[0]["resume"] is True
    assert {r["step"] for r in rows if "step" in r} == {before["step"] + 1} and rows[-1]["event"] == "done"
    # the model and AdamW went on from the stored state: one more optimizer step on every tensor
    assert set(after["model"]) == set(before["model"])
    steps = [float(s["step"]) for s in after["optimizer"]["state"].values()]
    assert steps and all(s == float(next(iter(before["optimizer"]["state"].values()))["step"]) + 1 for s in steps)
    config = json.loads(json.dumps(before["config"]))
    config["train"]["steps"] = before["step"] + 1
    assert after["config"] == config


@pytest.mark.parametrize("stage", ["autoencoder", "denoiser"])
def test_a_topology_checkpoint_of_the_old_train_module_resumes(shards, tmp_path, stage):
    from nexus_training.latent.train import main

    args = ["--stage", stage] + (["--autoencoder", str(OLD / "autoencoder.pt")] if stage == "denoiser" else [])
    before, after, rows = resume(main, OLD / f"{stage}.pt", tmp_path / stage, shards, args)
    check(before, after, rows)
    if stage == "denoiser":
        assert after["latent_scale"] == before["latent_scale"]


def test_a_vertex_checkpoint_of_the_old_vertex_train_module_resumes(shards, tmp_path):
    from nexus_training.vertex.train import main

    check(*resume(main, OLD / "teacher.pt", tmp_path / "teacher", shards, ["--stage", "teacher"]))


@pytest.mark.skipif(not PREDICTOR.exists(), reason="no predictor run is committed under training/checkpoints")
def test_the_committed_predictor_run_resumes(shards, tmp_path):
    from nexus_training.predictor.train import main

    before, after, rows = resume(main, PREDICTOR, tmp_path / "predictor", shards)
    assert list(after) == list(before) and after["step"] == before["step"] + 1
    assert after["config"]["model"] == before["config"]["model"] and rows[0]["resume"] is True
    assert after["best_face_f1"] >= before["best_face_f1"] and rows[-1]["event"] == "done"
