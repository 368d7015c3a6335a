// The browser benchmark page: the same input and seed as the native run
// (`nexus generate MESH --points N --faces F --seed S`): the mesh is
// normalized, N points are sampled on it with the seed, then the pipeline
// runs `runs` times after one warm-up, then is cancelled at a few times to
// measure how soon a cancel takes effect. The result goes to
// window.benchResult (run.js reads it) and to the page.
import * as nexus from '../src/index.js';

const q = new URLSearchParams(location.search);
const bundleUrl = new URL(q.get('bundle') ?? '../../models/nexus-tiny/', location.href);
const meshUrl = new URL(q.get('mesh') ?? '../../tests/fixtures/rock.ply', location.href);
const points = Number(q.get('points') ?? 2048);
const faces = Number(q.get('faces') ?? 1000);
const seed = Number(q.get('seed') ?? 0);
const runs = Number(q.get('runs') ?? 3);
const depth = q.get('depth') ? Number(q.get('depth')) : undefined;
const out = document.getElementById('out');

async function main() {
  let t = performance.now();
  await nexus.ready;
  const wasmSeconds = (performance.now() - t) / 1000;
  t = performance.now();
  const bundle = await nexus.loadBundle(bundleUrl);
  const pipeline = new nexus.Pipeline(bundle);
  const loadSeconds = (performance.now() - t) / 1000;
  const mesh = nexus.readMesh(await nexus.fetchBytes(meshUrl));
  const normalized = { positions: nexus.normalize(mesh.positions).positions, indices: mesh.indices };
  const cloud = nexus.sampleSurface(normalized, points, seed);
  const input = { points: cloud.points, normals: cloud.normals };
  const options = { faces, seed, depth };
  const samples = [];
  let result;
  for (let r = 0; r <= runs; r++) {
    t = performance.now();
    result = pipeline.generate(input, options);
    const total = (performance.now() - t) / 1000;
    if (r > 0) samples.push({ ...result.stageSeconds, total });
  }
  // Cancel latency: the progress callback asks to stop once `at` ms have
  // passed; the latency is how long generate then takes to give up (the
  // worker's Atomics flag is read in that same callback).
  const cancelLatency = [];
  for (const at of [50, 150, 300, 600, 1000]) {
    const start = performance.now();
    let stage = null;
    try {
      pipeline.generate(input, options, (p) => {
        if (performance.now() - start < at) return true;
        stage ??= p.stage;
        return false;
      });
    } catch (e) {
      if (e.name !== 'AbortError') throw e;
    }
    const elapsed = performance.now() - start;
    if (stage !== null) cancelLatency.push({ at, stage, seconds: (elapsed - at) / 1000 });
  }
  return {
    cancelLatency,
    userAgent: navigator.userAgent,
    crossOriginIsolated,
    points,
    faces,
    seed,
    depth,
    runs,
    wasmSeconds,
    loadSeconds,
    vertices: result.positions.length / 3,
    generatedFaces: result.indices.length / 3,
    samples,
  };
}

main().then(
  (r) => {
    window.benchResult = r;
    out.textContent = JSON.stringify(r, null, 2);
  },
  (e) => {
    window.benchResult = { error: e.message };
    out.textContent = `error: ${e.message}`;
  },
);
