"""Training of the topology autoencoder and the topology denoiser, on CPU, one GPU, or many with torchrun.

    python -m nexus_training.latent.train --stage autoencoder --config tiny --data SHARDS --out runs/ae
    python -m nexus_training.latent.train --stage denoiser --config tiny --data SHARDS --out runs/dn \
        --autoencoder runs/ae/ckpt.pt
    torchrun --nproc_per_node 8 -m nexus_training.latent.train ...   # DDP (gloo on CPU, nccl on CUDA)

Checkpoints (`OUT/ckpt.pt`) store the run config beside the weights; `--resume`
continues from the step and optimizer state (the data order restarts with a
fresh epoch seed). Logs are JSONL rows in `OUT/log.jsonl`; only rank 0 writes.
The loop, checkpoints and process group are `run.py`'s, shared with the other stages.
"""

from __future__ import annotations

import functools

import numpy as np
import torch

from .. import config as C
from ..data import MeshCollate, MeshDataset, symmetry_matrices, to_device
from ..losses import autoencoder_loss, ensemble_embeddings, topology_counts, topology_loss
from ..models.autoencoder import TopologyAutoencoder
from ..models.denoiser import TopologyDenoiser
from ..run import (checkpoint_state, epochs, fit, hardware, load_checkpoint, make_optimizer, run_arguments, start_run,
                   summarize)
from ..vertex.data import condition_inputs
from ..vertex.train import load_vertex
from .sample import euler_sample


def load_autoencoder(path, device="cpu") -> tuple[TopologyAutoencoder, dict]:
    return load_checkpoint(path, TopologyAutoencoder, C.AutoencoderConfig, "autoencoder", device)


def load_denoiser(path, device="cpu") -> tuple[TopologyDenoiser, dict]:
    return load_checkpoint(path, TopologyDenoiser, C.DenoiserConfig, "denoiser", device)


def symmetric_batch(batch: dict, matrix) -> dict:
    """A one-mesh batch with its positions and face centroids under `matrix` (one of `symmetry_matrices`)."""
    m = torch.as_tensor(matrix, device=batch["positions"].device).T
    return batch | {"positions": batch["positions"] @ m, "face_centroids": batch["face_centroids"] @ m}


@torch.no_grad()
def decoded_embeddings(model: TopologyAutoencoder, batch: dict, latents_fn=None, symmetries: int = 1):
    """The edge and face embeddings (V,ce), (V,cf) of a one-mesh batch: its encoder mean (or `latents_fn(batch)`:
    latents, or a list of generated ones) decoded, at each of the first `symmetries` yaw8 symmetries of the
    mesh (core's `TopologyModels::roundtrip_embeddings`), all pooled as core's `ensemble_embeddings`."""
    matrices = symmetry_matrices("yaw8")
    if not 1 <= symmetries <= len(matrices):
        raise ValueError(f"{symmetries} symmetries is outside 1..={len(matrices)}")
    decoded = []
    for matrix in matrices[:symmetries]:
        b = batch if symmetries == 1 else symmetric_batch(batch, matrix)
        h = latents_fn(b) if latents_fn else model.encode(b)[0]
        decoded += [model.decoder.split(model.decoder(x, b["positions"], b["vertex_mask"])[0])
                    for x in (h if isinstance(h, list) else [h])]
    return ensemble_embeddings([e for e, _ in decoded]), ensemble_embeddings([f for _, f in decoded])


@torch.no_grad()
def validate_autoencoder(model: TopologyAutoencoder, val: MeshDataset, device, latents_fn=None,
                         faces_per_edge: int | None = None, min_face_probability: float | None = None,
                         symmetries: int = 1) -> dict:
    """Edge/face metrics of `decoded_embeddings` on each val mesh, decoded with `faces_per_edge` and
    `min_face_probability` as core decodes with those options."""
    model.eval()
    collate = MeshCollate(triplets=False)
    counts = []
    for m in val.meshes:
        ze, zf = decoded_embeddings(model, to_device(collate([m]), device), latents_fn, symmetries)
        counts.append((len(m["faces"]), topology_counts(ze, zf, m["faces"], model.cfg.interval, model.edge_threshold,
                                                        model.face_threshold, faces_per_edge, min_face_probability)))
    model.train()
    return summarize(counts)


def attach_condition(vertex_checkpoint, meshes: list[dict], device) -> int:
    """Gives each mesh `cond`: the condition tokens (M,C) of a frozen vertex condition encoder on its first P
    surface samples (as `vertex.eval`); returns C. The topology denoiser's point-cloud condition (paper:
    p(F | V, C)); an experiment: the bundle contract has no such input yet, so `export` refuses it."""
    vertex, _ = load_vertex(vertex_checkpoint, device)
    vcfg = vertex.cfg
    with torch.no_grad():
        for m in meshes:
            pts, qs = condition_inputs(m["points"], vcfg.points, vcfg.condition_tokens, None)
            m["cond"] = vertex.encoder(torch.from_numpy(pts)[None].to(device),
                                       torch.from_numpy(qs)[None].to(device))[0].cpu()
    return vcfg.condition_width


def _stack_x0(meshes: list[dict], topology: MeshCollate | None = None) -> dict:
    """Denoiser batches: padded x0 (B,V,L), positions (B,V,3), vertex_mask (B,V) [, cond (B,M,C)], plus the
    topology targets of `topology` (adjacency, triplets) for the decoder loss."""
    B, V = len(meshes), max(len(m["positions"]) for m in meshes)
    L = meshes[0]["x0"].shape[-1]
    x0 = torch.zeros(B, V, L)
    pos = torch.zeros(B, V, 3)
    mask = torch.zeros(B, V, dtype=torch.bool)
    for b, m in enumerate(meshes):
        n = len(m["positions"])
        x0[b, :n], pos[b, :n], mask[b, :n] = m["x0"], torch.from_numpy(m["positions"]), True
    out = {"x0": x0, "positions": pos, "vertex_mask": mask}
    if "cond" in meshes[0]:
        out["cond"] = torch.stack([m["cond"] for m in meshes])
    if topology is not None:
        t = topology(meshes)
        out |= {k: t[k] for k in ("adjacency", "triplets", "triplet_labels", "triplet_mask", "triplet_kinds")}
    return out


def flow_loss(net, batch, latent_scale: float, autoencoder=None, t: C.TrainConfig | None = None):
    """Rectified flow: x_t = (1-t) x0 + t e, target v = e - x0, MSE over real vertices; with
    `t.decoder_weight` > 0, plus the frozen autoencoder's topology loss on the decoded x0 = x_t - t v."""
    x0 = batch["x0"] / latent_scale
    B = x0.shape[0]
    tt = torch.sigmoid(torch.randn(B, device=x0.device))  # logit-normal t, as in SD3
    e = torch.randn_like(x0)
    xt = (1 - tt[:, None, None]) * x0 + tt[:, None, None] * e
    v = net(xt, tt, batch["positions"], batch["vertex_mask"], batch.get("cond"))
    m = batch["vertex_mask"].unsqueeze(-1).float()
    loss = (((v - (e - x0)) ** 2) * m).sum() / (m.sum() * x0.shape[-1])
    if t is None or t.decoder_weight <= 0:
        return loss, {"loss": loss.item()}
    x0_hat = xt - tt[:, None, None] * v
    z = autoencoder.decoder(x0_hat * latent_scale, batch["positions"], batch["vertex_mask"])
    edge, face = topology_loss(autoencoder, z, batch, t.balance)
    total = loss + t.decoder_weight * (edge + t.face_weight * face)
    return total, {"loss": total.item(), "flow": loss.item(), "edge": edge.item(), "face": face.item()}


def datasets(args, run, cfg, stage: str, resume, points: bool = False) -> tuple[MeshDataset, MeshDataset]:
    """The train and val meshes (with their surface samples when `points`), and the run's start row."""
    t = cfg.train
    train_ds = MeshDataset(args.data, "train", t.max_vertices, limit=args.limit, points=points)
    val_ds = MeshDataset(args.data, args.val_split, t.val_max_vertices, limit=t.val_meshes, points=points)
    run.log({"event": "start", "stage": stage, "config": C.to_dict(cfg), "train_meshes": len(train_ds),
             "train_skipped": train_ds.skipped, "val_meshes": len(val_ds), "world": run.world,
             "hardware": hardware(), "resume": resume is not None})
    return train_ds, val_ds


def train_autoencoder(args) -> dict:
    """The topology autoencoder: KL-regularized latents per vertex, decoded to edge and face embeddings, trained on
    the balanced edge and face losses of `losses.autoencoder_loss`."""
    run, resume, cfg = start_run(args, C.from_dict, C.get_config)
    t = cfg.train
    train_ds, val_ds = datasets(args, run, cfg, "autoencoder", resume)
    model = TopologyAutoencoder(cfg.autoencoder).to(run.device)
    if t.freeze_encoder:
        model.encoder.requires_grad_(False)
    # the Euclidean thresholds get no gradient under the spacetime interval
    opt, net, step, seconds = make_optimizer(model, t, run, resume, find_unused=True)
    collate = MeshCollate(seed=t.seed * 7919 + run.rank + step, knn=t.knn, knn_negatives=t.knn_negatives,
                          random_negatives=t.random_negatives, triplets=True, augment=t.augment,
                          wedge_negatives=t.wedge_negatives)
    info = run.info(args.data, t)

    def save(step, seconds, val):
        run.save(checkpoint_state("autoencoder", cfg, model, opt, step, seconds, val, info))

    return fit(run, t, model, opt, epochs(train_ds, t, run, collate, step),
               lambda batch: autoencoder_loss(net, batch, t.kl_weight, t.face_weight, balance=t.balance),
               lambda: validate_autoencoder(model, val_ds, run.device), save, step, seconds,
               resume.get("val") if resume else None, stop_at=args.stop_at)


def train_denoiser(args) -> dict:
    """The topology denoiser: rectified flow on the frozen autoencoder's encoder means (`flow_loss`), optionally
    conditioned on the point cloud through a frozen vertex condition encoder (`--condition`)."""
    run, resume, cfg = start_run(args, C.from_dict, C.get_config)
    t = cfg.train
    conditioned = getattr(args, "condition", None)
    train_ds, val_ds = datasets(args, run, cfg, "denoiser", resume, points=bool(conditioned))
    if not args.autoencoder:
        raise SystemExit("--stage denoiser needs --autoencoder CKPT")
    autoencoder, _ = load_autoencoder(args.autoencoder, run.device)
    autoencoder.requires_grad_(False)
    cfg.autoencoder = autoencoder.cfg
    cfg.denoiser.latent = autoencoder.cfg.latent
    cfg.denoiser.depth = autoencoder.cfg.depth
    if conditioned:
        cfg.denoiser.condition = attach_condition(args.condition, train_ds.meshes + val_ds.meshes, run.device)
    model = TopologyDenoiser(cfg.denoiser).to(run.device)
    if t.augment != "none":  # every symmetric copy of each train mesh, with its own latents
        train_ds.meshes = [m | {"positions": (m["positions"] @ s.T).astype(np.float32)}
                           for m in train_ds.meshes for s in symmetry_matrices(t.augment)]
        run.log({"event": "augmented", "augment": t.augment, "train_samples": len(train_ds)})
    # x0 = encoder mean of every train mesh, computed once (the autoencoder is frozen)
    collate0 = MeshCollate(triplets=False)
    with torch.no_grad():
        for m in train_ds.meshes:
            b = to_device(collate0([m]), run.device)
            m["x0"] = autoencoder.encode(b)[0][0].cpu()
    if resume is not None:
        latent_scale = resume["latent_scale"]
    else:
        latent_scale = float(torch.cat([m["x0"] for m in train_ds.meshes]).std())
    opt, net, step, seconds = make_optimizer(model, t, run, resume)
    topology = None
    if t.decoder_weight > 0:  # the decoder loss needs each batch's topology targets
        topology = MeshCollate(seed=t.seed * 7919 + run.rank + step, knn=t.knn, knn_negatives=t.knn_negatives,
                               random_negatives=t.random_negatives, triplets=True, augment="none",
                               wedge_negatives=t.wedge_negatives)
    info = run.info(args.data, t) | {"latent_scale": latent_scale, "autoencoder_path": str(args.autoencoder),
                                     "condition_path": str(args.condition) if conditioned else None}

    def save(step, seconds, val):
        run.save(checkpoint_state("denoiser", cfg, model, opt, step, seconds, val, info))

    def validate():
        g = torch.Generator(device=run.device).manual_seed(t.seed)
        model.eval()
        fn = lambda b: euler_sample(model, b["positions"], b["vertex_mask"], t.sample_steps, g,  # noqa: E731
                                    cond=b.get("cond")) * latent_scale
        res = validate_autoencoder(autoencoder, val_ds, run.device, fn)
        model.train()
        return res

    batches = epochs(train_ds, t, run, functools.partial(_stack_x0, topology=topology), step)
    return fit(run, t, model, opt, batches,
               lambda batch: flow_loss(net, batch, latent_scale, autoencoder, t), validate, save, step, seconds,
               resume.get("val") if resume else None, stop_at=args.stop_at)


STAGES = {"autoencoder": train_autoencoder, "denoiser": train_denoiser}


def main(argv=None):
    ap = run_arguments(__doc__, list(STAGES), C.SIZES, "autoencoder.interval=euclidean")
    ap.add_argument("--autoencoder", help="frozen autoencoder checkpoint (denoiser stage)")
    ap.add_argument("--condition", help="vertex checkpoint whose frozen condition encoder conditions the denoiser "
                                        "on the point cloud (experiment: not exportable yet)")
    args = ap.parse_args(argv)
    STAGES[args.stage](args)


if __name__ == "__main__":
    main()
