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

// Input from three.js: the geometry an editor already holds, e.g. a glTF
// that GLTFLoader decoded (Draco, meshopt, KHR_mesh_quantization), which
// readMesh refuses as bytes. These read three's objects by their `is*`
// flags and attribute accessors, not by instanceof, so they work with the
// app's copy of three whichever copy this module resolves.

/**
 * The most vertices, and the most faces, of a mesh taken from three.js:
 * `MAX_ELEMENTS` of the mesh readers (formats/src/lib.rs, docs/limits.md),
 * the limit readMesh puts on the same data as bytes.
 */
export const MAX_ELEMENTS = 2 ** 26;

/**
 * A mesh ({ positions, indices }) of a BufferGeometry's triangles, in the
 * geometry's own space. Every vertex of the position attribute is kept, as
 * three stores it (a BoxGeometry has 24), and nothing is welded; the
 * triangles are the index's (or each three vertices' without one) within
 * `drawRange`, all of them whatever the groups. Interleaved and normalized
 * integer attributes (KHR_mesh_quantization) are read through three's
 * accessors, which denormalize. Throws an Error for a geometry without a
 * position attribute or triangles, a NaN or infinite coordinate, an index
 * out of range, or more than MAX_ELEMENTS vertices or faces.
 */
export function fromBufferGeometry(geometry) {
  const what = 'nexus: fromBufferGeometry';
  if (geometry?.isBufferGeometry !== true) {
    const hint = geometry?.isObject3D ? ' (for a Mesh or a scene, use fromObject3D)' : '';
    throw new TypeError(`${what}: expected a three.js BufferGeometry${hint}`);
  }
  const part = geometryPart(geometry, what);
  checkBudget(part.vertexCount, part.triangles, what, '');
  if (part.triangles === 0) throw new Error(`${what}: the geometry has no triangles`);
  const mesh = {
    positions: new Float32Array(part.vertexCount * 3),
    indices: new Uint32Array(part.triangles * 3),
  };
  writePart(part, null, mesh, 0, 0, what);
  return mesh;
}

/**
 * One mesh ({ positions, indices }) of every Mesh under `object` (itself
 * included), e.g. `gltf.scene` from GLTFLoader, in world space: each mesh's
 * matrixWorld is applied (object.updateWorldMatrix(true, true) runs first),
 * and for an InstancedMesh each of its `count` instances' matrices too.
 * Each mesh is read as fromBufferGeometry reads its geometry; Points,
 * Lines and Sprites are skipped, hidden meshes are not, and skinning and
 * morph targets are not applied (the geometry as stored). Where a matrix
 * mirrors, the winding is reversed so faces keep their outward side. The
 * limits (MAX_ELEMENTS vertices and faces) apply to the sum over every
 * mesh and instance, checked before anything is allocated.
 */
export function fromObject3D(object) {
  const what = 'nexus: fromObject3D';
  if (object?.isObject3D !== true || typeof object.traverse !== 'function') {
    const hint = object?.scene?.isObject3D ? ' (pass gltf.scene, not the loader result)' : '';
    throw new TypeError(`${what}: expected a three.js Object3D${hint}`);
  }
  object.updateWorldMatrix(true, true);
  const meshes = [];
  object.traverse((o) => {
    if (o.isMesh === true) meshes.push(o);
  });
  let vertexCount = 0;
  let triangles = 0;
  const parts = meshes.map((mesh, k) => {
    const name = `${what}: mesh ${mesh.name ? JSON.stringify(mesh.name) : `${k} (unnamed)`}`;
    if (mesh.isBatchedMesh) throw new Error(`${name}: a BatchedMesh is not supported`);
    if (mesh.geometry?.isBufferGeometry !== true) throw new Error(`${name}: its geometry is not a BufferGeometry`);
    const part = geometryPart(mesh.geometry, name);
    let instances = 1;
    if (mesh.isInstancedMesh) {
      instances = mesh.count;
      if (!Number.isSafeInteger(instances) || instances < 0) {
        throw new Error(`${name}: the instance count ${instances} is not a whole number`);
      }
    }
    vertexCount += part.vertexCount * instances;
    triangles += part.triangles * instances;
    checkBudget(vertexCount, triangles, what, ' after instancing');
    if (instances > 0 && mesh.isInstancedMesh) {
      const matrices = mesh.instanceMatrix?.array;
      if (!(matrices?.length >= instances * 16)) {
        throw new Error(`${name}: instanceMatrix holds fewer than its ${instances} instances`);
      }
    }
    return { mesh, part, instances, name };
  });
  if (triangles === 0) {
    throw new Error(`${what}: no triangles (${meshes.length} meshes${meshes.length ? ', none with triangles' : ''})`);
  }
  const out = { positions: new Float32Array(vertexCount * 3), indices: new Uint32Array(triangles * 3) };
  let v = 0;
  let f = 0;
  for (const { mesh, part, instances, name } of parts) {
    if (part.triangles === 0) continue;
    const world = mesh.matrixWorld.elements;
    for (let i = 0; i < instances; i++) {
      const matrix = mesh.isInstancedMesh ? multiply(world, mesh.instanceMatrix.array, i * 16) : world;
      writePart(part, matrix, out, v, f, name);
      v += part.vertexCount;
      f += part.triangles;
    }
  }
  return out;
}

/** The triangles of a geometry: counts and ranges, checked; nothing allocated. */
function geometryPart(geometry, what) {
  const position = geometry.attributes?.position;
  if (!position) throw new Error(`${what}: the geometry has no position attribute`);
  const count = position.count;
  if (!Number.isSafeInteger(count) || count < 0) {
    throw new Error(`${what}: the position attribute's count ${count} is not a whole number`);
  }
  if (!(position.itemSize >= 3) || typeof position.getX !== 'function') {
    throw new Error(`${what}: the position attribute has ${position.itemSize} components, 3 are needed`);
  }
  const index = geometry.index ?? null;
  const dataCount = index ? index.count : count;
  if (!Number.isSafeInteger(dataCount) || dataCount < 0) {
    throw new Error(`${what}: the index's count ${dataCount} is not a whole number`);
  }
  // The range three draws: drawRange clipped to the index (or the vertices).
  const range = geometry.drawRange ?? {};
  const start = Math.min(Math.max(0, Math.floor(Number(range.start ?? 0)) || 0), dataCount);
  const wanted = range.count === undefined || range.count === Infinity ? Infinity : Number(range.count);
  const end = Math.min(dataCount, start + (wanted >= 0 ? Math.floor(wanted) : 0));
  const triangles = Math.floor((end - start) / 3);
  if (index) return { position, index, start, triangles, firstVertex: 0, vertexCount: count };
  // Without an index only the vertices of the range's triangles are kept.
  return { position, index: null, start, triangles, firstVertex: start, vertexCount: triangles * 3 };
}

function checkBudget(vertices, faces, what, context) {
  if (vertices > MAX_ELEMENTS) {
    throw new Error(`${what}: ${vertices} vertices${context} exceed the limit of ${MAX_ELEMENTS}`);
  }
  if (faces > MAX_ELEMENTS) {
    throw new Error(`${what}: ${faces} triangles${context} exceed the limit of ${MAX_ELEMENTS}`);
  }
}

/**
 * Writes a part's vertices (through `matrix`, column-major as three's
 * `elements`, when given) at vertex `v` of `out`, and its triangles at
 * face `f`, their indices offset by `v`.
 */
function writePart(part, matrix, out, v, f, what) {
  const { position, index, start, triangles, firstVertex, vertexCount } = part;
  const p = out.positions;
  const e = matrix;
  for (let i = 0; i < vertexCount; i++) {
    let x = position.getX(firstVertex + i);
    let y = position.getY(firstVertex + i);
    let z = position.getZ(firstVertex + i);
    if (e) {
      const w = 1 / (e[3] * x + e[7] * y + e[11] * z + e[15]);
      const tx = (e[0] * x + e[4] * y + e[8] * z + e[12]) * w;
      const ty = (e[1] * x + e[5] * y + e[9] * z + e[13]) * w;
      z = (e[2] * x + e[6] * y + e[10] * z + e[14]) * w;
      x = tx;
      y = ty;
    }
    const o = (v + i) * 3;
    p[o] = x;
    p[o + 1] = y;
    p[o + 2] = z;
    // Checked as stored: a finite double can round to an infinite float.
    if (!(Number.isFinite(p[o]) && Number.isFinite(p[o + 1]) && Number.isFinite(p[o + 2]))) {
      throw new Error(`${what}: vertex ${firstVertex + i} has a NaN or infinite coordinate`);
    }
  }
  // A mirroring matrix turns the faces inside out: reverse their winding.
  const flip = e ? determinant3(e) < 0 : false;
  const t = out.indices;
  for (let k = 0; k < triangles; k++) {
    const o = (f + k) * 3;
    for (let c = 0; c < 3; c++) {
      const at = start + k * 3 + c;
      let vertex = at - firstVertex;
      if (index) {
        vertex = index.getX(at);
        if (!(Number.isInteger(vertex) && vertex >= 0 && vertex < vertexCount)) {
          throw new Error(`${what}: index ${at} is ${vertex}, not one of the ${vertexCount} vertices`);
        }
      }
      t[o + (flip && c > 0 ? 3 - c : c)] = v + vertex;
    }
  }
}

/** world × the instance matrix at `offset` of `m` (column-major 4 × 4). */
function multiply(world, m, offset) {
  const r = new Array(16);
  for (let col = 0; col < 4; col++) {
    for (let row = 0; row < 4; row++) {
      let s = 0;
      for (let k = 0; k < 4; k++) s += world[k * 4 + row] * m[offset + col * 4 + k];
      r[col * 4 + row] = s;
    }
  }
  return r;
}

function determinant3(e) {
  return (
    e[0] * (e[5] * e[10] - e[9] * e[6]) - e[4] * (e[1] * e[10] - e[9] * e[2]) + e[8] * (e[1] * e[6] - e[5] * e[2])
  );
}
