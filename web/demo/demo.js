// The in-browser demo: plain ES modules, no build step. All work (reading
// files, sampling, generating, writing) runs in the nexus-web worker; this
// page only renders.
import * as THREE from 'three';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';
import { createWorker } from 'nexus-web/worker';
import { toBufferGeometry, toPointsGeometry } from 'nexus-web/three';

const params = new URLSearchParams(location.search);
const bundleUrl = new URL(params.get('bundle') ?? '../../models/nexus-tiny/', location.href);
/** Points sampled on an input mesh: `?points=N`, else 4096 or the bundle's
 * `dims.near_points` (the `near` input reads more points than the encoder). */
let samplePoints = Number(params.get('points') ?? 4096);

const $ = (id) => document.getElementById(id);
const ui = {
  file: document.querySelector('[data-testid=file-input]'),
  sample: $('sample'),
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
  faceCount: $('face-count'),
  vertexCount: $('vertex-count'),
  timings: $('timings'),
  downloadGlb: $('download-glb'),
  downloadObj: $('download-obj'),
  showPoints: $('show-points'),
  showWireframe: $('show-wireframe'),
  view: $('view'),
};

// --- the view ---------------------------------------------------------------

const renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
renderer.setPixelRatio(window.devicePixelRatio);
ui.view.appendChild(renderer.domElement);
const scene = new THREE.Scene();
scene.background = new THREE.Color(0x1b1d21);
const camera = new THREE.PerspectiveCamera(40, 1, 0.01, 100);
camera.position.set(2.2, 1.6, 2.8);
const controls = new OrbitControls(camera, renderer.domElement);
scene.add(new THREE.HemisphereLight(0xffffff, 0x404050, 1.6));
const sun = new THREE.DirectionalLight(0xffffff, 1.8);
sun.position.set(3, 5, 4);
scene.add(sun);

const group = new THREE.Group();
scene.add(group);
let pointsObject = null;
let meshObject = null;
let wireObject = null;

function resize() {
  const { clientWidth: w, clientHeight: h } = ui.view;
  renderer.setSize(w, h);
  camera.aspect = w / Math.max(h, 1);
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
    renderer.render(scene, camera);
  });
}
controls.addEventListener('change', render);
window.addEventListener('resize', () => {
  resize();
  render();
});
resize();
render();

function frame(geometry) {
  geometry.computeBoundingSphere();
  const { center, radius } = geometry.boundingSphere;
  controls.target.copy(center);
  const dir = camera.position.clone().sub(controls.target).normalize();
  camera.position.copy(center).addScaledVector(dir, radius * 3.2);
  camera.near = radius / 100;
  camera.far = radius * 100;
  camera.updateProjectionMatrix();
  controls.update();
  render();
}

function dispose(object) {
  if (!object) return;
  group.remove(object);
  object.geometry.dispose();
  object.material.dispose();
}

function showPoints(cloud) {
  dispose(pointsObject);
  const geometry = toPointsGeometry(cloud.points, cloud.normals);
  pointsObject = new THREE.Points(geometry, new THREE.PointsMaterial({ color: 0x6aa0ff, size: 0.012 * 2 }));
  pointsObject.visible = ui.showPoints.checked;
  group.add(pointsObject);
  frame(geometry);
}

function showMesh(mesh) {
  dispose(meshObject);
  dispose(wireObject);
  const geometry = toBufferGeometry(mesh, { flat: true });
  meshObject = new THREE.Mesh(
    geometry,
    new THREE.MeshStandardMaterial({
      color: 0xd9c7a0,
      flatShading: true,
      side: THREE.DoubleSide,
      polygonOffset: true,
      polygonOffsetFactor: 1,
      polygonOffsetUnits: 1,
    }),
  );
  wireObject = new THREE.LineSegments(
    new THREE.WireframeGeometry(geometry),
    new THREE.LineBasicMaterial({ color: 0x202020 }),
  );
  wireObject.visible = ui.showWireframe.checked;
  group.add(meshObject, wireObject);
  if (pointsObject) pointsObject.visible = false;
  ui.showPoints.checked = false;
  frame(geometry);
}

ui.showPoints.addEventListener('change', () => {
  if (pointsObject) pointsObject.visible = ui.showPoints.checked;
  render();
});
ui.showWireframe.addEventListener('change', () => {
  if (wireObject) wireObject.visible = ui.showWireframe.checked;
  render();
});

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
  const ext = name.split('.').pop().toLowerCase();
  const format = ['obj', 'ply', 'stl', 'glb', 'gltf'].includes(ext) ? ext : undefined;
  try {
    const mesh = await nexus.readMesh(bytes, format);
    let cloud;
    if (mesh.indices.length > 0) {
      cloud = await nexus.sampleSurface(mesh, samplePoints, Number(ui.seed.value) || 0);
    } else if (mesh.normals) {
      cloud = { points: mesh.positions, normals: mesh.normals };
    } else {
      throw new Error(`${name} is a point cloud without normals; the generator needs normals`);
    }
    input = { ...cloud, name };
    const faces = mesh.indices.length / 3;
    ui.inputInfo.textContent = `${name}: ${mesh.positions.length / 3} vertices, ${faces} faces; ${cloud.points.length / 3} points`;
    showPoints(cloud);
  } catch (e) {
    showError(new Error(`Could not open ${name}: ${e.message}`));
  }
  updateButtons();
}

ui.file.addEventListener('change', async () => {
  const file = ui.file.files?.[0];
  if (file) await openBytes(new Uint8Array(await file.arrayBuffer()), file.name);
});

ui.sample.addEventListener('click', async () => {
  try {
    const response = await fetch(new URL('samples/dolphin.ply', import.meta.url));
    if (!response.ok) throw new Error(`HTTP ${response.status}`);
    await openBytes(new Uint8Array(await response.arrayBuffer()), 'dolphin.ply');
  } catch (e) {
    showError(new Error(`Could not load the sample: ${e.message}`));
  }
});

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

function showResult(r) {
  result = r;
  const faces = r.indices.length / 3;
  ui.faceCount.textContent = String(faces);
  ui.vertexCount.textContent = String(r.positions.length / 3);
  ui.timings.replaceChildren(
    ...Object.entries(r.stageSeconds).map(([stage, s]) => {
      const row = document.createElement('tr');
      row.innerHTML = `<th></th><td></td>`;
      row.firstChild.textContent = stage;
      row.lastChild.textContent = `${(s * 1000).toFixed(0)} ms`;
      return row;
    }),
  );
  ui.result.hidden = false;
  showMesh(r);
}

ui.generate.addEventListener('click', async () => {
  if (!input) return;
  clearError();
  running = new AbortController();
  updateButtons();
  ui.progress.value = 0;
  const started = performance.now();
  try {
    const r = await nexus.generate(input.points, input.normals, {
      faces: Number(ui.faces.value),
      seed: Number(ui.seed.value) || 0,
      depth: Number(ui.depth.value) || undefined,
      vertices: ui.vertices.value,
      selection: ui.selection.value || undefined,
      topologySamples: Number(ui.topologySamples.value) || undefined,
      decode: ui.decode.value === 'surface' ? 'surface' : 'threshold',
      facesPerEdge: ui.decode.value === 'manifold' ? 2 : undefined,
      onProgress,
      signal: running.signal,
    });
    ui.progress.value = 1;
    ui.status.textContent = `Done in ${((performance.now() - started) / 1000).toFixed(1)} s`;
    showResult(r);
  } catch (e) {
    ui.progress.value = 0;
    if (e.name === 'AbortError') {
      ui.status.textContent = 'Cancelled';
    } else {
      ui.status.textContent = 'Failed';
      showError(e);
    }
  } finally {
    running = null;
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
