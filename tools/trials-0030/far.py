import sys, numpy as np, open3d as o3d
from pathlib import Path
from scipy.spatial import cKDTree
src, gt, pts = sys.argv[1:4]
allf=[]
for m in sorted(Path(src).rglob('*.ply')):
    rel=m.relative_to(src)
    a=o3d.io.read_triangle_mesh(str(m)); b=o3d.io.read_triangle_mesh(str(Path(gt)/rel))
    P=np.asarray(o3d.io.read_point_cloud(str(Path(pts)/rel)).points)
    v=np.asarray(a.vertices); f=np.asarray(a.triangles)
    gb=cKDTree(np.asarray(b.sample_points_uniformly(100000).points)); ip=cKDTree(P)
    # per face: 10 barycentric samples
    bc=np.array([[1/3,1/3,1/3],[.6,.2,.2],[.2,.6,.2],[.2,.2,.6],[.5,.5,0],[.5,0,.5],[0,.5,.5]])
    S=np.einsum('sk,fkd->fsd',bc,v[f])
    dg,_=gb.query(S.reshape(-1,3)); dg=dg.reshape(len(f),-1).max(1)
    di,_=ip.query(S.reshape(-1,3)); di=di.reshape(len(f),-1).max(1)
    el=np.stack([np.linalg.norm(v[f[:,i]]-v[f[:,(i+1)%3]],axis=1) for i in range(3)],1).max(1)
    area=0.5*np.linalg.norm(np.cross(v[f[:,1]]-v[f[:,0]],v[f[:,2]]-v[f[:,0]]),axis=1)
    # boundary vertex faces
    from collections import Counter
    ec=Counter(tuple(sorted(e)) for t in f for e in ((t[0],t[1]),(t[1],t[2]),(t[2],t[0])))
    nb=np.array([sum(ec[tuple(sorted(e))]==1 for e in ((t[0],t[1]),(t[1],t[2]),(t[2],t[0]))) for t in f])
    med=np.median(el)
    for i in range(len(f)): allf.append((dg[i],di[i],el[i]/med,area[i],nb[i]))
A=np.array(allf)
far=A[:,0]>0.04
print('faces', len(A), 'far share %.3f'%far.mean(), 'area share of far %.3f'%(A[far,3].sum()/A[:,3].sum()))
for name,col in (('dist to input',1),('edge/median',2),('boundary edges',4)):
    print(name, 'far: mean %.3f'%A[far,col].mean(), 'near: mean %.3f'%A[~far,col].mean())
# can dist to input separate?
for t in (0.03,0.04,0.05,0.06,0.08):
    sel=A[:,1]>t
    print('input dist >%.2f: share %.3f, of which far %.3f, recall of far %.3f'%(t, sel.mean(), (A[sel,0]>0.04).mean() if sel.any() else 0, (sel&far).sum()/far.sum()))
