"""Experiment 0028 (dropped): close the boundary loops of at most L edges of generated meshes by a minimum-area
triangulation, then score them as eval_set does.

    python tools/fill_small_holes.py L OUT/ours FILLED
    nexus eval FILLED OUT/gt --samples 50000 --seed 0 --json
"""
import collections
import os
import sys

import numpy as np


def read_ply(path):
    b = open(path, 'rb').read()
    head, _, body = b.partition(b'end_header\n')
    lines = head.decode().splitlines()
    fmt = [l for l in lines if l.startswith('format')][0].split()[1]
    nv = int([l for l in lines if l.startswith('element vertex')][0].split()[2])
    nf = int([l for l in lines if l.startswith('element face')][0].split()[2])
    props = [l.split() for l in lines if l.startswith('property')]
    vprops = []
    for l in lines:
        if l.startswith('element face'): break
        if l.startswith('property'): vprops.append(l.split()[1])
    if fmt == 'ascii':
        toks = body.decode().split()
        V = np.array(toks[:nv*len(vprops)], float).reshape(nv, len(vprops))[:, :3]
        rest = toks[nv*len(vprops):]
        F = np.array(rest, int).reshape(nf, 4)[:, 1:]
    else:
        size = {'float': 4, 'float32': 4, 'double': 8}
        vs = sum(size[p] for p in vprops)
        V = np.frombuffer(body[:nv*vs], dtype=np.dtype([(f'p{i}', '<f4') for i in range(len(vprops))]))
        V = np.stack([V['p0'], V['p1'], V['p2']], 1)
        fb = body[nv*vs:]
        F = np.frombuffer(fb[:nf*13], dtype=np.dtype([('n', 'u1'), ('i', '<i4', 3)]))['i']
    return V, F

def boundary_loops(F):
    half = {}
    for f in F:
        for a, b in ((f[0], f[1]), (f[1], f[2]), (f[2], f[0])):
            half[(a, b)] = half.get((a, b), 0) + 1
    # boundary half-edge a->b: no b->a and not duplicated; loop runs b->a
    nxt = collections.defaultdict(list)
    for (a, b), c in half.items():
        if (b, a) not in half and c == 1:
            nxt[b].append(a)  # reversed direction walks around the hole
    loops = []
    used = set()
    for s in list(nxt):
        for t in list(nxt[s]):
            if (s, t) in used: continue
            loop = [s]; u, v = s, t; ok = True
            while True:
                used.add((u, v))
                if v == s: break
                loop.append(v)
                cand = [w for w in nxt[v] if (v, w) not in used]
                if not cand or len(loop) > 200: ok = False; break
                u, v = v, cand[0]
            if ok: loops.append(loop)
    return loops

def tri_area(P, a, b, c):
    return 0.5 * np.linalg.norm(np.cross(P[b] - P[a], P[c] - P[a]))

def fill_loop(P, loop):
    n = len(loop)
    W = np.zeros((n, n)); K = np.zeros((n, n), int)
    for gap in range(2, n):
        for i in range(n - gap):
            j = i + gap; best = None
            for m in range(i + 1, j):
                w = W[i, m] + W[m, j] + tri_area(P, loop[i], loop[m], loop[j])
                if best is None or w < best: best, K[i, j] = w, m
            W[i, j] = best
    out = []
    def rec(i, j):
        if j - i < 2: return
        m = K[i, j]; out.append([loop[i], loop[m], loop[j]]); rec(i, m); rec(m, j)
    rec(0, n - 1)
    return out

def write_ply(path, V, F):
    with open(path, 'w') as f:
        f.write(f'ply\nformat ascii 1.0\nelement vertex {len(V)}\nproperty float x\nproperty float y\nproperty float z\nelement face {len(F)}\nproperty list uchar int vertex_indices\nend_header\n')
        for v in V: f.write(f'{v[0]} {v[1]} {v[2]}\n')
        for t in F: f.write(f'3 {t[0]} {t[1]} {t[2]}\n')

L = int(sys.argv[1]); src, dst = sys.argv[2], sys.argv[3]
tot = collections.Counter()
for root, _, files in os.walk(src):
    for name in files:
        if not name.endswith('.ply'): continue
        p = os.path.join(root, name); V, F = read_ply(p); F = [list(map(int, f)) for f in F]
        added = []
        for loop in boundary_loops(F):
            if 3 <= len(loop) <= L: added += fill_loop(V.astype(float), loop)
        tot['faces'] += len(F); tot['added'] += len(added)
        q = os.path.join(dst, os.path.relpath(p, src)); os.makedirs(os.path.dirname(q), exist_ok=True)
        write_ply(q, V, F + added)
print(dict(tot))
