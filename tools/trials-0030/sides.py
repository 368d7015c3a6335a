import sys, numpy as np, open3d as o3d
from pathlib import Path
from scipy.spatial import cKDTree
src, gt = sys.argv[1:3]
rows=[]
for m in sorted(Path(src).rglob('*.ply')):
    rel=m.relative_to(src)
    a=o3d.io.read_triangle_mesh(str(m)); b=o3d.io.read_triangle_mesh(str(Path(gt)/rel))
    pa=np.asarray(a.sample_points_uniformly(30000, seed=0).points) if hasattr(a,'x') else np.asarray(a.sample_points_uniformly(30000).points)
    pb=np.asarray(b.sample_points_uniformly(30000).points)
    d_ab,_=cKDTree(pb).query(pa); d_ba,_=cKDTree(pa).query(pb)
    rows.append((str(rel), d_ab.max(), d_ba.max(), d_ab.mean(), d_ba.mean()))
r=np.array([x[1:] for x in rows])
print('pred->gt max %.4f  gt->pred max %.4f  pred->gt mean %.4f gt->pred mean %.4f'%tuple(r.mean(0)))
print('share of meshes where gt->pred dominates HD: %.2f'%(r[:,1]>r[:,0]).mean())
