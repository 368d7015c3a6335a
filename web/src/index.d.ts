// Types of nexus-web (the main-thread API).

/** A triangle mesh or a point cloud: flat typed arrays. */
export interface Mesh {
  /** [x0, y0, z0, x1, ...] */
  positions: Float32Array;
  /** Triangles [a0, b0, c0, a1, ...]; empty for a point cloud. */
  indices: Uint32Array;
  /** One normal per vertex, when the file has them. */
  normals?: Float32Array | null;
}

export type MeshFormat = 'obj' | 'ply' | 'stl' | 'gltf' | 'glb';

/** Where the wasm comes from. */
export type WasmSource = string | URL | Response | BufferSource | WebAssembly.Module;

export interface InitOptions {
  /** Default: `defaultWasmUrl`, the .wasm next to the package's files. */
  wasm?: WasmSource;
}

export const defaultWasmUrl: URL;

/** Instantiates the wasm once; later calls return the same promise. */
export function init(options?: InitOptions): Promise<void>;

/** Resolves once the synchronous functions can be called (loads the default wasm unless init() ran first). */
export const ready: PromiseLike<void>;

/** A panic inside the wasm (a bug). The instance is unusable afterwards. */
export class NexusPanicError extends Error {}

export function version(): string;

export function readMesh(data: Uint8Array | ArrayBuffer, format?: MeshFormat | string): Mesh & { format: MeshFormat };
export function writeMesh(mesh: Mesh, format?: 'glb' | 'obj' | 'ply'): Uint8Array;

export function normalize(positions: Float32Array | ArrayLike<number>): {
  positions: Float32Array;
  centre: Float32Array;
  scale: number;
};

export interface PointCloud {
  points: Float32Array;
  normals: Float32Array;
}

export function sampleSurface(mesh: Mesh, count: number, seed?: number): PointCloud;
export function farthestPointSampling(positions: Float32Array, count: number, start?: number): Uint32Array;

export function encodeOctree(positions: Float32Array, depth?: number): Uint8Array;
export function decodeOctree(data: Uint8Array | ArrayBuffer): {
  depth: number;
  /** Cell centres in Morton order. */
  positions: Float32Array;
  /** Occupancy bytes of levels 0 .. depth - 1. */
  levels: Uint8Array[];
};

export function decodeTopology(
  edge: Float32Array,
  edgeWidth: number,
  face: Float32Array,
  faceWidth: number,
): { edges: Uint32Array; faces: Uint32Array };

export function orientFaces(mesh: Mesh): Uint32Array;

export interface MeshInfo {
  vertices: number;
  faces: number;
  edges: number;
  components: number;
  isolatedVertices: number;
  boundaryEdges: number;
  nonManifoldEdges: number;
  manifold: boolean;
  watertight: boolean;
  consistentlyOriented: boolean;
}
export function meshInfo(mesh: Mesh): MeshInfo;

export function chamferDistance(a: Float32Array, b: Float32Array): { chamfer: number; hausdorff: number };
export function evaluateMeshes(
  pred: Mesh,
  truth: Mesh,
  options?: { samples?: number; seed?: number },
): { cd: number; hd: number; ecd: number; nc: number | null };

/** Bytes of a URL (fetch; the file system for file: URLs under node). */
export function fetchBytes(url: string | URL): Promise<Uint8Array>;

/** Bytes fetched while a bundle loads: `loaded / total` only grows, to 1; `total` is null when a server sends no length. */
export interface LoadProgress {
  loaded: number;
  total: number | null;
}

/** Options of a bundle's load. */
export interface LoadOptions {
  /** Only these models' files are fetched (and usable): names, or a function of the manifest (`generationModels`). */
  models?: string[] | ((manifest: any) => string[]);
  onProgress?: (progress: LoadProgress) => void;
  /** The Cache API cache that keeps the files for the next visit (default `DEFAULT_CACHE`), or false. */
  cache?: string | false;
}

/** A URL opened for `loadBundleFiles`: its size (null when unknown) and its bytes, streamed. */
export interface OpenedUrl {
  size: number | null;
  read(onChunk: (byteCount: number) => void): Promise<Uint8Array>;
}

/** Opens a URL with fetch (a cached copy under `cache.key` when the Cache API has one), or a file: URL under node. */
export function openUrl(url: string | URL, cache?: { name: string; key: string } | null): Promise<OpenedUrl>;

/** manifest.json and every file it lists (or those of `options.models`), from a bundle folder URL. */
export function loadBundleFiles(
  baseUrl: string | URL,
  open: (url: URL, cache: { name: string; key: string } | null) => Promise<OpenedUrl>,
  options?: LoadOptions,
): Promise<Map<string, Uint8Array>>;

/** The Cache API cache name that bundle files are kept in by default. */
export const DEFAULT_CACHE: string;

/**
 * The models a generation with the default options uses: the topology predictor where the manifest lists one,
 * else the topology denoiser and decoder.
 */
export function generationModels(manifest: any): string[];

export type BundleFiles = Map<string, Uint8Array | ArrayBuffer> | Record<string, Uint8Array | ArrayBuffer>;

/**
 * A bundle from a folder URL or from its files; the sha256 of each model is checked. With `models`, only
 * those are fetched and needed (`generationModels`: 1.7 of nexus-tiny's 11.3 MB); the others are then no
 * `hasModel`, and options that need them (`vertices: 'learned'`) are refused with a clear error. From a URL, each file is
 * kept in the Cache API (keyed by its sha256) for the next visit, and `onProgress` sees the bytes fetched; a cached
 * file that fails its sha256 empties that cache and the bundle is fetched once more.
 */
export function loadBundle(source: string | URL | BundleFiles, options?: LoadOptions): Promise<Bundle>;

export class Bundle {
  readonly name: string;
  /** The parsed manifest.json. */
  readonly manifest: any;
  /** Whether the manifest lists the model and its file was loaded. */
  hasModel(name: string): boolean;
  free(): void;
}

export class TopologyModels {
  constructor(bundle: Bundle);
  readonly latent: number;
  readonly edgeWidth: number;
  readonly faceWidth: number;
  readonly depth: number;
  /** Posterior means [V, latent] of a mesh (positions: quantized cell centres). */
  encode(mesh: Mesh): Float32Array;
  decode(latents: Float32Array, positions: Float32Array): { edge: Float32Array; face: Float32Array };
  generateLatents(positions: Float32Array, options?: { steps?: number; seed?: number }): Float32Array;
  free(): void;
}

export type Stage = 'condition' | 'vertices' | 'topology' | 'decode' | 'orient' | 'simplify';

export interface Progress {
  stage: Stage;
  /** The octree level, in the vertex stage. */
  level: number | null;
  step: number;
  steps: number;
  /**
   * Of `total` reports, how many came before this one: `done / total` is
   * the share of the whole generation finished, monotone, and the last
   * report has `done === total`.
   */
  done: number;
  total: number;
  /**
   * A check within the topology predictor's run and the surface decoding (about every 20 ms), not a step:
   * `done` is unchanged. Returning false cancels here as at any report.
   */
  heartbeat: boolean;
}

/** The names of `Pipeline.generate`'s options, those of `GenerateOptions`; any other is refused. */
export function generateOptionNames(): string[];

export interface GenerateOptions {
  /** Face budget, 1 to 20000 (default 1000). */
  faces?: number;
  seed?: number;
  /**
   * Where the vertices come from: 'farthest' (the default, the closer
   * mesh): farthest point sampling of the input points, faces / 2 of them,
   * no model; 'learned': the bundle's vertex models grow the octree.
   */
  vertices?: 'farthest' | 'learned';
  /**
   * With `vertices: 'learned'`: give the parts of the surface the models
   * left bare vertices from the points, until every point is within this
   * many median vertex spacings of one (default: off).
   */
  cover?: number;
  /**
   * Which models give the topology. 'predictor' (the default where the
   * bundle has one): one pass over the vertices and the points around them;
   * 'latent': the topology denoiser's flow and the topology decoder.
   */
  topology?: 'predictor' | 'latent';
  /** Flow steps per octree level, with `vertices: 'learned'` (default: the bundle's). */
  vertexSteps?: number;
  /** Flow steps of the topology latents, with `topology: 'latent'` (default: the bundle's). */
  topologySteps?: number;
  /**
   * Topology samples whose decoded edge intervals are averaged, 1 to 64
   * (default: the bundle's): more cost time, and give fewer stray edges.
   */
  topologySamples?: number;
  sampler?: 'euler' | 'heun' | 'dpm-solver-2';
  /**
   * Children kept per octree level: 'threshold' (bits above 0) or 'budget'
   * (the model's expected count, at most faces / 2 nodes); default: the bundle's.
   */
  selection?: 'threshold' | 'budget';
  /** Stop the octree at this level (coarser vertices). */
  depth?: number;
  /**
   * How faces are chosen from the intervals. 'surface' (the default, the
   * closer mesh): greedily by probability, at most two per edge, none
   * overlapping or crossing a kept face, then small holes closed, under the
   * face budget. 'threshold': the paper's rule, every face whose four
   * intervals are positive.
   */
  decode?: 'surface' | 'threshold';
  /**
   * With `decode: 'threshold'`: at most this many faces on an edge, the
   * likeliest kept (2 gives an edge-manifold mesh; default: no cap).
   */
  facesPerEdge?: number;
  /**
   * Keep a face when σ(face) times the σ of its three edges exceeds this, in
   * (0, 1): the surface decoding's first pass (default 0.0625), or, with
   * 'threshold', instead of all four intervals positive.
   */
  minFaceProbability?: number;
}

export interface Generated {
  /** In the frame of the input points. */
  positions: Float32Array;
  indices: Uint32Array;
  /** Occupied octree nodes after each level. */
  verticesPerLevel: number[];
  /** Seconds per stage that ran ('simplify' only for budgets under 300 faces). */
  stageSeconds: Partial<Record<Stage, number>>;
  levelSeconds: number[];
}

export class Pipeline {
  constructor(bundle: Bundle);
  /** Blocks until done; `onProgress` may return false to cancel (an AbortError). */
  generate(
    input: { points: Float32Array; normals: Float32Array },
    options?: GenerateOptions,
    onProgress?: (progress: Progress) => boolean | void,
  ): Generated;
  free(): void;
}

/** @internal For tests of the panic path. */
export function __testPanic(message: string): never;
