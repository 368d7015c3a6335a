// A tiny app that uses nexus-web the way the README tells editor authors to:
// the default worker, a bundle folder served next to the page. e2e/bundlers.e2e.js
// builds it with Vite and with webpack 5 from the packed package and loads it in
// Chromium; the page shows the face count of a small generation, or the error.
// (It is not under test/: `node --test test/` would run every .js file there.)
import { createWorker } from 'nexus-web/worker';

// A cube, 8 vertices and 12 triangles, as OBJ.
const CUBE = [
  'v -1 -1 -1', 'v 1 -1 -1', 'v 1 1 -1', 'v -1 1 -1',
  'v -1 -1 1', 'v 1 -1 1', 'v 1 1 1', 'v -1 1 1',
  'f 1 3 2', 'f 1 4 3', 'f 5 6 7', 'f 5 7 8',
  'f 1 2 6', 'f 1 6 5', 'f 4 7 3', 'f 4 8 7',
  'f 1 5 8', 'f 1 8 4', 'f 2 3 7', 'f 2 7 6',
].join('\n');

const field = (id) => document.querySelector(`[data-testid=${id}]`);

async function main() {
  const nexus = createWorker({ bundle: './models/nexus-tiny/' });
  await nexus.ready;
  const mesh = await nexus.readMesh(new TextEncoder().encode(CUBE), 'obj');
  const cloud = await nexus.sampleSurface(mesh, 2048, 0);
  let reports = 0;
  const result = await nexus.generate(cloud.points, cloud.normals, {
    faces: 48,
    seed: 0,
    onProgress: () => reports++,
  });
  nexus.terminate();
  field('progress').textContent = String(reports);
  field('faces').textContent = String(result.indices.length / 3);
  field('status').textContent = 'done';
}

main().catch((e) => {
  field('error').textContent = `${e?.name ?? 'Error'}: ${e?.message ?? e}`;
  field('error').hidden = false;
  field('status').textContent = 'failed';
});
