"""The baselines a user would pick instead: Poisson and ball pivoting (open3d).

Both start from the same point cloud with normals as the generator and are
decimated with QEM to the ground truth's face count.
"""

from __future__ import annotations

import numpy as np
import open3d as o3d

from .geometry import ball_radii

POISSON_DEPTH = 8
# Poisson vertices whose density is below this quantile are trimmed away
# (0.01 as in open3d's own example; 0 keeps the whole surface).
POISSON_DENSITY_QUANTILE = 0.01

o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)


def point_cloud(points: np.ndarray, normals: np.ndarray) -> o3d.geometry.PointCloud:
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(points, dtype=np.float64)))
    pc.normals = o3d.utility.Vector3dVector(np.asarray(normals, dtype=np.float64))
    return pc


def clean(mesh: o3d.geometry.TriangleMesh) -> o3d.geometry.TriangleMesh:
    mesh.remove_degenerate_triangles()
    mesh.remove_duplicated_triangles()
    mesh.remove_unreferenced_vertices()
    return mesh


def decimate(mesh: o3d.geometry.TriangleMesh, faces: int) -> o3d.geometry.TriangleMesh:
    """QEM down to `faces` triangles; a mesh already at or below it is kept."""
    if len(mesh.triangles) > faces:
        mesh = mesh.simplify_quadric_decimation(target_number_of_triangles=faces)
    return clean(mesh)


def poisson(
    pc: o3d.geometry.PointCloud, faces: int, density_quantile: float = POISSON_DENSITY_QUANTILE
) -> o3d.geometry.TriangleMesh:
    """Screened Poisson at depth 8, low-density vertices trimmed, then QEM."""
    if not 0.0 <= density_quantile < 1.0:
        raise ValueError(f"the density quantile must be in [0, 1), got {density_quantile}")
    mesh, density = o3d.geometry.TriangleMesh.create_from_point_cloud_poisson(pc, depth=POISSON_DEPTH, n_threads=1)
    density = np.asarray(density)
    if len(density) == 0:
        raise RuntimeError("Poisson reconstruction produced no vertices")
    if density_quantile > 0.0:
        mesh.remove_vertices_by_mask(density < np.quantile(density, density_quantile))
    return decimate(clean(mesh), faces)


def ball_pivoting(pc: o3d.geometry.PointCloud, faces: int) -> o3d.geometry.TriangleMesh:
    """Ball pivoting with radii from the mean nearest-neighbour distance, then QEM."""
    radii = ball_radii(np.asarray(pc.compute_nearest_neighbor_distance()))
    mesh = o3d.geometry.TriangleMesh.create_from_point_cloud_ball_pivoting(pc, o3d.utility.DoubleVector(radii))
    return decimate(clean(mesh), faces)
