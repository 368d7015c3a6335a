"""The bundle's model contract, read from `engine/contract.json`: the one file that the engine and the export scripts
share, so that a model's ONNX names and shapes are written down once (docs/bundle.md explains it)."""

from __future__ import annotations

import json
from functools import lru_cache
from pathlib import Path

CONTRACT = Path(__file__).resolve().parents[2] / "engine" / "contract.json"


@lru_cache(maxsize=None)
def models() -> dict:
    """model name -> {"stage", "inputs", "outputs"}, each tensor a [name, shape] pair."""
    return json.loads(CONTRACT.read_text())["models"]


def names(model: str) -> tuple[list[str], list[str]]:
    """The model's input and output names, in order."""
    m = models()[model]
    return [t[0] for t in m["inputs"]], [t[0] for t in m["outputs"]]


def dtype(model: str, tensor: str) -> str:
    """The tensor's element type: float32 unless the model's `dtypes` names another."""
    return models()[model].get("dtypes", {}).get(tensor, "float32")


def dynamic_axes(model: str) -> dict:
    """`torch.onnx.export`'s dynamic_axes: each tensor's upper-case (dynamic) axes by position."""
    m = models()[model]
    out = {}
    for name, shape in m["inputs"] + m["outputs"]:
        axes = {i: a for i, a in enumerate(shape) if isinstance(a, str) and a[:1].isupper()}
        if axes:
            out[name] = axes
    return out


def spec(model: str) -> tuple[list[str], list[str], dict]:
    """(input names, output names, dynamic axes): what an export needs."""
    return (*names(model), dynamic_axes(model))


def shapes(model: str, dims: dict) -> tuple[list, list]:
    """The manifest shapes of the inputs and outputs at the bundle's `dims`: dims entries (and their `a+b` sums)
    resolved, dynamic axes kept as their symbols."""
    def axis(a):
        if isinstance(a, int) or a[:1].isupper():
            return a
        return sum(int(dims[part]) for part in a.split("+"))
    m = models()[model]
    return ([[axis(a) for a in s] for _, s in m["inputs"]], [[axis(a) for a in s] for _, s in m["outputs"]])
