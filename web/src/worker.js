// The Web Worker entry of nexus-web (a module worker). It runs the
// main-thread API here, so that generation never blocks the page. Talk to
// it through `nexus-web/worker` (client.js); the protocol is:
//   -> { type: 'init', id, wasm?, bundle?, cache? } <- { type: 'progress', id, progress: { loaded, total } } ...
//                                                  <- { type: 'ready', id, manifest }
//   -> { type: 'call', id, method, args }          <- { type: 'result', id, value }
//   -> { type: 'generate', id, points, normals, options, cancel? }
//                                                  <- { type: 'progress', id, progress } ...
//                                                  <- { type: 'result', id, value }
//   any request can end in                         <- { type: 'error', id, message, name }
// `cancel` is an optional SharedArrayBuffer holding one Int32: the client
// sets it to 1 to stop the generation at its next progress step.
import * as nexus from './index.js';

let bundle = null;
let pipeline = null;
// where the bundle came from, to fetch the vertex models when first asked for
let bundleSource = null;
let bundleCache;

const methods = {
  readMesh: (data, format) => nexus.readMesh(data, format),
  writeMesh: (mesh, format) => nexus.writeMesh(mesh, format),
  sampleSurface: (mesh, count, seed) => nexus.sampleSurface(mesh, count, seed),
  normalize: (positions) => nexus.normalize(positions),
  meshInfo: (mesh) => nexus.meshInfo(mesh),
  orientFaces: (mesh) => nexus.orientFaces(mesh),
  evaluateMeshes: (pred, truth, options) => nexus.evaluateMeshes(pred, truth, options),
  version: () => nexus.version(),
  __testPanic: (message) => nexus.__testPanic(message),
};

// Shared memory (the cancel flag) is never transferred.
const SharedArrayBufferOrNone = typeof SharedArrayBuffer === 'undefined' ? class {} : SharedArrayBuffer;

/** The ArrayBuffers of typed arrays in a result, to transfer them. */
function transferables(value, out = []) {
  if (ArrayBuffer.isView(value)) {
    if (!(value.buffer instanceof SharedArrayBufferOrNone) && !out.includes(value.buffer)) out.push(value.buffer);
  } else if (value instanceof ArrayBuffer) {
    out.push(value);
  } else if (value && typeof value === 'object') {
    for (const v of Object.values(value)) transferables(v, out);
  }
  return out;
}

async function handle(msg) {
  switch (msg.type) {
    case 'init': {
      await nexus.init({ wasm: msg.wasm });
      if (msg.bundle) {
        // Only the models the default generation uses are fetched; the
        // others follow when `vertices: 'learned'` or `topology: 'latent'`
        // first asks for them.
        bundleSource = msg.bundle;
        bundleCache = msg.cache;
        const onProgress = (progress) => self.postMessage({ type: 'progress', id: msg.id, progress });
        bundle = await nexus.loadBundle(msg.bundle, { models: nexus.generationModels, onProgress, cache: msg.cache });
        const generates = bundle.hasModel('topology_predictor') || bundle.hasModel('topology_denoiser');
        pipeline = generates ? new nexus.Pipeline(bundle) : null;
      }
      return { type: 'ready', id: msg.id, manifest: bundle?.manifest ?? null };
    }
    case 'call': {
      await nexus.init();
      const f = methods[msg.method];
      if (!f) throw new Error(`nexus worker: unknown method ${msg.method}`);
      return { type: 'result', id: msg.id, value: f(...msg.args) };
    }
    case 'generate': {
      if (!bundle) throw new Error('nexus worker: no model bundle was loaded (pass `bundle` to createWorker)');
      if (!pipeline) {
        throw new Error(`nexus worker: the bundle ${bundle.name} has no topology_predictor and no topology_denoiser`);
      }
      const needed = [
        ...(msg.options?.vertices === 'learned' ? ['vertex_denoiser', 'condition_encoder'] : []),
        ...(msg.options?.topology === 'latent' ? ['topology_denoiser', 'topology_decoder'] : []),
      ];
      if (needed.some((m) => !bundle.hasModel(m))) {
        const all = await nexus.loadBundle(bundleSource, { cache: bundleCache });
        if (needed.every((m) => all.hasModel(m))) {
          pipeline.free();
          bundle.free();
          [bundle, pipeline] = [all, new nexus.Pipeline(all)];
        }
      }
      const flag = msg.cancel ? new Int32Array(msg.cancel) : null;
      const value = pipeline.generate({ points: msg.points, normals: msg.normals }, msg.options, (progress) => {
        self.postMessage({ type: 'progress', id: msg.id, progress });
        return !(flag && Atomics.load(flag, 0) === 1);
      });
      return { type: 'result', id: msg.id, value };
    }
    default:
      throw new Error(`nexus worker: unknown message type ${msg.type}`);
  }
}

self.onmessage = async (event) => {
  const msg = event.data;
  try {
    const reply = await handle(msg);
    self.postMessage(reply, transferables(reply.value));
  } catch (e) {
    self.postMessage({
      type: 'error',
      id: msg.id,
      name: e?.name ?? 'Error',
      message: e?.message ?? String(e),
    });
  }
};
