"""Training of the topology autoencoder and the topology denoiser, on CPU, one GPU, or many with torchrun.

    python -m nexus_training.train --stage autoencoder --config tiny --data SHARDS --out runs/ae
    python -m nexus_training.train --stage denoiser --config tiny --data SHARDS --out runs/dn \
        --autoencoder runs/ae/ckpt.pt
    torchrun --nproc_per_node 8 -m nexus_training.train ...   # DDP (gloo on CPU, nccl on CUDA)

Checkpoints (`OUT/ckpt.pt`) store the run config beside the weights; `--resume`
continues from the step and optimizer state (the data order restarts with a
fresh epoch seed). Logs are JSONL rows in `OUT/log.jsonl`; only rank 0 writes.
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import os
import platform
import time
from pathlib import Path

import numpy as np
import torch
import torch.distributed as dist
from torch.utils.data import DataLoader, DistributedSampler, RandomSampler

from . import config as C
from .data import MeshCollate, MeshDataset, dataset_info, symmetry_matrices, to_device
from .losses import autoencoder_loss, ensemble_embeddings, f1_from_counts, topology_counts, topology_loss
from .models.autoencoder import TopologyAutoencoder
from .models.denoiser import TopologyDenoiser
from .sample import euler_sample

FACE_BUCKETS = (0, 100, 500, 1000, 2000, 10**9)  # face-count bucket edges of the validation table


def hardware() -> str:
    if torch.cuda.is_available():
        return f"{torch.cuda.device_count()}x {torch.cuda.get_device_name(0)}"
    return f"CPU {platform.processor() or platform.machine()}, {torch.get_num_threads()} thread(s)"


def apply_overrides(cfg: C.RunConfig, pairs: list[str]) -> None:
    """`section.field=value` overrides, e.g. autoencoder.interval=euclidean or train.steps=100."""
    for pair in pairs:
        key, value = pair.split("=", 1)
        section, name = key.split(".", 1)
        obj = getattr(cfg, section)
        old = getattr(obj, name)
        setattr(obj, name, type(old)(value) if not isinstance(old, bool) else value.lower() in ("1", "true"))


def lr_at(step: int, t: C.TrainConfig) -> float:
    if step < t.warmup:
        return t.lr * (step + 1) / t.warmup
    p = min(1.0, (step - t.warmup) / max(1, t.steps - t.warmup))
    return t.lr * (0.1 + 0.9 * 0.5 * (1.0 + math.cos(math.pi * p)))


class Run:
    """Process-group, logging and checkpoint plumbing shared by both stages."""

    def __init__(self, out: Path):
        self.distributed = "WORLD_SIZE" in os.environ and int(os.environ["WORLD_SIZE"]) > 1
        if self.distributed:
            backend = "nccl" if torch.cuda.is_available() else "gloo"
            dist.init_process_group(backend)
            self.rank, self.world = dist.get_rank(), dist.get_world_size()
            local = int(os.environ.get("LOCAL_RANK", 0))
            if torch.cuda.is_available():
                torch.cuda.set_device(local)
            self.device = torch.device(f"cuda:{local}" if torch.cuda.is_available() else "cpu")
        else:
            self.rank, self.world = 0, 1
            self.device = torch.device("cuda" if torch.cuda.is_available() else "cpu")
        self.out = out
        self.main = self.rank == 0
        if self.main:
            out.mkdir(parents=True, exist_ok=True)

    def log(self, row: dict) -> None:
        if self.main:
            with open(self.out / "log.jsonl", "a") as f:
                f.write(json.dumps(row) + "\n")
            print(json.dumps(row), flush=True)

    def save(self, state: dict, name: str = "ckpt.pt") -> None:
        if self.main:
            tmp = self.out / (name + ".tmp")
            torch.save(state, tmp)
            os.replace(tmp, self.out / name)

    def close(self) -> None:
        if self.distributed:
            dist.destroy_process_group()


def make_loader(ds, t: C.TrainConfig, run: Run, collate, epoch: int):
    if run.distributed:
        sampler = DistributedSampler(ds, num_replicas=run.world, rank=run.rank, shuffle=True, seed=t.seed)
        sampler.set_epoch(epoch)
    else:
        g = torch.Generator().manual_seed(t.seed * 1000003 + epoch)
        sampler = RandomSampler(ds, generator=g)
    return DataLoader(ds, batch_size=t.batch_size, sampler=sampler, collate_fn=collate, num_workers=t.workers,
                      drop_last=len(ds) >= t.batch_size * run.world)


def bucket_of(faces: int) -> str:
    for lo, hi in zip(FACE_BUCKETS, FACE_BUCKETS[1:]):
        if lo <= faces < hi:
            return f"{lo}-{hi - 1}" if hi < 10**9 else f">={lo}"
    return "?"


def summarize(counts: list[tuple[int, dict]]) -> dict:
    """Micro-averaged precision/recall/F1 over meshes, in total and per face-count bucket."""
    keys = ("edge_tp", "edge_fp", "edge_fn", "face_tp", "face_fp", "face_fn")
    total = {k: sum(c[k] for _, c in counts) for k in keys}
    out = f1_from_counts(total) | {"meshes": len(counts)}
    buckets = {}
    for nf, c in counts:
        b = buckets.setdefault(bucket_of(nf), {k: 0 for k in keys} | {"meshes": 0})
        for k in keys:
            b[k] += c[k]
        b["meshes"] += 1
    order = sorted(buckets, key=lambda name: int(name.lstrip(">=").split("-")[0]))
    out["buckets"] = {name: f1_from_counts(buckets[name]) | {"meshes": buckets[name]["meshes"]} for name in order}
    return out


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


def load_checkpoint(path, model_class, config_class, section: str, device="cpu"):
    """(model in eval mode on `device`, checkpoint dict): `model_class` built from the `section` of the
    checkpoint's recorded config (less the deleted options it has off), with its weights."""
    ck = torch.load(path, map_location="cpu", weights_only=False)
    model = model_class(config_class(**C.without_deleted(section, ck["config"][section])))
    model.load_state_dict(ck["model"])
    return model.to(device).eval(), ck


def load_autoencoder(path, device="cpu") -> tuple[TopologyAutoencoder, dict]:
    return load_checkpoint(path, TopologyAutoencoder, C.AutoencoderConfig, "autoencoder", device)


def load_denoiser(path, device="cpu") -> tuple[TopologyDenoiser, dict]:
    return load_checkpoint(path, TopologyDenoiser, C.DenoiserConfig, "denoiser", device)


def start_run(args, from_dict, get_config):
    """The run folder, the checkpoint to resume (or None) and the config: the checkpoint's when
    resuming, else the named size; then the `--set` overrides (so a resumed run can get, say, a
    longer time limit), `--steps`, seeds and threads."""
    run = Run(Path(args.out))
    ckpt_path = Path(args.out) / "ckpt.pt"
    resume = None
    if args.resume and ckpt_path.exists():
        resume = torch.load(ckpt_path, map_location="cpu", weights_only=False)
        cfg = from_dict(resume["config"])
    else:
        cfg = get_config(args.config)
    apply_overrides(cfg, args.set or [])
    if args.steps is not None:
        cfg.train.steps = args.steps
    t = cfg.train
    torch.manual_seed(t.seed + run.rank)
    np.random.seed(t.seed + run.rank)
    if run.device.type == "cpu":
        torch.set_num_threads(t.threads)
    return run, resume, cfg


def make_optimizer(model, t, run: Run, resume, find_unused: bool = False):
    """AdamW, restored with the model from `resume`; the (DDP-wrapped under torchrun) net, step, seconds."""
    opt = torch.optim.AdamW(model.parameters(), lr=t.lr, weight_decay=t.weight_decay, betas=(0.9, 0.99))
    step, seconds = 0, 0.0
    if resume is not None:
        model.load_state_dict(resume["model"])
        if "optimizer" in resume:  # absent from checkpoints rebuilt by import_bundle: a fresh AdamW
            opt.load_state_dict(resume["optimizer"])
        step, seconds = resume["step"], resume["seconds"]
    net = model
    if run.distributed:
        net = torch.nn.parallel.DistributedDataParallel(
            model, device_ids=[run.device.index] if run.device.type == "cuda" else None,
            find_unused_parameters=find_unused)
    return opt, net, step, seconds


def optimizer_step(opt, model, loss, grad_clip: float) -> float:
    """Backward, global-norm clip and one optimizer step; the gradient norm before clipping."""
    opt.zero_grad(set_to_none=True)
    loss.backward()
    gn = torch.nn.utils.clip_grad_norm_(model.parameters(), grad_clip)
    opt.step()
    return float(gn)


def train(args) -> dict:
    run, resume, cfg = start_run(args, C.from_dict, C.get_config)
    t = cfg.train

    conditioned = args.stage == "denoiser" and getattr(args, "condition", None)
    train_ds = MeshDataset(args.data, "train", t.max_vertices, limit=args.limit, points=bool(conditioned))
    val_ds = MeshDataset(args.data, args.val_split, t.val_max_vertices, limit=t.val_meshes, points=bool(conditioned))
    run.log({"event": "start", "stage": args.stage, "config": C.to_dict(cfg), "train_meshes": len(train_ds),
             "train_skipped": train_ds.skipped, "val_meshes": len(val_ds), "world": run.world,
             "hardware": hardware(), "resume": resume is not None})

    ae_ck = None
    if args.stage == "autoencoder":
        model = TopologyAutoencoder(cfg.autoencoder).to(run.device)
        if t.freeze_encoder:
            model.encoder.requires_grad_(False)
    else:
        if not args.autoencoder:
            raise SystemExit("--stage denoiser needs --autoencoder CKPT")
        autoencoder, ae_ck = load_autoencoder(args.autoencoder, run.device)
        for p in autoencoder.parameters():
            p.requires_grad_(False)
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
            allx = torch.cat([m["x0"] for m in train_ds.meshes])
            latent_scale = float(allx.std())

    # the Euclidean thresholds get no gradient under the spacetime interval
    opt, net, step, seconds = make_optimizer(model, t, run, resume, find_unused=args.stage == "autoencoder")

    decoder_loss = args.stage == "denoiser" and t.decoder_weight > 0  # the denoiser batches need the topology
    collate = MeshCollate(seed=t.seed * 7919 + run.rank + step, knn=t.knn, knn_negatives=t.knn_negatives,
                          random_negatives=t.random_negatives, triplets=args.stage == "autoencoder" or decoder_loss,
                          augment=t.augment if args.stage == "autoencoder" else "none",
                          wedge_negatives=t.wedge_negatives)
    dn_collate = functools.partial(_stack_x0, topology=collate if decoder_loss else None)
    info = {"dataset": dataset_info(args.data), "hardware": hardware(), "seed": t.seed, "world": run.world}
    last_val = resume.get("val") if resume else None

    def checkpoint():
        state = {"stage": args.stage, "config": C.to_dict(cfg), "model": model.state_dict(),
                 "optimizer": opt.state_dict(), "step": step, "seconds": seconds, "val": last_val} | info
        if args.stage == "denoiser":
            state |= {"latent_scale": latent_scale, "autoencoder_path": str(args.autoencoder),
                      "condition_path": str(args.condition) if conditioned else None}
        run.save(state)

    def validate():
        if args.stage == "autoencoder":
            return validate_autoencoder(model, val_ds, run.device)
        g = torch.Generator(device=run.device).manual_seed(t.seed)
        model.eval()
        fn = lambda b: euler_sample(model, b["positions"], b["vertex_mask"], t.sample_steps, g,  # noqa: E731
                                    cond=b.get("cond")) * latent_scale
        res = validate_autoencoder(autoencoder, val_ds, run.device, fn)
        model.train()
        return res

    epoch = step // max(1, len(train_ds) // (t.batch_size * run.world))
    t0 = time.time()
    model.train()
    interrupted = False
    try:  # SIGINT (e.g. `timeout --signal=INT`) stops cleanly with a checkpoint
        while step < t.steps:
            for batch in make_loader(train_ds, t, run, collate if args.stage == "autoencoder" else dn_collate, epoch):
                if step >= t.steps:
                    break
                for group in opt.param_groups:
                    group["lr"] = lr_at(step, t)
                batch = to_device(batch, run.device)
                if args.stage == "autoencoder":
                    loss, parts = autoencoder_loss(net, batch, t.kl_weight, t.face_weight, balance=t.balance)
                else:
                    loss, parts = flow_loss(net, batch, latent_scale, autoencoder, t)
                gn = optimizer_step(opt, model, loss, t.grad_clip)
                step += 1
                now = time.time()
                seconds += now - t0
                t0 = now
                if step % t.log_every == 0 or step == 1:
                    run.log({"step": step, "seconds": round(seconds, 1), "lr": lr_at(step, t), "grad_norm": float(gn)}
                            | parts)
                if run.main and (step % t.val_every == 0 or step == t.steps):
                    last_val = validate()
                    run.log({"step": step, "seconds": round(seconds, 1), "val": last_val})
                    t0 = time.time()  # validation time is not training time
                if step % t.ckpt_every == 0 or step == t.steps:
                    checkpoint()
            epoch += 1
    except KeyboardInterrupt:
        interrupted = True
    checkpoint()
    run.log({"event": "interrupted" if interrupted else "done", "step": step, "seconds": round(seconds, 1),
             "val": last_val})
    run.close()
    return {"step": step, "seconds": seconds, "val": last_val}


def attach_condition(vertex_checkpoint, meshes: list[dict], device) -> int:
    """Gives each mesh `cond`: the condition tokens (M,C) of a frozen vertex condition encoder on its first P
    surface samples (as `vertex_eval`); returns C. The topology denoiser's point-cloud condition (paper:
    p(F | V, C)); an experiment: the bundle contract has no such input yet, so `export` refuses it."""
    from .vertex_data import condition_inputs
    from .vertex_train import load_vertex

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


def run_arguments(doc: str, stages: list[str], sizes, set_example: str) -> argparse.ArgumentParser:
    """The options every training script shares; each adds its own checkpoint input."""
    ap = argparse.ArgumentParser(description=doc, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--stage", choices=stages, required=True)
    ap.add_argument("--config", default="tiny", choices=sorted(sizes))
    ap.add_argument("--data", required=True, help="folder of shards written by `nexus prepare`")
    ap.add_argument("--out", required=True, help="run folder (ckpt.pt, log.jsonl)")
    ap.add_argument("--steps", type=int, help="override train.steps")
    ap.add_argument("--resume", action="store_true", help="continue from OUT/ckpt.pt when it exists")
    ap.add_argument("--set", action="append", help=f"override, e.g. --set {set_example}")
    ap.add_argument("--limit", type=int, help="use only the first N train meshes (debugging, overfitting)")
    ap.add_argument("--val-split", default="val", help="split used for validation")
    return ap


def main(argv=None):
    ap = run_arguments(__doc__, ["autoencoder", "denoiser"], C.SIZES, "autoencoder.interval=euclidean")
    ap.add_argument("--autoencoder", help="frozen autoencoder checkpoint (denoiser stage)")
    ap.add_argument("--condition", help="vertex checkpoint whose frozen condition encoder conditions the denoiser "
                                        "on the point cloud (experiment: not exportable yet)")
    train(ap.parse_args(argv))


if __name__ == "__main__":
    main()
