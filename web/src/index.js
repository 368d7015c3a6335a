// nexus-web: the main-thread API. Every function but init() and
// loadBundle() is synchronous once `ready` has resolved. Generation on the
// main thread blocks the page while it runs: pages should use the worker
// (`nexus-web/worker`), which runs this same API off the main thread.
import initWasm, * as raw from '../dist/nexus_wasm.js';
import { loadBundleFiles, generationModels, DEFAULT_CACHE } from './bundle.js';

export { loadBundleFiles, generationModels, DEFAULT_CACHE };

/** The default location of the wasm, next to this package's files. */
export const defaultWasmUrl = new URL('../dist/nexus_wasm_bg.wasm', import.meta.url);

let loading = null;
let poisoned = null;

const isNode = typeof process !== 'undefined' && !!process.versions?.node;

/** Bytes of a URL: fetch, or the file system for file: URLs under node. */
export async function fetchBytes(url) {
  const u = url instanceof URL ? url : new URL(String(url), globalThis.location?.href ?? import.meta.url);
  if (u.protocol === 'file:' && isNode) {
    const fsName = 'node:fs/promises';
    const fs = await import(/* @vite-ignore */ /* webpackIgnore: true */ fsName);
    return new Uint8Array(await fs.readFile(u));
  }
  const response = await fetch(u);
  if (!response.ok) {
    throw new Error(`nexus: fetching ${u.href} failed: HTTP ${response.status} ${response.statusText}`);
  }
  return new Uint8Array(await response.arrayBuffer());
}

/**
 * Opens a URL for `loadBundleFiles`: `{ size, read(onChunk) }`, the body
 * streamed in chunks. With `cache` (`{ name, key }`) and the Cache API, a
 * cached copy is read instead of the network, and a fetched file is stored
 * once read whole (best effort: a full or disabled store only costs the
 * download next time). file: URLs under node are read from the disk.
 */
export async function openUrl(url, cache = null) {
  const u = url instanceof URL ? url : new URL(String(url), globalThis.location?.href ?? import.meta.url);
  if (u.protocol === 'file:' && isNode) {
    const bytes = await fetchBytes(u);
    return { size: bytes.length, read: async (onChunk) => (onChunk(bytes.length), bytes) };
  }
  const store = cache && globalThis.caches ? await caches.open(cache.name).catch(() => null) : null;
  const hit = store ? await store.match(cache.key).catch(() => undefined) : undefined;
  const response = hit ?? (await fetch(u));
  if (!response.ok) {
    throw new Error(`nexus: fetching ${u.href} failed: HTTP ${response.status} ${response.statusText}`);
  }
  const length = Number(response.headers.get('content-length'));
  return {
    size: response.headers.has('content-length') && Number.isFinite(length) ? length : null,
    read: async (onChunk) => {
      const bytes = await readBody(response, onChunk);
      if (store && !hit) {
        const copy = new Response(bytes, { headers: { 'content-length': String(bytes.length) } });
        await store.put(cache.key, copy).catch(() => {});
      }
      return bytes;
    },
  };
}

/** A response's body as one Uint8Array, `onChunk(byteCount)` called per chunk read. */
async function readBody(response, onChunk) {
  if (!response.body?.getReader) {
    const bytes = new Uint8Array(await response.arrayBuffer());
    onChunk(bytes.length);
    return bytes;
  }
  const reader = response.body.getReader();
  const chunks = [];
  let length = 0;
  for (;;) {
    const { done, value } = await reader.read();
    if (done) break;
    chunks.push(value);
    length += value.length;
    onChunk(value.length);
  }
  const bytes = new Uint8Array(length);
  let at = 0;
  for (const c of chunks) {
    bytes.set(c, at);
    at += c.length;
  }
  return bytes;
}

async function wasmSource(wasm) {
  if (wasm === undefined) wasm = defaultWasmUrl;
  if (wasm instanceof WebAssembly.Module) return wasm;
  if (typeof Response !== 'undefined' && wasm instanceof Response) return wasm;
  if (wasm instanceof ArrayBuffer || ArrayBuffer.isView(wasm)) return wasm;
  const url = wasm instanceof URL ? wasm : new URL(String(wasm), globalThis.location?.href ?? import.meta.url);
  if (url.protocol === 'file:') return fetchBytes(url);
  return fetch(url).then((r) => {
    if (!r.ok) throw new Error(`nexus: fetching the wasm at ${url.href} failed: HTTP ${r.status}`);
    return r;
  });
}

/**
 * Loads and instantiates the wasm once. `options.wasm` overrides where it
 * comes from: a URL (string or URL), a Response, bytes, or a compiled
 * WebAssembly.Module. Later calls return the first call's promise.
 */
export function init(options = {}) {
  if (!loading) {
    loading = (async () => {
      const source = await wasmSource(options.wasm);
      await initWasm({ module_or_path: source });
    })();
    loading.catch(() => {
      loading = null;
    });
  }
  return loading;
}

/**
 * `await ready` instantiates the wasm from its default URL unless init()
 * was called first with another source; it resolves once the functions
 * below can be called.
 */
export const ready = {
  then(resolve, reject) {
    return init().then(resolve, reject);
  },
};

/** A wasm panic (a bug): the instance cannot be used after it. */
export class NexusPanicError extends Error {
  constructor(message) {
    super(message);
    this.name = 'NexusPanicError';
  }
}

function call(name, f) {
  if (poisoned) {
    throw new NexusPanicError(
      `nexus: ${name}: the wasm instance panicked earlier (${poisoned}); reload the page, or use the worker, which restarts itself`,
    );
  }
  try {
    return f();
  } catch (e) {
    if (e instanceof WebAssembly.RuntimeError) {
      let message;
      try {
        message = raw.takePanicMessage();
      } catch {
        message = undefined;
      }
      poisoned = message ?? e.message;
      throw new NexusPanicError(`nexus: ${name}: internal error (wasm panic): ${poisoned}`);
    }
    if (e instanceof Error) throw e;
    throw new Error(`nexus: ${name}: ${String(e)}`);
  }
}

function f32(a) {
  return a instanceof Float32Array ? a : Float32Array.from(a);
}

function u32(a) {
  return a instanceof Uint32Array ? a : Uint32Array.from(a ?? []);
}

/**
 * A whole number the wasm takes as a 32-bit unsigned integer, checked here:
 * wasm-bindgen would wrap 2^32 + 5 to 5 silently.
 */
function whole(name, what, v) {
  if (!Number.isSafeInteger(v) || v < 0 || v > 0xffffffff) {
    throw new RangeError(`nexus: ${name}: ${what} must be a whole number from 0 to 4294967295, not ${String(v)}`);
  }
  return v;
}

function bytes(a) {
  if (a instanceof Uint8Array) return a;
  if (a instanceof ArrayBuffer) return new Uint8Array(a);
  if (ArrayBuffer.isView(a)) return new Uint8Array(a.buffer, a.byteOffset, a.byteLength);
  throw new TypeError('nexus: expected a Uint8Array or an ArrayBuffer');
}

/** The names of `Pipeline.generate`'s options (any other is refused). */
export function generateOptionNames() {
  return call('generateOptionNames', () => raw.generateOptionNames());
}

/** The crate version of the wasm. */
export function version() {
  return call('version', () => raw.version());
}

/**
 * Reads OBJ, PLY, STL, glTF or GLB bytes. `format` is optional (an
 * extension such as "obj"); without it the content decides.
 */
export function readMesh(data, format) {
  return call('readMesh', () => raw.readMesh(bytes(data), format?.replace(/^\./, '').toLowerCase()));
}

/** Encodes a mesh as "glb", "obj" or "ply"; returns the file's bytes. */
export function writeMesh(mesh, format = 'glb') {
  return call('writeMesh', () =>
    raw.writeMesh(f32(mesh.positions), u32(mesh.indices), format, mesh.normals ? f32(mesh.normals) : undefined),
  );
}

/** Centre on the bounding box, scale the longest side to [-1, 1]. */
export function normalize(positions) {
  return call('normalize', () => raw.normalize(f32(positions)));
}

/** `count` points with face normals, uniform by area; seeded. */
export function sampleSurface(mesh, count, seed = 0) {
  return call('sampleSurface', () =>
    raw.sampleSurface(f32(mesh.positions), u32(mesh.indices), whole('sampleSurface', 'count', count), seed),
  );
}

/** Indices of `count` farthest points, starting from point `start`. */
export function farthestPointSampling(positions, count, start = 0) {
  return call('farthestPointSampling', () =>
    raw.farthestPointSampling(f32(positions), whole('farthestPointSampling', 'count', count), whole('farthestPointSampling', 'start', start)),
  );
}

/** The octree container (NXOT) of normalized positions at `depth`. */
export function encodeOctree(positions, depth = 9) {
  return call('encodeOctree', () => raw.encodeOctree(f32(positions), whole('encodeOctree', 'depth', depth)));
}

/** Cell centres (Morton order) and occupancy bytes of a container. */
export function decodeOctree(data) {
  return call('decodeOctree', () => raw.decodeOctree(bytes(data)));
}

/** Edges and faces from edge [V, edgeWidth] and face [V, faceWidth] embeddings. */
export function decodeTopology(edge, edgeWidth, face, faceWidth) {
  return call('decodeTopology', () => raw.decodeTopology(f32(edge), edgeWidth, f32(face), faceWidth));
}

/** Consistent, outward winding; returns the new indices. */
export function orientFaces(mesh) {
  return call('orientFaces', () => raw.orientFaces(f32(mesh.positions), u32(mesh.indices)));
}

/** Counts and manifold / watertight / orientation flags. */
export function meshInfo(mesh) {
  return call('meshInfo', () => raw.meshInfo(f32(mesh.positions), u32(mesh.indices)));
}

/** Chamfer and Hausdorff distance of two point sets. */
export function chamferDistance(a, b) {
  return call('chamferDistance', () => raw.chamferDistance(f32(a), f32(b)));
}

/** CD, HD, ECD and NC of `pred` against `truth` (the paper's protocol). */
export function evaluateMeshes(pred, truth, options = {}) {
  return call('evaluateMeshes', () =>
    raw.evaluateMeshes(f32(pred.positions), u32(pred.indices), f32(truth.positions), u32(truth.indices), options),
  );
}

/**
 * A model bundle: from a URL of its folder (manifest.json and the files it
 * lists are fetched) or from a Map / object of file name to bytes. Options:
 * `models` (model names, or `generationModels`): only those are fetched
 * and needed; the others are then no `hasModel`. `onProgress({ loaded,
 * total })`: bytes fetched (see `loadBundleFiles`). `cache`: the Cache API
 * cache that keeps the files for the next visit (default `DEFAULT_CACHE`),
 * or false.
 */
export async function loadBundle(source, { models, onProgress, cache } = {}) {
  const given = source instanceof Map || (typeof source === 'object' && !(source instanceof URL));
  const files = given ? source : await loadBundleFiles(source, openUrl, { models, onProgress, cache });
  await init();
  try {
    return new Bundle(call('loadBundle', () => raw.ModelBundle.fromFiles(files, models !== undefined)));
  } catch (e) {
    // A cached copy that no longer matches its sha256 (the store was damaged): forget it and fetch once more,
    // rather than fail the same way on every visit.
    if (given || cache === false || !globalThis.caches || !/sha256 mismatch/.test(e.message)) throw e;
    await caches.delete(cache ?? DEFAULT_CACHE).catch(() => {});
    return loadBundle(source, { models, onProgress, cache: false });
  }
}

/** A checked bundle (manifest and single-file ONNX models). */
export class Bundle {
  constructor(inner) {
    this.inner = inner;
    this.manifest = JSON.parse(inner.manifestJson);
  }

  get name() {
    return this.inner.name;
  }

  hasModel(name) {
    return this.inner.hasModel(name);
  }

  /** Frees the wasm memory now instead of at garbage collection. */
  free() {
    this.inner.free();
  }
}

/** The topology autoencoder and denoiser of a bundle. */
export class TopologyModels {
  constructor(bundle) {
    this.inner = call('TopologyModels', () => raw.TopologyModels.fromBundle(bundle.inner));
    this.latent = this.inner.latent;
    this.edgeWidth = this.inner.edgeWidth;
    this.faceWidth = this.inner.faceWidth;
    this.depth = this.inner.depth;
  }

  encode(mesh) {
    return call('encode', () => this.inner.encode(f32(mesh.positions), u32(mesh.indices)));
  }

  decode(latents, positions) {
    return call('decode', () => this.inner.decode(f32(latents), f32(positions)));
  }

  generateLatents(positions, { steps, seed = 0 } = {}) {
    return call('generateLatents', () => this.inner.generateLatents(f32(positions), steps, seed));
  }

  free() {
    this.inner.free();
  }
}

/**
 * The whole generation on a bundle with the vertex models. `generate`
 * blocks until the mesh is done: call it in a worker (`nexus-web/worker`)
 * on a page.
 */
export class Pipeline {
  constructor(bundle) {
    this.inner = call('Pipeline', () => raw.Pipeline.fromBundle(bundle.inner));
  }

  /**
   * `input`: { points, normals } (flat Float32Arrays, any frame).
   * `options`: { faces, seed, vertices, cover, vertexSteps, topologySteps, topologySamples, sampler, selection, depth, decode,
   *   facesPerEdge, minFaceProbability }.
   * `onProgress({ stage, level, step, steps, done, total })` may return false to cancel; `done / total` is the
   *   share finished.
   */
  generate(input, options = {}, onProgress) {
    return call('generate', () => this.inner.generate(f32(input.points), f32(input.normals), options, onProgress));
  }

  free() {
    this.inner.free();
  }
}

/** For tests of the panic path only: panics inside the wasm. */
export function __testPanic(message) {
  return call('__testPanic', () => raw.__testPanic(message));
}
