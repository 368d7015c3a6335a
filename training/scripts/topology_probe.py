"""Diagnostics of the topology models (most figures of training/experiments/0012 to 0026).

    python scripts/topology_probe.py noise --autoencoder AE.pt --data SHARDS [--meshes 48]
        round-trip edge/face F1 when the encoder mean gets Gaussian noise of sigma x the latents' std
    python scripts/topology_probe.py capped --denoiser DN.pt --data SHARDS [--meshes 32] [--steps 2,8]
        [--samples 1,4] [--autoencoder AE.pt]
        generation F1 from the true vertices, decoded at threshold 0 and count-capped as the budget
        selection does (the 3F/2 strongest edges, then the F strongest faces; F = the true face count);
        steps 0 decodes zero latents (the prior's mean), the baseline of what the denoiser adds; with K
        samples, the decoded embeddings of K generated latents pooled (`ensemble_embeddings`, as
        `--topology-samples K` in the CLI; `--pool latents`: their mean latent, decoded once)
    python scripts/topology_probe.py candidates --autoencoder AE.pt --data SHARDS [--meshes 96] [--caps 2]
        [--denoiser DN.pt --steps 2] [--min-face-probability 0.0625] [--symmetries 8] [--split train]
        [--max-vertices 400]
        round-trip (with a denoiser: generation) F1 at threshold 0 and with each faces-per-edge cap (and each
        minimum face probability), by face bucket; the face candidates (triangles of the predicted edge graph)
        that are not faces: how many the face interval keeps, by the number of their edges that are true; and
        for each minimum face probability under the first cap, the faces that decoding misses and keeps wrongly;
        for each cap, the true faces no decoding under it can keep (on edges with more faces than the cap) and the
        face F1 that leaves at best;
        with K symmetries, the embeddings of the first K yaw8 images of each mesh pooled (the round trip's
        symmetric ensemble; with a denoiser, one generated latent per image); with --split train, N train meshes
        spaced evenly through that split instead of the first N val meshes; --max-vertices keeps the smaller meshes only
    python scripts/topology_probe.py gap --autoencoder AE.pt --data SHARDS [--denoiser DN.pt] [--meshes 96]
        overfitting: round-trip (and with a denoiser, generation at --steps) F1 on train and on val meshes of
        the same size (at most 400 vertices, the training cap), every k-th mesh of each split
"""

from __future__ import annotations

import argparse
import itertools
import json
import math

import numpy as np
import torch

from nexus_training.data import MeshCollate, MeshDataset
from nexus_training.losses import (EDGE_CAP_PER_VERTEX, _counts, _keys, candidate_threshold, decode_topology,
                                   edge_logits, ensemble_embeddings, f1_from_counts, face_log_probability,
                                   face_logits, topology_counts, triangles_of, unique_edges)
from nexus_training.latent.sample import euler_sample
from nexus_training.latent.train import decoded_embeddings, load_autoencoder, load_denoiser, validate_autoencoder
from nexus_training.run import summarize

COLLATE = MeshCollate(triplets=False)


def probe_meshes(data: str, meshes: int, split: str = "val", max_vertices: int = 1000) -> MeshDataset:
    """The first N val meshes, or N train meshes spaced evenly through the split (its order follows the sources);
    either way those of at most `max_vertices` vertices (1000, as in the validation during training)."""
    ds = MeshDataset(data, split, limit=meshes if split == "val" else None)
    ds.meshes = [m for m in ds.meshes if len(m["positions"]) <= max_vertices]
    if split != "val":
        ds.meshes = ds.meshes[::max(1, len(ds.meshes) // meshes)][:meshes]
    return ds


@torch.no_grad()
def noise(a) -> None:
    ae, _ = load_autoencoder(a.autoencoder, "cpu")
    val = probe_meshes(a.data, a.meshes)
    std = torch.cat([ae.encode(COLLATE([m]))[0][0] for m in val.meshes]).std().item()
    g = torch.Generator().manual_seed(0)
    for sigma in (0.0, 0.05, 0.1, 0.2, 0.4):
        def noisy(b, sigma=sigma):
            mu = ae.encode(b)[0]
            return mu + sigma * std * torch.randn(mu.shape, generator=g)
        r = validate_autoencoder(ae, val, "cpu", noisy)
        print(json.dumps({"sigma": sigma, "latent_std": round(std, 3), "edge_f1": round(r["edge_f1"], 4),
                          "face_f1": round(r["face_f1"], 4)}), flush=True)


def decode_counts(ze, zf, faces: np.ndarray, cap: bool) -> dict:
    """tp/fp/fn of edges and faces, at threshold 0 or count-capped by the true face count."""
    V, F = ze.shape[0], len(faces)
    logits = edge_logits(ze[None], "spacetime")[0]
    upper = torch.triu(torch.ones(V, V, dtype=torch.bool), 1) & (logits > 0)
    if cap and int(upper.sum()) > 3 * F // 2:
        upper &= logits >= logits[upper].topk(3 * F // 2).values[-1]
    pe = upper.nonzero().numpy()
    true_e = unique_edges(faces)
    c = dict(zip(("edge_tp", "edge_fp", "edge_fn"), _counts(pe[:, 0] * V + pe[:, 1], true_e[:, 0] * V + true_e[:, 1])))
    tri = triangles_of(upper) if len(pe) < 64 * V else upper.new_zeros((0, 3), dtype=torch.long)
    if len(tri):
        fl = face_logits(zf[tri[:, 0]], zf[tri[:, 1]], zf[tri[:, 2]], "spacetime")
        tri, fl = tri[fl > 0], fl[fl > 0]
        if cap and len(tri) > F:
            tri = tri[fl.topk(F).indices]
    return c | dict(zip(("face_tp", "face_fp", "face_fn"), _counts(_keys(tri.numpy(), V), _keys(faces, V))))


@torch.no_grad()
def capped(a) -> None:
    dn, ck = load_denoiser(a.denoiser)
    ae, _ = load_autoencoder(a.autoencoder or ck["autoencoder_path"], "cpu")
    val = probe_meshes(a.data, a.meshes)
    counts = [int(k) for k in a.samples.split(",")]
    for steps in (int(s) for s in a.steps.split(",")):
        g = torch.Generator().manual_seed(0)
        totals = {(k, mode): {} for k in counts for mode in ("threshold", "capped")}
        for m in val.meshes:
            b = COLLATE([m])
            if steps == 0:  # the prior's mean: what the decoder makes of the positions alone
                hs = [torch.zeros(*b["positions"].shape[:2], dn.cfg.latent)]
            else:  # the first k of these for k samples
                hs = [euler_sample(dn, b["positions"], b["vertex_mask"], steps, g) * ck["latent_scale"]
                      for _ in range(max(counts))]
            decode = lambda h: ae.decoder.split(ae.decoder(h, b["positions"], b["vertex_mask"])[0])  # noqa: E731
            if a.pool == "latents":  # their mean, decoded once
                pooled = {k: [decode(torch.stack(hs[:k]).mean(0))] for k in counts}
            else:
                decoded = [decode(h) for h in hs]
                pooled = {k: decoded[:k] for k in counts}
            faces = np.asarray(m["faces"]).reshape(-1, 3)
            for k, mode in totals:
                ze, zf = ensemble_embeddings([e for e, _ in pooled[k]]), ensemble_embeddings([f for _, f in pooled[k]])
                for key, v in decode_counts(ze, zf, faces, mode == "capped").items():
                    totals[k, mode][key] = totals[k, mode].get(key, 0) + v
        for (k, mode), c in totals.items():
            print(json.dumps({"steps": steps, "samples": k, "decode": mode}
                             | {key: round(v, 4) for key, v in f1_from_counts(c).items()}), flush=True)


@torch.no_grad()
def candidates(a) -> None:
    ae, _ = load_autoencoder(a.autoencoder, "cpu")
    dn, ck = load_denoiser(a.denoiser) if a.denoiser else (None, None)
    val = probe_meshes(a.data, a.meshes, a.split, a.max_vertices)
    g = torch.Generator().manual_seed(0)
    sample = None if dn is None else lambda b: euler_sample(  # noqa: E731
        dn, b["positions"], b["vertex_mask"], a.steps, g) * ck["latent_scale"]
    embeddings = {m["id"]: decoded_embeddings(ae, COLLATE([m]), sample, a.symmetries)
                  for m in val.meshes}  # the same embeddings for every decoding
    of = ("roundtrip" if dn is None else f"generation, {a.steps} steps") + (
        f", {a.symmetries} symmetries" if a.symmetries > 1 else "") + (", train meshes" if a.split == "train" else "")
    probabilities = [None] + [float(p) for p in a.min_face_probability.split(",") if p]
    caps = [int(c) for c in a.caps.split(",") if c]
    for cap, p in itertools.product([None] + caps, probabilities):
        r = summarize([(len(m["faces"]), topology_counts(*embeddings[m["id"]], m["faces"], ae.cfg.interval,
                                                         ae.edge_threshold, ae.face_threshold, cap, p))
                       for m in val.meshes])
        print(json.dumps({"of": of, "faces_per_edge": cap, "min_face_probability": p, "meshes": r["meshes"]}
                         | {k: round(v, 4) for k, v in r.items() if k.endswith(("precision", "recall", "f1"))}
                         | {"face_f1_by_bucket": {n: round(x["face_f1"], 4) for n, x in r["buckets"].items()}}),
              flush=True)
    faces = sum(len(m["faces"]) for m in val.meshes)
    for cap in caps:
        lost = sum(faces_beyond_cap(np.asarray(m["faces"]).reshape(-1, 3), cap) for m in val.meshes)
        print(json.dumps({"of": of, "faces_per_edge": cap, "true_faces": faces, "true_faces_beyond_cap": lost,
                          "face_f1_ceiling": round(2 * (faces - lost) / max(2 * faces - lost, 1), 5)}), flush=True)
    kept, total = np.zeros(4, np.int64), np.zeros(4, np.int64)  # non-face candidates by their true edges (0-3)
    for m in val.meshes:
        ze, zf = embeddings[m["id"]]
        V = ze.shape[0]
        logits = edge_logits(ze[None], ae.cfg.interval, ae.edge_threshold)[0]
        upper = torch.triu(torch.ones(V, V, dtype=torch.bool), 1) & (logits > 0)
        if int(upper.sum()) > EDGE_CAP_PER_VERTEX * V:  # decoded without faces
            continue
        tri = triangles_of(upper)
        faces = np.asarray(m["faces"]).reshape(-1, 3)
        tri = tri[~torch.from_numpy(np.isin(_keys(tri.numpy(), V), _keys(faces, V)))]
        if not len(tri):
            continue
        true_e = unique_edges(faces)
        t = tri.numpy()
        true_edges = sum(np.isin(t[:, i] * V + t[:, j], true_e[:, 0] * V + true_e[:, 1])
                         for i, j in ((0, 1), (1, 2), (0, 2)))
        keep = (face_logits(zf[tri[:, 0]], zf[tri[:, 1]], zf[tri[:, 2]], ae.cfg.interval, ae.face_threshold)
                > 0).numpy()
        np.add.at(total, true_edges, 1)
        np.add.at(kept, true_edges, keep.astype(np.int64))
    print(json.dumps({"of": of, "non_face_candidates": {f"{k}_true_edges": {"count": int(total[k]),
                      "kept_by_face_interval": round(float(kept[k] / max(total[k], 1)), 4)} for k in range(4)}}),
          flush=True)
    for p in probabilities[1:]:  # what the decoding by probability still gets wrong, under the first cap
        print(json.dumps({"of": of, "faces_per_edge": caps[0] if caps else None, "min_face_probability": p}
                         | errors_by_probability(ae, val, embeddings, caps[0] if caps else None, p)), flush=True)


def faces_beyond_cap(faces: np.ndarray, cap: int, exact_up_to: int = 16) -> int:
    """The fewest of the faces (F,3) to drop so that no edge has more than `cap` faces: what every decoding with
    `faces_per_edge = cap` misses at least. Exact for each group of faces linked through over-full edges of at most
    `exact_up_to` faces (smallest drop sets first); a larger group counts its worst edge's excess, a lower bound,
    so the F1 ceiling it gives stays a ceiling."""
    faces_on = {}
    for i, (u, v, w) in enumerate(np.sort(np.asarray(faces).reshape(-1, 3), 1).tolist()):
        for edge in ((u, v), (v, w), (u, w)):
            faces_on.setdefault(edge, []).append(i)
    over = [set(f) for f in faces_on.values() if len(f) > cap]
    groups = []  # [faces, edges] linked through over-full edges
    for edge in over:
        linked = [g for g in groups if g[0] & edge]
        groups = [g for g in groups if not g[0] & edge] + [[edge.union(*(g[0] for g in linked)),
                                                            [edge] + [e for g in linked for e in g[1]]]]
    lost = 0
    for group, edges in groups:
        if len(group) > exact_up_to:
            lost += max(len(e) - cap for e in edges)
            continue
        lost += next(r for r in range(len(group) + 1) for drop in itertools.combinations(sorted(group), r)
                     if all(len(e - set(drop)) <= cap for e in edges))
    return lost


def errors_by_probability(ae, val, embeddings, cap, p) -> dict:
    """The true faces `decode_topology(..., faces_per_edge=cap, min_face_probability=p)` misses, by why (an edge
    with sigma <= p, a probability <= p, or left out by the cap: then whether a kept false face shares an edge), and
    the false faces it keeps by their true edges; of those with two, how many have as their false edge the other
    diagonal of a quad of two true faces."""
    out = {"missed": {"edge_below_p": 0, "probability_below_p": 0, "capped": 0, "capped_by_a_false_face": 0},
           "false_faces_by_true_edges": [0, 0, 0, 0], "false_quad_diagonals": 0}
    sides = ((0, 1), (1, 2), (0, 2))
    for m in val.meshes:
        ze, zf = embeddings[m["id"]]
        logits = edge_logits(ze[None], ae.cfg.interval, ae.edge_threshold)[0]
        _, tri = decode_topology(ze, zf, ae.cfg.interval, ae.edge_threshold, ae.face_threshold, cap, p)
        faces = np.sort(np.asarray(m["faces"]).reshape(-1, 3), 1)
        truth, kept = set(map(tuple, faces.tolist())), set(map(tuple, tri.tolist()))
        faces_on = {}  # true edge -> its true faces
        for f in truth:
            for i, j in sides:
                faces_on.setdefault((f[i], f[j]), []).append(f)
        false_edges_used = set()
        for f in kept - truth:
            true_sides = [(f[i], f[j]) in faces_on for i, j in sides]
            out["false_faces_by_true_edges"][sum(true_sides)] += 1
            false_edges_used.update((f[i], f[j]) for i, j in sides)
            if sum(true_sides) == 2:
                (i, j), k = next(((s, 3 - s[0] - s[1]) for s, t in zip(sides, true_sides) if not t))
                x, y, u = f[i], f[j], f[k]  # the false edge x-y, both faces on u-x and u-y sharing an edge at u
                out["false_quad_diagonals"] += any(u in set(g) & set(h) and len(set(g) & set(h)) == 2
                                                   for g in faces_on[tuple(sorted((u, x)))]
                                                   for h in faces_on[tuple(sorted((u, y)))])
        missed = sorted(truth - kept)
        if not missed:
            continue
        t = torch.tensor(missed)
        fl = face_logits(zf[t[:, 0]], zf[t[:, 1]], zf[t[:, 2]], ae.cfg.interval, ae.face_threshold)
        log_p = face_log_probability(t, fl, logits).tolist()
        for f, lp in zip(missed, log_p):
            if min(float(logits[f[i], f[j]]) for i, j in sides) <= candidate_threshold(p):
                out["missed"]["edge_below_p"] += 1
            elif lp <= math.log(p):
                out["missed"]["probability_below_p"] += 1
            else:
                out["missed"]["capped"] += 1
                out["missed"]["capped_by_a_false_face"] += any((f[i], f[j]) in false_edges_used for i, j in sides)
    return out


@torch.no_grad()
def gap(a) -> None:
    ae, _ = load_autoencoder(a.autoencoder, "cpu")
    dn, ck = load_denoiser(a.denoiser) if a.denoiser else (None, None)
    for split in ("train", "val"):
        ds = MeshDataset(a.data, split, max_vertices=400)
        ds.meshes = ds.meshes[::max(1, len(ds.meshes) // a.meshes)][:a.meshes]
        rows = {"roundtrip": validate_autoencoder(ae, ds, "cpu")}
        if dn is not None:
            g = torch.Generator().manual_seed(0)
            rows["generation"] = validate_autoencoder(ae, ds, "cpu", lambda b: euler_sample(
                dn, b["positions"], b["vertex_mask"], a.steps, g) * ck["latent_scale"])
        for what, r in rows.items():
            print(json.dumps({"split": split, "meshes": len(ds.meshes), "of": what, "edge_f1": round(r["edge_f1"], 4),
                              "face_f1": round(r["face_f1"], 4)}), flush=True)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="probe", required=True)
    n = sub.add_parser("noise")
    n.add_argument("--autoencoder", required=True)
    c = sub.add_parser("capped")
    c.add_argument("--denoiser", required=True, help="denoiser checkpoint (names its autoencoder)")
    c.add_argument("--steps", default="2,8", help="Euler steps to compare; 0 = zero latents")
    c.add_argument("--samples", default="1", help="generated latents pooled per decoding, to compare (comma-separated)")
    c.add_argument("--pool", choices=("embeddings", "latents"), default="embeddings",
                   help="pool the samples' decoded embeddings (as the CLI) or average their latents and decode once")
    c.add_argument("--autoencoder", help="decode with this autoencoder checkpoint instead of the one the denoiser "
                                         "was trained on")
    o = sub.add_parser("gap")
    o.add_argument("--autoencoder", required=True)
    o.add_argument("--denoiser", help="also the generation from the true vertices")
    o.add_argument("--steps", type=int, default=2, help="Euler steps of the generation")
    o.add_argument("--meshes", type=int, default=96, help="meshes per split")
    d = sub.add_parser("candidates")
    d.add_argument("--autoencoder", required=True)
    d.add_argument("--denoiser", help="decode its samples from the true vertices instead of the encoder's latents")
    d.add_argument("--steps", type=int, default=2, help="Euler steps of the generation")
    d.add_argument("--caps", default="2", help="faces-per-edge caps to compare with threshold 0 (comma-separated)")
    d.add_argument("--min-face-probability", default="", help="minimum face probabilities to compare with the "
                   "paper's rule, at each cap (comma-separated; core's `DecodeOptions::min_face_probability`)")
    d.add_argument("--symmetries", type=int, default=1, help="decode each mesh at its first K yaw8 symmetries and "
                   "pool the embeddings (1 to 8; `nexus topology roundtrip --symmetries K`)")
    for p in (n, c):
        p.add_argument("--meshes", type=int, default=48, help="the first N val meshes (at most 1000 vertices kept)")
    d.add_argument("--meshes", type=int, default=96, help="the first N val meshes (at most 1000 vertices kept)")
    d.add_argument("--split", choices=("val", "train"), default="val", help="train: N train meshes spaced evenly "
                   "through the split instead, to tell underfitting from overfitting")
    d.add_argument("--max-vertices", type=int, default=1000, help="keep only the meshes of at most this many "
                   "vertices (400: the CPU recipes' training cap)")
    for p in (n, c, o, d):
        p.add_argument("--data", required=True)
        p.add_argument("--threads", type=int, default=1)
    a = ap.parse_args(argv)
    torch.set_num_threads(a.threads)
    {"noise": noise, "capped": capped, "gap": gap, "candidates": candidates}[a.probe](a)


if __name__ == "__main__":
    main()
