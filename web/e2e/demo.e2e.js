// End-to-end test of the demo in Debian's Chromium, driven by
// playwright-core (no browser download): serve the repository on
// localhost, load the sample, generate, and check that a mesh with faces
// was rendered (the face count shown, a screenshot that is not blank);
// then check that a malformed file shows an error, not a dead page.
// Usage: node web/e2e/demo.e2e.js  (CHROMIUM overrides /usr/bin/chromium;
// E2E_SCREENSHOT=path keeps the screenshot).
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

const { server, url } = await serve(0);
// WebGL without a GPU: Chromium's software renderer.
const browser = await launchChromium(['--enable-unsafe-swiftshader']);
const failures = [];
try {
  const page = watchPage(await browser.newPage({ viewport: { width: 1200, height: 800 } }), failures);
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
  const text = (id) => page.evaluate((id) => document.querySelector(`[data-testid=${id}]`).textContent, id);
  const faces = Number(await text('face-count'));
  assert.ok(Number.isInteger(faces) && faces > 0 && faces <= 300, `face count ${faces} for a budget of 300`);
  const progress = await page.getByTestId('progress').evaluate((p) => p.value);
  assert.equal(progress, 1);

  // Let a few frames render, then look at the pixels of the view.
  await page.waitForTimeout(500);
  // A page screenshot clipped to the view (an element screenshot waits for
  // animation frames to settle, which software WebGL makes slow).
  const box = await page.getByTestId('view').boundingBox();
  const shot = await page.screenshot({ clip: box, timeout: 120_000 });
  if (process.env.E2E_SCREENSHOT) await writeFile(process.env.E2E_SCREENSHOT, shot);
  const { foreground, colours } = inspect(decodePng(shot));
  assert.ok(foreground > 0.02, `only ${(foreground * 100).toFixed(2)}% of the view is not background`);
  assert.ok(colours > 20, `only ${colours} colours: no shading`);
  console.log(`generated ${faces} faces; ${(foreground * 100).toFixed(1)}% of the view drawn, ${colours} colours`);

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
