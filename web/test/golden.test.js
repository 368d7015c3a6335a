// Node tests of the package against the golden vectors in tests/golden/
// (written by `cargo run -p nexus-core --example make_golden`, read by core's
// and Python's tests too): what the wasm in dist/ computes through the
// package API is what core wrote into the files. Integers and sets exactly,
// floats within each file's `tolerance`.
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { readFile } from 'node:fs/promises';

import * as nexus from '../src/index.js';

const golden = new URL('../../tests/golden/', import.meta.url);
const load = async (name) => JSON.parse(await readFile(new URL(`${name}.json`, golden), 'utf8'));

await nexus.ready;

const flat = (rows) => Float32Array.from(rows.flat(Infinity));
const hex = (bytes) => Array.from(bytes, (b) => b.toString(16).padStart(2, '0')).join('');

function assertClose(got, want, { absolute, relative }, what) {
  const g = typeof got === 'number' ? [got] : Array.from(got);
  const w = typeof want === 'number' ? [want] : want.flat(Infinity);
  assert.equal(g.length, w.length, `${what}: length`);
  g.forEach((x, i) => {
    assert.ok(Math.abs(x - w[i]) <= absolute + relative * Math.abs(w[i]), `${what}[${i}]: ${x} vs ${w[i]}`);
  });
}

/** Points of a flat Float32Array as strings "x y z", sorted (a set). */
function pointSet(positions) {
  const out = [];
  for (let i = 0; i < positions.length; i += 3) out.push(`${positions[i]} ${positions[i + 1]} ${positions[i + 2]}`);
  return [...new Set(out)].sort();
}

test('normalize matches normalization.json', async () => {
  const g = await load('normalization');
  const tol = { absolute: g.tolerance, relative: 0 };
  const n = nexus.normalize(flat(g.points));
  assertClose(n.positions, g.normalized, tol, 'normalized');
  assertClose(n.centre, g.centre, tol, 'centre');
  assertClose(n.scale, g.scale, tol, 'scale');
});

test('encodeOctree and decodeOctree match octree.json exactly', async () => {
  const g = await load('octree');
  const bytes = nexus.encodeOctree(flat(g.points), g.depth);
  assert.equal(hex(bytes), g.container_hex);
  const octree = nexus.decodeOctree(bytes);
  assert.equal(octree.depth, g.depth);
  assert.deepEqual(octree.levels.map((l) => Array.from(l)), g.levels);
  assert.equal(octree.positions.length, g.cells.length * 3);
});

test('quantized cell centres match quantization.json exactly', async () => {
  const g = await load('quantization');
  const points = flat(g.points);
  assert.equal(g.cases.length, 4);
  for (const c of g.cases) {
    // encodeOctree quantizes (clamping out-of-range values), decodeOctree
    // returns the unique cells' centres: the set of the file's centres.
    const octree = nexus.decodeOctree(nexus.encodeOctree(points, c.depth));
    assert.equal(octree.depth, c.depth);
    assert.deepEqual(pointSet(octree.positions), pointSet(flat(c.centres)), `depth ${c.depth}`);
  }
});

test('decodeTopology matches decoding.json exactly', async () => {
  const g = await load('decoding');
  const t = nexus.decodeTopology(flat(g.edge_embeddings), g.width, flat(g.face_embeddings), g.width);
  assert.ok(t.edges instanceof Uint32Array && t.faces instanceof Uint32Array);
  assert.deepEqual(Array.from(t.edges), g.edges.flat());
  assert.deepEqual(Array.from(t.faces), g.faces.flat());
  assert.ok(g.faces.length > 0 && g.faces_capped.length < g.faces.length);
});

test('chamferDistance matches metrics.json', async () => {
  const g = await load('metrics');
  assert.ok(g.chamfer.length >= 3);
  for (const c of g.chamfer) {
    const d = nexus.chamferDistance(flat(c.a), flat(c.b));
    assertClose(d.chamfer, c.chamfer, g.tolerance, `${c.name} chamfer`);
    assertClose(d.hausdorff, c.hausdorff, g.tolerance, `${c.name} hausdorff`);
  }
});

test('farthestPointSampling matches fps.json exactly', async () => {
  const g = await load('fps');
  assert.equal(g.cases.length, 3);
  for (const c of g.cases) {
    const indices = nexus.farthestPointSampling(flat(c.points), c.count, c.start);
    assert.deepEqual(Array.from(indices), c.indices, c.name);
  }
});
