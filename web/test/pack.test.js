// The prepack hook: `npm pack` without the built wasm is refused, not a package that fails at its first call.
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { spawnSync } from 'node:child_process';
import { copyFileSync, mkdirSync, mkdtempSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join } from 'node:path';

test('prepack refuses a package without its wasm', () => {
  const web = join(mkdtempSync(join(tmpdir(), 'nexus-pack-')), 'web');
  mkdirSync(join(web, 'scripts'), { recursive: true });
  copyFileSync(new URL('../scripts/prepack.js', import.meta.url), join(web, 'scripts', 'prepack.js'));
  const run = spawnSync(process.execPath, [join(web, 'scripts', 'prepack.js')], { encoding: 'utf8' });
  assert.equal(run.status, 1);
  assert.match(run.stderr, /^error: dist\/nexus_wasm\.js and dist\/nexus_wasm_bg\.wasm missing/);
});
