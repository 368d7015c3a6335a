// Hostile input through the npm package (issue 28, "wasm parity of the
// catalogue"): the inputs that the CLI's regression tests
// (cli/tests/cli/*.rs, formats/tests/formats.rs) and docs/limits.md catalogue
// must give, in the real wasm, an Error with the native message: never a
// NexusPanicError (a panic poisons the instance), a hang or an unbounded
// allocation. Every input is built here; the small fixtures (rock.ply, the
// shipped bundle's files) are read and damaged in memory. Each case checks
// the error's name and message, the time it took, how much the instance's
// memory grew, and that the instance still answers afterwards.
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { createHash } from 'node:crypto';
import { readFile, readdir } from 'node:fs/promises';

import * as nexus from '../src/index.js';
// The instance's exports, read for `memory` only: its size shows whether a refusal allocated without bound.
import { initSync } from '../dist/nexus_wasm.js';

const repo = new URL('../../', import.meta.url);
const rock = new Uint8Array(await readFile(new URL('tests/fixtures/rock.ply', repo)));
const bundleDir = new URL('models/nexus-tiny/', repo);

await nexus.ready;
const { memory } = initSync();
const version = nexus.version();
const MiB = 1 << 20;

// Everything is read and loaded before the first test starts, so that none of it falls in a test's measurement.
const shipped = new Map();
for (const name of await readdir(bundleDir)) {
  shipped.set(name, new Uint8Array(await readFile(new URL(name, bundleDir))));
}
const pipeline = new nexus.Pipeline(await nexus.loadBundle(shipped));
const rockMesh = nexus.readMesh(rock, 'ply');
const cloud = nexus.sampleSurface(rockMesh, 2048, 1);
const input = { points: cloud.points, normals: cloud.normals };
const quick = { faces: 102, seed: 2 };

/**
 * Runs `run` (sync or async) and checks that it fails cleanly: an Error, not a NexusPanicError, whose message
 * matches `message`, within `ms` milliseconds and `growth` bytes of new wasm memory; the instance still works.
 */
async function refuses(run, message, { ms = 5000, growth = 64 * MiB } = {}) {
  const before = memory.buffer.byteLength;
  const start = performance.now();
  let error;
  try {
    await run();
  } catch (e) {
    error = e;
  }
  const elapsed = performance.now() - start;
  assert.ok(error !== undefined, 'no error was thrown');
  assert.ok(error instanceof Error, `not an Error: ${error}`);
  assert.notEqual(error.name, 'NexusPanicError', error.message);
  assert.ok(error.message.length > 0, 'an empty message');
  assert.match(error.message, message);
  assert.ok(elapsed < ms, `${elapsed.toFixed(0)} ms, more than ${ms}: ${error.message}`);
  const grown = memory.buffer.byteLength - before;
  assert.ok(grown <= growth, `the wasm memory grew by ${grown} bytes: ${error.message}`);
  assert.equal(nexus.version(), version, 'the instance answers afterwards');
}

/**
 * One test per row, `[name, run, message, limits?]`: `limits` (over the group's `defaults`) are `refuses`'s `ms`
 * and `growth`, and `timeout`, the test's hang guard.
 */
function table(group, rows, defaults = {}) {
  for (const [name, run, message, limits] of rows) {
    const { timeout = 20000, ...bounds } = { ...defaults, ...limits };
    test(`${group}: ${name}`, { timeout }, () => refuses(run, message, bounds));
  }
}

// ---------------------------------------------------------------- bytes

const text = (s) => new TextEncoder().encode(s);
const f32s = (...v) => new Uint8Array(Float32Array.from(v).buffer);
const u16s = (...v) => new Uint8Array(Uint16Array.from(v).buffer);
const u32 = (x) => new Uint8Array(Uint32Array.of(x).buffer);

function concat(...parts) {
  const out = new Uint8Array(parts.reduce((n, p) => n + p.length, 0));
  let at = 0;
  for (const p of parts) {
    out.set(p, at);
    at += p.length;
  }
  return out;
}

/** A copy of `bytes` with `patch` written at `at`. */
function patched(bytes, at, patch) {
  const out = Uint8Array.from(bytes);
  out.set(patch, at);
  return out;
}

const reads = (bytes, format) => () => nexus.readMesh(bytes, format);

// ---------------------------------------------------------------- PLY

const plyHead = (format, body) => text(`ply\nformat ${format} 1.0\n${body}end_header\n`);
const xyz = 'property float x\nproperty float y\nproperty float z\n';
const twoVertices = `element vertex 2\n${xyz}`;
const asciiPly = (body) => concat(plyHead('ascii', twoVertices), text(body));
const plyFace = (face) =>
  concat(
    plyHead('ascii', `${twoVertices}element face 1\nproperty list uchar int vertex_indices\n`),
    text(`0 0 0\n1 0 0\n${face}\n`),
  );

table('PLY', [
  ['empty', reads(new Uint8Array(0), 'ply'), /^PLY: line 1: missing the magic line "ply"$/],
  [
    'no end_header',
    reads(text('ply\nformat ascii 1.0\n'), 'ply'),
    /^PLY: line 3: truncated: the header has no end_header line$/,
  ],
  [
    'garbage format line',
    reads(text('ply\nformat nonsense\n'), 'ply'),
    /^PLY: line 2: unexpected header line "format nonsense"$/,
  ],
  [
    'garbage bytes',
    reads(Uint8Array.from({ length: 256 }, (_, i) => (i * 37) & 255), 'ply'),
    /^PLY: line 1: missing the magic line "ply"$/,
  ],
  ['rock.ply cut in half', reads(rock.subarray(0, rock.length >> 1), 'ply'),
    /^PLY: byte 399: truncated: element face claims 34 rows of at least 1 bytes, but 21 bytes remain$/,
  ],
  [
    'element vertex 4000000000',
    reads(plyHead('binary_little_endian', `element vertex 4000000000\n${xyz}`), 'ply'),
    /^PLY: 4000000000 elements exceed the limit of 67108864$/,
  ],
  [
    'element vertex 10000000 with no body',
    reads(plyHead('binary_little_endian', `element vertex 10000000\n${xyz}`), 'ply'),
    /^PLY: byte 122: truncated: element vertex claims 10000000 rows of at least 12 bytes, but 0 bytes remain$/,
  ],
  [
    'a list length of 2^32 - 1',
    reads(
      concat(
        plyHead('binary_little_endian', `${twoVertices}element face 1\nproperty list uint int vertex_indices\n`),
        f32s(0, 0, 0, 0, 0, 0),
        u32(0xffffffff),
      ),
      'ply',
    ),
    /^PLY: byte 196: truncated: a list of 4294967295 items needs 17179869180 bytes, 0 remain$/,
  ],
  [
    'trailing bytes after a binary body',
    reads(concat(plyHead('binary_little_endian', twoVertices), f32s(0, 0, 0, 1, 1, 1), new Uint8Array(1)), 'ply'),
    /^PLY: byte 139: 1 trailing bytes after the last element$/,
  ],
  [
    'a NaN coordinate',
    reads(asciiPly('0 0 0\nnan 1 1\n'), 'ply'),
    /^invalid mesh: vertex 1 has a NaN or infinite coordinate$/,
  ],
  [
    'a 1e39 coordinate',
    reads(asciiPly('0 0 0\n1e39 1 1\n'), 'ply'),
    /^invalid mesh: vertex 1 has a NaN or infinite coordinate$/,
  ],
  [
    'a face index past the vertices',
    reads(plyFace('3 0 1 2'), 'ply'),
    /^invalid mesh: face 0 refers to vertex 2, but the mesh has 2 vertices$/,
  ],
  ['a negative face index', reads(plyFace('3 0 1 -1'), 'ply'), /^PLY: line 12: vertex index -1 is out of range$/],
  ['a face of 2 corners', reads(plyFace('2 0 1'), 'ply'), /^PLY: line 12: a face with 2 vertices$/],
]);

// ---------------------------------------------------------------- OBJ

const triangleObj = 'v 0 0 0\nv 1 0 0\nv 0 1 0\n';

table('OBJ', [
  ['empty', reads(new Uint8Array(0), 'obj'), /^invalid mesh: the mesh has no vertices$/],
  [
    'garbage bytes',
    reads(Uint8Array.from({ length: 256 }, (_, i) => (i * 37) & 255), 'obj'),
    /^invalid mesh: the mesh has no vertices$/,
  ],
  ['a coordinate that is no number', reads(text('v 0 0 zero\n'), 'obj'), /^OBJ: line 1: v: "zero" is not a number$/],
  ['two coordinates', reads(text('v 0 0 0\nv 1 2\n'), 'obj'), /^OBJ: line 2: v: expected 3 coordinates, found 2$/],
  [
    'a NaN coordinate',
    reads(text('v 0 0 0\nv 1 0 0\nv NaN 1 0\nf 1 2 3\n'), 'obj'),
    /^invalid mesh: vertex 2 has a NaN or infinite coordinate$/,
  ],
  [
    'a 1e39 coordinate',
    reads(text('v 0 0 0\nv 1 0 0\nv 1e39 1 0\nf 1 2 3\n'), 'obj'),
    /^invalid mesh: vertex 2 has a NaN or infinite coordinate$/,
  ],
  [
    'an index past the vertices (1-based, as written)',
    reads(text(`${triangleObj}f 1 2 4\nf 1 2 3\n`), 'obj'),
    /^OBJ: line 4: vertex index 4 is past the 3 vertices of the file$/,
  ],
  [
    'index 0',
    reads(text(`${triangleObj}f 0 1 2\n`), 'obj'),
    /^OBJ: line 4: vertex index 0 does not refer to one of the 3 defined so far$/,
  ],
  [
    'a negative index before the start',
    reads(text(`${triangleObj}f 1 2 -4\n`), 'obj'),
    /^OBJ: line 4: vertex index -4 does not refer to one of the 3 defined so far$/,
  ],
  ['an index beyond any integer', reads(text(`${triangleObj}f 1 2 99999999999999999999\n`), 'obj'),
    /^OBJ: line 4: bad vertex index "99999999999999999999"$/,
  ],
  ['a face of 2 corners', reads(text('v 0 0 0\nv 1 0 0\nf 1 2\n'), 'obj'), /^OBJ: line 3: a face with 2 vertices$/],
  ['a normal index past the normals', reads(text(`${triangleObj}f 1//2 2//1 3//1\nvn 0 0 1\n`), 'obj'),
    /^OBJ: a face refers to normal 2, but there are 1$/,
  ],
  ['a bad face corner', reads(text('v 0 0 0\nf 1/1/1/1 1 1\n'), 'obj'), /^OBJ: line 2: bad face corner "1\/1\/1\/1"$/],
]);

// ---------------------------------------------------------------- STL

const asciiStl =
  'solid square\n facet normal 0 0 1\n  outer loop\n   vertex 0 0 0\n   vertex 1 0 0\n   vertex 1 1 0\n' +
  '  endloop\n endfacet\n facet normal 0 0 1\n outer loop\n vertex 0 0 0\n vertex 1 1 0\n vertex 0 1 0\n' +
  ' endloop\n endfacet\nendsolid square\n';

/** A binary STL: an 80-byte header, the count, 50 bytes per triangle. */
function binaryStl(triangles, header = 'binary') {
  const head = new Uint8Array(80);
  head.set(text(header));
  const body = triangles.map((t) => concat(f32s(0, 0, 1), f32s(...t.flat()), new Uint8Array(2)));
  return concat(head, u32(triangles.length), ...body);
}

const oneTriangle = binaryStl([
  [
    [0, 0, 0],
    [1, 0, 0],
    [0, 1, 0],
  ],
]);
const withCount = (count) => patched(oneTriangle, 80, u32(count));

table('STL', [
  ['empty', reads(new Uint8Array(0), 'stl'),
    /^STL: byte 0: truncated: a binary STL needs at least 84 bytes, the input has 0$/,
  ],
  ['a binary cut by one byte', reads(oneTriangle.subarray(0, oneTriangle.length - 1), 'stl'),
    /^STL: byte 80: truncated: the file holds 133 bytes, but the header says 1 triangles \(84 \+ 50 \* 1 = 134 bytes\)$/,
  ],
  [
    'a binary claiming 1869573220 triangles',
    reads(withCount(1869573220), 'stl'),
    /^STL: byte 80: truncated: the file holds 134 bytes, but the header says 1869573220 triangles \(84 \+ 50 \* 1869573220 = 93478661084 bytes\)$/,
  ],
  [
    'a binary claiming 2^32 - 1 triangles',
    reads(withCount(0xffffffff), 'stl'),
    /^STL: byte 80: truncated: the file holds 134 bytes, but the header says 4294967295 triangles \(84 \+ 50 \* 4294967295 = 214748364834 bytes\)$/,
  ],
  ['a binary of no triangles', reads(binaryStl([]), 'stl'), /^invalid mesh: the mesh has no vertices$/],
  [
    'ascii with a control byte (once read as 1869573220 triangles)',
    reads(text(asciiStl.replace('   vertex 1 0 0\n', '   vertex 1 0\x01 0\n')), 'stl'),
    /^(?!.*triangles).*line 5: .*"0\\u\{1\}" is not a number.*byte 75 is a control byte\)$/,
  ],
  [
    'ascii with a 1e39 corner',
    reads(text(asciiStl.replace('vertex 1 1 0\n  endloop', 'vertex 1e39 1 0\n  endloop')), 'stl'),
    /^STL: line 6: facet 0, vertex 2: \(inf, 1, 0\) is not finite/,
  ],
  [
    'a binary with a NaN corner',
    reads(
      binaryStl([
        [
          [0, 0, 0],
          [1, 0, 0],
          [1, 1, 0],
        ],
        [
          [0, 0, 0],
          [NaN, 1, 0],
          [0, 1, 0],
        ],
      ]),
      'stl',
    ),
    /^STL: byte 158: facet 1, vertex 1: \(NaN, 1, 0\) is not finite/,
  ],
  [
    'ascii with a bad keyword',
    reads(text(asciiStl.replace('outer loop\n   vertex', 'outer lop\n vertex')), 'stl'),
    /^STL: line 3: expected "loop", found "lop"$/,
  ],
  [
    'ascii with trailing garbage',
    reads(text(`${asciiStl}garbage\n`), 'stl'),
    /^STL: line 17: expected "solid", found "garbage"$/,
  ],
  [
    'ascii cut short',
    reads(text(asciiStl.slice(0, 60)), 'stl'),
    /^STL: line 4: truncated: expected a number, found the end$/,
  ],
]);

// ---------------------------------------------------------------- glTF and GLB

/** A GLB container built here, independently of the writer. */
function glb(doc, bin = new Uint8Array(0)) {
  const json = text(JSON.stringify(doc).padEnd(Math.ceil(JSON.stringify(doc).length / 4) * 4, ' '));
  const body = concat(bin, new Uint8Array((4 - (bin.length % 4)) % 4));
  const total = 12 + 8 + json.length + (body.length ? 8 + body.length : 0);
  const chunks = [text('glTF'), u32(2), u32(total), u32(json.length), text('JSON'), json];
  if (body.length) chunks.push(u32(body.length), text('BIN\0'), body);
  return concat(...chunks);
}

/** One triangle (0,0,0) (1,0,0) (0,1,0), normals +z, u16 indices, in one buffer. */
const triangleBuffer = concat(f32s(0, 0, 0, 1, 0, 0, 0, 1, 0), f32s(0, 0, 1, 0, 0, 1, 0, 0, 1), u16s(0, 1, 2));

function triangleDoc(buffer = { byteLength: 78 }) {
  return {
    asset: { version: '2.0' },
    scene: 0,
    scenes: [{ nodes: [0] }],
    nodes: [{ mesh: 0 }],
    meshes: [{ primitives: [{ attributes: { POSITION: 0, NORMAL: 1 }, indices: 2 }] }],
    accessors: [
      { bufferView: 0, componentType: 5126, count: 3, type: 'VEC3' },
      { bufferView: 1, componentType: 5126, count: 3, type: 'VEC3' },
      { bufferView: 2, componentType: 5123, count: 3, type: 'SCALAR' },
    ],
    bufferViews: [
      { buffer: 0, byteOffset: 0, byteLength: 36 },
      { buffer: 0, byteOffset: 36, byteLength: 36 },
      { buffer: 0, byteOffset: 72, byteLength: 6 },
    ],
    buffers: [buffer],
  };
}

/** The triangle GLB after `edit(doc)`, its BIN chunk `bin`. */
function editedGlb(edit, bin = triangleBuffer) {
  const doc = triangleDoc();
  edit(doc);
  return glb(doc, bin);
}

/**
 * A GLB whose mesh 0 has `copies` primitives, each drawing `points` points (a u8 index accessor, all zeros, over
 * one vertex), and `nodes` nodes instancing it: `nodes * copies * points` vertices from `points + 12` bytes.
 */
function instancedPoints(nodes, copies, points) {
  const bin = concat(f32s(1, 2, 3), new Uint8Array(points));
  const primitive = { attributes: { POSITION: 0 }, indices: 1, mode: 0 };
  const doc = {
    asset: { version: '2.0' },
    scene: 0,
    scenes: [{ nodes: [...Array(nodes).keys()] }],
    nodes: [...Array(nodes).keys()].map((i) => ({ mesh: 0, translation: [i, 0, 0] })),
    meshes: [{ primitives: Array(copies).fill(primitive) }],
    accessors: [
      { bufferView: 0, componentType: 5126, count: 1, type: 'VEC3' },
      { bufferView: 1, componentType: 5121, count: points, type: 'SCALAR' },
    ],
    bufferViews: [
      { buffer: 0, byteOffset: 0, byteLength: 12 },
      { buffer: 0, byteOffset: 12, byteLength: points },
    ],
    buffers: [{ byteLength: bin.length }],
  };
  return glb(doc, bin);
}

/** 4,095 nodes drawing one list of 16,389 triangles over 3 vertices. */
function instancedTriangles() {
  const corners = 3 * 16389;
  const bin = concat(f32s(0, 0, 0, 1, 0, 0, 0, 1, 0), Uint8Array.from({ length: corners }, (_, i) => i % 3));
  const doc = {
    asset: { version: '2.0' },
    nodes: Array(4095).fill({ mesh: 0 }),
    meshes: [{ primitives: [{ attributes: { POSITION: 0 }, indices: 1 }] }],
    accessors: [
      { bufferView: 0, componentType: 5126, count: 3, type: 'VEC3' },
      { bufferView: 1, componentType: 5121, count: corners, type: 'SCALAR' },
    ],
    bufferViews: [
      { buffer: 0, byteOffset: 0, byteLength: 36 },
      { buffer: 0, byteOffset: 36, byteLength: corners },
    ],
    buffers: [{ byteLength: bin.length }],
  };
  return glb(doc, bin);
}

// From bytes every external URI is refused, whatever it names: nothing is fetched or read.
const escape = (s) => s.replace(/[.*+?^${}()|[\]\\/]/g, '\\$&');
const externalUris = [
  '../../etc/passwd',
  '%2e%2e/x',
  '..%2Fsecret.bin',
  '/etc/passwd',
  '%2Fetc%2Fpasswd',
  'file:///etc/passwd',
  'https://example.com/a.bin',
  'C:\\Windows\\win.ini',
  'x.bin',
];
table(
  'glTF external buffer URIs',
  externalUris.flatMap((uri) => {
    const named = escape(JSON.stringify(uri));
    const refused = (f) => new RegExp(`^${f}: unsupported: external buffer URI ${named} when reading from bytes`);
    const doc = triangleDoc({ byteLength: 78, uri });
    return [
      [`glTF ${uri}`, reads(text(JSON.stringify(doc)), 'gltf'), refused('glTF')],
      [`GLB ${uri}`, reads(glb(doc, triangleBuffer), 'glb'), refused('GLB')],
    ];
  }),
);

const dataDoc = (uri) => text(JSON.stringify(triangleDoc({ byteLength: 78, uri })));
const nanBuffer = patched(triangleBuffer, 0, f32s(NaN));
const badIndex = patched(triangleBuffer, 76, u16s(7));

table('glTF and GLB', [
  [
    'empty glTF',
    reads(new Uint8Array(0), 'gltf'),
    /^glTF: line 1: invalid JSON: EOF while parsing a value at line 1 column 0$/,
  ],
  ['empty GLB', reads(new Uint8Array(0), 'glb'), /^GLB: byte 0: missing the magic "glTF"$/],
  ['cut JSON', reads(text('{"asset": '), 'gltf'), /^glTF: line 1: invalid JSON: EOF while parsing a value/],
  [
    'a mesh index that is a string',
    reads(text('{"asset": {"version": "2.0"}, "nodes": [{"mesh": "x"}]}'), 'gltf'),
    /^glTF: node 0: mesh is not a non-negative integer$/,
  ],
  [
    'GLB with the wrong magic',
    reads(patched(glb(triangleDoc(), triangleBuffer), 0, text('x')), 'glb'),
    /^GLB: byte 0: missing the magic "glTF"$/,
  ],
  [
    'GLB cut by 4 bytes',
    reads(glb(triangleDoc(), triangleBuffer).subarray(0, -4), 'glb'),
    /^GLB: byte 8: truncated: the header announces (\d+) bytes, the input has \d+$/,
  ],
  [
    'GLB cut to 10 bytes',
    reads(glb(triangleDoc(), triangleBuffer).subarray(0, 10), 'glb'),
    /^GLB: byte 10: truncated: the 12-byte header is incomplete$/,
  ],
  [
    'GLB with trailing bytes',
    reads(concat(glb(triangleDoc(), triangleBuffer), new Uint8Array(4)), 'glb'),
    /^GLB: byte \d+: 4 trailing bytes after the announced length$/,
  ],
  [
    'GLB version 1',
    reads(patched(glb(triangleDoc(), triangleBuffer), 4, [1]), 'glb'),
    /^GLB: unsupported: GLB version 1$/,
  ],
  [
    'a BIN chunk shorter than its views',
    reads(glb(triangleDoc(), triangleBuffer.subarray(0, 40)), 'glb'),
    /^GLB: bufferView 2: truncated: ends at byte 78, but buffer 0 has 40 bytes$/,
  ],
  [
    'data: URI with bad base64',
    reads(dataDoc('data:;base64,!!'), 'gltf'),
    /^glTF: buffer 0: invalid base64 in the data URI$/,
  ],
  [
    'data: URI without base64',
    reads(dataDoc('data:application/octet-stream,AAAA'), 'gltf'),
    /^glTF: unsupported: data URIs that are not base64 \(buffer 0\)$/,
  ],
  [
    'data: URI of 3 bytes for 78',
    reads(dataDoc('data:application/octet-stream;base64,AAAA'), 'gltf'),
    /^glTF: bufferView 0: truncated: ends at byte 36, but buffer 0 has 3 bytes$/,
  ],
  [
    '4,095 nodes instancing 32,768 points',
    reads(instancedPoints(4095, 1, 32768), 'glb'),
    /^GLB: 134184960 vertices after instancing exceed the limit of 67108864$/,
    { ms: 2000 },
  ],
  [
    'one mesh of 4,095 copies of a primitive',
    reads(instancedPoints(1, 4095, 32768), 'glb'),
    /^GLB: 134184960 vertices after instancing exceed the limit of 67108864$/,
    { ms: 2000 },
  ],
  [
    '4,095 nodes times 4,095 copies',
    reads(instancedPoints(4095, 4095, 32768), 'glb'),
    /^GLB: 549487411200 vertices after instancing exceed the limit of 67108864$/,
    { ms: 2000 },
  ],
  [
    '4,095 nodes instancing 16,389 triangles',
    reads(instancedTriangles(), 'glb'),
    /^GLB: 67112955 triangles after instancing exceed the limit of 67108864$/,
    { ms: 2000 },
  ],
  [
    'an accessor count of 10^9',
    reads(editedGlb((d) => (d.accessors[0].count = 1e9)), 'glb'),
    /^GLB: 1000000000 accessor elements exceed the limit of 67108864$/,
  ],
  [
    'an accessor past its view',
    reads(editedGlb((d) => (d.accessors[0].count = 4)), 'glb'),
    /^GLB: accessor 0: truncated: 4 elements of stride 12 from offset 0 overrun bufferView 0 \(36 bytes\)$/,
  ],
  [
    'an accessor offset past its view',
    reads(editedGlb((d) => (d.accessors[0].byteOffset = 1 << 30)), 'glb'),
    /^GLB: accessor 0: truncated: 3 elements of stride 12 from offset 1073741824 overrun bufferView 0 \(36 bytes\)$/,
  ],
  [
    'a view past its buffer',
    reads(editedGlb((d) => (d.bufferViews[0].byteLength = 1 << 30)), 'glb'),
    /^GLB: bufferView 0: truncated: ends at byte 1073741824, but buffer 0 has 80 bytes$/,
  ],
  [
    'a view of a missing buffer',
    reads(editedGlb((d) => (d.bufferViews[0].buffer = 5)), 'glb'),
    /^GLB: buffer 5: does not exist$/,
  ],
  [
    'positions as doubles (componentType 5130)',
    reads(editedGlb((d) => (d.accessors[0].componentType = 5130)), 'glb'),
    /^GLB: accessor 0: unknown componentType 5130$/,
  ],
  [
    'componentType 1',
    reads(editedGlb((d) => (d.accessors[0].componentType = 1)), 'glb'),
    /^GLB: accessor 0: unknown componentType 1$/,
  ],
  [
    'float indices',
    reads(
      editedGlb((d) => {
        d.accessors[2].componentType = 5126;
        d.bufferViews[2] = { buffer: 0, byteOffset: 0, byteLength: 12 };
      }),
      'glb',
    ),
    /^GLB: accessor 2: indices must be SCALAR of unsigned byte, short or int$/,
  ],
  [
    'positions of type MAT4',
    reads(
      editedGlb((d) => {
        Object.assign(d.accessors[0], { type: 'MAT4', count: 1 });
        d.bufferViews[0].byteLength = 64;
      }),
      'glb',
    ),
    /^GLB: accessor 0: expected type VEC3$/,
  ],
  [
    'positions of type FOO',
    reads(editedGlb((d) => (d.accessors[0].type = 'FOO')), 'glb'),
    /^GLB: accessor 0: missing or unknown type$/,
  ],
  [
    'an index past the vertices',
    reads(glb(triangleDoc(), badIndex), 'glb'),
    /^GLB: mesh 0 primitive 0: index 7 is out of range for 3 vertices$/,
  ],
  [
    'a NaN coordinate',
    reads(glb(triangleDoc(), nanBuffer), 'glb'),
    /^invalid mesh: vertex 0 has a NaN or infinite coordinate$/,
  ],
  [
    'a missing accessor',
    reads(editedGlb((d) => (d.meshes[0].primitives[0].indices = 9)), 'glb'),
    /^GLB: accessor 9: does not exist \(3 accessors\)$/,
  ],
  [
    'a missing node',
    reads(editedGlb((d) => (d.scenes[0].nodes = [7])), 'glb'),
    /^GLB: node 7: does not exist \(1 nodes\)$/,
  ],
  [
    'a node cycle',
    reads(
      editedGlb((d) => {
        d.nodes = [{ mesh: 0, children: [1] }, { children: [0] }];
      }),
      'glb',
    ),
    /^GLB: node 0: is reached twice \(a cycle, or more than one parent\)$/,
  ],
  [
    'Draco compression',
    reads(
      editedGlb((d) => (d.meshes[0].primitives[0].extensions = { KHR_draco_mesh_compression: { bufferView: 0 } })),
      'glb',
    ),
    /^GLB: unsupported: KHR_draco_mesh_compression$/,
  ],
  [
    'GPU instancing',
    reads(editedGlb((d) => (d.extensionsRequired = ['EXT_mesh_gpu_instancing'])), 'glb'),
    /^GLB: unsupported: EXT_mesh_gpu_instancing$/,
  ],
  [
    'a zero quaternion',
    reads(editedGlb((d) => (d.nodes[0].rotation = [0, 0, 0, 0])), 'glb'),
    /^GLB: node 0: rotation is not a unit quaternion$/,
  ],
  [
    'mode 9',
    reads(editedGlb((d) => (d.meshes[0].primitives[0].mode = 9)), 'glb'),
    /^GLB: mesh 0 primitive 0: unknown mode 9$/,
  ],
  [
    'byteStride 4',
    reads(editedGlb((d) => (d.bufferViews[0].byteStride = 4)), 'glb'),
    /^GLB: bufferView 0: byteStride 4 is less than the element size 12$/,
  ],
  [
    'asset version 1.0',
    reads(editedGlb((d) => (d.asset.version = '1.0')), 'glb'),
    /^GLB: unsupported: glTF version 1\.0$/,
  ],
]);

/**
 * The triangle GLB with a sparse accessor 0 (positions): `indices` (u16, in a view of their own after the
 * triangle's bytes) replaced by the first values of view 1 (the normals), after `edit(doc)`.
 */
function sparseGlb(indices, edit = () => {}) {
  const bin = concat(triangleBuffer, new Uint8Array(2), u16s(...indices));
  const doc = triangleDoc({ byteLength: bin.length });
  doc.bufferViews.push({ buffer: 0, byteOffset: 80, byteLength: 2 * indices.length });
  doc.accessors[0].sparse = {
    count: indices.length,
    indices: { bufferView: 3, componentType: 5123 },
    values: { bufferView: 1 },
  };
  edit(doc);
  return glb(doc, bin);
}

/** The triangle GLB whose positions have no bufferView (zeros), `count` of them, drawn by `nodes` nodes. */
function zerosGlb(count, nodes = 1) {
  return editedGlb((d) => {
    delete d.accessors[0].bufferView;
    d.accessors[0].count = count;
    d.nodes = Array(nodes).fill({ mesh: 0 });
    d.scenes[0].nodes = [...Array(nodes).keys()];
  });
}

test('the sparse cases break a file that reads', () => {
  // vertex 0 replaced by the first normal
  assert.deepEqual([...nexus.readMesh(sparseGlb([0]), 'glb').positions], [0, 0, 1, 1, 0, 0, 0, 1, 0]);
  assert.equal(nexus.readMesh(zerosGlb(3), 'glb').positions.length, 3);
});

const sparseAt = (at) => new RegExp(`^GLB: accessor 0 sparse${at}`);

table('glTF sparse accessors and accessors without a view', [
  ['an empty sparse object', reads(editedGlb((d) => (d.accessors[0].sparse = {})), 'glb'), sparseAt(': no count$')],
  [
    'a sparse index past the elements',
    reads(sparseGlb([1, 3]), 'glb'),
    sparseAt(' indices: index 3 is out of range for 3 elements$'),
  ],
  [
    'sparse indices that fall',
    reads(sparseGlb([2, 1]), 'glb'),
    sparseAt(' indices: index 1 after 2: the indices must strictly increase$'),
  ],
  [
    'a sparse index repeated',
    reads(sparseGlb([1, 1]), 'glb'),
    sparseAt(' indices: index 1 after 1: the indices must strictly increase$'),
  ],
  [
    'a sparse count of 2^31',
    reads(sparseGlb([0, 1], (d) => (d.accessors[0].sparse.count = 2 ** 31)), 'glb'),
    sparseAt(": count 2147483648 is more than the accessor's 3 elements$"),
  ],
  [
    'more sparse indices than their view holds',
    reads(sparseGlb([0, 1], (d) => (d.accessors[0].sparse.count = 3)), 'glb'),
    sparseAt(' indices: truncated: 3 elements of stride 2 from offset 0 overrun bufferView 3 \\(4 bytes\\)$'),
  ],
  [
    'float sparse indices',
    reads(sparseGlb([0, 1], (d) => (d.accessors[0].sparse.indices.componentType = 5126)), 'glb'),
    sparseAt(' indices: componentType 5126 is not unsigned byte, short or int$'),
  ],
  [
    'a byteStride on the sparse indices',
    reads(sparseGlb([0, 1], (d) => (d.bufferViews[3].byteStride = 2)), 'glb'),
    /^GLB: bufferView 3: has a byteStride, which views of sparse indices or values must not have$/,
  ],
  [
    'sparse values without a view',
    reads(sparseGlb([0, 1], (d) => delete d.accessors[0].sparse.values.bufferView), 'glb'),
    sparseAt(' values: no bufferView$'),
  ],
  [
    '10^9 zeros',
    reads(zerosGlb(1e9), 'glb'),
    /^GLB: 1000000000 accessor elements exceed the limit of 67108864$/,
  ],
  [
    '2^20 + 1 zeros',
    reads(zerosGlb(2 ** 20 + 1), 'glb'),
    /^GLB: 1048577 accessor elements without a bufferView exceed the limit of 1048576$/,
  ],
  [
    '2^20 zeros drawn by 65 nodes',
    reads(zerosGlb(2 ** 20, 65), 'glb'),
    /^GLB: 68157440 vertices after instancing exceed the limit of 67108864$/,
    { ms: 2000 },
  ],
]);

// ---------------------------------------------------------------- any format, and writing

const triangle = { positions: Float32Array.of(0, 0, 0, 1, 0, 0, 0, 1, 0), indices: Uint32Array.of(0, 1, 2) };

table('readMesh and writeMesh', [
  [
    'unrecognised bytes without a format',
    reads(text('hello, world')),
    /^unrecognised mesh file \(expected OBJ, PLY, STL, glTF or GLB\)$/,
  ],
  [
    'an unknown format name',
    reads(rock, 'fbx'),
    /^unknown mesh format "fbx" \(expected obj, ply, stl, gltf or glb\)$/,
  ],
  ['not bytes', () => nexus.readMesh('ply'), /^nexus: expected a Uint8Array or an ArrayBuffer$/],
  ['writing STL', () => nexus.writeMesh(triangle, 'stl'), /^STL: unsupported: writing$/],
  [
    'writing an index past the vertices',
    () => nexus.writeMesh({ ...triangle, indices: Uint32Array.of(0, 1, 5) }, 'ply'),
    /^invalid mesh: face 0 refers to vertex 5, but the mesh has 3 vertices$/,
  ],
  [
    'writing a NaN coordinate',
    () => nexus.writeMesh({ ...triangle, positions: triangle.positions.map((x, i) => (i === 4 ? NaN : x)) }),
    /^invalid mesh: vertex 1 has a NaN or infinite coordinate$/,
  ],
  [
    'writing 10 position values',
    () => nexus.writeMesh({ ...triangle, positions: new Float32Array(10) }, 'obj'),
    /^positions has 10 values, not a multiple of 3$/,
  ],
  [
    'writing 4 normals for 3 vertices',
    () => nexus.writeMesh({ ...triangle, normals: new Float32Array(12) }, 'glb'),
    /^4 normals for 3 vertices$/,
  ],
]);

// ---------------------------------------------------------------- octree container

const container = nexus.encodeOctree(Float32Array.of(0.5, 0.5, 0.5, -0.5, -0.5, -0.5), 3);
const decodes = (bytes) => () => nexus.decodeOctree(bytes);

table('octree container', [
  ['empty', decodes(new Uint8Array(0)), /^octree container truncated: needs 12 bytes, has 0$/],
  [
    "the CLI test's 8 bytes",
    decodes(text('NXOT\x01\x09\x00\x00')),
    /^octree container truncated: needs 12 bytes, has 8$/,
  ],
  ['cut by one byte', decodes(container.subarray(0, -1)), /^octree container truncated: needs 29 bytes, has 28$/],
  ['wrong magic', decodes(patched(container, 0, text('NXOX'))), /^not an octree container \(bad magic\)$/],
  ['version 2', decodes(patched(container, 4, [2])), /^octree container version 2 is not supported \(expected 1\)$/],
  ['depth 0', decodes(patched(container, 5, [0])), /^octree depth 0 is outside 1\.\.=16$/],
  ['depth 17', decodes(patched(container, 5, [17])), /^octree depth 17 is outside 1\.\.=16$/],
  ['depth 255', decodes(patched(container, 5, [255])), /^octree depth 255 is outside 1\.\.=16$/],
  ['a nonzero reserved field', decodes(patched(container, 6, [1])), /^octree container reserved field is not zero$/],
  [
    'a level of 2^32 - 1 bytes',
    decodes(patched(container, 12, u32(0xffffffff))),
    /^octree container truncated: needs 4294967323 bytes, has 29$/,
  ],
  [
    'a vertex count of 2^32 - 1',
    decodes(patched(container, 8, u32(0xffffffff))),
    /^octree container states 4294967295 vertices but its levels hold 2$/,
  ],
  ['trailing bytes', decodes(concat(container, new Uint8Array(3))), /^octree container has 3 trailing bytes$/],
  [
    'an empty node',
    decodes(patched(container, container.length - 1, [0])),
    /^octree node 1 of level 2 has no children$/,
  ],
  [
    'encoding at depth 17',
    () => nexus.encodeOctree(triangle.positions, 17),
    /^quantization depth 17 is outside 1\.\.=16/,
  ],
  ['encoding at depth 0', () => nexus.encodeOctree(triangle.positions, 0), /^quantization depth 0 is outside 1\.\.=16/],
  [
    'encoding at depth 1e9',
    () => nexus.encodeOctree(triangle.positions, 1e9),
    /^quantization depth 255 is outside 1\.\.=16$/,
  ],
  ['encoding no positions', () => nexus.encodeOctree(new Float32Array(0), 9), /^an octree needs at least one vertex$/],
  // 2^32 + 1 would wrap to depth 1 at the wasm boundary; the wrapper refuses it
  [
    'encoding at depth 2^32 + 1',
    () => nexus.encodeOctree(triangle.positions, 2 ** 32 + 1),
    /^nexus: encodeOctree: depth must be a whole number from 0 to 4294967295, not 4294967297$/,
  ],
  [
    'encoding at depth 2.5',
    () => nexus.encodeOctree(triangle.positions, 2.5),
    /^nexus: encodeOctree: depth must be a whole number/,
  ],
  [
    'encoding a NaN position',
    () => nexus.encodeOctree(Float32Array.of(0, NaN, 0), 9),
    /^vertex 0 has a NaN or infinite coordinate$/,
  ],
]);

// ---------------------------------------------------------------- topology decoding

/** 4,000 vertices whose edge embeddings make every pair an edge (s = i, t = 0): 7,998,000 edges. */
const clique = Float32Array.from({ length: 8000 }, (_, i) => (i % 2 === 0 ? i / 2 : 0));
const decodesTopology = (edge, edgeWidth, face, faceWidth) => () =>
  nexus.decodeTopology(edge, edgeWidth, face, faceWidth);

table('decodeTopology', [
  [
    'a 4,000-vertex clique with zero face embeddings',
    decodesTopology(clique, 2, new Float32Array(8000), 2),
    /^the edges form too many triangles to test \(more than 268435456 steps\): the edge embeddings join far too many pairs$/,
    // 7,998,000 edges, then the triangle search's cap: 13 s in the wasm on a busy 2-core machine, 6.5 s native
    { ms: 60000, growth: 512 * MiB, timeout: 90000 },
  ],
  [
    'a NaN edge embedding',
    decodesTopology(Float32Array.of(0, 0, NaN, 0), 2, new Float32Array(4), 2),
    /^vertex 1 has a NaN or infinite value in channel 0$/,
  ],
  [
    'an infinite face embedding',
    decodesTopology(new Float32Array(4), 2, Float32Array.of(0, 0, 0, -Infinity), 2),
    /^vertex 1 has a NaN or infinite value in channel 1$/,
  ],
  [
    'an edge embedding whose square overflows',
    decodesTopology(Float32Array.of(0, 0, 1e20, 0), 2, new Float32Array(4), 2),
    /^the edge embedding of vertex 1 is too large: its squared norm overflows f32$/,
  ],
  [
    '3 edge rows, 2 face rows',
    decodesTopology(new Float32Array(6), 2, new Float32Array(4), 2),
    /^edge embeddings have 3 vertices but face embeddings have 2$/,
  ],
  [
    '7 values of width 2',
    decodesTopology(new Float32Array(7), 2, new Float32Array(8), 2),
    /^embedding data of length 7 is not a multiple of the width 2$/,
  ],
  [
    'width 7',
    decodesTopology(new Float32Array(14), 7, new Float32Array(4), 2),
    /^embedding width 7 is not a positive even number$/,
  ],
  [
    'width 0',
    decodesTopology(new Float32Array(4), 2, new Float32Array(4), 0),
    /^embedding width 0 is not a positive even number$/,
  ],
]);

// ---------------------------------------------------------------- sampling, metrics, orientation

const outOfRange = { positions: triangle.positions, indices: Uint32Array.of(0, 1, 3) };
const nanMesh = { positions: Float32Array.of(0, 0, 0, 1, 0, 0, 0, NaN, 0), indices: triangle.indices };

table('sampling and metrics', [
  [
    'sampleSurface of 10^8 points',
    () => nexus.sampleSurface(rockMesh, 1e8),
    /^sample count 100000000 is out of range \(1 to 16777216\)$/,
    { ms: 1000, growth: MiB },
  ],
  [
    'sampleSurface of 2^24 + 1 points',
    () => nexus.sampleSurface(rockMesh, 2 ** 24 + 1),
    /^sample count 16777217 is out of range \(1 to 16777216\)$/,
    { growth: MiB },
  ],
  [
    'sampleSurface of 0 points',
    () => nexus.sampleSurface(rockMesh, 0),
    /^sample count 0 is out of range \(1 to 16777216\)$/,
  ],
  [
    'sampleSurface of 2^32 + 5 points (not wrapped to 5)',
    () => nexus.sampleSurface(rockMesh, 2 ** 32 + 5),
    /^nexus: sampleSurface: count must be a whole number from 0 to 4294967295, not 4294967301$/,
  ],
  [
    'farthestPointSampling of 2^32 + 1 points (not wrapped to 1)',
    () => nexus.farthestPointSampling(rockMesh.positions, 2 ** 32 + 1),
    /^nexus: farthestPointSampling: count must be a whole number from 0 to 4294967295, not 4294967297$/,
  ],
  [
    'farthestPointSampling from point -1',
    () => nexus.farthestPointSampling(rockMesh.positions, 4, -1),
    /^nexus: farthestPointSampling: start must be a whole number/,
  ],
  [
    'sampleSurface with seed -1',
    () => nexus.sampleSurface(rockMesh, 10, -1),
    /^seed must be an integer from 0 to 9007199254740991, got -1$/,
  ],
  [
    'sampleSurface of an index past the vertices',
    () => nexus.sampleSurface(outOfRange, 10),
    /^face 0 refers to vertex 3, but the mesh has 3 vertices$/,
  ],
  [
    'sampleSurface of a NaN vertex',
    () => nexus.sampleSurface(nanMesh, 10),
    /^vertex 2 has a NaN or infinite coordinate$/,
  ],
  [
    'sampleSurface of a point cloud',
    () => nexus.sampleSurface({ positions: triangle.positions, indices: [] }, 10),
    /^cannot sample a surface: the mesh has no faces$/,
  ],
  [
    'sampleSurface of a zero-area face',
    () => nexus.sampleSurface({ positions: new Float32Array(9), indices: triangle.indices }, 10),
    /^cannot sample a surface: all 1 faces have zero area$/,
  ],
  [
    'farthestPointSampling of no points',
    () => nexus.farthestPointSampling(new Float32Array(0), 4),
    /^farthest point sampling needs at least one point$/,
  ],
  [
    'farthestPointSampling from a start past the points',
    () => nexus.farthestPointSampling(triangle.positions, 2, 3),
    /^farthest point sampling start 3 is out of range for 3 points$/,
  ],
  [
    'farthestPointSampling of a NaN point',
    () => nexus.farthestPointSampling(nanMesh.positions, 2),
    /^cannot sample: vertex 2 has a NaN or infinite coordinate$/,
  ],
  [
    'farthestPointSampling of 10 values',
    () => nexus.farthestPointSampling(new Float32Array(10), 2),
    /^positions has 10 values, not a multiple of 3$/,
  ],
  [
    'meshInfo of an index past the vertices',
    () => nexus.meshInfo(outOfRange),
    /^face 0 refers to vertex 3, but the mesh has 3 vertices$/,
  ],
  [
    'meshInfo of 4 indices',
    () => nexus.meshInfo({ ...triangle, indices: Uint32Array.of(0, 1, 2, 0) }),
    /^mesh indices has 4 indices, not a multiple of 3$/,
  ],
  [
    'orientFaces of an index past the vertices',
    () => nexus.orientFaces(outOfRange),
    /^face 0 refers to vertex 3, but the mesh has 3 vertices$/,
  ],
  [
    'orientFaces of a NaN vertex',
    () => nexus.orientFaces(nanMesh),
    /^vertex 2 has a NaN or infinite coordinate$/,
  ],
  [
    'chamferDistance of no points',
    () => nexus.chamferDistance(new Float32Array(0), triangle.positions),
    /^the first point set is empty$/,
  ],
  [
    'chamferDistance of a NaN point',
    () => nexus.chamferDistance(nanMesh.positions, triangle.positions),
    /^point 2 of the first point set has a NaN or infinite coordinate$/,
  ],
  [
    'normalize of a NaN point',
    () => nexus.normalize(nanMesh.positions),
    /^vertex 2 has a NaN or infinite coordinate$/,
  ],
  [
    'evaluateMeshes of 10^8 samples',
    () => nexus.evaluateMeshes(rockMesh, rockMesh, { samples: 1e8 }),
    /^option samples must be an integer from 0 to 16777216, got 100000000$/,
    { growth: MiB },
  ],
]);

test('farthestPointSampling clamps a count above the points and gives nothing for 0 (documented, no error)', () => {
  const points = rockMesh.positions;
  const n = points.length / 3;
  for (const count of [n + 1, 1e9, 2 ** 32 - 1]) {
    const picked = nexus.farthestPointSampling(points, count);
    assert.equal(picked.length, n, String(count));
    assert.deepEqual([...new Set(picked)].sort((a, b) => a - b), [...Array(n).keys()]);
  }
  assert.equal(nexus.farthestPointSampling(points, 0).length, 0);
  assert.equal(nexus.version(), version);
});

// ---------------------------------------------------------------- bundles

const shippedManifest = JSON.parse(new TextDecoder().decode(shipped.get('manifest.json')));
const sha256 = (bytes) => createHash('sha256').update(bytes).digest('hex');

/** The shipped files with `edit(manifest, files)` applied to copies. */
function editedBundle(edit) {
  const files = new Map(shipped);
  const manifest = structuredClone(shippedManifest);
  edit(manifest, files);
  files.set('manifest.json', text(JSON.stringify(manifest)));
  return files;
}

/** A model file replaced by `bytes`, with the manifest's sha256 updated so that tract sees them. */
const replacedModel = (model, bytes) =>
  editedBundle((m, files) => {
    files.set(m.models[model].file, bytes);
    m.models[model].sha256 = sha256(bytes);
  });

const predictorFile = shippedManifest.models.topology_predictor.file;
const half = (name) => shipped.get(name).subarray(0, shipped.get(name).length >> 1);
const loads = (files) => () => nexus.loadBundle(files);

/** `use(bundle)` of the bundle of `files`, freed afterwards. */
async function withBundle(files, use) {
  const bundle = await nexus.loadBundle(files);
  try {
    return use(bundle);
  } finally {
    bundle.free();
  }
}

const pipelineOf = (files) => () => withBundle(files, (b) => new nexus.Pipeline(b));

table(
  'loadBundle',
  [
    [
      `${predictorFile} truncated to half`,
      loads(editedBundle((m, f) => f.set(predictorFile, half(predictorFile)))),
      /^sha256 mismatch for topology_predictor\.onnx: manifest says [0-9a-f]{64}, file has [0-9a-f]{64}$/,
    ],
    [
      'the predictor truncated to half, its sha256 updated',
      pipelineOf(replacedModel('topology_predictor', half(predictorFile))),
      /^model topology_predictor: invalid ONNX: /,
    ],
    [
      'the vertex denoiser truncated to half, its sha256 updated',
      pipelineOf(replacedModel('vertex_denoiser', half('vertex_denoiser.onnx'))),
      /^model vertex_denoiser: invalid ONNX: /,
    ],
    [
      'the topology decoder replaced by garbage, its sha256 updated',
      pipelineOf(replacedModel('topology_decoder', text('no model'))),
      /^model topology_decoder: invalid ONNX: /,
    ],
    [
      'a manifest that is not JSON',
      loads(new Map([...shipped, ['manifest.json', text('not json')]])),
      /^invalid manifest\.json: expected ident at line 1 column 2$/,
    ],
    [
      'a manifest that is empty',
      loads(new Map([...shipped, ['manifest.json', new Uint8Array(0)]])),
      /^invalid manifest\.json: EOF while parsing a value at line 1 column 0$/,
    ],
    [
      'no manifest',
      loads(new Map([...shipped].filter(([k]) => k !== 'manifest.json'))),
      /^missing bundle file manifest\.json$/,
    ],
    [
      'format nexus-bundle-v2',
      loads(editedBundle((m) => (m.format = 'nexus-bundle-v2'))),
      /^bundle format "nexus-bundle-v2" is not supported \(this engine reads "nexus-bundle-v1"\)$/,
    ],
    [
      'dims.depth 10',
      pipelineOf(editedBundle((m) => (m.dims.depth = 10))),
      /^invalid bundle dims: dims\.depth 10 is deeper than the 9 levels the vertex denoiser was trained to$/,
    ],
    [
      'dims.depth 16',
      pipelineOf(editedBundle((m) => (m.dims.depth = 16))),
      /^invalid bundle dims: dims\.depth 16 is deeper than the 9 levels the vertex denoiser was trained to$/,
    ],
    [
      'dims.depth 17',
      loads(editedBundle((m) => (m.dims.depth = 17))),
      /^invalid bundle dims: depth 17 is outside 1\.\.=16$/,
    ],
    // serde's message, as native: no u8
    [
      'dims.depth 300',
      loads(editedBundle((m) => (m.dims.depth = 300))),
      /^invalid manifest\.json: invalid value: integer `300`, expected u8$/,
    ],
    [
      'dims.condition_tokens 10^12',
      loads(editedBundle((m) => (m.dims.condition_tokens = 1e12))),
      /^invalid bundle dims: condition_tokens 1000000000000 is above 65536$/,
    ],
    [
      'dims.points 10^8',
      loads(editedBundle((m) => (m.dims.points = 1e8))),
      /^invalid bundle dims: points 100000000 is above 33554432$/,
    ],
    [
      'dims.predictor_neighbours 65',
      loads(editedBundle((m) => (m.dims.predictor_neighbours = 65))),
      /^invalid bundle dims: predictor_neighbours 65 is above 64$/,
    ],
    [
      'dims.edge_width 7',
      loads(editedBundle((m) => (m.dims.edge_width = 7))),
      /^invalid bundle dims: edge_width 7 is not a positive even number$/,
    ],
    // The default step counts are checked on load (the JSON numbers, so
    // 10^12, which fits no 32-bit usize, gets the native message too).
    [
      'sampler.steps 10^9',
      loads(editedBundle((m) => (m.sampler.steps = 1e9))),
      /^invalid manifest\.json: sampler\.steps 1000000000 is above the limit of 1000$/,
    ],
    [
      'sampler.steps 10^12',
      loads(editedBundle((m) => (m.sampler.steps = 1e12))),
      /^invalid manifest\.json: sampler\.steps 1000000000000 is above the limit of 1000$/,
    ],
    [
      'sampler.vertex.steps 10^12',
      loads(editedBundle((m) => (m.sampler.vertex = { ...m.sampler.vertex, steps: 1e12 }))),
      /^invalid manifest\.json: sampler\.vertex\.steps 1000000000000 is above the limit of 1000$/,
    ],
    [
      'sampler.samples 0',
      pipelineOf(editedBundle((m) => (m.sampler.samples = 0))),
      /^invalid manifest\.json: sampler\.samples is 0, outside 1\.\.=64$/,
    ],
    [
      'a file name with ../',
      loads(editedBundle((m) => (m.models.topology_predictor.file = `../${predictorFile}`))),
      /^invalid manifest\.json: file name "\.\.\/topology_predictor\.onnx" is not a plain file name$/,
    ],
    [
      'a file name with a backslash',
      loads(editedBundle((m) => (m.models.topology_predictor.file = 'a\\b.onnx'))),
      /^invalid manifest\.json: file name "a\\\\b\.onnx" is not a plain file name$/,
    ],
    [
      'a missing model file',
      loads(new Map([...shipped].filter(([k]) => k !== predictorFile))),
      /^missing bundle file topology_predictor\.onnx$/,
    ],
    [
      'a model file that is not bytes',
      loads(new Map([...shipped, [predictorFile, 'text']])),
      /^bundle file topology_predictor\.onnx must be a Uint8Array or an ArrayBuffer, got "text"$/,
    ],
  ],
  { ms: 60000, growth: 1024 * MiB, timeout: 120000 },
);

// ---------------------------------------------------------------- generation

const generates = (given, options = quick) => () => pipeline.generate(given, options);
const nanAt = (a, i, x = NaN) => a.map((v, k) => (k === i ? x : v));

table('Pipeline.generate', [
  [
    'topologySteps 10^6',
    generates(input, { ...quick, topologySteps: 1e6 }),
    /^option topologySteps must be an integer from 0 to 10000, got 1000000$/,
  ],
  [
    'vertexSteps 10^6',
    generates(input, { ...quick, vertexSteps: 1e6 }),
    /^option vertexSteps must be an integer from 0 to 10000, got 1000000$/,
  ],
  [
    'topologySteps 5000',
    generates(input, { ...quick, topology: 'latent', topologySteps: 5000 }),
    /^flow sampling: 5000 flow steps are above the limit of 1000$/,
  ],
  [
    'vertexSteps 5000 with farthest vertices',
    generates(input, { ...quick, vertexSteps: 5000 }),
    /^flow sampling: 5000 flow steps are above the limit of 1000$/,
  ],
  [
    'topologySteps 0',
    generates(input, { ...quick, topology: 'latent', topologySteps: 0 }),
    /^flow sampling: flow sampling needs at least one step$/,
  ],
  [
    'points of 10 values',
    generates({ points: new Float32Array(10), normals: new Float32Array(9) }),
    /^points has 10 values, not a multiple of 3$/,
  ],
  [
    'normals of 10 values',
    generates({ points: input.points, normals: new Float32Array(10) }),
    /^normals has 10 values, not a multiple of 3$/,
  ],
  [
    'a NaN point',
    generates({ ...input, points: nanAt(input.points, 10) }),
    /^invalid mesh: vertex 3 has a NaN or infinite coordinate$/,
  ],
  [
    'an infinite normal',
    generates({ ...input, normals: nanAt(input.normals, 4, Infinity) }),
    /^invalid mesh: vertex 1 has a NaN or infinite coordinate$/,
  ],
  [
    'points as a plain array with a string',
    generates({ points: [...input.points.subarray(0, 47), 'x'], normals: input.normals.subarray(0, 48) }),
    /^invalid mesh: vertex 15 has a NaN or infinite coordinate$/,
  ],
  [
    'fewer normals than points',
    generates({ ...input, normals: input.normals.subarray(0, 3000) }),
    /^1000 normals for 2048 points: give one normal per point$/,
  ],
  [
    '8 points',
    generates({ points: input.points.subarray(0, 24), normals: input.normals.subarray(0, 24) }),
    /^8 input points, at least 16 are needed$/,
  ],
  [
    'every point at one position',
    generates({ points: new Float32Array(96).fill(1), normals: new Float32Array(96) }),
    /^invalid input points: all points are at one position \(the cloud has no extent\)$/,
  ],
  ['faces 30000', generates(input, { faces: 30000 }), /^face budget 30000 is outside 1\.\.=20000$/],
  ['faces 0', generates(input, { faces: 0 }), /^face budget 0 is outside 1\.\.=20000$/],
  [
    'faces 10^12',
    generates(input, { faces: 1e12 }),
    /^option faces must be an integer from 0 to 4294967295, got 1000000000000$/,
  ],
  [
    'faces -1',
    generates(input, { faces: -1 }),
    /^option faces must be an integer from 0 to 4294967295, got -1$/,
  ],
  [
    'faces 1.5',
    generates(input, { faces: 1.5 }),
    /^option faces must be an integer from 0 to 4294967295, got 1\.5$/,
  ],
  ['depth 12', generates(input, { ...quick, depth: 12 }), /^depth 12 is outside 1\.\.=9$/],
  [
    'topologySamples 65',
    generates(input, { ...quick, topologySamples: 65 }),
    /^65 topology samples is outside 1\.\.=64$/,
  ],
  [
    'minFaceProbability 1.5',
    generates(input, { ...quick, minFaceProbability: 1.5 }),
    /^the minimum face probability 1\.5 is not strictly between 0 and 1$/,
  ],
  [
    'minFaceProbability NaN',
    generates(input, { ...quick, minFaceProbability: NaN }),
    /^the minimum face probability NaN is not strictly between 0 and 1$/,
  ],
  [
    'cover 0',
    generates(input, { ...quick, vertices: 'learned', cover: 0 }),
    /^the cover factor 0 is not a positive number of vertex spacings$/,
  ],
  [
    'sampler ddim',
    generates(input, { ...quick, sampler: 'ddim' }),
    /^unknown sampler "ddim" \(expected euler, heun or dpm-solver-2\)$/,
  ],
  [
    'seed -1',
    generates(input, { ...quick, seed: -1 }),
    /^option seed must be an integer from 0 to 9007199254740991, got -1$/,
  ],
  ['options that are a string', generates(input, 'faces'), /^options must be an object$/],
]);
