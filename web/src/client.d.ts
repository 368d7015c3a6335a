// Types of nexus-web/worker.
import type { BundleFiles, Generated, GenerateOptions, Mesh, MeshFormat, MeshInfo, PointCloud, Progress } from './index.js';

export interface WorkerOptions {
  /** A bundle folder URL, or its files. */
  bundle?: string | URL | BundleFiles;
  /** Where the worker loads the wasm from (default: next to the package). */
  wasm?: string | URL | BufferSource | WebAssembly.Module;
  /** The worker script (default: this package's worker.js). */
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
