// The GLB that writeMesh makes, checked by the Khronos glTF Validator (the
// gltf-validator devDependency): no errors and no warnings, for a mesh with
// computed crease-aware normals, a smooth one, the rock fixture, a mesh with
// given normals and point clouds. It also checks what the writer adds for
// three.js: NORMAL on every mesh and the default material, and that
// readMesh welds the vertices split for the normals back into the mesh.
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { readFile } from 'node:fs/promises';

import { validateBytes } from 'gltf-validator';

import * as nexus from '../src/index.js';

const repo = new URL('../../', import.meta.url);

await nexus.ready;

const rock = nexus.readMesh(await readFile(new URL('tests/fixtures/rock.ply', repo)), 'ply');

/** The unit cube, two outward triangles per side: 8 vertices. */
function cube() {
  const positions = new Float32Array(24);
  for (let i = 0; i < 8; i++) positions.set([i & 1, (i >> 1) & 1, (i >> 2) & 1], 3 * i);
  const quads = [
    [0, 2, 3, 1],
    [4, 5, 7, 6],
    [0, 1, 5, 4],
    [2, 6, 7, 3],
    [0, 4, 6, 2],
    [1, 3, 7, 5],
  ];
  const indices = Uint32Array.from(quads.flatMap(([a, b, c, d]) => [a, b, c, a, c, d]));
  return { positions, indices };
}

/** A UV sphere of 12 rings and 24 segments: 15 degree steps, no crease. */
function sphere(rings = 12, segments = 24) {
  const points = [[0, 0, 1]];
  for (let r = 1; r < rings; r++) {
    const theta = (Math.PI * r) / rings;
    for (let s = 0; s < segments; s++) {
      const phi = (2 * Math.PI * s) / segments;
      points.push([Math.sin(theta) * Math.cos(phi), Math.sin(theta) * Math.sin(phi), Math.cos(theta)]);
    }
  }
  points.push([0, 0, -1]);
  const south = points.length - 1;
  const at = (r, s) => 1 + (r - 1) * segments + (s % segments);
  const indices = [];
  for (let s = 0; s < segments; s++) {
    indices.push(0, at(1, s), at(1, s + 1));
    for (let r = 1; r < rings - 1; r++) {
      indices.push(at(r, s), at(r + 1, s), at(r + 1, s + 1), at(r, s), at(r + 1, s + 1), at(r, s + 1));
    }
    indices.push(south, at(rings - 1, s + 1), at(rings - 1, s));
  }
  return { positions: Float32Array.from(points.flat()), indices: Uint32Array.from(indices) };
}

/** The JSON chunk of a GLB. */
function gltfJson(bytes) {
  const view = new DataView(bytes.buffer, bytes.byteOffset, bytes.byteLength);
  const length = view.getUint32(12, true);
  return JSON.parse(new TextDecoder().decode(bytes.subarray(20, 20 + length)));
}

/**
 * The floats of a FLOAT accessor of a GLB, as the file holds them (readMesh
 * welds the vertices a writer split, so it does not show them).
 */
function accessorFloats(bytes, index) {
  const view = new DataView(bytes.buffer, bytes.byteOffset, bytes.byteLength);
  const bin = 20 + view.getUint32(12, true) + 8;
  const doc = gltfJson(bytes);
  const accessor = doc.accessors[index];
  assert.equal(accessor.componentType, 5126);
  const start = bin + (doc.bufferViews[accessor.bufferView].byteOffset ?? 0) + (accessor.byteOffset ?? 0);
  const values = new Float32Array(3 * accessor.count);
  for (let i = 0; i < values.length; i++) values[i] = view.getFloat32(start + 4 * i, true);
  return values;
}

async function assertValid(bytes, name) {
  const report = await validateBytes(bytes);
  const { numErrors, numWarnings, messages } = report.issues;
  const shown = messages.map((m) => `${m.code} at ${m.pointer}: ${m.message}`).join('\n');
  assert.equal(numErrors, 0, `${name}: errors\n${shown}`);
  assert.equal(numWarnings, 0, `${name}: warnings\n${shown}`);
  return report;
}

const sphereMesh = sphere();
const meshes = {
  cube: cube(),
  sphere: sphereMesh,
  rock: { positions: rock.positions, indices: rock.indices },
  'cube with given normals': { ...cube(), normals: cube().positions.map((c) => 2 * c - 1) },
};

for (const [name, mesh] of Object.entries(meshes)) {
  test(`GLB of the ${name} is valid glTF, with normals and the default material`, async () => {
    const bytes = nexus.writeMesh(mesh, 'glb');
    const report = await assertValid(bytes, name);
    assert.equal(report.info.totalTriangleCount, mesh.indices.length / 3);
    const doc = gltfJson(bytes);
    const primitive = doc.meshes[0].primitives[0];
    assert.equal(primitive.mode, 4);
    assert.ok(Number.isInteger(primitive.attributes.NORMAL), `${name}: no NORMAL`);
    assert.equal(primitive.material, 0);
    const material = doc.materials[0];
    assert.equal(material.doubleSided, true);
    assert.equal(material.pbrMetallicRoughness.metallicFactor, 0);
    assert.equal(material.pbrMetallicRoughness.roughnessFactor, 0.8);
    // The file's normals are unit length.
    const normals = accessorFloats(bytes, primitive.attributes.NORMAL);
    for (let i = 0; i < normals.length; i += 3) {
      const n = Math.hypot(normals[i], normals[i + 1], normals[i + 2]);
      assert.ok(Math.abs(n - 1) < 1e-6, `${name}: normal ${i / 3} has length ${n}`);
    }
    // Read back, the split vertices weld: the mesh written (its positions
    // are distinct), with unit normals when it has any.
    const back = nexus.readMesh(bytes, 'glb');
    assert.deepEqual(back.positions, Float32Array.from(mesh.positions), name);
    assert.deepEqual(back.indices, mesh.indices, name);
    for (let i = 0; i < (back.normals?.length ?? 0); i += 3) {
      const n = Math.hypot(back.normals[i], back.normals[i + 1], back.normals[i + 2]);
      assert.ok(Math.abs(n - 1) < 1e-6, `${name}: read normal ${i / 3} has length ${n}`);
    }
  });
}

test('the cube is split at its 90 degree edges (24 vertices), the sphere is not', () => {
  const count = (bytes) => {
    const doc = gltfJson(bytes);
    return doc.accessors[doc.meshes[0].primitives[0].attributes.POSITION].count;
  };
  const cubeBytes = nexus.writeMesh(cube(), 'glb');
  assert.equal(count(cubeBytes), 24);
  // readMesh welds the copies back: the cube's 8 vertices, closed. Their
  // normals disagree, so it has none.
  const welded = nexus.readMesh(cubeBytes, 'glb');
  assert.deepEqual(welded.positions, cube().positions);
  assert.deepEqual(welded.indices, cube().indices);
  assert.equal(welded.normals, null);
  const info = nexus.meshInfo(welded);
  assert.equal(info.vertices, 8);
  assert.equal(info.components, 1);
  assert.equal(info.boundaryEdges, 0);
  assert.equal(info.watertight, true);
  const sphereBytes = nexus.writeMesh(sphereMesh, 'glb');
  assert.equal(count(sphereBytes), sphereMesh.positions.length / 3);
  const back = nexus.readMesh(sphereBytes, 'glb');
  assert.deepEqual(back.positions, sphereMesh.positions);
  assert.deepEqual(back.indices, sphereMesh.indices);
  assert.equal(back.normals.length, sphereMesh.positions.length);
});

test('GLB point clouds are valid glTF, with or without normals', async () => {
  const positions = sphereMesh.positions;
  for (const normals of [undefined, positions]) {
    const bytes = nexus.writeMesh({ positions, indices: new Uint32Array(), normals }, 'glb');
    await assertValid(bytes, normals ? 'points with normals' : 'points');
    const primitive = gltfJson(bytes).meshes[0].primitives[0];
    assert.equal(primitive.mode, 0);
    assert.equal('NORMAL' in primitive.attributes, normals !== undefined);
    assert.equal(primitive.material, 0);
  }
});
