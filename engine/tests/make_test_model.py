"""Builds the small random-weight test models of `nexus-engine`.

The models have exactly the ONNX inputs and outputs of the bundle contract (engine/contract.json)
(topology_encoder, topology_decoder, topology_denoiser) and the same kinds of
layers as the trained ones: LayerNorm, scaled_dot_product_attention with a
3D RoPE built from integer-like coordinates, GELU MLPs, and a SAGE-style mean
aggregation that is a dense matmul with the incidence matrices. The weights
are random (seed 0): the files test that tract loads and runs the exported
graphs and matches PyTorch, not that the models are any good.

Writes, under engine/tests/data/bundle/:
- topology_{encoder,decoder,denoiser}.onnx (opset 17, legacy exporter,
  single file, dynamic V and F axes),
- <name>.io.npz: inputs and PyTorch outputs at V=37, F=70 (the encoder's
  file also holds the `faces` it was built from, int32),
- <name>.io2.npz: the same at V=61, F=110 (the dynamic axis),
- manifest.json (nexus-bundle-v1, sha256 of every model file).

Run: .venv-test/bin/python engine/tests/make_test_model.py
"""

import hashlib
import json
import math
import os

import numpy as np
import torch
from torch import nn
import torch.nn.functional as F

DEPTH = 9
LATENT = 8
EDGE_WIDTH = 8
FACE_WIDTH = 8
WIDTH = 36
HEADS = 3
LAYERS = 2
HEAD_DIM = WIDTH // HEADS  # 12: 6 rotation pairs, 2 per axis
OUT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "data", "bundle")


def rope_angles(positions):
    """[V, HEAD_DIM // 2] angles: 2 frequencies per axis of (p + 1) * 2^(D-1)."""
    coords = (positions + 1.0) * float(2 ** (DEPTH - 1))
    pairs_per_axis = HEAD_DIM // 6
    freqs = torch.tensor(
        [1.0 / (64.0 ** (i / pairs_per_axis)) for i in range(pairs_per_axis)]
    )
    return torch.cat([coords[:, a : a + 1] * freqs for a in range(3)], dim=1)


def apply_rope(x, cos, sin):
    """Rotates the pairs (x[2i], x[2i+1]) of x [1, H, V, HEAD_DIM]."""
    x1 = x[..., 0::2]
    x2 = x[..., 1::2]
    r1 = x1 * cos - x2 * sin
    r2 = x1 * sin + x2 * cos
    return torch.stack([r1, r2], dim=-1).flatten(-2)


class Block(nn.Module):
    """Pre-norm transformer block over the vertices with RoPE attention."""

    def __init__(self):
        super().__init__()
        self.norm1 = nn.LayerNorm(WIDTH)
        self.qkv = nn.Linear(WIDTH, 3 * WIDTH)
        self.proj = nn.Linear(WIDTH, WIDTH)
        self.norm2 = nn.LayerNorm(WIDTH)
        self.mlp = nn.Sequential(
            nn.Linear(WIDTH, 2 * WIDTH), nn.GELU(), nn.Linear(2 * WIDTH, WIDTH)
        )

    def forward(self, h, cos, sin):
        v = h.shape[0]
        qkv = self.qkv(self.norm1(h)).reshape(v, 3, HEADS, HEAD_DIM)
        q, k, val = (qkv[:, i].transpose(0, 1).unsqueeze(0) for i in range(3))
        q = apply_rope(q, cos, sin)
        k = apply_rope(k, cos, sin)
        a = F.scaled_dot_product_attention(q, k, val)
        a = a[0].transpose(0, 1).reshape(v, WIDTH)
        h = h + self.proj(a)
        return h + self.mlp(self.norm2(h))


def rope_tables(positions):
    ang = rope_angles(positions)
    return torch.cos(ang), torch.sin(ang)


class Sage(nn.Module):
    """Mean aggregation of the other node kind, as a dense matmul."""

    def __init__(self):
        super().__init__()
        self.norm = nn.LayerNorm(WIDTH)
        self.own = nn.Linear(WIDTH, WIDTH)
        self.other = nn.Linear(WIDTH, WIDTH)

    def forward(self, h, other, incidence):
        return h + F.gelu(self.own(self.norm(h)) + self.other(incidence @ other))


class Encoder(nn.Module):
    def __init__(self):
        super().__init__()
        self.vin = nn.Linear(3, WIDTH)
        self.fin = nn.Linear(3, WIDTH)
        self.v_sage = nn.ModuleList(Sage() for _ in range(LAYERS))
        self.f_sage = nn.ModuleList(Sage() for _ in range(LAYERS))
        self.blocks = nn.ModuleList(Block() for _ in range(LAYERS))
        self.norm = nn.LayerNorm(WIDTH)
        self.head = nn.Linear(WIDTH, 2 * LATENT)

    def forward(self, positions, face_centroids, vertex_from_face, face_from_vertex):
        cos, sin = rope_tables(positions)
        hv = self.vin(positions)
        hf = self.fin(face_centroids)
        for vs, fs, block in zip(self.v_sage, self.f_sage, self.blocks):
            hv, hf = vs(hv, hf, vertex_from_face), fs(hf, hv, face_from_vertex)
            hv = block(hv, cos, sin)
        out = self.head(self.norm(hv))
        return out[:, :LATENT], out[:, LATENT:]


class Decoder(nn.Module):
    def __init__(self):
        super().__init__()
        self.inp = nn.Linear(LATENT, WIDTH)
        self.blocks = nn.ModuleList(Block() for _ in range(LAYERS))
        self.norm = nn.LayerNorm(WIDTH)
        self.head = nn.Linear(WIDTH, EDGE_WIDTH + FACE_WIDTH)

    def forward(self, latents, positions):
        cos, sin = rope_tables(positions)
        h = self.inp(latents)
        for block in self.blocks:
            h = block(h, cos, sin)
        return self.head(self.norm(h))


class Denoiser(nn.Module):
    def __init__(self):
        super().__init__()
        self.inp = nn.Linear(LATENT, WIDTH)
        self.time = nn.Sequential(
            nn.Linear(WIDTH, WIDTH), nn.GELU(), nn.Linear(WIDTH, WIDTH)
        )
        self.blocks = nn.ModuleList(Block() for _ in range(LAYERS))
        self.norm = nn.LayerNorm(WIDTH)
        self.head = nn.Linear(WIDTH, LATENT)
        half = WIDTH // 2
        self.register_buffer(
            "freqs", torch.exp(-math.log(1000.0) * torch.arange(half) / half)
        )

    def forward(self, latents, t, positions):
        cos, sin = rope_tables(positions)
        ang = t.reshape(1, 1) * 1000.0 * self.freqs.reshape(1, -1)
        temb = self.time(torch.cat([torch.cos(ang), torch.sin(ang)], dim=1))
        h = self.inp(latents) + temb
        for block in self.blocks:
            h = block(h, cos, sin)
        return self.head(self.norm(h))


def random_mesh(rng, v, f):
    """Distinct cell-centre positions and f distinct non-degenerate faces."""
    cells = rng.choice(2**DEPTH, size=(v * 4, 3))
    cells = np.unique(cells, axis=0)[:v]
    assert len(cells) == v
    positions = ((cells + 0.5) / 2**DEPTH * 2 - 1).astype(np.float32)
    faces = set()
    while len(faces) < f:
        tri = tuple(sorted(rng.choice(v, size=3, replace=False).tolist()))
        faces.add(tri)
    faces = np.array(sorted(faces), dtype=np.int32)
    rng.shuffle(faces)
    return positions, faces


def incidence(positions, faces):
    """The contract's dense matrices, built independently of the Rust code."""
    v, f = len(positions), len(faces)
    vf = np.zeros((v, f), np.float32)
    fv = np.zeros((f, v), np.float32)
    for j, tri in enumerate(faces):
        for i in tri:
            vf[i, j] = 1.0
            fv[j, i] = 1.0 / 3.0
    deg = vf.sum(axis=1, keepdims=True)
    vf = np.where(deg > 0, vf / np.maximum(deg, 1.0), 0.0).astype(np.float32)
    centroids = positions[faces].mean(axis=1).astype(np.float32)
    return centroids, vf, fv


def export(model, name, args, input_names, output_names, dynamic):
    path = os.path.join(OUT, f"{name}.onnx")
    torch.onnx.export(
        model,
        args,
        path,
        input_names=input_names,
        output_names=output_names,
        dynamic_axes=dynamic,
        opset_version=17,
        dynamo=False,
    )
    return path


def save_io(name, suffix, inputs, outputs, extra=None):
    arrays = {k: v.detach().numpy().astype(np.float32) for k, v in inputs.items()}
    arrays.update(
        {k: v.detach().numpy().astype(np.float32) for k, v in outputs.items()}
    )
    if extra:
        arrays.update(extra)
    np.savez_compressed(os.path.join(OUT, f"{name}.{suffix}.npz"), **arrays)


def sha256(path):
    with open(path, "rb") as f:
        return hashlib.sha256(f.read()).hexdigest()


TOPOLOGY_MODELS = ("topology_encoder", "topology_decoder", "topology_denoiser")


def contract_io(name, dims):
    """(input names, shapes, output names, shapes) of a model in engine/contract.json at these dims."""
    with open(os.path.join(os.path.dirname(__file__), "..", "contract.json")) as f:
        model = json.load(f)["models"][name]

    def shape(s):
        return [a if isinstance(a, int) or a[:1].isupper() else sum(dims[p] for p in a.split("+")) for a in s]

    return ([t[0] for t in model["inputs"]], [shape(t[1]) for t in model["inputs"]],
            [t[0] for t in model["outputs"]], [shape(t[1]) for t in model["outputs"]])


def main():
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    os.makedirs(OUT, exist_ok=True)
    encoder, decoder, denoiser = Encoder().eval(), Decoder().eval(), Denoiser().eval()
    # names and shapes from the bundle contract, at this bundle's dims
    dims = {"latent": LATENT, "edge_width": EDGE_WIDTH, "face_width": FACE_WIDTH}
    specs = {name: contract_io(name, dims) for name in TOPOLOGY_MODELS}
    modules = {
        "topology_encoder": encoder,
        "topology_decoder": decoder,
        "topology_denoiser": denoiser,
    }

    def inputs_at(name, v, f):
        positions, faces = random_mesh(rng, v, f)
        pos = torch.from_numpy(positions)
        if name == "topology_encoder":
            c, vf, fv = incidence(positions, faces)
            return (
                [pos, torch.from_numpy(c), torch.from_numpy(vf), torch.from_numpy(fv)],
                {"faces": faces},
            )
        latents = torch.randn(v, LATENT)
        if name == "topology_decoder":
            return [latents, pos], None
        return [latents, torch.tensor([0.7]), pos], None

    models = {}
    with torch.no_grad():
        for name, (ins, in_shapes, outs, out_shapes) in specs.items():
            module = modules[name]
            dynamic = {}
            for n, shape in zip(ins + outs, in_shapes + out_shapes):
                axes = {i: d for i, d in enumerate(shape) if isinstance(d, str)}
                if axes:
                    dynamic[n] = axes
            args, extra = inputs_at(name, 37, 70)
            path = export(module, name, tuple(args), ins, outs, dynamic)
            for suffix, (a, e) in [
                ("io", (args, extra)),
                ("io2", inputs_at(name, 61, 110)),
            ]:
                result = module(*a)
                if not isinstance(result, tuple):
                    result = (result,)
                save_io(name, suffix, dict(zip(ins, a)), dict(zip(outs, result)), e)
            models[name] = {
                "file": f"{name}.onnx",
                "sha256": sha256(path),
                "inputs": [{"name": n, "shape": s} for n, s in zip(ins, in_shapes)],
                "outputs": [{"name": n, "shape": s} for n, s in zip(outs, out_shapes)],
            }
            print(f"{path}: {os.path.getsize(path)} bytes")

    manifest = {
        "format": "nexus-bundle-v1",
        "name": "engine-test-random",
        "dims": {
            "depth": DEPTH,
            "latent": LATENT,
            "edge_width": EDGE_WIDTH,
            "face_width": FACE_WIDTH,
            "width": WIDTH,
            "layers": LAYERS,
            "heads": HEADS,
        },
        "models": models,
        "sampler": {"steps": 4, "sampler": "euler"},
        "dataset": None,
        "training": {"steps": 0, "seconds": 0, "hardware": "none", "seed": 0},
        "metrics": {"note": "random weights (engine/tests/make_test_model.py)"},
    }
    with open(os.path.join(OUT, "manifest.json"), "w") as f:
        json.dump(manifest, f, indent=2)
        f.write("\n")


if __name__ == "__main__":
    main()
