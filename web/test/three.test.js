// Node tests of nexus-web/three's input side (fromBufferGeometry,
// fromObject3D), against the real three package and, end to end, the real
// wasm in dist/. Expected values come from three's own arrays and
// Vector3.applyMatrix4, not from the functions under test.
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { readFile } from 'node:fs/promises';
import * as THREE from 'three';
import { GLTFLoader } from 'three/addons/loaders/GLTFLoader.js';

import * as nexus from '../src/index.js';
import { fromBufferGeometry, fromObject3D, MAX_ELEMENTS } from '../src/three.js';

const repo = new URL('../../', import.meta.url);

await nexus.ready;

/** The positions three stores for a geometry, as Vector3s (denormalized by three). */
function vectors(attribute) {
  const out = [];
  for (let i = 0; i < attribute.count; i++) out.push(new THREE.Vector3().fromBufferAttribute(attribute, i));
  return out;
}

/** positions[i] is close to v (each coordinate within tol). */
function assertVertex(positions, i, v, tol = 1e-6) {
  const got = [positions[i * 3], positions[i * 3 + 1], positions[i * 3 + 2]];
  const want = [v.x, v.y, v.z];
  for (let c = 0; c < 3; c++) {
    assert.ok(Math.abs(got[c] - want[c]) <= tol * Math.max(1, Math.abs(want[c])), `vertex ${i}: ${got} vs ${want}`);
  }
}

test('an indexed BoxGeometry: its vertices as three stores them and its 12 triangles', () => {
  const box = new THREE.BoxGeometry(2, 3, 4);
  assert.ok(box.groups.length === 6 && box.index); // groups, one per side: all triangles are taken
  const mesh = fromBufferGeometry(box);
  assert.ok(mesh.positions instanceof Float32Array);
  assert.ok(mesh.indices instanceof Uint32Array);
  const position = box.getAttribute('position');
  assert.ok(position.count === 24 || position.count === 8);
  assert.deepEqual(mesh.positions, Float32Array.from(position.array));
  assert.equal(mesh.indices.length / 3, 12);
  assert.deepEqual(mesh.indices, Uint32Array.from(box.index.array));
});

test('a non-indexed geometry: each three vertices a triangle', () => {
  const box = new THREE.BoxGeometry().toNonIndexed();
  const position = box.getAttribute('position');
  assert.equal(box.index, null);
  const mesh = fromBufferGeometry(box);
  assert.deepEqual(mesh.positions, Float32Array.from(position.array));
  assert.deepEqual(mesh.indices, Uint32Array.from({ length: position.count }, (_, i) => i));
  assert.equal(mesh.indices.length / 3, 12);
});

test('drawRange: only the triangles three draws', () => {
  const box = new THREE.BoxGeometry();
  box.setDrawRange(6, 12); // indices 6 .. 17: the second and third sides
  const mesh = fromBufferGeometry(box);
  assert.deepEqual(mesh.indices, Uint32Array.from(box.index.array.slice(6, 18)));
  assert.equal(mesh.positions.length, box.getAttribute('position').count * 3); // every vertex kept
  const flat = new THREE.BoxGeometry().toNonIndexed();
  flat.setDrawRange(3, 8); // vertices 3 .. 10: two whole triangles (three drops the rest)
  const part = fromBufferGeometry(flat);
  assert.deepEqual(part.positions, Float32Array.from(flat.getAttribute('position').array.slice(9, 27)));
  assert.deepEqual(part.indices, Uint32Array.from([0, 1, 2, 3, 4, 5]));
  flat.setDrawRange(30, Infinity); // past the end: clipped, as three clips it
  assert.equal(fromBufferGeometry(flat).indices.length, 6);
});

test('an interleaved position attribute', () => {
  // [nx ny nz x y z] per vertex: the position at offset 3 of a stride of 6
  const data = new Float32Array([0, 0, 1, 0, 0, 0, 0, 0, 1, 1, 0, 0, 0, 0, 1, 0, 1, 0, 0, 0, 1, 1, 1, 0.5]);
  const buffer = new THREE.InterleavedBuffer(data, 6);
  const geometry = new THREE.BufferGeometry();
  geometry.setAttribute('normal', new THREE.InterleavedBufferAttribute(buffer, 3, 0));
  geometry.setAttribute('position', new THREE.InterleavedBufferAttribute(buffer, 3, 3));
  geometry.setIndex([0, 1, 2, 1, 3, 2]);
  const mesh = fromBufferGeometry(geometry);
  const expected = [];
  for (let i = 0; i < 4; i++) expected.push(...data.slice(i * 6 + 3, i * 6 + 6));
  assert.deepEqual(mesh.positions, Float32Array.from(expected));
  assert.deepEqual(mesh.indices, Uint32Array.from([0, 1, 2, 1, 3, 2]));
});

test('a normalized Int16 attribute (KHR_mesh_quantization) under a matrix', () => {
  const q = new Int16Array([-32768, 0, 32767, 16384, -100, 0, 0, 32767, -16384, 32767, 32767, 32767]);
  const geometry = new THREE.BufferGeometry();
  geometry.setAttribute('position', new THREE.BufferAttribute(q, 3, true));
  geometry.setIndex([0, 1, 2, 2, 1, 3]);
  // three's own geometry is denormalized: max(q / 32767, -1)
  const local = fromBufferGeometry(geometry);
  assert.deepEqual(local.positions, Float32Array.from(q, (v) => Math.max(v / 32767, -1)));
  // the dequantization scale of a glTF node, and a placement
  const mesh = new THREE.Mesh(geometry);
  mesh.scale.set(2.5, 2.5, 2.5);
  mesh.position.set(1, -2, 3);
  mesh.rotation.set(0.3, -0.7, 1.1);
  const world = fromObject3D(mesh);
  const expected = vectors(geometry.getAttribute('position')).map((v) => v.applyMatrix4(mesh.matrixWorld));
  expected.forEach((v, i) => assertVertex(world.positions, i, v));
  assert.deepEqual(world.indices, Uint32Array.from([0, 1, 2, 2, 1, 3]));
});

test('a scene of two meshes with transforms, in world space; points and lines are skipped', () => {
  const scene = new THREE.Scene();
  const group = new THREE.Group();
  group.position.set(0, 5, 0);
  group.rotation.y = Math.PI / 3;
  scene.add(group);
  const a = new THREE.Mesh(new THREE.BoxGeometry(1, 2, 3));
  a.position.set(1, 0, 0);
  a.scale.set(1, 2, 1);
  group.add(a);
  const b = new THREE.Mesh(new THREE.TetrahedronGeometry(1)); // non-indexed
  b.position.set(-3, 0, 2);
  b.quaternion.setFromAxisAngle(new THREE.Vector3(1, 1, 0).normalize(), 0.8);
  scene.add(b);
  scene.add(new THREE.Points(new THREE.BoxGeometry()));
  scene.add(new THREE.LineSegments(new THREE.BoxGeometry()));
  scene.updateMatrixWorld(); // the expected values below need the world matrices: fromObject3D updates its own
  const out = fromObject3D(scene);
  const va = vectors(a.geometry.getAttribute('position')).map((v) => v.applyMatrix4(a.matrixWorld));
  const vb = vectors(b.geometry.getAttribute('position')).map((v) => v.applyMatrix4(b.matrixWorld));
  assert.equal(out.positions.length, (va.length + vb.length) * 3);
  [...va, ...vb].forEach((v, i) => assertVertex(out.positions, i, v));
  const ia = Array.from(a.geometry.index.array);
  const ib = Array.from({ length: vb.length }, (_, i) => va.length + i);
  assert.deepEqual(out.indices, Uint32Array.from([...ia, ...ib]));
});

test('the world matrices are brought up to date first', () => {
  const parent = new THREE.Group();
  const child = new THREE.Mesh(new THREE.BoxGeometry());
  parent.add(child);
  parent.position.set(10, 0, 0); // not yet in any matrixWorld
  child.position.set(0, 0, -4);
  const out = fromObject3D(child); // the parent's placement counts too
  const m = new THREE.Matrix4().makeTranslation(10, 0, -4);
  vectors(child.geometry.getAttribute('position')).forEach((v, i) => assertVertex(out.positions, i, v.applyMatrix4(m)));
});

test('an InstancedMesh: each instance under its own matrix', () => {
  const geometry = new THREE.BoxGeometry(1, 1, 1);
  const mesh = new THREE.InstancedMesh(geometry, undefined, 2);
  mesh.position.set(0, 1, 0);
  mesh.setMatrixAt(0, new THREE.Matrix4().makeTranslation(-2, 0, 0));
  mesh.setMatrixAt(
    1,
    new THREE.Matrix4().compose(
      new THREE.Vector3(3, 0, 1),
      new THREE.Quaternion().setFromAxisAngle(new THREE.Vector3(0, 0, 1), 0.5),
      new THREE.Vector3(2, 2, 2),
    ),
  );
  mesh.updateMatrixWorld();
  const out = fromObject3D(mesh);
  const n = geometry.getAttribute('position').count;
  assert.equal(out.positions.length, 2 * n * 3);
  for (let k = 0; k < 2; k++) {
    const instance = new THREE.Matrix4();
    mesh.getMatrixAt(k, instance);
    const m = new THREE.Matrix4().multiplyMatrices(mesh.matrixWorld, instance);
    vectors(geometry.getAttribute('position')).forEach((v, i) => assertVertex(out.positions, k * n + i, v.applyMatrix4(m)));
  }
  const index = Array.from(geometry.index.array);
  assert.deepEqual(out.indices, Uint32Array.from([...index, ...index.map((i) => i + n)]));
  mesh.count = 1; // fewer drawn than allocated: only those
  assert.equal(fromObject3D(mesh).positions.length, n * 3);
});

test('a mirroring matrix reverses the winding, so faces stay outward', () => {
  const mesh = new THREE.Mesh(new THREE.IcosahedronGeometry(1, 1));
  mesh.scale.set(-1, 1, 1);
  const out = fromObject3D(mesh);
  const cloud = nexus.sampleSurface(out, 500, 3);
  for (let i = 0; i < 500; i++) {
    const dot = [0, 1, 2].reduce((s, c) => s + cloud.points[i * 3 + c] * cloud.normals[i * 3 + c], 0);
    assert.ok(dot > 0.9, `point ${i}: the normal points inward (${dot})`);
  }
  // without the mirror the same geometry keeps three's winding
  const plain = fromBufferGeometry(mesh.geometry);
  assert.deepEqual(out.indices.slice(0, 3), Uint32Array.from([plain.indices[0], plain.indices[2], plain.indices[1]]));
});

test('end to end: an IcosahedronGeometry sampled by the wasm lies on the unit sphere', () => {
  const mesh = fromBufferGeometry(new THREE.IcosahedronGeometry(1, 3));
  const cloud = nexus.sampleSurface(mesh, 4096, 0);
  assert.equal(cloud.points.length, 4096 * 3);
  // detail 3: 320 flat triangles, whose centres are about 0.987 from the centre
  for (let i = 0; i < 4096; i++) {
    const [x, y, z] = cloud.points.slice(i * 3, i * 3 + 3);
    const r = Math.hypot(x, y, z);
    assert.ok(r > 0.98 && r <= 1 + 1e-5, `point ${i} at radius ${r}`);
    const dot = (x * cloud.normals[i * 3] + y * cloud.normals[i * 3 + 1] + z * cloud.normals[i * 3 + 2]) / r;
    assert.ok(dot > 0.97, `point ${i}: normal not outward (${dot})`);
  }
});

test('a GLB loaded with GLTFLoader gives the mesh readMesh reads from its bytes', async () => {
  const rock = nexus.readMesh(await readFile(new URL('tests/fixtures/rock.ply', repo)), 'ply');
  const glb = nexus.writeMesh(rock, 'glb');
  const fromBytes = nexus.readMesh(glb, 'glb');
  const gltf = await new GLTFLoader().parseAsync(glb.buffer.slice(glb.byteOffset, glb.byteOffset + glb.byteLength), '');
  assert.throws(() => fromObject3D(gltf), { name: 'TypeError', message: /pass gltf\.scene/ });
  const fromThree = fromObject3D(gltf.scene);
  // The writer splits vertices at creases for their normals and readMesh joins them again; this keeps
  // three's vertices. The triangles are the same, corner for corner.
  const soup = (mesh) => Array.from(mesh.indices, (v) => Array.from(mesh.positions.slice(v * 3, v * 3 + 3)));
  assert.equal(fromThree.indices.length, fromBytes.indices.length);
  assert.deepEqual(soup(fromThree), soup(fromBytes));
});

test('MAX_ELEMENTS is the readers\' limit in formats/src/lib.rs and docs/limits.md', async () => {
  const rust = await readFile(new URL('formats/src/lib.rs', repo), 'utf8');
  const shift = Number(/pub const MAX_ELEMENTS: usize = 1 << (\d+);/.exec(rust)?.[1]);
  assert.equal(MAX_ELEMENTS, 2 ** shift);
  const doc = await readFile(new URL('docs/limits.md', repo), 'utf8');
  assert.ok(doc.includes(`\`MAX_ELEMENTS\` = 2^${shift} = ${MAX_ELEMENTS.toLocaleString('en-US')}`));
});

test('errors: what is wrong, as an Error', () => {
  assert.throws(() => fromBufferGeometry(new THREE.Mesh()), { name: 'TypeError', message: /use fromObject3D/ });
  assert.throws(() => fromBufferGeometry(null), { name: 'TypeError', message: /expected a three\.js BufferGeometry/ });
  assert.throws(() => fromObject3D(new THREE.BoxGeometry()), { name: 'TypeError', message: /expected a three\.js Object3D/ });

  assert.throws(() => fromBufferGeometry(new THREE.BufferGeometry()), {
    message: 'nexus: fromBufferGeometry: the geometry has no position attribute',
  });
  const nan = new THREE.BoxGeometry();
  nan.getAttribute('position').setXYZ(5, 0, NaN, 0);
  assert.throws(() => fromBufferGeometry(nan), { message: /vertex 5 has a NaN or infinite coordinate/ });
  // finite in the geometry, infinite as a float32 in world space
  const huge = new THREE.Mesh(new THREE.BoxGeometry(), undefined);
  huge.name = 'huge';
  huge.scale.setScalar(1e39);
  assert.throws(() => fromObject3D(huge), { message: /mesh "huge": vertex 0 has a NaN or infinite coordinate/ });

  const empty = new THREE.BoxGeometry();
  empty.setDrawRange(0, 2);
  assert.throws(() => fromBufferGeometry(empty), { message: /the geometry has no triangles/ });
  const points = new THREE.Group().add(new THREE.Points(new THREE.BoxGeometry()));
  assert.throws(() => fromObject3D(points), { message: 'nexus: fromObject3D: no triangles (0 meshes)' });
  assert.throws(() => fromObject3D(new THREE.Mesh(empty)), { message: /no triangles \(1 meshes, none with triangles\)/ });

  const bad = new THREE.BoxGeometry();
  bad.index.setX(7, 24);
  assert.throws(() => fromBufferGeometry(bad), { message: /index 7 is 24, not one of the 24 vertices/ });
  const noMesh = new THREE.Mesh(new THREE.BufferGeometry());
  assert.throws(() => fromObject3D(new THREE.Group().add(noMesh)), {
    message: 'nexus: fromObject3D: mesh 0 (unnamed): the geometry has no position attribute',
  });
  const flat = new THREE.BufferGeometry();
  flat.setAttribute('position', new THREE.BufferAttribute(new Float32Array(6), 2));
  assert.throws(() => fromBufferGeometry(flat), { message: /the position attribute has 2 components, 3 are needed/ });
});

test('a hostile count is refused before anything is allocated or read', () => {
  // A geometry that claims 2^40 vertices and fails if any were read.
  const never = () => assert.fail('a vertex was read');
  const claim = (count) => ({ count, itemSize: 3, getX: never, getY: never, getZ: never });
  const geometry = (position, index = null) => ({
    isBufferGeometry: true,
    attributes: { position },
    index,
    drawRange: { start: 0, count: Infinity },
  });
  assert.throws(() => fromBufferGeometry(geometry(claim(2 ** 40))), {
    message: `nexus: fromBufferGeometry: ${2 ** 40 - (2 ** 40 % 3)} vertices exceed the limit of ${MAX_ELEMENTS}`,
  });
  assert.throws(() => fromBufferGeometry(geometry(claim(3), { count: 3 * (MAX_ELEMENTS + 1), getX: never })), {
    message: `nexus: fromBufferGeometry: ${MAX_ELEMENTS + 1} triangles exceed the limit of ${MAX_ELEMENTS}`,
  });
  assert.throws(() => fromBufferGeometry(geometry(claim(-1))), { message: /count -1 is not a whole number/ });
  assert.throws(() => fromBufferGeometry(geometry(claim(1.5))), { message: /count 1\.5 is not a whole number/ });
  // Within the limit alone, over it after instancing: 24 vertices × 2^22 instances.
  const instanced = new THREE.InstancedMesh(new THREE.BoxGeometry(), undefined, 1);
  instanced.count = 2 ** 22;
  assert.throws(() => fromObject3D(instanced), {
    message: `nexus: fromObject3D: ${24 * 2 ** 22} vertices after instancing exceed the limit of ${MAX_ELEMENTS}`,
  });
  instanced.count = 3; // under the limit, but only one matrix is stored
  assert.throws(() => fromObject3D(instanced), { message: /instanceMatrix holds fewer than its 3 instances/ });
  // One geometry shared by many meshes counts once per mesh.
  const shared = geometry(claim(2 ** 24 - 1)); // a multiple of 3
  const scene = new THREE.Group();
  for (let i = 0; i < 5; i++) {
    const m = new THREE.Mesh();
    m.geometry = shared;
    scene.add(m);
  }
  assert.throws(() => fromObject3D(scene), { message: new RegExp(`${5 * (2 ** 24 - 1)} vertices after instancing exceed the limit`) });
});
