// Loading a model bundle from a URL: manifest.json, then every file it
// lists (single-file ONNX models). The wasm checks the sha256 of each.

/**
 * The files of the bundle at `baseUrl` (a folder URL, with or without a
 * trailing slash) as a Map from file name to bytes. `fetchBytes(url)`
 * returns a Uint8Array.
 */
export async function loadBundleFiles(baseUrl, fetchBytes) {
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
  const names = new Set(Object.values(manifest.models ?? {}).map((m) => m.file));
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
