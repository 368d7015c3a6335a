// Loading a model bundle from a URL: manifest.json, then every file it
// lists (single-file ONNX models), with byte progress and a Cache API copy
// of each file keyed by its sha256. The wasm checks the sha256 of each.

/**
 * The models a generation with the default options uses (farthest point
 * vertices): the topology predictor where the manifest lists one, else the
 * topology denoiser and decoder.
 */
export function generationModels(manifest) {
  return manifest?.models?.topology_predictor ? ['topology_predictor'] : ['topology_denoiser', 'topology_decoder'];
}

/**
 * Whether a manifest's file name names a file of the bundle's own folder as
 * a URL: not empty, `.` or `..`, and free of what a URL reads as a path,
 * scheme, escape, query or fragment (`/ \\ : % ? #`), checked before any fetch.
 */
export function isPlainName(name) {
  return typeof name === 'string' && name !== '' && name !== '.' && name !== '..' && !/[/\\:%?#\0]/.test(name);
}

/** The Cache API cache that keeps bundle files between visits (pass `cache: false` to skip it). */
export const DEFAULT_CACHE = 'nexus-bundles';

/**
 * The files of the bundle at `baseUrl` (a folder URL, with or without a
 * trailing slash) as a Map from file name to bytes.
 *
 * `open(url, cache)` opens one file: it resolves to `{ size, read(onChunk) }`,
 * where `size` is its length in bytes (null when unknown) and `read` streams
 * it, calling `onChunk(byteCount)` per chunk, to a Uint8Array; `cache` is
 * `{ name, key }` or null. `openUrl` in index.js is the one the package uses.
 *
 * Options: `models` (model names, or a function of the manifest that gives
 * them, such as `generationModels`): only their files are fetched, besides
 * the manifest. `onProgress({ loaded, total })`: bytes of the listed files
 * read so far, and their sum (null when a server does not send a length).
 * Every file is opened before any is read, so `total` is known from the
 * first report and `loaded / total` only grows, to exactly 1 at the end.
 * `cache`: the Cache API cache name (default `DEFAULT_CACHE`), or false.
 * Each file is cached under its URL and sha256, so a bundle updated in
 * place is fetched again, and the entries of this folder that the manifest
 * no longer names are deleted.
 */
export async function loadBundleFiles(baseUrl, open, { models, onProgress, cache = DEFAULT_CACHE } = {}) {
  let base = baseUrl instanceof URL ? baseUrl.href : String(baseUrl);
  if (!base.endsWith('/')) base += '/';
  const root = new URL(base, globalThis.location?.href ?? import.meta.url);
  const manifestBytes = await (await open(new URL('manifest.json', root), null)).read(() => {});
  let manifest;
  try {
    manifest = JSON.parse(new TextDecoder().decode(manifestBytes));
  } catch (e) {
    throw new Error(`nexus: ${root.href}manifest.json is not JSON: ${e.message}`);
  }
  const all = Object.values(manifest.models ?? {});
  const names = typeof models === 'function' ? models(manifest) : models;
  const wanted = Object.entries(manifest.models ?? {}).filter(([name]) => !names || names.includes(name));
  const byFile = new Map(wanted.map(([, m]) => [m.file, m.sha256]));
  for (const name of byFile.keys()) {
    if (!isPlainName(name)) {
      throw new Error(`nexus: manifest file name ${JSON.stringify(name)} is not a plain file name`);
    }
  }
  const keyOf = (name, sha) => `${new URL(name, root).href}?sha256=${sha}`;
  const opened = await Promise.all(
    [...byFile].map(async ([name, sha]) => {
      const key = cache && typeof sha === 'string' ? { name: cache, key: keyOf(name, sha) } : null;
      return [name, await open(new URL(name, root), key)];
    }),
  );
  const sizes = opened.map(([, f]) => f.size);
  const total = sizes.every((s) => Number.isFinite(s)) ? sizes.reduce((a, b) => a + b, 0) : null;
  // each file counts at most its promised size (a compressed transfer may read more), and exactly that at its end
  const counted = opened.map(() => 0);
  const report = () => {
    const loaded = counted.reduce((sum, c, i) => sum + Math.min(c, sizes[i] ?? Infinity), 0);
    onProgress?.({ loaded, total });
  };
  report();
  const files = new Map([['manifest.json', manifestBytes]]);
  await Promise.all(
    opened.map(async ([name, f], i) => {
      const bytes = await f.read((n) => {
        counted[i] += n;
        report();
      });
      counted[i] = f.size ?? bytes.length;
      report();
      files.set(name, bytes);
    }),
  );
  if (cache && globalThis.caches) await prune(cache, root, new Set(all.map((m) => keyOf(m.file, m.sha256))));
  return files;
}

/** Deletes the cached files of the folder `root` whose key the manifest no longer names (best effort). */
async function prune(name, root, keep) {
  try {
    const store = await caches.open(name);
    for (const request of await store.keys()) {
      if (request.url.startsWith(root.href) && !keep.has(request.url)) await store.delete(request);
    }
  } catch {
    // a cache that cannot be read (storage disabled, quota) only costs a download
  }
}
