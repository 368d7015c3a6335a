// nexus-web/worker: the main-thread client of the Web Worker entry
// (worker.js). Generation runs in the worker, with progress events and
// cancellation; the page never blocks.
//
// Cancellation: where the page is cross-origin isolated (SharedArrayBuffer
// exists), abort() sets a shared flag that the worker reads at every
// progress step, and the worker stays loaded. Elsewhere abort() terminates
// the worker, and the next request starts a new one (loading the wasm and
// the bundle again). A wasm panic also replaces the worker.

/** The error of an aborted request (`name` is "AbortError"). */
export class AbortError extends Error {
  constructor(message = 'nexus: generation was cancelled') {
    super(message);
    this.name = 'AbortError';
  }
}

const canShare = () => typeof SharedArrayBuffer !== 'undefined' && globalThis.crossOriginIsolated === true;

/**
 * Starts a worker. Options:
 * - `bundle`: URL of a bundle folder, or a Map of file name to bytes;
 * - `onLoadProgress({ loaded, total })`: bytes of the bundle fetched so far
 *   (`loaded / total` only grows, to 1; `total` is null when the server
 *   sends no length), on each (re)start of the worker;
 * - `cache`: the Cache API cache that keeps the bundle's files for the next
 *   visit (default 'nexus-bundles'), or false;
 * - `wasm`: where the worker loads the wasm from (URL, bytes or
 *   WebAssembly.Module); default: next to the package's files;
 * - `workerUrl`: the worker script, for unusual setups only (a bundler
 *   that does not bundle workers, such as esbuild, or a worker served from
 *   elsewhere); default: this package's worker.js, which Vite and webpack 5
 *   bundle themselves.
 */
export function createWorker(options = {}) {
  return new NexusWorker(options);
}

export class NexusWorker {
  constructor(options = {}) {
    this.options = options;
    this.nextId = 1;
    this.pending = new Map();
    this.worker = null;
    this.ready = this.start();
  }

  start() {
    // The default is written inline, `new Worker(new URL('./worker.js', import.meta.url), ...)`, the form
    // that bundlers (Vite, webpack 5) recognise: they bundle worker.js and its imports (the wasm glue and
    // the .wasm asset) as a worker. A URL computed apart from `new Worker` is only an asset to them, copied
    // or inlined without its imports, and the worker fails to load (e2e/bundlers.e2e.js).
    this.worker = this.options.workerUrl != null
      ? new Worker(this.options.workerUrl, { type: 'module' })
      : new Worker(new URL('./worker.js', import.meta.url), { type: 'module' });
    this.worker.onmessage = (e) => this.receive(e.data);
    this.worker.onerror = (e) => {
      const error = new Error(`nexus worker failed: ${e.message ?? 'script error'}`);
      for (const p of this.pending.values()) p.reject(error);
      this.pending.clear();
      e.preventDefault?.();
    };
    // URLs go to the worker absolute: relative ones are the page's, not the worker script's.
    const absolute = (u) =>
      u instanceof URL || typeof u === 'string' ? new URL(String(u), globalThis.location?.href).href : u;
    const bundle = absolute(this.options.bundle);
    const wasm = absolute(this.options.wasm);
    const init = { type: 'init', wasm, bundle, cache: this.options.cache };
    return this.request(init, this.options.onLoadProgress).then((r) => {
      this.manifest = r.manifest;
      return this;
    });
  }

  receive(msg) {
    const p = this.pending.get(msg.id);
    if (!p) return;
    if (msg.type === 'progress') {
      p.onProgress?.(msg.progress);
      return;
    }
    this.pending.delete(msg.id);
    if (msg.type === 'error') {
      const error = new Error(msg.message);
      error.name = msg.name;
      if (msg.name === 'NexusPanicError') this.restart();
      p.reject(error);
    } else {
      p.resolve(msg.type === 'ready' ? msg : msg.value);
    }
  }

  request(msg, onProgress, transfer = []) {
    const id = this.nextId++;
    return new Promise((resolve, reject) => {
      this.pending.set(id, { resolve, reject, onProgress });
      this.worker.postMessage({ ...msg, id }, transfer);
    });
  }

  /** Ends the worker and starts a fresh one (used after abort and panics). */
  restart() {
    this.worker.terminate();
    const error = new AbortError('nexus: the worker was restarted');
    for (const p of this.pending.values()) p.reject(error);
    this.pending.clear();
    this.ready = this.start();
  }

  async call(method, ...args) {
    await this.ready;
    return this.request({ type: 'call', method, args });
  }

  readMesh(data, format) {
    return this.call('readMesh', data, format);
  }

  writeMesh(mesh, format) {
    return this.call('writeMesh', mesh, format);
  }

  sampleSurface(mesh, count, seed) {
    return this.call('sampleSurface', mesh, count, seed);
  }

  meshInfo(mesh) {
    return this.call('meshInfo', mesh);
  }

  /**
   * Generates a mesh from points and normals (flat Float32Arrays).
   * `options`: the generation options (faces, seed, vertices, cover, vertexSteps,
   * topologySteps, topologySamples, sampler, selection, depth, decode,
   * facesPerEdge, minFaceProbability), plus
   * `onProgress(progress)` and an AbortSignal `signal`.
   */
  async generate(points, normals, options = {}) {
    const { onProgress, signal, ...generateOptions } = options;
    await this.ready;
    if (signal?.aborted) throw new AbortError();
    const cancel = canShare() ? new SharedArrayBuffer(4) : null;
    const done = this.request({ type: 'generate', points, normals, options: generateOptions, cancel }, onProgress);
    const onAbort = () => {
      if (cancel) {
        Atomics.store(new Int32Array(cancel), 0, 1);
      } else {
        this.restart();
      }
    };
    signal?.addEventListener('abort', onAbort, { once: true });
    try {
      return await done;
    } catch (e) {
      if (signal?.aborted) throw new AbortError();
      throw e;
    } finally {
      signal?.removeEventListener('abort', onAbort);
    }
  }

  terminate() {
    this.worker.terminate();
    for (const p of this.pending.values()) p.reject(new AbortError('nexus: the worker was terminated'));
    this.pending.clear();
  }
}
