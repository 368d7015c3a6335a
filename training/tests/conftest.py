import sys
from pathlib import Path

import pytest
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from shardwriter import example_meshes, write_shards  # noqa: E402

torch.set_num_threads(1)  # the suite is small; threads only contend on a shared CPU

GOLDEN = Path(__file__).resolve().parents[2] / "tests" / "golden"


@pytest.fixture(scope="session")
def shards(tmp_path_factory):
    root = tmp_path_factory.mktemp("shards")
    write_shards(root, example_meshes(0, 6), "train")
    write_shards(root, example_meshes(1, 3), "val")
    return root
