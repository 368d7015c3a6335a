// Types of nexus-web/worker.
import type {
  BundleFiles,
  Generated,
  GenerateOptions,
  LoadProgress,
  Mesh,
  MeshFormat,
  MeshInfo,
  PointCloud,
  Progress,
} from './index.js';

export interface WorkerOptions {
  /** A bundle folder URL, or its files. */
  bundle?: string | URL | BundleFiles;
  /** Bytes of the bundle fetched, on each (re)start of the worker: `loaded / total` only grows, to 1. */
  onLoadProgress?: (progress: LoadProgress) => void;
  /** The Cache API cache that keeps the bundle's files for the next visit (default 'nexus-bundles'), or false. */
  cache?: string | false;
  /** Where the worker loads the wasm from (default: the package's .wasm, which Vite and webpack 5 emit as an asset). */
  wasm?: string | URL | BufferSource | WebAssembly.Module;
  /**
   * The worker script, for unusual setups only: a bundler that does not bundle workers (esbuild: build
   * `nexus-web/worker-entry` as an entry point), or a worker served from elsewhere. Default: this package's
   * worker.js, started as `new Worker(new URL('./worker.js', import.meta.url), { type: 'module' })`, which
   * Vite and webpack 5 bundle with its imports and the wasm, with no configuration.
   */
  workerUrl?: string | URL;
}

export class AbortError extends Error {}

export function createWorker(options?: WorkerOptions): NexusWorker;

export class NexusWorker {
  constructor(options?: WorkerOptions);
  /** Resolves once the wasm and the bundle are loaded in the worker. */
  ready: Promise<NexusWorker>;
  /** The bundle's manifest.json, once ready. */
  manifest: any;
  readMesh(data: Uint8Array | ArrayBuffer, format?: MeshFormat | string): Promise<Mesh & { format: MeshFormat }>;
  writeMesh(mesh: Mesh, format?: 'glb' | 'obj' | 'ply'): Promise<Uint8Array>;
  sampleSurface(mesh: Mesh, count: number, seed?: number): Promise<PointCloud>;
  meshInfo(mesh: Mesh): Promise<MeshInfo>;
  generate(
    points: Float32Array,
    normals: Float32Array,
    options?: GenerateOptions & { onProgress?: (progress: Progress) => void; signal?: AbortSignal },
  ): Promise<Generated>;
  /** Ends the worker and starts a fresh one. */
  restart(): void;
  terminate(): void;
}
