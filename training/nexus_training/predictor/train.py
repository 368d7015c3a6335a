"""Training of the topology predictor on CPU (or one GPU, or many with torchrun), resumable.

    python -m nexus_training.predictor.train --data SHARDS --out runs/predictor
    python -m nexus_training.predictor.train --data SHARDS --out runs/predictor --resume --steps 20000

Each step draws `batch_size` train meshes (the predictor is exactly invariant to rotations, so none are drawn). The loss is the label-balanced BCE of the edge interval over candidate pairs (each vertex's
neighbours, the true edges, random pairs) plus that of the face interval over candidate triplets (the faces, the
edge graph's other triangles, wedges, flipped diagonals, neighbour and random triplets): O(V K) per mesh, never
O(V^2). Validation decodes all pairs of each val mesh as core does (threshold, and the cap of two faces per edge).
Logs: OUT/log.jsonl, with the training seconds of every row (the learning curve); checkpoints OUT/ckpt.pt (the last) and
OUT/best.pt (the best by val cap-2 face F1).
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import torch

from ..data import MeshDataset
from ..losses import (_keys, balanced_bce, edge_interval, face_interval, flips, graph_triangles, topology_counts,
                      unique_edges, wedges)
from ..run import Run, apply_overrides, fit, hardware, run_folder_arguments, summarize
from . import features as feat
from .remesh import remeshed
from .model import PredictorConfig, TopologyPredictor, batch_inputs


@dataclasses.dataclass
class PredictorTrainConfig:
    steps: int = 20000
    batch_size: int = 4  # meshes per step
    lr: float = 1e-3
    warmup: int = 200
    weight_decay: float = 0.01
    grad_clip: float = 1.0
    max_vertices: int = 3000  # train meshes with more vertices are skipped
    face_weight: float = 1.0
    logit_clip: float = 8.0  # logits clamped to [-clip, clip] before the BCE: pairs beyond it stop pulling
    random_pairs: int = 2  # random negative pairs per vertex
    knn_triplets: int = 4  # triplets (i, two neighbours of i) per vertex
    wedge_triplets: int = 2  # wedges of the true edge graph per vertex
    random_triplets: int = 1  # random triplets per vertex
    remeshed_share: float = 0.5  # share of steps' meshes with the pipeline's vertices (remesh.py), not the artist's
    min_points: int = 0  # > 0: each train mesh keeps a random subset of its surface samples, log-uniform in count
    # between this and all of them (users give clouds of any density; 0: all)
    val_every: int = 1000
    val_meshes: int = 96
    val_max_vertices: int = 1000
    ckpt_every: int = 250
    log_every: int = 25
    seed: int = 0
    threads: int = 2


def thin_points(meshes: list[dict], least: int, seed: int) -> None:
    """Each mesh keeps a uniform random subset of its surface samples, `least` to all of them (log-uniform count,
    drawn once per mesh): the features then cover the densities users give (`nexus generate` keeps up to 8,192
    points, `tools/eval_set.py` gives 2,048)."""
    rng = np.random.default_rng([seed, 7])
    for m in meshes:
        total = len(m["points"])
        if total <= least:
            continue
        count = int(round(np.exp(rng.uniform(np.log(least), np.log(total)))))
        m["points"] = m["points"][np.sort(rng.choice(total, size=count, replace=False))]


def remeshed_meshes(meshes: list[dict], cache: Path, seed: int, write: bool) -> list[dict]:
    """Each mesh's `remeshed` twin (in the same order), computed once per run folder (minutes for the train split)
    and cached there."""
    done = torch.load(cache, weights_only=False) if cache.exists() else {}
    out, computed = [], False
    for i, m in enumerate(meshes):
        if m["id"] not in done:
            r = remeshed(m, np.random.default_rng([seed, i]))
            done[m["id"]] = {"positions": r["positions"], "faces": r["faces"]}
            computed = True
        out.append({"id": m["id"] + "#remeshed", "points": m["points"]} | done[m["id"]])
    if write and computed:  # the cache is tens of MB: rewritten only when it grew
        torch.save(done, cache)
    return out


def attach_features(meshes: list[dict], cfg: PredictorConfig) -> None:
    for m in meshes:
        if "features" not in m:
            m["features"] = feat.mesh_features(m["positions"], m["points"], cfg.neighbours, cfg.surface)


class PredictorCollate:
    """Meshes -> one flattened batch: the forward inputs (global neighbour indices), edge pairs and labels,
    face triplets and labels, and `offsets` (B+1) of each mesh's vertices."""

    def __init__(self, t: PredictorTrainConfig, seed: int):
        self.t, self.rng = t, np.random.default_rng(seed)

    def pairs(self, m: dict, f: dict) -> tuple[np.ndarray, np.ndarray]:
        V = len(m["positions"])
        nb, mask = f["neighbours"], f["neighbour_mask"]
        i = np.repeat(np.arange(V), nb.shape[1] - 1).reshape(V, -1)
        cand = [np.stack([i[mask[:, 1:]], nb[:, 1:][mask[:, 1:]]], 1)]
        true = unique_edges(m["faces"])
        cand.append(true)
        cand.append(self.rng.integers(0, V, size=(V * self.t.random_pairs, 2)))
        e = np.sort(np.concatenate(cand), 1)
        e = e[e[:, 0] != e[:, 1]]
        keys = np.unique(e[:, 0] * V + e[:, 1])
        labels = np.isin(keys, true[:, 0] * V + true[:, 1]).astype(np.float32)
        return np.stack([keys // V, keys % V], 1), labels

    def triplets(self, m: dict, f: dict) -> tuple[np.ndarray, np.ndarray]:
        V, faces = len(m["positions"]), m["faces"]
        nb, mask = f["neighbours"], f["neighbour_mask"]
        real = mask[:, 1:].sum(1)  # neighbours per vertex (without itself)
        parts = [np.sort(faces, 1), graph_triangles(faces, V), wedges(faces, V, self.t.wedge_triplets, self.rng),
                 flips(faces)]
        centre = np.repeat(np.arange(V), self.t.knn_triplets)
        if real.max(initial=0) > 0:
            a = 1 + (self.rng.random(len(centre)) * real[centre]).astype(np.int64)
            b = 1 + (self.rng.random(len(centre)) * real[centre]).astype(np.int64)
            parts.append(np.stack([centre, nb[centre, a], nb[centre, b]], 1))
        parts.append(self.rng.integers(0, V, size=(V * self.t.random_triplets, 3)))
        tri = np.concatenate([p.reshape(-1, 3).astype(np.int64) for p in parts])
        tri = tri[(tri[:, 0] != tri[:, 1]) & (tri[:, 1] != tri[:, 2]) & (tri[:, 0] != tri[:, 2])]
        tri = np.sort(tri, 1)
        keys, first = np.unique(_keys(tri, V), return_index=True)
        labels = np.isin(keys, _keys(faces, V)).astype(np.float32)
        return tri[first], labels

    def __call__(self, meshes: list[dict]) -> dict:
        cols = {k: [] for k in ("positions", "neighbours", "neighbour_mask", "scale", "pair", "surface", "colour",
                                "pairs", "pair_labels", "triplets", "triplet_labels")}
        offset, offsets = 0, [0]
        for m in meshes:
            f, pos = m["features"], m["positions"]
            e, el = self.pairs(m, f)
            tri, tl = self.triplets(m, f)
            cols["positions"].append((pos / f["spacing"]).astype(np.float32))  # in units of the mesh's spacing
            cols["neighbours"].append(f["neighbours"] + offset)
            for k in ("neighbour_mask", "scale", "pair", "surface", "colour"):
                cols[k].append(f[k])
            cols["pairs"].append(e + offset)
            cols["pair_labels"].append(el)
            cols["triplets"].append(tri + offset)
            cols["triplet_labels"].append(tl)
            offset += len(pos)
            offsets.append(offset)
        out = {k: torch.from_numpy(np.concatenate(v)) for k, v in cols.items()}
        out["offsets"] = torch.tensor(offsets)
        return out


def predictor_loss(model, batch, face_weight: float, logit_clip: float):
    """Label-balanced BCE of the edge and face intervals. The logits are clamped (zero gradient outside), so a true
    edge or face whose position term puts it at -10 to -100 (a long edge, a large face) stops raising every
    interval: in experiment 0001 those pulled val F1 down after step 400."""
    core = model if hasattr(model, "cfg") else model.module
    z = model(*batch_inputs(batch))
    ze, zf = core.split(z)
    e = batch["pairs"]
    edge_logits = edge_interval(ze[e[:, 0]], ze[e[:, 1]]).clamp(-logit_clip, logit_clip)
    edge = balanced_bce(edge_logits, batch["pair_labels"], balance="label")
    t = batch["triplets"]
    face_logits = face_interval(zf[t[:, 0]], zf[t[:, 1]], zf[t[:, 2]]).clamp(-logit_clip, logit_clip)
    face = balanced_bce(face_logits, batch["triplet_labels"], balance="label")
    total = edge + face_weight * face
    return total, {"loss": total.item(), "edge": edge.item(), "face": face.item()}


@torch.no_grad()
def embeddings(model: TopologyPredictor, mesh: dict) -> tuple[torch.Tensor, torch.Tensor]:
    """(ze (V,ce), zf (V,cf)) of one mesh in its own frame."""
    b = PredictorCollate(PredictorTrainConfig(), 0)([mesh])
    return model.split(model(*batch_inputs(b)))


@torch.no_grad()
def validate(model: TopologyPredictor, meshes: list[dict]) -> dict:
    model.eval()
    out = {}
    for name, cap in (("threshold", None), ("cap2", 2)):
        counts = []
        for m in meshes:
            ze, zf = embeddings(model, m)
            counts.append((len(m["faces"]), topology_counts(ze, zf, m["faces"], faces_per_edge=cap)))
        out[name] = summarize(counts)
    model.train()
    return out


def load_predictor(path, device="cpu") -> tuple[TopologyPredictor, dict]:
    ck = torch.load(path, map_location="cpu", weights_only=False)
    model = TopologyPredictor(PredictorConfig(**ck["config"]["model"]))
    model.load_state_dict(ck["model"])
    return model.to(device).eval(), ck


def train_predictor(args) -> dict:
    run = Run(Path(args.out))
    ckpt_path = Path(args.out) / "ckpt.pt"
    resume = torch.load(ckpt_path, map_location="cpu", weights_only=False) if args.resume and ckpt_path.exists() \
        else None
    if resume:
        cfg = SimpleNamespace(model=PredictorConfig(**resume["config"]["model"]),
                              train=PredictorTrainConfig(**resume["config"]["train"]))
    else:
        cfg = SimpleNamespace(model=PredictorConfig(), train=PredictorTrainConfig())
    apply_overrides(cfg, args.set or [])
    if args.steps is not None:
        cfg.train.steps = args.steps
    t, mc = cfg.train, cfg.model
    config = {k: dataclasses.asdict(v) for k, v in vars(cfg).items()}
    torch.manual_seed(t.seed + run.rank)
    if run.device.type == "cpu":
        torch.set_num_threads(t.threads)
    train_ds = MeshDataset(args.data, "train", t.max_vertices, limit=args.limit, points=True)
    val_ds = MeshDataset(args.data, "val", t.val_max_vertices, limit=t.val_meshes, points=True)
    t0 = time.time()
    twins = remeshed_meshes(train_ds.meshes, Path(args.out) / "remeshed.pt", t.seed, run.main) \
        if t.remeshed_share > 0 else []
    if t.min_points > 0:
        thin_points(train_ds.meshes + twins, t.min_points, t.seed)
    attach_features(train_ds.meshes + twins + val_ds.meshes, mc)
    run.log({"event": "start", "config": config, "train_meshes": len(train_ds),
             "remeshed_meshes": sum(len(m["faces"]) > 0 for m in twins), "train_skipped": train_ds.skipped,
             "val_meshes": len(val_ds), "features_s": round(time.time() - t0, 1), "hardware": hardware(),
             "resume": resume is not None})
    model = TopologyPredictor(mc).to(run.device)
    opt = torch.optim.AdamW(model.parameters(), lr=t.lr, weight_decay=t.weight_decay, betas=(0.9, 0.99))
    step, seconds, val, best = 0, 0.0, None, -1.0
    if resume:
        model.load_state_dict(resume["model"])
        opt.load_state_dict(resume["optimizer"])
        step, seconds, val = resume["step"], resume["seconds"], resume.get("val")
        best = resume.get("best_face_f1", -1.0)
    net = model
    if run.distributed:
        net = torch.nn.parallel.DistributedDataParallel(model)
    info = run.info(args.data, t)

    def checkpoint(step, seconds, val, name="ckpt.pt"):
        run.save({"stage": "predictor", "config": config, "model": model.state_dict(), "optimizer": opt.state_dict(),
                  "step": step, "seconds": seconds, "val": val, "best_face_f1": best} | info, name)

    def batches():
        """Batches of random train meshes, each its twin with probability `remeshed_share`; each process draws
        from its own meshes."""
        collate = PredictorCollate(t, t.seed * 7919 + run.rank + step)
        rng = np.random.default_rng(t.seed * 104729 + run.rank + step)
        shard = np.arange(run.rank, len(train_ds), run.world)
        while True:
            picks = rng.choice(shard, size=t.batch_size)
            twin = rng.random(t.batch_size) < t.remeshed_share
            yield collate([twins[i] if tw and twins and len(twins[i]["faces"]) else train_ds.meshes[i]
                           for i, tw in zip(picks, twin)])

    def loss_fn(batch):
        loss, parts = predictor_loss(net, batch, t.face_weight, t.logit_clip)
        return loss, {"gain": float(model.log_gain.detach().exp()),
                      "face_gain": float(model.log_face_gain.detach().exp()),
                      "colour_gain": model.log_colour.detach().exp().tolist()} | parts

    def keep_best(step, seconds, v):
        nonlocal best
        if v["cap2"]["face_f1"] > best:  # the run keeps its best model by val, not its last
            best = v["cap2"]["face_f1"]
            checkpoint(step, seconds, v, "best.pt")

    return fit(run, t, model, opt, batches(), loss_fn, lambda: validate(model, val_ds.meshes), checkpoint, step,
               seconds, val, stop_at=args.stop_at, on_val=keep_best)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    run_folder_arguments(ap, "model.width=128 --set train.lr=5e-4")
    train_predictor(ap.parse_args(argv))


if __name__ == "__main__":
    main()
