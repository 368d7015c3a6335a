// Node tests of the bundle loader (src/bundle.js): which files it reads,
// and that its byte progress only grows, to exactly 1, however the bytes
// arrive. The shipped bundle's real files, and a server stand-in that sends
// them in chunks.
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { readFile, stat } from 'node:fs/promises';

import { loadBundleFiles, generationModels } from '../src/bundle.js';
import { openUrl } from '../src/index.js';

const bundle = new URL('../../models/nexus-tiny/', import.meta.url);
const manifest = JSON.parse(await readFile(new URL('manifest.json', bundle), 'utf8'));
const generationFiles = generationModels(manifest).map((m) => manifest.models[m].file);

/** The file's bytes in `chunks` pieces; `size` is what a header would say (the true length unless given). */
function chunked(chunks, sizeOf = (bytes) => bytes.length) {
  return async (url) => {
    const bytes = new Uint8Array(await readFile(url));
    return {
      size: url.pathname.endsWith('manifest.json') ? bytes.length : sizeOf(bytes),
      read: async (onChunk) => {
        const step = Math.ceil(bytes.length / chunks);
        for (let at = 0; at < bytes.length; at += step) onChunk(Math.min(step, bytes.length - at));
        return bytes;
      },
    };
  };
}

function assertMonotoneToOne(reports, total) {
  assert.ok(reports.length > 2, `${reports.length} reports`);
  assert.ok(reports.every((r) => r.total === total), 'the total is known from the first report');
  for (let i = 1; i < reports.length; i++) assert.ok(reports[i].loaded >= reports[i - 1].loaded, `report ${i} fell`);
  assert.equal(reports.at(-1).loaded, total);
}

test('only the asked models are read, with their bytes as progress', async () => {
  const reports = [];
  const files = await loadBundleFiles(bundle, chunked(7), { models: generationModels, onProgress: (p) => reports.push(p) });
  assert.deepEqual([...files.keys()].sort(), ['manifest.json', ...generationFiles].sort());
  let total = 0;
  for (const f of generationFiles) total += (await stat(new URL(f, bundle))).size;
  assertMonotoneToOne(reports, total);
});

test('a transfer longer than its header (compressed) still ends at exactly 1 and never falls', async () => {
  const reports = [];
  const promised = (bytes) => Math.floor(bytes.length / 3);
  await loadBundleFiles(bundle, chunked(5, promised), { onProgress: (p) => reports.push(p) });
  let total = 0;
  for (const m of Object.values(manifest.models)) total += promised(await readFile(new URL(m.file, bundle)));
  assertMonotoneToOne(reports, total);
});

test('an unknown length gives a null total; file: URLs under node read from the disk', async () => {
  const reports = [];
  const files = await loadBundleFiles(bundle, chunked(3, () => null), {
    models: generationModels,
    onProgress: (p) => reports.push(p),
  });
  assert.ok(reports.every((r) => r.total === null));
  assert.equal(reports.at(-1).loaded, generationFiles.reduce((s, f) => s + files.get(f).length, 0));
  const disk = await loadBundleFiles(bundle, openUrl, { models: generationModels });
  for (const f of generationFiles) assert.deepEqual(disk.get(f), files.get(f));
});

test('a manifest naming a file outside its folder is refused before anything is read', async () => {
  const refusing = (file) => async (url) => {
    if (!url.pathname.endsWith('manifest.json')) throw new Error(`read ${url.href}`);
    const bad = { models: { m: { file, sha256: '00' } } };
    const bytes = new TextEncoder().encode(JSON.stringify(bad));
    return { size: bytes.length, read: async () => bytes };
  };
  const open = refusing('../secret.onnx');
  await assert.rejects(loadBundleFiles(bundle, open), /"\.\.\/secret\.onnx" is not a plain file name/);
  // what a URL resolves to the parent folder or another origin, though it has no slash
  for (const file of ['..', '.', '', '%2e%2e', 'http:evil.example', 'a?b', 'a#b', 'a\\b']) {
    await assert.rejects(loadBundleFiles(bundle, refusing(file)), /is not a plain file name/, file);
  }
});

test('a default generation needs the predictor alone, or the latent pair without one', () => {
  assert.deepEqual(generationModels(manifest), ['topology_predictor']);
  const { topology_predictor: _, ...latent } = manifest.models;
  assert.deepEqual(generationModels({ ...manifest, models: latent }), ['topology_denoiser', 'topology_decoder']);
});
