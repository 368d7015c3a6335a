// Node tests of the package API, against the real wasm in dist/ (built by
// scripts/build-wasm.sh) and the real shipped bundle. Expected values come
// from the files themselves (tests/fixtures/README.md) or by hand.
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { readFile } from 'node:fs/promises';

import * as nexus from '../src/index.js';
import { toBufferGeometry, toPointsGeometry } from '../src/three.js';

const repo = new URL('../../', import.meta.url);
const rock = await readFile(new URL('tests/fixtures/rock.ply', repo));
const topologyBundle = new URL('models/nexus-tiny/', repo);

await nexus.ready;

test('version is the package version', async () => {
  const pkg = JSON.parse(await readFile(new URL('../package.json', import.meta.url), 'utf8'));
  assert.equal(nexus.version(), pkg.version);
});

test('reads the fixture mesh: 19 vertices, 34 faces', () => {
  const mesh = nexus.readMesh(rock, 'ply');
  assert.equal(mesh.format, 'ply');
  assert.ok(mesh.positions instanceof Float32Array);
  assert.ok(mesh.indices instanceof Uint32Array);
  assert.equal(mesh.positions.length, 19 * 3);
  assert.equal(mesh.indices.length, 34 * 3);
  const info = nexus.meshInfo(mesh);
  assert.equal(info.watertight, true);
  // The format is recognised without a hint, and from an ArrayBuffer too.
  const sniffed = nexus.readMesh(rock.buffer.slice(rock.byteOffset, rock.byteOffset + rock.byteLength));
  assert.deepEqual(sniffed.positions, mesh.positions);
});

test('GLB and OBJ written are read back the same', () => {
  const mesh = nexus.readMesh(rock, 'ply');
  for (const format of ['glb', 'obj']) {
    const bytes = nexus.writeMesh(mesh, format);
    assert.ok(bytes instanceof Uint8Array);
    const back = nexus.readMesh(bytes, format);
    assert.deepEqual(back.positions, mesh.positions, format);
    assert.deepEqual(back.indices, mesh.indices, format);
  }
});

test('malformed input throws an Error with a clear message', () => {
  assert.throws(() => nexus.readMesh(new TextEncoder().encode('garbage')), {
    name: 'Error',
    message: /unrecognised mesh file/,
  });
  assert.throws(() => nexus.readMesh(rock.subarray(0, rock.length - 40), 'ply'), Error);
  assert.throws(() => nexus.readMesh(new TextEncoder().encode('v 0 0 0\nf 1 2 3\n'), 'obj'), Error);
  assert.throws(() => nexus.writeMesh({ positions: new Float32Array(4), indices: new Uint32Array() }), {
    message: /positions has 4 values/,
  });
  assert.throws(() => nexus.sampleSurface(nexus.readMesh(rock, 'ply'), 10, -1), { message: /seed/ });
  assert.throws(() => nexus.decodeOctree(new Uint8Array([1, 2, 3])), Error);
});

test('surface samples are seeded and lie within the mesh bounds', () => {
  const mesh = nexus.readMesh(rock, 'ply');
  const a = nexus.sampleSurface(mesh, 2048, 1);
  const b = nexus.sampleSurface(mesh, 2048, 1);
  const c = nexus.sampleSurface(mesh, 2048, 2);
  assert.deepEqual(a.points, b.points);
  assert.notDeepEqual(a.points, c.points);
  assert.equal(a.normals.length, 2048 * 3);
  for (let axis = 0; axis < 3; axis++) {
    let lo = Infinity;
    let hi = -Infinity;
    for (let i = axis; i < mesh.positions.length; i += 3) {
      lo = Math.min(lo, mesh.positions[i]);
      hi = Math.max(hi, mesh.positions[i]);
    }
    for (let i = axis; i < a.points.length; i += 3) {
      assert.ok(a.points[i] >= lo - 1e-5 && a.points[i] <= hi + 1e-5);
    }
  }
  for (let i = 0; i < a.normals.length; i += 3) {
    const n = Math.hypot(a.normals[i], a.normals[i + 1], a.normals[i + 2]);
    assert.ok(Math.abs(n - 1) < 1e-5);
  }
});

test('the octree codec round-trips normalized vertices', () => {
  const mesh = nexus.readMesh(rock, 'ply');
  const { positions } = nexus.normalize(mesh.positions);
  const depth = 6;
  const decoded = nexus.decodeOctree(nexus.encodeOctree(positions, depth));
  assert.equal(decoded.depth, depth);
  assert.equal(decoded.levels.length, depth);
  // Every input vertex lies in the cell of one decoded centre (half a cell away at most).
  const half = 1 / 2 ** depth;
  for (let i = 0; i < positions.length; i += 3) {
    let found = false;
    for (let j = 0; j < decoded.positions.length && !found; j += 3) {
      found = [0, 1, 2].every((k) => Math.abs(positions[i + k] - decoded.positions[j + k]) <= half + 1e-6);
    }
    assert.ok(found, `vertex ${i / 3}`);
  }
});

test('metrics of a mesh against itself are small', () => {
  const mesh = nexus.readMesh(rock, 'ply');
  const r = nexus.evaluateMeshes(mesh, mesh, { samples: 5000, seed: 3 });
  assert.ok(r.cd > 0 && r.cd < 0.05, `cd ${r.cd}`);
  assert.ok(r.nc >= 0 && r.nc <= 2);
  const c = nexus.chamferDistance(new Float32Array([0, 0, 0]), new Float32Array([3, 4, 0]));
  assert.equal(c.chamfer, 5);
});

test('orientFaces undoes flipped faces', () => {
  const mesh = nexus.readMesh(rock, 'ply');
  const flipped = Uint32Array.from(mesh.indices);
  for (let f = 0; f < flipped.length; f += 6) [flipped[f + 1], flipped[f + 2]] = [flipped[f + 2], flipped[f + 1]];
  assert.equal(nexus.meshInfo({ positions: mesh.positions, indices: flipped }).consistentlyOriented, false);
  const oriented = nexus.orientFaces({ positions: mesh.positions, indices: flipped });
  assert.equal(nexus.meshInfo({ positions: mesh.positions, indices: oriented }).consistentlyOriented, true);
});

test('the shipped topology bundle loads from a URL and runs', async () => {
  const bundle = await nexus.loadBundle(topologyBundle);
  assert.equal(bundle.name, 'nexus-tiny');
  assert.equal(bundle.manifest.name, 'nexus-tiny');
  const models = new nexus.TopologyModels(bundle);
  const mesh = nexus.readMesh(rock, 'ply');
  const { positions } = nexus.normalize(mesh.positions);
  const latents = models.encode({ positions, indices: mesh.indices });
  assert.equal(latents.length, 19 * models.latent);
  const { edge, face } = models.decode(latents, positions);
  assert.equal(edge.length, 19 * models.edgeWidth);
  const topology = nexus.decodeTopology(edge, models.edgeWidth, face, models.faceWidth);
  assert.ok(topology.edges.length > 0);
  assert.ok(topology.edges.every((i) => i < 19));
  const generated = models.generateLatents(positions, { steps: 2, seed: 5 });
  assert.deepEqual(generated, models.generateLatents(positions, { steps: 2, seed: 5 }));
});

test('a corrupted bundle file is an error naming it', async () => {
  const files = await nexus.loadBundleFiles(topologyBundle, nexus.openUrl);
  const bad = new Map(files);
  const decoder = Uint8Array.from(files.get('topology_decoder.onnx'));
  decoder[500] ^= 0xff;
  bad.set('topology_decoder.onnx', decoder);
  await assert.rejects(nexus.loadBundle(bad), { message: /sha256 mismatch for topology_decoder\.onnx/ });
  await assert.rejects(nexus.loadBundle(new URL('models/no-such-bundle/', repo)), /no-such-bundle/);
});

test('three.js geometry of a mesh and of points', () => {
  const mesh = nexus.readMesh(rock, 'ply');
  const g = toBufferGeometry(mesh);
  assert.equal(g.getAttribute('position').count, 19);
  assert.equal(g.index.count, 34 * 3);
  assert.equal(g.getAttribute('normal').count, 19);
  const flat = toBufferGeometry(mesh, { flat: true });
  assert.equal(flat.getAttribute('position').count, 34 * 3);
  const cloud = nexus.sampleSurface(mesh, 100, 0);
  assert.equal(toPointsGeometry(cloud.points, cloud.normals).getAttribute('position').count, 100);
});

test('the shipped generation bundle makes a mesh, reports progress and cancels', async () => {
  const pipeline = new nexus.Pipeline(await nexus.loadBundle(new URL('models/nexus-tiny/', repo)));
  const mesh = nexus.readMesh(rock, 'ply');
  const cloud = nexus.sampleSurface(mesh, 2048, 1);
  const input = { points: cloud.points, normals: cloud.normals };
  const quick = { faces: 102, seed: 2 }; // 3x the rock's faces: its own 34 leave the topology stage 17 vertices
  const seen = [];
  const r = pipeline.generate(input, quick, (p) => {
    seen.push(p);
  });
  assert.ok(r.indices.length > 0 && r.indices.length % 3 === 0);
  assert.ok(r.indices.every((i) => i < r.positions.length / 3));
  assert.equal(r.verticesPerLevel.length, 9);
  // a budget under 300 faces is decoded denser, then simplified to it
  assert.deepEqual(Object.keys(r.stageSeconds), ['condition', 'vertices', 'topology', 'decode', 'orient', 'simplify']);
  assert.deepEqual([...new Set(seen.map((p) => p.stage))], Object.keys(r.stageSeconds));
  assert.ok(r.indices.length / 3 <= quick.faces);
  // the default vertices are farthest point sampling, one report; the models report each level
  assert.ok(seen.filter((p) => p.stage === 'vertices').every((p) => p.level === null));
  const levels = [];
  const learned = pipeline.generate(input, { ...quick, vertices: 'learned' }, (p) => {
    if (p.stage === 'vertices') levels.push(p.level);
  });
  assert.deepEqual([...new Set(levels)], [1, 2, 3, 4, 5, 6, 7, 8, 9]);
  assert.deepEqual(Object.keys(learned.stageSeconds), ['condition', 'vertices', 'topology', 'decode', 'orient']);
  assert.throws(() => pipeline.generate(input, { ...quick, cover: 2 }), { message: /farthest point sampling leaves none/ });
  // a misspelt option is refused, and the wasm's options are the .d.ts's
  assert.throws(() => pipeline.generate(input, { ...quick, face: 10 }), { message: /unknown generate option "face"/ });
  const dts = await readFile(new URL('../src/index.d.ts', import.meta.url), 'utf8');
  const body = dts.slice(dts.indexOf('export interface GenerateOptions {'));
  const declared = [...body.slice(0, body.indexOf('\n}')).matchAll(/^ {2}(\w+)\?:/gm)].map((m) => m[1]);
  assert.deepEqual([...declared].sort(), [...nexus.generateOptionNames()].sort());
  assert.throws(() => pipeline.generate(input, { ...quick, vertices: 'octree' }), { message: /unknown vertex source/ });
  // one overall fraction: the same total throughout, done counting up to it over the steps; heartbeats are
  // checks within the predictor's run and the surface decoding (when they run long enough to need one)
  const total = seen[0].total;
  assert.ok(total > 5 && seen.every((p) => p.total === total));
  const steps = seen.filter((p) => !p.heartbeat);
  assert.deepEqual(steps.map((p) => p.done), [...Array(steps.length).keys()]);
  assert.equal(seen.at(-1).done, total);
  // a heartbeat counts nothing: it shows the count of the report after it
  seen.forEach((p, i) => {
    if (!p.heartbeat) return;
    assert.ok(['topology', 'decode'].includes(p.stage), p.stage);
    assert.equal(p.done, (seen.slice(i + 1).find((q) => !q.heartbeat) ?? { done: total }).done);
  });
  // In the frame of the input: inside the cube that normalization maps to
  // [-1, 1]^3 (the bounding box's centre, half its longest side).
  const axes = [0, 1, 2].map((k) => {
    const xs = Array.from(mesh.positions).filter((_, i) => i % 3 === k);
    return [Math.min(...xs), Math.max(...xs)];
  });
  const half = Math.max(...axes.map(([lo, hi]) => hi - lo)) / 2;
  for (let i = 0; i < r.positions.length; i++) {
    const [lo, hi] = axes[i % 3];
    assert.ok(Math.abs(r.positions[i] - (lo + hi) / 2) <= half * 1.001, `coordinate ${i}: ${r.positions[i]}`);
  }
  assert.throws(() => pipeline.generate(input, quick, (p) => p.stage !== 'topology'), {
    name: 'AbortError',
    message: 'generation cancelled',
  });
  assert.throws(() => pipeline.generate(input, { faces: 0 }), { message: /face budget/ });
  // the surface decoding (the default) is edge-manifold; the threshold rule takes a cap
  const edgeUses = (indices) => {
    const uses = new Map();
    for (let f = 0; f < indices.length; f += 3) {
      for (let k = 0; k < 3; k++) {
        const [a, b] = [indices[f + k], indices[f + (k + 1) % 3]].sort((x, y) => x - y);
        uses.set(`${a},${b}`, (uses.get(`${a},${b}`) ?? 0) + 1);
      }
    }
    return Math.max(...uses.values());
  };
  assert.ok(edgeUses(r.indices) <= 2);
  const capped = pipeline.generate(input, { ...quick, decode: 'threshold', facesPerEdge: 2 });
  assert.ok(capped.indices.length > 0 && edgeUses(capped.indices) <= 2);
  assert.throws(() => pipeline.generate(input, { ...quick, facesPerEdge: 2 }), { message: /threshold decoding/ });
  assert.throws(() => pipeline.generate(input, { ...quick, decode: 'poisson' }), { message: /decode must be/ });
  // only the models the default uses: the same mesh; the learned vertices refused
  const partial = await nexus.loadBundle(new URL('models/nexus-tiny/', repo), { models: nexus.generationModels });
  assert.ok(partial.hasModel('topology_predictor') && !partial.hasModel('topology_denoiser'));
  assert.ok(!partial.hasModel('condition_encoder'));
  const lean = new nexus.Pipeline(partial);
  assert.deepEqual(lean.generate(input, quick).indices, r.indices);
  assert.throws(() => lean.generate(input, { ...quick, vertices: 'learned' }), {
    message: /loaded without the model condition_encoder/,
  });
  assert.throws(() => lean.generate(input, { ...quick, topology: 'latent' }), { message: /topology_denoiser/ });
  const latent = pipeline.generate(input, { ...quick, topology: 'latent' });
  assert.ok(latent.indices.length > 0 && latent.indices.every((i) => i < latent.positions.length / 3));
  assert.throws(() => pipeline.generate(input, { ...quick, topology: 'flow' }), { message: /unknown topology source/ });
  lean.free();
  partial.free();
  const pooled = pipeline.generate(input, { ...quick, topology: 'latent', topologySamples: 2 });
  assert.ok(pooled.indices.length > 0 && pooled.indices.every((i) => i < pooled.positions.length / 3));
  assert.throws(() => pipeline.generate(input, { ...quick, topologySamples: 0 }), { message: /topology samples/ });
  assert.throws(() => pipeline.generate({ points: new Float32Array(9), normals: new Float32Array(9) }, quick), Error);
});
