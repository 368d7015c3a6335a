// The in-browser demo: plain ES modules, no build step. All work (reading
// files, sampling, generating, writing) runs in the nexus-web worker; this
// page only renders.
import * as THREE from 'three';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';
import { AbortError, createWorker } from 'nexus-web/worker';
import { toBufferGeometry, toPointsGeometry } from 'nexus-web/three';

const params = new URLSearchParams(location.search);
const bundleUrl = new URL(params.get('bundle') ?? '../../models/nexus-tiny/', location.href);
/** Points sampled on an input mesh: `?points=N`, else 4096 or the bundle's
 * `dims.near_points` (the `near` input reads more points than the encoder). */
let samplePoints = Number(params.get('points') ?? 4096);

const $ = (id) => document.getElementById(id);
const ui = {
  file: document.querySelector('[data-testid=file-input]'),
  samples: document.querySelectorAll('[data-sample]'),
  faces: $('faces'),
  facesValue: $('faces-value'),
  seed: $('seed'),
  depth: $('depth'),
  vertices: $('vertices'),
  selection: $('selection'),
  topologySamples: $('topology-samples'),
  decode: $('decode'),
  generate: $('generate'),
  cancel: $('cancel'),
  progress: $('progress'),
  status: $('status'),
  error: $('error'),
  inputInfo: $('input-info'),
  result: $('result'),
  summary: $('summary'),
  faceCount: $('face-count'),
  vertexCount: $('vertex-count'),
  timings: $('timings'),
  downloadGlb: $('download-glb'),
  downloadObj: $('download-obj'),
  showPoints: $('show-points'),
  showWireframe: $('show-wireframe'),
  view: $('view'),
  inputPane: $('input-pane'),
  outputPane: $('output-pane'),
  inputCaption: $('input-caption'),
  outputCaption: $('output-caption'),
};

// --- the views ----------------------------------------------------------------

// Two views side by side, the input (its mesh shaded, or its points) and the
// output, each with its own canvas and scene but one camera: an OrbitControls
// on each canvas moves that camera about one shared target, so dragging
// either view turns both.
const camera = new THREE.PerspectiveCamera(40, 1, 0.01, 100);
camera.position.set(2.2, 1.6, 2.8);

function createView(pane, testid) {
  const renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
  renderer.setPixelRatio(window.devicePixelRatio);
  renderer.domElement.dataset.testid = testid;
  pane.appendChild(renderer.domElement);
  const scene = new THREE.Scene();
  scene.background = new THREE.Color(0x1b1d21);
  scene.add(new THREE.HemisphereLight(0xffffff, 0x404050, 1.6));
  const sun = new THREE.DirectionalLight(0xffffff, 1.8);
  sun.position.set(3, 5, 4);
  scene.add(sun);
  const group = new THREE.Group();
  scene.add(group);
  const controls = new OrbitControls(camera, renderer.domElement);
  return { pane, renderer, scene, group, controls };
}

const inputView = createView(ui.inputPane, 'input-canvas');
const outputView = createView(ui.outputPane, 'output-canvas');
const views = [inputView, outputView];
// one target: a pan in either view moves both
outputView.controls.target = inputView.controls.target;
const target = inputView.controls.target;

// the input view: the input mesh (shaded, with its wireframe) and the points sampled on it
let inputPoints = null;
let inputMesh = null;
let inputWire = null;
// the output view: the generated mesh and its wireframe
let outputMesh = null;
let outputWire = null;

function resize() {
  for (const { pane, renderer } of views) renderer.setSize(pane.clientWidth, pane.clientHeight);
  camera.aspect = ui.inputPane.clientWidth / Math.max(ui.inputPane.clientHeight, 1);
  camera.updateProjectionMatrix();
}
// Frames are drawn on demand (a change of view or of the scene), so an idle
// page costs nothing, even with a large mesh and software WebGL.
let frameQueued = false;
function render() {
  if (frameQueued) return;
  frameQueued = true;
  requestAnimationFrame(() => {
    frameQueued = false;
    for (const { renderer, scene } of views) renderer.render(scene, camera);
  });
}
for (const { controls } of views) controls.addEventListener('change', render);
window.addEventListener('resize', () => {
  resize();
  render();
});
resize();
render();

/** Points the camera at a geometry (the input's: the output is in the same frame). */
function frame(geometry) {
  geometry.computeBoundingSphere();
  const { center, radius } = geometry.boundingSphere;
  target.copy(center);
  const dir = camera.position.clone().sub(target).normalize();
  // far enough that the sphere fits the narrower of the two fields of view (the views are often tall)
  const halfFov = THREE.MathUtils.degToRad(camera.fov / 2);
  const narrowest = Math.min(halfFov, Math.atan(Math.tan(halfFov) * camera.aspect));
  camera.position.copy(center).addScaledVector(dir, (radius / Math.sin(narrowest)) * 1.1);
  camera.near = radius / 100;
  camera.far = radius * 100;
  camera.updateProjectionMatrix();
  for (const { controls } of views) controls.update();
  render();
}

function dispose(object) {
  if (!object) return null;
  object.parent?.remove(object);
  object.geometry.dispose();
  object.material.dispose();
  return null;
}

/** A flat-shaded mesh of `color` and its wireframe. */
function meshObjects(mesh, color) {
  const geometry = toBufferGeometry(mesh, { flat: true });
  const shaded = new THREE.Mesh(
    geometry,
    new THREE.MeshStandardMaterial({
      color,
      flatShading: true,
      side: THREE.DoubleSide,
      polygonOffset: true,
      polygonOffsetFactor: 1,
      polygonOffsetUnits: 1,
    }),
  );
  const wire = new THREE.LineSegments(new THREE.WireframeGeometry(geometry), new THREE.LineBasicMaterial({ color: 0x202020 }));
  wire.visible = ui.showWireframe.checked;
  return [shaded, wire];
}

/** The input view: `mesh` shaded when it has faces, and the sampled points (`cloud`). */
function showInput(mesh, cloud) {
  inputPoints = dispose(inputPoints);
  inputMesh = dispose(inputMesh);
  inputWire = dispose(inputWire);
  const points = toPointsGeometry(cloud.points, cloud.normals);
  points.computeBoundingSphere();
  const size = points.boundingSphere.radius * 0.018;
  inputPoints = new THREE.Points(points, new THREE.PointsMaterial({ color: 0x6aa0ff, size }));
  // a mesh is shown shaded, its points on request; a point cloud as its points
  ui.showPoints.checked = mesh.indices.length === 0;
  inputPoints.visible = ui.showPoints.checked;
  inputView.group.add(inputPoints);
  if (mesh.indices.length > 0) {
    [inputMesh, inputWire] = meshObjects(mesh, 0x9db4cc);
    inputView.group.add(inputMesh, inputWire);
  }
  frame(points);
}

function showOutput(mesh) {
  clearOutput();
  [outputMesh, outputWire] = meshObjects(mesh, 0xd9c7a0);
  outputView.group.add(outputMesh, outputWire);
  render();
}

function clearOutput() {
  outputMesh = dispose(outputMesh);
  outputWire = dispose(outputWire);
  render();
}

ui.showPoints.addEventListener('change', () => {
  if (inputPoints) inputPoints.visible = ui.showPoints.checked;
  render();
});
ui.showWireframe.addEventListener('change', () => {
  for (const wire of [inputWire, outputWire]) if (wire) wire.visible = ui.showWireframe.checked;
  render();
});

// --- statistics -----------------------------------------------------------------

// The rows of the Result table: cells `input-<key>` and `output-<key>`, from meshInfo().
const yesNo = (b) => (b ? 'yes' : 'no');
const STATS = [
  ['faces', 'faces', String],
  ['vertices', 'vertices', String],
  ['components', 'components', String],
  ['boundary-edges', 'boundaryEdges', String],
  ['non-manifold-edges', 'nonManifoldEdges', String],
  ['manifold', 'manifold', yesNo],
  ['watertight', 'watertight', yesNo],
];

/** Fills one column of the table; `info` may lack fields (a point cloud has only vertices), or be null. */
function fillStats(side, info) {
  for (const [key, field, format] of STATS) {
    const value = info?.[field];
    document.querySelector(`[data-testid=${side}-${key}]`).textContent = value === undefined || value === null ? '–' : format(value);
  }
}

// --- state and messages -----------------------------------------------------

// The models' load shows its bytes; they come from the Cache API on the next visit.
const nexus = createWorker({
  bundle: bundleUrl,
  onLoadProgress: ({ loaded, total }) => {
    const mb = (n) => (n / 1e6).toFixed(1);
    ui.status.textContent = total ? `Loading the models: ${mb(loaded)} / ${mb(total)} MB` : `Loading the models: ${mb(loaded)} MB`;
  },
});
let input = null; // { points, normals, name }
let result = null;
let modelsReady = false;
let running = null; // AbortController of the running generation

function showError(e) {
  const message = e instanceof Error ? e.message : String(e);
  ui.error.textContent = message;
  ui.error.hidden = false;
}

function clearError() {
  ui.error.hidden = true;
  ui.error.textContent = '';
}

function updateButtons() {
  ui.generate.disabled = !(modelsReady && input) || running !== null;
  ui.cancel.disabled = running === null;
}

nexus.ready.then(
  (w) => {
    modelsReady = true;
    const near = w.manifest?.dims?.near_points;
    if (!params.has('points') && near > samplePoints) samplePoints = near;
    const depth = w.manifest?.dims?.depth;
    if (depth) {
      ui.depth.max = String(depth);
      if (Number(ui.depth.value) > depth) ui.depth.value = String(depth);
    }
    ui.status.textContent = `Models: ${w.manifest?.name ?? 'loaded'}`;
    updateButtons();
  },
  (e) => {
    ui.status.textContent = 'The models could not be loaded.';
    showError(e);
  },
);

ui.faces.addEventListener('input', () => {
  ui.facesValue.textContent = ui.faces.value;
});

// --- input --------------------------------------------------------------------

async function openBytes(bytes, name) {
  clearError();
  // A new input replaces the old one: a generation for the old one stops,
  // first (the worker reads the file only once it is free).
  running?.abort();
  const ext = name.split('.').pop().toLowerCase();
  const format = ['obj', 'ply', 'stl', 'glb', 'gltf'].includes(ext) ? ext : undefined;
  try {
    const mesh = await nexus.readMesh(bytes, format);
    const faces = mesh.indices.length / 3;
    const vertices = mesh.positions.length / 3;
    let cloud;
    let info;
    if (faces > 0) {
      [cloud, info] = await Promise.all([
        nexus.sampleSurface(mesh, samplePoints, Number(ui.seed.value) || 0),
        nexus.meshInfo(mesh),
      ]);
    } else if (mesh.normals) {
      cloud = { points: mesh.positions, normals: mesh.normals };
      info = { vertices }; // a point cloud: no faces, so no edges to count
    } else {
      throw new Error(`${name} is a point cloud without normals; the generator needs normals`);
    }
    input = { ...cloud, name };
    const points = cloud.points.length / 3;
    ui.inputInfo.textContent = faces > 0
      ? `${name}: ${vertices} vertices, ${faces} faces; ${points} points sampled`
      : `${name}: a point cloud of ${points} points`;
    ui.inputCaption.textContent = faces > 0 ? `${name}, ${faces} faces` : `${name}, ${points} points`;
    showInput(mesh, cloud);
    clearResult();
    fillStats('input', info);
    ui.result.hidden = false;
  } catch (e) {
    showError(new Error(`Could not open ${name}: ${e.message}`));
  }
  updateButtons();
}

ui.file.addEventListener('change', async () => {
  const file = ui.file.files?.[0];
  if (file) await openBytes(new Uint8Array(await file.arrayBuffer()), file.name);
});

// The gallery (samples/README.md): each button names its file in data-sample.
for (const button of ui.samples) {
  button.addEventListener('click', async () => {
    const name = button.dataset.sample;
    try {
      const response = await fetch(new URL(`samples/${name}`, import.meta.url));
      if (!response.ok) throw new Error(`HTTP ${response.status}`);
      await openBytes(new Uint8Array(await response.arrayBuffer()), name);
    } catch (e) {
      showError(new Error(`Could not load the sample ${name}: ${e.message}`));
    }
  });
}

ui.view.addEventListener('dragover', (e) => {
  e.preventDefault();
  ui.view.classList.add('drop');
});
ui.view.addEventListener('dragleave', () => ui.view.classList.remove('drop'));
ui.view.addEventListener('drop', async (e) => {
  e.preventDefault();
  ui.view.classList.remove('drop');
  const file = e.dataTransfer?.files?.[0];
  if (file) await openBytes(new Uint8Array(await file.arrayBuffer()), file.name);
});

// --- generation ---------------------------------------------------------------

function onProgress(p) {
  ui.progress.value = p.total > 0 ? p.done / p.total : 0;
  const level = p.level !== undefined && p.level !== null ? ` level ${p.level}` : '';
  ui.status.textContent = `${p.stage}${level}: ${p.step} / ${p.steps}`;
}

/** Forgets the output (a new input): its view, its column of the table, the downloads. */
function clearResult() {
  result = null;
  clearOutput();
  ui.faceCount.textContent = '';
  ui.vertexCount.textContent = '';
  ui.summary.hidden = true;
  ui.timings.replaceChildren();
  fillStats('output', null);
  ui.outputCaption.textContent = 'not generated yet';
  ui.downloadGlb.disabled = ui.downloadObj.disabled = true;
}

/** Shows a generated mesh and its statistics (`info`: meshInfo, or null when that failed). */
function showResult(r, info) {
  result = r;
  const faces = r.indices.length / 3;
  ui.faceCount.textContent = String(faces);
  ui.vertexCount.textContent = String(r.positions.length / 3);
  ui.summary.hidden = false;
  fillStats('output', info);
  ui.outputCaption.textContent = info
    ? `${faces} faces, ${info.manifold ? 'manifold' : 'not manifold'}, ${info.watertight ? 'watertight' : `${info.boundaryEdges} boundary edges`}`
    : `${faces} faces`;
  ui.timings.replaceChildren(
    ...Object.entries(r.stageSeconds).map(([stage, s]) => {
      const row = document.createElement('tr');
      row.innerHTML = `<th></th><td></td>`;
      row.firstChild.textContent = stage;
      row.lastChild.textContent = `${(s * 1000).toFixed(0)} ms`;
      return row;
    }),
  );
  ui.downloadGlb.disabled = ui.downloadObj.disabled = false;
  ui.result.hidden = false;
  showOutput(r);
}

ui.generate.addEventListener('click', async () => {
  if (!input) return;
  const source = input;
  clearError();
  running = new AbortController();
  const { signal } = running;
  updateButtons();
  ui.progress.value = 0;
  const started = performance.now();
  try {
    const r = await nexus.generate(source.points, source.normals, {
      faces: Number(ui.faces.value),
      seed: Number(ui.seed.value) || 0,
      depth: Number(ui.depth.value) || undefined,
      vertices: ui.vertices.value,
      selection: ui.selection.value || undefined,
      topologySamples: Number(ui.topologySamples.value) || undefined,
      decode: ui.decode.value === 'surface' ? 'surface' : 'threshold',
      facesPerEdge: ui.decode.value === 'manifold' ? 2 : undefined,
      onProgress,
      signal,
    });
    let info = null;
    try {
      info = await nexus.meshInfo(r);
    } catch (e) {
      showError(new Error(`Could not compute the statistics of the result: ${e.message}`));
    }
    // another input came while this one was generating: its result is not shown
    if (signal.aborted || input !== source) throw new AbortError();
    ui.progress.value = 1;
    ui.status.textContent = `Done in ${((performance.now() - started) / 1000).toFixed(1)} s`;
    showResult(r, info);
  } catch (e) {
    ui.progress.value = 0;
    if (e.name === 'AbortError') {
      ui.status.textContent = 'Cancelled';
    } else {
      ui.status.textContent = 'Failed';
      showError(e);
    }
  } finally {
    if (running?.signal === signal) running = null;
    updateButtons();
  }
});

ui.cancel.addEventListener('click', () => running?.abort());

// --- downloads ----------------------------------------------------------------

async function download(format) {
  if (!result) return;
  try {
    const bytes = await nexus.writeMesh({ positions: result.positions, indices: result.indices }, format);
    const blob = new Blob([bytes], { type: format === 'glb' ? 'model/gltf-binary' : 'text/plain' });
    const a = document.createElement('a');
    a.href = URL.createObjectURL(blob);
    a.download = `${(input?.name ?? 'mesh').replace(/\.[^.]+$/, '')}-nexus.${format}`;
    a.click();
    setTimeout(() => URL.revokeObjectURL(a.href), 10_000);
  } catch (e) {
    showError(e);
  }
}

ui.downloadGlb.addEventListener('click', () => download('glb'));
ui.downloadObj.addEventListener('click', () => download('obj'));
