// Types of nexus-web/three (needs the optional peer dependency three).
import type { BufferGeometry, Object3D } from 'three';
import type { Mesh } from './index.js';

/** A BufferGeometry of a mesh; `flat` unshares vertices for flat shading. */
export function toBufferGeometry(
  mesh: Pick<Mesh, 'positions' | 'indices'>,
  options?: { normals?: boolean; flat?: boolean },
): BufferGeometry;

/** A BufferGeometry of points, with optional normals. */
export function toPointsGeometry(points: Float32Array, normals?: Float32Array): BufferGeometry;

/**
 * The most vertices, and the most faces, of a mesh taken from three.js: 2^26
 * (67,108,864), `MAX_ELEMENTS` of the mesh readers (docs/limits.md), as
 * readMesh limits the same data given as bytes.
 */
export const MAX_ELEMENTS: number;

/**
 * A mesh of a BufferGeometry's triangles, in the geometry's own space: the
 * input of `sampleSurface` for a glTF that GLTFLoader decoded (Draco,
 * EXT_meshopt_compression, KHR_mesh_quantization), which `readMesh` refuses
 * as bytes.
 *
 * Every vertex of the `position` attribute is kept, as three stores it (a
 * `BoxGeometry` has 24), and nothing is welded. The triangles are those of
 * the index, or each three vertices without one (then only the vertices of
 * the drawn range are kept), within `drawRange`; all of them, whatever the
 * groups. Interleaved and normalized integer attributes are read through
 * `getX` / `getY` / `getZ`, which denormalize.
 *
 * Throws an `Error` for a geometry without a position attribute or without
 * triangles, a NaN or infinite coordinate, an index out of range, or more
 * than `MAX_ELEMENTS` vertices or faces (checked before anything is
 * allocated); a `TypeError` for anything but a BufferGeometry.
 */
export function fromBufferGeometry(geometry: BufferGeometry): Mesh;

/**
 * One mesh of every `Mesh` under `object` (itself included), e.g.
 * `gltf.scene`, in world space: `object.updateWorldMatrix(true, true)` runs
 * first, then each mesh's `matrixWorld` is applied, and for an
 * `InstancedMesh` each of its `count` instances' matrices too. Each mesh's
 * geometry is read as `fromBufferGeometry` reads it. `Points`, `Line`s and
 * `Sprite`s are skipped, hidden meshes are not, and skinning and morph
 * targets are not applied (the geometry as stored); a `BatchedMesh` is
 * refused. Where a matrix mirrors (a negative determinant) the winding is
 * reversed, so faces keep their outward side.
 *
 * Throws as `fromBufferGeometry` does, naming the mesh; the limits apply to
 * the sum over every mesh and instance, checked before anything is allocated.
 */
export function fromObject3D(object: Object3D): Mesh;
