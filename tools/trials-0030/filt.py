import sys, numpy as np, open3d as o3d
from pathlib import Path
from scipy.spatial import cKDTree
src, pts, dst, t, bonly = sys.argv[1], sys.argv[2], sys.argv[3], float(sys.argv[4]), int(sys.argv[5])
bc=np.array([[1/3,1/3,1/3],[.6,.2,.2],[.2,.6,.2],[.2,.2,.6],[.5,.5,0],[.5,0,.5],[0,.5,.5]])
for m in sorted(Path(src).rglob('*.ply')):
    rel=m.relative_to(src)
    a=o3d.io.read_triangle_mesh(str(m)); v=np.asarray(a.vertices); f=np.asarray(a.triangles)
    P=np.asarray(o3d.io.read_point_cloud(str(Path(pts)/rel)).points)
    S=np.einsum('sk,fkd->fsd',bc,v[f]); di,_=cKDTree(P).query(S.reshape(-1,3)); di=di.reshape(len(f),-1).max(1)
    from collections import Counter
    ec=Counter(tuple(sorted(e)) for tt in f for e in ((tt[0],tt[1]),(tt[1],tt[2]),(tt[2],tt[0])))
    nb=np.array([sum(ec[tuple(sorted(e))]==1 for e in ((x[0],x[1]),(x[1],x[2]),(x[2],x[0]))) for x in f])
    drop=(di>t)&((nb>0) if bonly else True)
    if drop.all(): drop[:]=False
    a.triangles=o3d.utility.Vector3iVector(f[~drop])
    (Path(dst)/rel).parent.mkdir(parents=True,exist_ok=True); o3d.io.write_triangle_mesh(str(Path(dst)/rel),a)
