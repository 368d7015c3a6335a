// Production builds of an app that uses nexus-web: the package is packed
// (`npm pack`, so `files` and `exports` are the published ones) and
// installed into a copy of the app in examples/web-app/, which is built with Vite
// (`vite build`, no config) and with webpack 5 (its Node API, a minimal
// config: an entry and an output folder). Each build is served with the
// model bundle next to it and loaded in Debian's Chromium: the page creates
// the default worker, reads a mesh, samples it and generates a small mesh.
// The test fails unless every page shows a face count; it also checks that
// each build emitted the .wasm as a file and that the page fetched it.
// esbuild is not tested: it leaves `new Worker(new URL(...))` alone and
// bundles no worker (see README.md, "Bundlers").
// Usage: node web/e2e/bundlers.e2e.js [vite|webpack ...]  (default: both;
// CHROMIUM overrides /usr/bin/chromium; KEEP=1 keeps the temporary folder).
import assert from 'node:assert/strict';
import { execFileSync } from 'node:child_process';
import { copyFileSync, mkdirSync, mkdtempSync, readdirSync, readFileSync, rmSync, statSync, symlinkSync, writeFileSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join } from 'node:path';
import { fileURLToPath } from 'node:url';

import { serve } from '../scripts/serve.js';
import { launchChromium, watchPage } from './chromium.js';

const web = fileURLToPath(new URL('..', import.meta.url));
const fixture = join(web, '..', 'examples', 'web-app');
const models = fileURLToPath(new URL('../../models/', import.meta.url));
const FACES = 48; // the budget in app/main.js
const PAGE_TIMEOUT_MS = 180_000;

const npm = (args, cwd) => execFileSync('npm', args, { cwd, encoding: 'utf8', stdio: ['ignore', 'pipe', 'inherit'] });
const elapsed = (t0) => `${((performance.now() - t0) / 1000).toFixed(1)} s`;

/** Every file under `dir`, relative to it. */
function files(dir) {
  return readdirSync(dir, { recursive: true }).filter((f) => statSync(join(dir, f)).isFile());
}

const builds = {
  vite(app, out) {
    execFileSync(process.execPath, [join(web, 'node_modules', 'vite', 'bin', 'vite.js'), 'build', '--outDir', out, '--emptyOutDir', '--logLevel', 'warn'], {
      cwd: app,
      stdio: ['ignore', 'inherit', 'inherit'],
    });
  },
  async webpack(app, out) {
    const { default: webpack } = await import('webpack');
    const config = {
      mode: 'production',
      context: app,
      entry: './main.js',
      output: { path: out, filename: 'main.js', clean: true },
      performance: { hints: false },
    };
    const stats = await new Promise((resolve, reject) => {
      webpack(config, (error, stats) => (error ? reject(error) : resolve(stats)));
    });
    const { errors, warnings } = stats.toJson({ all: false, errors: true, warnings: true });
    assert.deepEqual(errors.map((e) => e.message), [], 'webpack errors');
    assert.deepEqual(warnings.map((e) => e.message), [], 'webpack warnings');
    copyFileSync(join(app, 'index.html'), join(out, 'index.html'));
  },
};

const wanted = process.argv.slice(2);
for (const name of wanted) assert.ok(name in builds, `unknown bundler ${name} (${Object.keys(builds).join(', ')})`);
const bundlers = wanted.length > 0 ? wanted : Object.keys(builds);

const tmp = mkdtempSync(join(tmpdir(), 'nexus-bundlers-'));
const wasmBytes = statSync(join(web, 'dist', 'nexus_wasm_bg.wasm')).size;
let browser = null;
try {
  // The app, with the package installed from its tarball as a user would.
  let t0 = performance.now();
  const tarball = npm(['pack', '--silent', '--pack-destination', tmp], web).trim().split('\n').pop();
  const app = join(tmp, 'app');
  mkdirSync(app);
  for (const f of ['index.html', 'main.js']) copyFileSync(join(fixture, f), join(app, f));
  writeFileSync(join(app, 'package.json'), JSON.stringify({ name: 'nexus-bundled-app', private: true, type: 'module' }));
  npm(['install', '--offline', '--no-audit', '--no-fund', '--no-package-lock', '--ignore-scripts', join(tmp, tarball)], app);
  console.log(`packed and installed ${tarball} (${elapsed(t0)})`);

  browser = await launchChromium();
  for (const bundler of bundlers) {
    const out = join(tmp, `out-${bundler}`);
    t0 = performance.now();
    await builds[bundler](app, out);
    const built = files(out);
    console.log(`${bundler}: built ${built.join(', ')} (${elapsed(t0)})`);

    // The model bundle next to the app, as the README's `bundle: '/models/nexus-tiny/'` expects.
    symlinkSync(models, join(out, 'models'), 'dir');
    const { server, url } = await serve(0, out);
    const requested = [];
    server.on('request', (req) => requested.push(req.url));
    const failures = [];
    t0 = performance.now();
    try {
      const page = watchPage(await browser.newPage(), failures);
      await page.goto(`${url}/`);
      await page.waitForFunction(() => document.querySelector('[data-testid=status]').textContent !== 'loading', null, {
        timeout: PAGE_TIMEOUT_MS,
      });
      const text = (id) => page.evaluate((id) => document.querySelector(`[data-testid=${id}]`).textContent, id);
      const [status, error, faces, progress] = await Promise.all(['status', 'error', 'faces', 'progress'].map(text));
      assert.equal(status, 'done', `${bundler}: the page failed: ${error}`);
      const n = Number(faces);
      assert.ok(Number.isInteger(n) && n > 0 && n <= FACES, `${bundler}: ${faces} faces for a budget of ${FACES}`);
      assert.ok(Number(progress) > 0, `${bundler}: no progress reports`);
      assert.deepEqual(failures, [], `${bundler}: errors in the page (requests: ${requested.join(' ')})`);
      await page.close();
      console.log(`${bundler}: the page generated ${faces} faces, ${progress} progress reports (${elapsed(t0)})`);
    } finally {
      server.closeAllConnections();
      server.close();
    }

    // The worker and the wasm were bundled, not inlined: one .wasm file, the package's, which the page fetched.
    const wasm = built.filter((f) => f.endsWith('.wasm'));
    assert.equal(wasm.length, 1, `${bundler}: one .wasm in the build, not ${JSON.stringify(wasm)}`);
    assert.equal(statSync(join(out, wasm[0])).size, wasmBytes, `${bundler}: the .wasm is not the package's`);
    assert.ok(requested.includes(`/${wasm[0]}`), `${bundler}: the page never fetched ${wasm[0]}`);
    assert.ok(requested.includes('/models/nexus-tiny/manifest.json'), `${bundler}: the worker never fetched the bundle`);
    // only the models the default generation uses
    const onnx = requested.filter((r) => r.endsWith('.onnx')).sort();
    assert.deepEqual(onnx, ['/models/nexus-tiny/topology_predictor.onnx'],
      `${bundler}: the worker fetched ${JSON.stringify(onnx)}`);
    for (const f of built.filter((f) => f.endsWith('.js'))) {
      assert.doesNotMatch(readFileSync(join(out, f), 'utf8'), /data:(text|application)\/javascript/, `${bundler}: ${f} inlines a script`);
    }
  }
  console.log(`bundlers e2e: ok (${bundlers.join(', ')})`);
} finally {
  await browser?.close();
  if (process.env.KEEP) console.log(`kept ${tmp}`);
  else rmSync(tmp, { recursive: true, force: true });
}
