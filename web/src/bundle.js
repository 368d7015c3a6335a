// Loading a model bundle from a URL: manifest.json, then every file it
// lists (single-file ONNX models). The wasm checks the sha256 of each.

/** The models a generation with the default options uses (farthest point vertices). */
export const GENERATION_MODELS = ['topology_denoiser', 'topology_decoder'];

/**
 * The files of the bundle at `baseUrl` (a folder URL, with or without a
 * trailing slash) as a Map from file name to bytes. `fetchBytes(url)`
 * returns a Uint8Array. With `models` (model names), only their files are
 * fetched, besides the manifest.
 */
export async function loadBundleFiles(baseUrl, fetchBytes, models) {
  let base = baseUrl instanceof URL ? baseUrl.href : String(baseUrl);
  if (!base.endsWith('/')) base += '/';
  const root = new URL(base, globalThis.location?.href ?? import.meta.url);
  const manifestBytes = await fetchBytes(new URL('manifest.json', root));
  let manifest;
  try {
    manifest = JSON.parse(new TextDecoder().decode(manifestBytes));
  } catch (e) {
    throw new Error(`nexus: ${root.href}manifest.json is not JSON: ${e.message}`);
  }
  const entries = Object.entries(manifest.models ?? {}).filter(([name]) => !models || models.includes(name));
  const names = new Set(entries.map(([, m]) => m.file));
  const files = new Map([['manifest.json', manifestBytes]]);
  await Promise.all(
    [...names].map(async (name) => {
      if (typeof name !== 'string' || name.includes('/') || name.includes('\\')) {
        throw new Error(`nexus: manifest file name ${JSON.stringify(name)} is not a plain file name`);
      }
      files.set(name, await fetchBytes(new URL(name, root)));
    }),
  );
  return files;
}
