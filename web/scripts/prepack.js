// `npm pack` / `npm publish` hook: refuses to pack without the built wasm (a package without it would install
// and then fail at its first call), and copies the licenses from the repository root into the package.
import { copyFileSync, existsSync } from 'node:fs';
import { dirname, join } from 'node:path';
import { fileURLToPath } from 'node:url';

const web = join(dirname(fileURLToPath(import.meta.url)), '..');
const missing = ['dist/nexus_wasm.js', 'dist/nexus_wasm_bg.wasm'].filter((f) => !existsSync(join(web, f)));
if (missing.length > 0) {
  console.error(`error: ${missing.join(' and ')} missing: build the wasm first (npm run build, which needs Rust)`);
  process.exit(1);
}
for (const license of ['LICENSE-MIT', 'LICENSE-APACHE']) {
  copyFileSync(join(web, '..', license), join(web, license));
}
