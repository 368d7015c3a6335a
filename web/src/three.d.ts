// Types of nexus-web/three (needs the optional peer dependency three).
import type { BufferGeometry } from 'three';
import type { Mesh } from './index.js';

/** A BufferGeometry of a mesh; `flat` unshares vertices for flat shading. */
export function toBufferGeometry(
  mesh: Pick<Mesh, 'positions' | 'indices'>,
  options?: { normals?: boolean; flat?: boolean },
): BufferGeometry;

/** A BufferGeometry of points, with optional normals. */
export function toPointsGeometry(points: Float32Array, normals?: Float32Array): BufferGeometry;
