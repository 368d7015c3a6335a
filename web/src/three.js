// nexus-web/three: results as three.js geometry. `three` is an optional
// peer dependency: only this subpath imports it.
import { BufferAttribute, BufferGeometry } from 'three';

/**
 * A BufferGeometry of a mesh ({ positions, indices }, flat typed arrays).
 * Options: `normals` (default true) computes vertex normals; `flat`
 * (default false) unshares vertices so every face is shaded flat, the look
 * of a low-poly mesh.
 */
export function toBufferGeometry(mesh, { normals = true, flat = false } = {}) {
  let geometry = new BufferGeometry();
  geometry.setAttribute('position', new BufferAttribute(Float32Array.from(mesh.positions), 3));
  if (mesh.indices && mesh.indices.length > 0) {
    geometry.setIndex(new BufferAttribute(Uint32Array.from(mesh.indices), 1));
  }
  if (flat && geometry.index) geometry = geometry.toNonIndexed();
  if (normals) geometry.computeVertexNormals();
  geometry.computeBoundingSphere();
  return geometry;
}

/** A BufferGeometry of points (a flat Float32Array), with optional normals. */
export function toPointsGeometry(points, normals) {
  const geometry = new BufferGeometry();
  geometry.setAttribute('position', new BufferAttribute(Float32Array.from(points), 3));
  if (normals) geometry.setAttribute('normal', new BufferAttribute(Float32Array.from(normals), 3));
  geometry.computeBoundingSphere();
  return geometry;
}
