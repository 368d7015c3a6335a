import numpy as np
import pytest
import torch

from nexus_training.data import MeshCollate, MeshDataset, ShardError, incidence_matrices, read_shard, shard_files


def test_reads_the_contract_layout(shards):
    ds = MeshDataset(shards, "train")
    assert len(ds) == 6
    m = ds[0]
    assert m["id"] == "synthetic/mesh0"
    assert m["positions"].dtype == np.float32 and m["faces"].max() < len(m["positions"])
    # positions are the cell centres of the cells
    assert np.array_equal(m["positions"], (((m["cells"] + 0.5) / 512) * 2 - 1).astype(np.float32))
    assert len(MeshDataset(shards, "train", max_vertices=50)) < 6


def test_rejects_a_foreign_format(tmp_path):
    from safetensors.numpy import save_file
    save_file({"x": np.zeros(1, np.float32)}, str(tmp_path / "train-00000.safetensors"), metadata={"format": "x"})
    with pytest.raises(ShardError):
        read_shard(shard_files(tmp_path, "train")[0])


def test_incidence_rows_are_normalized():
    vf, fv = incidence_matrices(np.array([[0, 1, 2], [0, 2, 3]]), 5)
    assert np.allclose(vf[0], [0.5, 0.5]) and np.allclose(vf[1], [1.0, 0.0]) and np.allclose(vf[4], 0.0)
    assert np.allclose(fv.sum(1), 1.0) and np.allclose(fv[1], [1 / 3, 0, 1 / 3, 1 / 3, 0])


def test_collate_pads_with_masks(shards):
    ds = MeshDataset(shards, "train")
    b = MeshCollate(seed=0)([ds[0], ds[2]])
    nv = [len(ds[0]["positions"]), len(ds[2]["positions"])]
    V = max(nv)
    assert b["positions"].shape == (2, V, 3) and b["vertex_mask"].sum(1).tolist() == nv
    small = int(np.argmin(nv))
    assert torch.all(b["adjacency"][small, nv[small]:] == 0)
    assert torch.all(b["vertex_from_face"][small, nv[small]:] == 0)
    # adjacency is symmetric and counts each edge of the mesh
    assert torch.equal(b["adjacency"], b["adjacency"].transpose(1, 2))
    assert b["triplet_labels"][b["triplet_mask"]].sum() == sum(len(ds[i]["faces"]) for i in (0, 2))
