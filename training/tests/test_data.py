import numpy as np
import pytest
import torch

from nexus_training.data import (MeshCollate, MeshDataset, ShardError, incidence_matrices, read_shard, shard_files,
                                 symmetry_matrices)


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


@pytest.mark.parametrize("kind,count", [("none", 1), ("yaw8", 8), ("cube48", 48)])
def test_symmetries_map_cell_centres_onto_cell_centres(kind, count):
    mats = symmetry_matrices(kind)
    assert len(mats) == count and len({m.tobytes() for m in mats}) == count
    for m in mats:
        assert np.array_equal(m @ m.T, np.eye(3)) and np.all(np.abs(m).sum(1) == 1)
        if kind == "yaw8":
            assert np.array_equal(m[1], [0, 1, 0])  # up stays up
    cells = np.random.default_rng(0).integers(0, 512, (200, 3))
    centres = ((cells + 0.5) / 512 * 2 - 1).astype(np.float32)
    for m in mats:
        back = ((centres @ m.T + 1) / 2 * 512 - 0.5)
        assert np.array_equal(back, np.round(back)) and back.min() >= 0 and back.max() <= 511
    with pytest.raises(ValueError, match="unknown augmentation"):
        symmetry_matrices("rotate")


def test_augmented_collate_moves_the_positions_and_keeps_the_topology(shards):
    ds = MeshDataset(shards, "train")
    plain = MeshCollate(seed=0, triplets=False)([ds[0]])
    moved = [MeshCollate(seed=s, triplets=False, augment="cube48")([ds[0]]) for s in range(4)]
    assert any(not torch.equal(b["positions"], plain["positions"]) for b in moved)
    dist = torch.cdist(plain["positions"][0], plain["positions"][0])
    for b in moved:
        assert torch.equal(b["adjacency"], plain["adjacency"])
        assert torch.allclose(torch.cdist(b["positions"][0], b["positions"][0]), dist, atol=1e-5)
        assert torch.allclose(b["face_centroids"].abs().sort(-1).values,
                              plain["face_centroids"].abs().sort(-1).values, atol=1e-6)
