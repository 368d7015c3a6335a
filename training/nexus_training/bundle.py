"""What every export into a bundle shares (docs/bundle.md): the format name, ONNX graphs under the contract's
names and dynamic axes, the tolerances, file hashes and the record of a training run.

Graphs have no batch axis, float32, opset 17, legacy exporter (`dynamo=False`), single file.
"""

from __future__ import annotations

import hashlib
import io
from pathlib import Path

import onnx
import torch
from torch import nn

from . import contract

OPSET = 17
BUNDLE_FORMAT = "nexus-bundle-v1"
IO_TARGET_VERTICES = 37  # the io.npz mesh is the val mesh whose vertex count is closest to this
ONNX_TOLERANCE = 1e-4  # torch vs onnx reference evaluator, absolute + relative


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def to_onnx(module: nn.Module, name: str, args: tuple) -> onnx.ModelProto:
    """The checked ONNX graph of `module` under the bundle contract's names and dynamic axes of model `name`."""
    in_names, out_names, axes = contract.spec(name)
    buf = io.BytesIO()
    torch.onnx.export(module, args, buf, input_names=in_names, output_names=out_names, dynamic_axes=axes,
                      opset_version=OPSET, dynamo=False, do_constant_folding=True)
    proto = onnx.load_from_string(buf.getvalue())
    onnx.checker.check_model(proto, full_check=True)
    return proto


def training_record(ck: dict) -> dict:
    """What a bundle manifest records of the run that wrote a checkpoint."""
    return {"steps": ck["step"], "seconds": round(ck["seconds"], 1), "hardware": ck.get("hardware"),
            "seed": ck.get("seed"), "world": ck.get("world"), "target_steps": ck["config"]["train"]["steps"],
            "config": ck["config"]}
