"""Dataclass configs and the registry of named sizes ("tiny" for CPU, "small"/"base" for GPU)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field


@dataclass
class AutoencoderConfig:
    depth: int = 9  # octree depth D of the quantized positions (RoPE coordinates 0..2^D)
    latent: int = 8  # L, per-vertex latent size of the KL bottleneck
    width: int = 96  # transformer / graph hidden width
    heads: int = 4  # attention heads (width / heads must be divisible by 6 for 3D RoPE)
    encoder_blocks: int = 2  # each block = vertex<->face SAGE convs + one vertex attention block
    decoder_layers: int = 3  # transformer blocks of the decoder
    edge_width: int = 32  # ce, edge embedding size ([s, t] halves of ce/2)
    face_width: int = 32  # cf, face embedding size ([s, t] halves of cf/2)
    interval: str = "spacetime"  # "spacetime" (Minkowski) or "euclidean" (ablation, learned thresholds)
    shared: bool = False  # ablation: faces use the edge embedding instead of their own
    fourier: int = 8  # sinusoidal frequencies per axis for the encoder's position features
    mlp_ratio: float = 4.0  # MLP hidden size / width in every block


@dataclass
class DenoiserConfig:
    depth: int = 9  # octree depth D (RoPE coordinates)
    latent: int = 8  # L, must equal the autoencoder's latent size
    width: int = 96  # transformer width
    heads: int = 4  # attention heads (width / heads divisible by 6)
    layers: int = 4  # adaLN transformer blocks
    condition: int = 0  # width of the optional condition tokens (0 = no cross-attention)
    mlp_ratio: float = 4.0  # MLP hidden size / width


@dataclass
class TrainConfig:
    steps: int = 3000  # optimizer steps
    batch_size: int = 4  # meshes per step (per process under DDP)
    lr: float = 1e-3  # peak AdamW learning rate
    warmup: int = 100  # linear warm-up steps, then cosine decay to lr / 10
    weight_decay: float = 0.01  # AdamW weight decay
    grad_clip: float = 1.0  # global gradient-norm clip
    max_vertices: int = 400  # meshes with more vertices are skipped (memory is O(V^2) for edges)
    kl_weight: float = 1e-4  # weight of the KL term of the autoencoder
    face_weight: float = 1.0  # weight of the face loss relative to the edge loss
    balance: str = "groups"  # BCE balancing: "groups" (TP/TN/FP/FN means, the paper), "label" (positives,
    # negatives) or "none" (plain mean: the paper's "w/o balance loss")
    decoder_weight: float = 0.0  # denoiser stage: weight of the frozen decoder's topology loss (as the autoencoder's)
    # on the predicted x0 = x_t - t v, so that the denoiser lands where the decoder decodes right; 0 = plain flow
    augment: str = "none"  # grid symmetries (data.symmetry_matrices): "none", "yaw8" (flips and swap of x and z, y up
    # stays up) or "cube48"; the autoencoder draws one per mesh and step, the denoiser trains on every symmetric copy
    # of each mesh with the encoder's latents of that copy (for an autoencoder trained so); ours, not the paper's
    freeze_encoder: bool = False  # autoencoder stage: train the decoder only, so that the latents (and a denoiser
    # trained on them) stay valid; for fine-tuning a shipped pair (import_bundle)
    random_negatives: int = 2  # random negative triplets per vertex
    knn_negatives: int = 2  # nearby-vertex negative triplets per vertex
    knn: int = 8  # neighbourhood size for the nearby-vertex negatives
    wedge_negatives: int = 0  # wedge triplets per vertex (two true edges, not a face: losses.wedges), the
    # candidates a false diagonal makes at decoding; ours, not the paper's (0 = the paper's negatives)
    val_every: int = 250  # steps between validation passes
    val_meshes: int = 96  # at most this many validation meshes per pass
    val_max_vertices: int = 1000  # validation skips meshes above this size (the CPU decodes all pairs)
    sample_steps: int = 8  # Euler steps when the denoiser's validation generates latents
    ckpt_every: int = 250  # steps between checkpoints
    log_every: int = 10  # steps between JSONL log rows
    seed: int = 0  # seed of torch, numpy and the data order
    workers: int = 0  # DataLoader worker processes
    threads: int = 1  # torch intra-op threads on CPU


@dataclass
class VertexConfig:
    depth: int = 9  # octree depth D: levels 1..D are created, RoPE coordinates 0..2^D
    points: int = 1024  # P, surface points with normals fed to the condition encoder
    near_points: int = 0  # surface points the `near` input measures to (0, as in checkpoints older than the field: the
    # P condition points); more keep it informative at the deep levels, whose cells are far smaller than P's spacing
    condition_tokens: int = 128  # M, FPS queries = condition tokens
    condition_width: int = 99  # C of the condition tokens: C-3 encoder features (width / heads divisible by 6) + xyz
    encoder_layers: int = 1  # self-attention blocks after the queries' cross-attention
    width: int = 96  # denoiser width
    heads: int = 4  # attention heads (width / heads divisible by 6 for 3D RoPE)
    layers: int = 4  # adaLN blocks of the denoiser, each with a cross-attention to the condition
    fourier: int = 9  # sinusoidal frequencies per axis of the point and parent-centre features
    mlp_ratio: float = 2.0  # MLP hidden size / width


@dataclass
class VertexTrainConfig:
    steps: int = 700  # optimizer steps
    batch_size: int = 8  # (mesh, level) samples per step (per process under DDP)
    lr: float = 1e-3  # peak AdamW learning rate
    warmup: int = 100  # linear warm-up steps, then cosine decay to lr / 10
    weight_decay: float = 0.01  # AdamW weight decay
    grad_clip: float = 1.0  # global gradient-norm clip
    max_tokens: int = 512  # a level with more parents is cropped to a random Morton-contiguous window
    level_uniform: float = 0.5  # level sampling: this share uniform over 1..D, the rest by token count
    val_every: int = 250  # steps between validation passes (teacher-forced, on val)
    val_meshes: int = 96  # at most this many validation meshes per pass
    ckpt_every: int = 250  # steps between checkpoints
    log_every: int = 10  # steps between JSONL log rows
    seed: int = 0  # seed of torch, numpy and the data order
    workers: int = 0  # DataLoader worker processes
    threads: int = 1  # torch intra-op threads on CPU
    max_minutes: float = 0.0  # > 0: stop cleanly (checkpoint, "time_limit" row) after this much training time
    # distillation (stage "student"): reflow on pairs (noise, teacher sample) at teacher-forced parents
    teacher_steps: int = 8  # Euler steps of the teacher that make each pair
    student_steps: int = 2  # the sampling steps per level the student is shipped with (recorded in the bundle)


@dataclass
class VertexRunConfig:
    vertex: VertexConfig = field(default_factory=VertexConfig)
    train: VertexTrainConfig = field(default_factory=VertexTrainConfig)


def _vertex_tiny() -> VertexRunConfig:
    return VertexRunConfig(VertexConfig(near_points=8192))


def _vertex_small() -> VertexRunConfig:
    return VertexRunConfig(
        VertexConfig(points=4096, near_points=8192, condition_tokens=256, condition_width=195, encoder_layers=2,
                     width=192, heads=4, layers=8, mlp_ratio=4.0),
        VertexTrainConfig(steps=40000, batch_size=32, lr=5e-4, max_tokens=4096, val_every=2000, ckpt_every=1000,
                          workers=4, threads=4),
    )


VERTEX_SIZES = {"tiny": _vertex_tiny, "small": _vertex_small}


def get_vertex_config(name: str) -> VertexRunConfig:
    if name not in VERTEX_SIZES:
        raise KeyError(f"unknown vertex config {name!r}; known: {sorted(VERTEX_SIZES)}")
    return VERTEX_SIZES[name]()


def vertex_from_dict(d: dict) -> VertexRunConfig:
    return VertexRunConfig(VertexConfig(**d["vertex"]), VertexTrainConfig(**d["train"]))


@dataclass
class RunConfig:
    autoencoder: AutoencoderConfig = field(default_factory=AutoencoderConfig)
    denoiser: DenoiserConfig = field(default_factory=DenoiserConfig)
    train: TrainConfig = field(default_factory=TrainConfig)


def _tiny() -> RunConfig:
    return RunConfig()


# The GPU sizes train with what lifted the CPU round trip at equal steps (training/experiments/0017-augmentation.md,
# 0020-wedge-negatives.md); `tiny` keeps the paper's negatives so that the shipped bundle reproduces.
_GPU_RECIPE = dict(augment="yaw8", wedge_negatives=4)


def _small() -> RunConfig:
    return RunConfig(
        AutoencoderConfig(width=192, heads=8, encoder_blocks=3, decoder_layers=6,
                          edge_width=64, face_width=64, latent=16),
        DenoiserConfig(width=192, heads=4, layers=8, latent=16),
        TrainConfig(steps=20000, batch_size=16, lr=5e-4, max_vertices=2000, val_every=1000, ckpt_every=1000,
                    workers=4, threads=4, **_GPU_RECIPE),
    )


def _base() -> RunConfig:
    return RunConfig(
        AutoencoderConfig(width=384, heads=8, encoder_blocks=4, decoder_layers=12, edge_width=64, face_width=64,
                          latent=16),
        DenoiserConfig(width=384, heads=8, layers=12, latent=16),
        TrainConfig(steps=100000, batch_size=16, lr=3e-4, warmup=2000, max_vertices=4000, val_every=2000,
                    ckpt_every=2000, workers=8, threads=8, **_GPU_RECIPE),
    )


SIZES = {"tiny": _tiny, "small": _small, "base": _base}


def get_config(name: str) -> RunConfig:
    """Returns a fresh copy of a named size; raises KeyError with the known names."""
    if name not in SIZES:
        raise KeyError(f"unknown config {name!r}; known: {sorted(SIZES)}")
    return SIZES[name]()


def to_dict(cfg: RunConfig) -> dict:
    return dataclasses.asdict(cfg)


# Options deleted after they measured level or worse (training/experiments/), by config section, with the value that
# meant "off": a checkpoint or bundle manifest saved with them off still loads; one that used them says so.
DELETED_TRAIN_KEYS = {"flip_negatives": False, "graph_negative_weight": 0.0, "crowded_face_weight": 0.0}
DELETED_MODEL_KEYS = {
    "autoencoder": {"decoder_fourier": 0},  # absolute positions in the decoder (0013-decoder-positions.md)
    "denoiser": {"fourier": 0},  # absolute positions in the denoiser's input (0013-decoder-positions.md)
}
DELETED_KEYS = {"train": DELETED_TRAIN_KEYS, **DELETED_MODEL_KEYS}


def without_deleted(section: str, d: dict) -> dict:
    """A copy of the recorded `section` of a config without its deleted keys; ValueError naming the key when the
    record used one (a value other than its "off")."""
    d = dict(d)
    for key, off in DELETED_KEYS.get(section, {}).items():
        if key in d and d.pop(key) != off:
            raise ValueError(f"this run used {section}.{key}, which was deleted (see training/experiments/)")
    return d


def from_dict(d: dict) -> RunConfig:
    return RunConfig(
        AutoencoderConfig(**without_deleted("autoencoder", d["autoencoder"])),
        DenoiserConfig(**without_deleted("denoiser", d["denoiser"])),
        TrainConfig(**without_deleted("train", d["train"])),
    )
