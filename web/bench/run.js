// The browser benchmark against native, on the same input and seed:
// headless Chromium (Debian's, via playwright-core) runs bench/index.html,
// and the native `nexus generate` runs the same mesh, point count, face
// budget and seed. Prints the median seconds per stage of both, their
// ratio, how soon a cancel takes effect, and the package sizes (wasm raw
// and gzipped, the bundle gzipped).
//
// Usage: node web/bench/run.js [--mesh PATH] [--points N] [--faces F]
//        [--seed S] [--depth D] [--runs R] [--bundle DIR]
// NEXUS_BIN names the native binary (default: cargo build --release -p nexus-cli).
import { execFileSync } from 'node:child_process';
import { readFile, readdir, mkdtemp } from 'node:fs/promises';
import { gzipSync } from 'node:zlib';
import { join, relative, resolve } from 'node:path';
import { tmpdir } from 'node:os';
import { fileURLToPath } from 'node:url';
import { parseArgs } from 'node:util';
import { chromium } from 'playwright-core';

import { serve } from '../scripts/serve.js';
import { generationModels } from '../src/bundle.js';

const repo = fileURLToPath(new URL('../../', import.meta.url));
const { values: args } = parseArgs({
  options: {
    mesh: { type: 'string', default: 'tests/fixtures/rock.ply' },
    points: { type: 'string', default: '2048' },
    faces: { type: 'string', default: '1000' },
    seed: { type: 'string', default: '0' },
    runs: { type: 'string', default: '3' },
    depth: { type: 'string' },
    bundle: { type: 'string', default: 'models/nexus-tiny' },
  },
});
const STAGES = ['condition', 'vertices', 'topology', 'decode', 'orient', 'total'];
const median = (xs) => [...xs].sort((a, b) => a - b)[Math.floor(xs.length / 2)];

async function browserRun() {
  const { server, url } = await serve(0);
  const browser = await chromium.launch({
    executablePath: process.env.CHROMIUM ?? '/usr/bin/chromium',
    args: ['--no-sandbox', '--disable-gpu', '--disable-background-networking', '--disable-component-update', '--disable-sync'],
  });
  try {
    const page = await browser.newPage();
    const q = new URLSearchParams({
      bundle: `/${relative(repo, resolve(repo, args.bundle))}/`,
      mesh: `/${relative(repo, resolve(repo, args.mesh))}`,
      points: args.points,
      faces: args.faces,
      seed: args.seed,
      runs: args.runs,
      ...(args.depth ? { depth: args.depth } : {}),
    });
    await page.goto(`${url}/web/bench/?${q}`);
    await page.waitForFunction(() => window.benchResult !== undefined, null, { timeout: 1_800_000, polling: 1000 });
    const r = await page.evaluate(() => window.benchResult);
    if (r.error) throw new Error(`browser benchmark: ${r.error}`);
    return r;
  } finally {
    await browser.close();
    server.close();
  }
}

function nativeBinary() {
  if (process.env.NEXUS_BIN) return process.env.NEXUS_BIN;
  execFileSync('cargo', ['build', '--release', '-q', '-p', 'nexus-cli'], { cwd: repo, stdio: 'inherit' });
  const target = process.env.CARGO_TARGET_DIR ?? join(repo, 'target');
  return join(target, 'release', 'nexus');
}

async function nativeRun() {
  const bin = nativeBinary();
  const dir = await mkdtemp(join(tmpdir(), 'nexus-bench-'));
  const samples = [];
  let report;
  for (let r = 0; r <= Number(args.runs); r++) {
    const stdout = execFileSync(bin, [
      'generate', resolve(repo, args.mesh), '--json', '-o', join(dir, 'out.glb'),
      '--points', args.points, '--faces', args.faces, '--seed', args.seed, '--bundle', resolve(repo, args.bundle),
      ...(args.depth ? ['--depth', args.depth] : []),
    ], { encoding: 'utf8' });
    report = JSON.parse(stdout);
    const total = Object.values(report.stage_s).reduce((a, b) => a + b, 0);
    if (r > 0) samples.push({ ...report.stage_s, total });
  }
  return { vertices: report.vertices, generatedFaces: report.faces, samples };
}

async function sizes() {
  const wasm = await readFile(join(repo, 'web/dist/nexus_wasm_bg.wasm'));
  const dir = resolve(repo, args.bundle);
  const manifest = JSON.parse(await readFile(join(dir, 'manifest.json'), 'utf8'));
  // what a default generation fetches: the manifest and the files of generationModels (the worker's `bundle`)
  const fetched = new Set(['manifest.json', ...generationModels(manifest).map((m) => manifest.models[m].file)]);
  let bundleRaw = 0;
  let bundleGzip = 0;
  let defaultGzip = 0;
  for (const name of await readdir(dir)) {
    if (name.endsWith('.npz') || name.endsWith('.md')) continue; // test references, not shipped to the page
    const bytes = await readFile(join(dir, name));
    const gz = gzipSync(bytes, { level: 9 }).length;
    bundleRaw += bytes.length;
    bundleGzip += gz;
    if (fetched.has(name)) defaultGzip += gz;
  }
  return { wasm: wasm.length, wasmGzip: gzipSync(wasm, { level: 9 }).length, bundleRaw, bundleGzip, defaultGzip };
}

const browser = await browserRun();
const native = await nativeRun();
const size = await sizes();
const rows = STAGES.map((stage) => {
  const w = median(browser.samples.map((s) => s[stage]));
  const n = median(native.samples.map((s) => s[stage]));
  return { stage, wasm: w, native: n, ratio: w / n };
});
console.log(JSON.stringify({ args, browser, native, size, rows }, null, 2));
console.log(`\n${browser.userAgent}`);
console.log(`input ${args.mesh}, ${args.points} points, face budget ${args.faces}, seed ${args.seed}, depth ${args.depth ?? 'default'}, median of ${args.runs} runs after a warm-up`);
console.log(`faces: wasm ${browser.generatedFaces}, native ${native.generatedFaces}`);
console.log('| stage | wasm (s) | native (s) | wasm / native |\n|---|---|---|---|');
for (const r of rows) console.log(`| ${r.stage} | ${r.wasm.toFixed(3)} | ${r.native.toFixed(3)} | ${r.ratio.toFixed(2)} |`);
console.log('\n| cancel asked at (ms) | in stage | took effect after (ms) |\n|---|---|---|');
for (const c of browser.cancelLatency) console.log(`| ${c.at} | ${c.stage} | ${(c.seconds * 1000).toFixed(0)} |`);
const mb = (b) => `${(b / 1e6).toFixed(2)} MB`;
console.log(`\nwasm ${mb(size.wasm)} (${mb(size.wasmGzip)} gzipped); bundle ${mb(size.bundleRaw)} (${mb(size.bundleGzip)} gzipped)`);
console.log(`a default generation's first load (wasm and the topology models): ${mb(size.wasmGzip + size.defaultGzip)} gzipped`);
