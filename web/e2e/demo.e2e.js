// End-to-end test of the demo in Debian's Chromium, driven by
// playwright-core (no browser download): serve the repository on
// localhost, load the sample, generate, and check that a mesh with faces
// was rendered (the face count shown, the statistics table consistent with
// it, screenshots of the input and the output views that are not blank);
// then check that a malformed file shows an error, not a dead page, and
// that a gallery mesh loads and generates.
// Usage: node web/e2e/demo.e2e.js  (CHROMIUM overrides /usr/bin/chromium;
// E2E_SCREENSHOT=path keeps a screenshot of the page).
import assert from 'node:assert/strict';
import { writeFile } from 'node:fs/promises';

import { serve } from '../scripts/serve.js';
import { launchChromium, watchPage } from './chromium.js';
import { decodePng } from './png.js';

const BACKGROUND = [0x1b, 0x1d, 0x21];
const GENERATE_TIMEOUT_MS = 300_000;

/** The share of pixels away from the background, and the number of distinct colours. */
function inspect(png) {
  const { width, height, channels, pixels } = png;
  let foreground = 0;
  const colours = new Set();
  for (let i = 0; i < width * height; i++) {
    const [r, g, b] = pixels.subarray(i * channels, i * channels + 3);
    colours.add((r << 16) | (g << 8) | b);
    if (Math.abs(r - BACKGROUND[0]) + Math.abs(g - BACKGROUND[1]) + Math.abs(b - BACKGROUND[2]) > 30) foreground++;
  }
  return { foreground: foreground / (width * height), colours: colours.size };
}

/** A non-negative integer, as a table cell shows it. */
const COUNT = /^(0|[1-9][0-9]*)$/;

const { server, url } = await serve(0);
// WebGL without a GPU: Chromium's software renderer.
const browser = await launchChromium(['--enable-unsafe-swiftshader']);
const failures = [];
try {
  const page = watchPage(await browser.newPage({ viewport: { width: 1200, height: 800 } }), failures);
  const cell = (side, key) => page.evaluate((id) => document.querySelector(`[data-testid=${id}]`).textContent, `${side}-${key}`);
  const KEYS = ['faces', 'vertices', 'components', 'boundary-edges', 'non-manifold-edges', 'manifold', 'watertight'];
  /** The Result table's column `side` (input or output): counts, yes/no flags that agree with them, and `expected` cells. */
  async function checkStats(side, expected = {}) {
    const s = Object.fromEntries(await Promise.all(KEYS.map(async (k) => [k, await cell(side, k)])));
    for (const k of ['faces', 'vertices', 'components', 'boundary-edges', 'non-manifold-edges']) {
      assert.match(s[k], COUNT, `${side} ${k}: "${s[k]}" is not a count`);
    }
    assert.ok(Number(s.faces) > 0 && Number(s.components) > 0, `${side}: ${s.faces} faces in ${s.components} components`);
    for (const k of ['manifold', 'watertight']) assert.match(s[k], /^(yes|no)$/, `${side} ${k}: "${s[k]}"`);
    assert.equal(s.manifold === 'yes', s['non-manifold-edges'] === '0', `${side}: manifold ${s.manifold} with ${s['non-manifold-edges']} non-manifold edges`);
    assert.equal(s.watertight === 'yes', s.manifold === 'yes' && s['boundary-edges'] === '0',
      `${side}: watertight ${s.watertight} with ${s['boundary-edges']} boundary edges, manifold ${s.manifold}`);
    for (const [k, v] of Object.entries(expected)) assert.equal(s[k], v, `${side} ${k}`);
    return s;
  }
  const statsLine = async (side) => (await Promise.all(KEYS.map(async (k) => `${k} ${await cell(side, k)}`))).join(', ');
  /** inspect() of one canvas's pixels, as the page drew them (toDataURL: the
   * WebGL canvases keep their drawing buffer), without the caption over them. */
  async function look(testid) {
    const box = await page.getByTestId(testid).boundingBox();
    assert.ok(box && box.width > 100 && box.height > 100, `${testid}: ${JSON.stringify(box)}`);
    const url = await page.getByTestId(testid).evaluate((c) => c.toDataURL('image/png'), null, { timeout: 120_000 });
    return inspect(decodePng(Buffer.from(url.slice(url.indexOf(',') + 1), 'base64')));
  }
  /** Clicks Generate and waits for a face count or an error; fails on an error. */
  async function generate() {
    await page.getByTestId('generate').click();
    await page.waitForFunction(
      () => document.querySelector('[data-testid=face-count]').textContent !== '' ||
        !document.querySelector('[data-testid=error]').hidden,
      null,
      { timeout: GENERATE_TIMEOUT_MS },
    );
    const shown = await page.evaluate(() => {
      const e = document.querySelector('[data-testid=error]');
      return e.hidden ? null : e.textContent;
    });
    assert.equal(shown, null, `the demo showed an error: ${shown}`);
  }
  await page.goto(`${url}/web/demo/${process.env.E2E_QUERY ?? ''}`);

  // Load the built-in sample; Generate is enabled once the models are loaded too.
  await page.getByTestId('sample').click();
  await page.waitForSelector('[data-testid=generate]:not([disabled])', { timeout: 120_000 });
  await page.getByTestId('faces').fill('300');
  await page.getByTestId('seed').fill('1');
  await page.getByTestId('depth').fill('9');
  // the vertex models: the worker fetches them now (the default needs only the topology models)
  await page.getByTestId('vertices').selectOption('learned');
  await page.getByTestId('selection').selectOption('budget');
  await page.getByTestId('topology-samples').fill('2');
  await page.getByTestId('decode').selectOption('manifold');
  await generate();
  const text = (id) => page.evaluate((id) => document.querySelector(`[data-testid=${id}]`).textContent, id);
  const faces = Number(await text('face-count'));
  assert.ok(Number.isInteger(faces) && faces > 0 && faces <= 300, `face count ${faces} for a budget of 300`);
  const progress = await page.getByTestId('progress').evaluate((p) => p.value);
  assert.equal(progress, 1);
  await checkStats('output', { faces: String(faces), vertices: await text('vertex-count') });
  // the sample's counts in samples/README.md (the manifest's)
  await checkStats('input', { faces: '440', vertices: '222', watertight: 'yes' });
  console.log(`statistics: input ${await statsLine('input')}; output ${await statsLine('output')}`);

  // Let a few frames render, then look at the pixels of both views.
  await page.waitForTimeout(500);
  if (process.env.E2E_SCREENSHOT) await writeFile(process.env.E2E_SCREENSHOT, await page.screenshot({ timeout: 120_000 }));
  for (const view of ['input', 'output']) {
    const { foreground, colours } = await look(`${view}-canvas`);
    assert.ok(foreground > 0.02, `only ${(foreground * 100).toFixed(2)}% of the ${view} view is not background`);
    assert.ok(colours > 20, `only ${colours} colours in the ${view} view: no shading`);
    console.log(`${view} view: ${(foreground * 100).toFixed(1)}% drawn, ${colours} colours`);
  }
  console.log(`generated ${faces} faces`);

  // Cancellation: start again, cancel at once; the page says so and
  // can generate again.
  await page.getByTestId('seed').fill('2');
  await page.getByTestId('generate').click();
  await page.getByTestId('cancel').click();
  await page.waitForFunction(() => document.querySelector('[data-testid=status]').textContent === 'Cancelled', null, {
    timeout: 120_000,
  });
  await page.waitForSelector('[data-testid=generate]:not([disabled])', { timeout: 120_000 });
  assert.equal(await text('face-count'), String(faces), 'the last result stays');
  console.log('cancel: ok');

  // A malformed file: a visible message, and the page still works.
  await page.getByTestId('file-input').setInputFiles({
    name: 'broken.obj',
    mimeType: 'text/plain',
    buffer: Buffer.from('v 0 0 0\nv 1 0 0\nf 1 2 9\n'),
  });
  await page.waitForSelector('[data-testid=error]:not([hidden])', { timeout: 30_000 });
  const message = await text('error');
  assert.match(message, /Could not open broken\.obj: .+/);
  console.log(`malformed file: "${message}"`);
  assert.equal(await text('face-count'), String(faces), 'the last result stays');
  assert.deepEqual(failures, []);

  // A gallery mesh: it replaces the input (the old output goes), then generates.
  await page.getByTestId('gallery-dagger').click();
  await page.waitForFunction(() => document.querySelector('[data-testid=input-info]').textContent.startsWith('dagger.ply:'), null, {
    timeout: 120_000,
  });
  assert.equal(await text('face-count'), '', 'the output of the last input stays');
  assert.equal(await cell('output', 'faces'), '–');
  await checkStats('input', { faces: '736', vertices: '370', watertight: 'yes', components: '1' });
  await page.waitForSelector('[data-testid=generate]:not([disabled])', { timeout: 120_000 });
  await page.getByTestId('faces').fill('200');
  await page.getByTestId('vertices').selectOption('farthest');
  await page.getByTestId('decode').selectOption('surface');
  await generate();
  const daggerFaces = Number(await text('face-count'));
  assert.ok(Number.isInteger(daggerFaces) && daggerFaces > 0 && daggerFaces <= 200, `face count ${daggerFaces} for a budget of 200`);
  await checkStats('output', { faces: String(daggerFaces), vertices: await text('vertex-count') });
  await page.waitForTimeout(500);
  const dagger = await look('output-canvas');
  assert.ok(dagger.foreground > 0.005 && dagger.colours > 20, `the dagger's output view: ${JSON.stringify(dagger)}`);
  console.log(`gallery: dagger.ply generated ${daggerFaces} faces (${await statsLine('output')}); output view ${(dagger.foreground * 100).toFixed(1)}% drawn, ${dagger.colours} colours`);
  assert.deepEqual(failures, []);

  // A second visit reads the models from the Cache API: no model file crosses the network.
  const fetched = [];
  page.on('request', (r) => {
    if (r.url().endsWith('.onnx')) fetched.push(r.url());
  });
  await page.reload();
  await page.waitForFunction(() => document.querySelector('[data-testid=status]').textContent.startsWith('Models:'), null, {
    timeout: 120_000,
  });
  const cached = await page.evaluate(async () => (await (await caches.open('nexus-bundles')).keys()).length);
  assert.ok(cached >= 1, `${cached} bundle files in the cache`);
  assert.deepEqual(fetched, [], 'the reload fetched model files');
  console.log(`second visit: the ${cached} model files came from the cache`);

  // A damaged cache entry (same key, other bytes): the load forgets the cache and fetches again, once.
  await page.evaluate(async () => {
    const store = await caches.open('nexus-bundles');
    const [first] = (await store.keys()).filter((r) => r.url.includes('topology_predictor.onnx'));
    await store.put(first, new Response(new Uint8Array([1, 2, 3])));
  });
  await page.reload();
  await page.waitForFunction(() => /^(Models:|The models could not)/.test(document.querySelector('[data-testid=status]').textContent), null, {
    timeout: 120_000,
  });
  assert.match(await text('status'), /^Models:/, 'a damaged cache entry broke the load');
  assert.ok(fetched.some((u) => u.includes('topology_predictor.onnx')), 'the damaged file was not fetched again');
  console.log('damaged cache entry: fetched again');
  assert.deepEqual(failures, []);
  console.log('e2e: ok');
} finally {
  await browser.close();
  server.close();
}
