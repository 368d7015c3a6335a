"""Prototype: move each vertex of a generated mesh to the QEF minimiser of the
tangent planes of its nearest input points (dual-contouring style), bounded."""
import sys, numpy as np, open3d as o3d
from pathlib import Path
from scipy.spatial import cKDTree

def read_points(p):
    pc = o3d.io.read_point_cloud(str(p))
    return np.asarray(pc.points), np.asarray(pc.normals)

def refine(v, f, pts, nrm, k=16, trunc=0.1, max_move=0.5, iters=1, cos=-0.5):
    tree = cKDTree(pts)
    # local spacing: mean edge length at each vertex
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    l = np.linalg.norm(v[e[:, 0]] - v[e[:, 1]], axis=1)
    s = np.zeros(len(v)); c = np.zeros(len(v))
    np.add.at(s, e[:, 0], l); np.add.at(s, e[:, 1], l); np.add.at(c, e[:, 0], 1); np.add.at(c, e[:, 1], 1)
    spacing = s / np.maximum(c, 1)
    out = v.copy()
    for _ in range(iters):
        _, idx = tree.query(out, k=k)
        P = pts[idx]; N = nrm[idx]               # (V,k,3)
        # the other side of a thin wall faces away: leave it out
        W = (np.einsum('vki,vi->vk', N, N[:, 0]) > cos).astype(float)
        A = np.einsum('vk,vki,vkj->vij', W, N, N)
        b = np.einsum('vk,vki,vk->vi', W, N, np.einsum('vki,vki->vk', N, P))
        w, U = np.linalg.eigh(A)
        wmax = w[:, -1:]
        inv = np.where(w > trunc * wmax, 1.0 / np.maximum(w, 1e-12), 0.0)
        r = b - np.einsum('vij,vj->vi', A, out)
        d = np.einsum('vij,vj,vkj->vk', U, inv * np.einsum('vji,vj->vi', U, r), U) if False else \
            np.einsum('vij,vj->vi', U, inv * np.einsum('vji,vj->vi', U, r))
        n = np.linalg.norm(d, axis=1)
        lim = max_move * spacing
        d *= np.minimum(1, lim / np.maximum(n, 1e-12))[:, None]
        out = out + d
    return out

def main(src, points, dst, **kw):
    for m in Path(src).rglob('*.ply'):
        rel = m.relative_to(src)
        mesh = o3d.io.read_triangle_mesh(str(m))
        v = np.asarray(mesh.vertices); f = np.asarray(mesh.triangles)
        pts, nrm = read_points(Path(points) / rel)
        v2 = refine(v, f, pts, nrm, **kw)
        mesh.vertices = o3d.utility.Vector3dVector(v2)
        (Path(dst) / rel).parent.mkdir(parents=True, exist_ok=True)
        o3d.io.write_triangle_mesh(str(Path(dst) / rel), mesh)

if __name__ == '__main__':
    src, points, dst = sys.argv[1:4]
    kw = {a.split('=')[0]: float(a.split('=')[1]) for a in sys.argv[4:]}
    if 'k' in kw: kw['k'] = int(kw['k'])
    if 'iters' in kw: kw['iters'] = int(kw['iters'])
    main(src, points, dst, **kw)
