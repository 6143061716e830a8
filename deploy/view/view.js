// The web view's page logic. Everything drawn comes from the server: the model from /api/model
// (deploy/view_json.h), the URDF from /robot/urdf, the answers from /api/solve. The scene is the
// world frame W itself (z up, metres). The robot's pose is set joint by joint through urdf-loader,
// so the hand marker's drawn position is three.js's own forward kinematics of the answer, which the
// browser test (tests/view/view_browser_test.mjs) checks against the answer's hand_final.
import * as THREE from 'three';
import { OrbitControls } from 'three/examples/jsm/controls/OrbitControls.js';
import { TransformControls } from 'three/examples/jsm/controls/TransformControls.js';
import { STLLoader } from 'three/examples/jsm/loaders/STLLoader.js';
import { Line2 } from 'three/examples/jsm/lines/Line2.js';
import { LineGeometry } from 'three/examples/jsm/lines/LineGeometry.js';
import { LineMaterial } from 'three/examples/jsm/lines/LineMaterial.js';
import URDFLoader from 'urdf-loader';

// What the test and a curious user can read: state, the last answer, the drawn hand in W.
const view = { ready: false, animating: false, done: false, error: null, answer: null, step: -1, meshes: { loaded: 0, missing: 0 } };
window.poiseView = view;

const $ = (id) => document.getElementById(id);
const fmt = (x, d = 3) => Number(x).toFixed(d);

function setStatus(text, isError = false) {
  $('status').textContent = text;
  $('status').className = isError ? 'error' : '';
}

async function getJson(url, options) {
  const res = await fetch(url, options);
  const body = await res.json().catch(() => ({ error: `${url}: HTTP ${res.status}, body is not JSON` }));
  if (!res.ok) throw new Error(body.error || `${url}: HTTP ${res.status}`);
  return body;
}

// ---- scene ----
const container = $('scene');
const renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
renderer.setPixelRatio(window.devicePixelRatio);
container.appendChild(renderer.domElement);
const scene = new THREE.Scene();
view.scene = scene;
scene.background = new THREE.Color(0xeef1f4);
const camera = new THREE.PerspectiveCamera(40, 1, 0.01, 50);
camera.up.set(0, 0, 1);
const orbit = new OrbitControls(camera, renderer.domElement);
scene.add(new THREE.HemisphereLight(0xffffff, 0x667788, 2.2));
const sun = new THREE.DirectionalLight(0xffffff, 1.5);
sun.position.set(1, -1.5, 3);
scene.add(sun);

// Ground marks are drawn over everything (no depth test): the support polygon, the soles, the ZMP
// and the CoM lie under the feet, whose boxes would hide them. Later render orders draw on top.
const ON_TOP = { polygon: 10, outline: 11, path: 12, zmp: 13, com: 14 };
const fatLineMaterials = [];  // their line width is in pixels: they need the canvas size

function resize() {
  const w = container.clientWidth, h = container.clientHeight;
  renderer.setSize(w, h);
  for (const m of fatLineMaterials) m.resolution.set(w, h);
  camera.aspect = w / Math.max(h, 1);
  camera.updateProjectionMatrix();
}
window.addEventListener('resize', resize);

function matrixFromRows(rows) {
  const m = new THREE.Matrix4();
  m.set(...rows);
  return m;
}

// A closed outline on the ground, `widthPx` pixels wide (WebGL draws plain lines 1 px wide).
function fatLoop(points2d, z, color, widthPx, renderOrder) {
  const geometry = new LineGeometry();
  geometry.setPositions([...points2d, points2d[0]].flatMap(([x, y]) => [x, y, z]));
  const material = new LineMaterial({ color, linewidth: widthPx, depthTest: false, depthWrite: false, transparent: true });
  material.resolution.set(container.clientWidth, container.clientHeight);
  fatLineMaterials.push(material);
  const line = new Line2(geometry, material);
  line.computeLineDistances();
  line.renderOrder = renderOrder;
  line.frustumCulled = false;  // always in view; spares three.js a bounding sphere of a flat loop
  return line;
}

// The support polygon filled and outlined, over the feet.
function supportPolygon(points2d) {
  const shape = new THREE.Shape(points2d.map(([x, y]) => new THREE.Vector2(x, y)));
  const fill = new THREE.Mesh(new THREE.ShapeGeometry(shape), new THREE.MeshBasicMaterial({
    color: 0x1b9e3a, transparent: true, opacity: 0.3, depthTest: false, depthWrite: false, side: THREE.DoubleSide }));
  fill.position.z = 0.001;
  fill.renderOrder = ON_TOP.polygon;
  const group = new THREE.Group();
  group.add(fill, fatLoop(points2d, 0.001, 0x13802e, 3, ON_TOP.outline));
  return group;
}

function capsuleMesh(a, b, radius, material) {
  const va = new THREE.Vector3(...a), vb = new THREE.Vector3(...b);
  const axis = vb.clone().sub(va);
  const length = axis.length();
  const mesh = new THREE.Mesh(new THREE.CapsuleGeometry(radius, length, 4, 12), material);
  mesh.position.copy(va.clone().add(vb).multiplyScalar(0.5));
  if (length > 1e-9) mesh.quaternion.setFromUnitVectors(new THREE.Vector3(0, 1, 0), axis.normalize());
  return mesh;
}

// ---- model ----
let model = null, robot = null;
const handMarkers = {};  // hand name -> sphere attached to the hand link at p_L_tip
// The ZMP is a ring around the CoM dot: at rest they coincide, and a disc under the dot was hidden.
const ZMP_RING = { inner: 0.011, outer: 0.022 }, COM_RADIUS = 0.007;
const onTopMaterial = (color) => new THREE.MeshBasicMaterial({ color, depthTest: false, depthWrite: false, transparent: true, side: THREE.DoubleSide });
const zmpMarker = new THREE.Mesh(new THREE.RingGeometry(ZMP_RING.inner, ZMP_RING.outer, 48), onTopMaterial(0x1b9e3a));
zmpMarker.renderOrder = ON_TOP.zmp;
const comMarker = new THREE.Mesh(new THREE.CircleGeometry(COM_RADIUS, 32), onTopMaterial(0x2255cc));
comMarker.renderOrder = ON_TOP.com;
const goalMarker = new THREE.Mesh(new THREE.SphereGeometry(0.012, 20, 14), new THREE.MeshStandardMaterial({ color: 0xf2c300 }));
let handPath = null, zmpPath = null;

function loadMeshCb(path, manager, material, done) {
  // Most shipped robots come without their mesh files: a missing mesh is counted, not an error
  // (the config's capsules are drawn for every link anyway).
  if (!model.mesh_files[path] || !/\.stl$/i.test(path)) { view.meshes.missing++; done(null); return; }
  fetch(path).then(async (res) => {
    if (!res.ok) { view.meshes.missing++; done(null); return; }
    const geometry = new STLLoader().parse(await res.arrayBuffer());
    view.meshes.loaded++;
    done(new THREE.Mesh(geometry, material || new THREE.MeshPhongMaterial()));
  }).catch(() => { view.meshes.missing++; done(null); });
}

function showModelInfo() {
  const s = model.served;
  $('robot-name').textContent = `${model.robot} (${model.fingerprint})`;
  const hands = model.hands.map((h) => `${h.name}: ${h.link}, reach ${fmt(s.reach_radius[h.name] || 0, 2)} m`).join('<br>');
  $('model-info').innerHTML =
    `${model.dof} movable joints, ${model.actuated_joints.length} actuated; ${fmt(model.total_mass, 2)} kg; ` +
    `${model.capsules.length} capsules; ${model.soles.length} soles<br>` +
    `hands: ${hands}<br>` +
    `served policy: ${s.policy_version ? `v${s.policy_version} (${s.policy_preset}, ${s.policy_hand} hand)` : 'none (refinement only)'}<br>` +
    `control period ${fmt(s.control_period_s * 1000, 0)} ms, at most ${fmt(s.action_bound, 3)} rad per period<br>` +
    `<span id="mesh-info"></span>`;
  const byName = Object.fromEntries(model.joints.map((j) => [j.name, j]));
  $('joints').innerHTML = model.actuated_joints.map((n) =>
    `<tr><td>${n}</td><td>[${fmt(byName[n].lower, 2)}, ${fmt(byName[n].upper, 2)}]</td><td id="q-${n}">${fmt(byName[n].nominal, 3)}</td></tr>`).join('');
  $('hand').innerHTML = model.hands.map((h) => `<option>${h.name}</option>`).join('');
  updateRoutes();
}

// Route "policy" needs a policy for the hand: on a `--policy none` server it would answer
// NOT_REACHED in 0 steps, so the choice is disabled and says why.
function updateRoutes() {
  const hand = $('hand').value;
  const served = !!(model.served.has_policy || {})[hand];
  const option = $('route').querySelector('option[value=policy]');
  option.disabled = !served;
  option.textContent = served ? 'policy stage only (hands over at 5 cm)' : `policy stage only: no policy served for the ${hand} hand`;
  if (!served && $('route').value === 'policy') $('route').value = 'service';
}

async function loadModel() {
  setStatus('loading: the robot model ...');
  model = await getJson('/api/model');
  setStatus(`loading: ${model.robot}'s URDF ...`);
  const urdfRes = await fetch('/robot/urdf');
  if (!urdfRes.ok) throw new Error(`/robot/urdf: HTTP ${urdfRes.status}`);
  const urdfText = await urdfRes.text();
  const loader = new URDFLoader();
  loader.packages = (pkg) => `/robot/mesh/${pkg}`;
  loader.loadMeshCb = loadMeshCb;
  robot = loader.parse(urdfText);
  robot.traverse((o) => {
    if (o.isMesh) { o.material = new THREE.MeshStandardMaterial({ color: 0x8a8f99, transparent: true, opacity: 0.55 }); }
  });
  // The URDF root sits where the model puts it in W (both soles on the ground, the base sole at the origin).
  const rootGroup = new THREE.Group();
  rootGroup.matrixAutoUpdate = false;
  rootGroup.matrix.copy(matrixFromRows(model.X_W_root));
  rootGroup.add(robot);
  scene.add(rootGroup);

  const capsuleMaterial = new THREE.MeshStandardMaterial({ color: 0x3d7fc1, transparent: true, opacity: 0.35 });
  for (const c of model.capsules) robot.links[c.link].add(capsuleMesh(c.a_L, c.b_L, c.radius, capsuleMaterial));
  for (const h of model.hands) {
    const marker = new THREE.Mesh(new THREE.SphereGeometry(0.01, 16, 12), new THREE.MeshStandardMaterial({ color: 0xd43d3d }));
    marker.position.set(...h.p_L_tip);
    robot.links[h.link].add(marker);
    handMarkers[h.name] = marker;
  }
  setJoints(model.q_nominal);

  scene.add(supportPolygon(model.support_polygon_W));
  for (const sole of model.soles) {
    // Corners in order around their centre, so the outline is the rectangle.
    const cx = sole.corners_W.reduce((a, c) => a + c[0], 0) / 4, cy = sole.corners_W.reduce((a, c) => a + c[1], 0) / 4;
    const around = [...sole.corners_W].sort((p, q) => Math.atan2(p[1] - cy, p[0] - cx) - Math.atan2(q[1] - cy, q[0] - cx));
    scene.add(fatLoop(around.map((c) => [c[0], c[1]]), 0.0015, 0x555555, 1.5, ON_TOP.outline));
  }
  const grid = new THREE.GridHelper(2, 40, 0xbbbbbb, 0xdddddd);
  grid.rotation.x = Math.PI / 2;
  scene.add(grid, zmpMarker, comMarker, goalMarker);
  showRest();

  // Camera: the whole robot in view, from the front-left (x is forward in W).
  scene.updateMatrixWorld(true);
  const box = new THREE.Box3().setFromObject(rootGroup);
  const centre = box.getCenter(new THREE.Vector3()), size = box.getSize(new THREE.Vector3());
  const d = 0.75 * Math.max(size.z, size.y, 0.3) / Math.tan(THREE.MathUtils.degToRad(camera.fov / 2));
  camera.position.set(centre.x + d * 0.8, centre.y + d * 0.5, centre.z + d * 0.3);
  orbit.target.copy(centre);
  orbit.update();

  const transform = new TransformControls(camera, renderer.domElement);
  transform.attach(goalMarker);
  transform.setSize(0.6);
  transform.addEventListener('dragging-changed', (e) => {
    orbit.enabled = !e.value;
    if (!e.value) solve();
  });
  transform.addEventListener('objectChange', () => writeGoalInputs(goalMarker.position));
  scene.add(transform.getHelper());

  showModelInfo();
  const hand = model.hands[0];
  const g = hand.p_W_nominal;  // a first goal a little in front of the hand's nominal position
  setGoal([g[0] + 0.04, g[1], g[2] + 0.03]);
  setStatus('ready: drag the yellow goal, type one or ask for a random one; Solve asks the IK service');
}

// The nominal pose, with its ZMP and CoM (at rest: the CoM's projection): every answer starts here.
function showRest() {
  setJoints(model.q_nominal);
  const com = model.com_W_nominal;
  zmpMarker.position.set(com[0], com[1], 0.002);
  zmpMarker.material.color.set(0x1b9e3a);
  comMarker.position.set(com[0], com[1], 0.003);
}

// Nothing of a previous answer stays drawn once a new one is asked for or an error came instead.
function clearAnswer() {
  view.answer = null;
  view.step = -1;
  if (handPath) scene.remove(handPath);
  if (zmpPath) scene.remove(zmpPath);
  handPath = zmpPath = null;
  drawMarginPlot([], -1);
  showRest();
}

function setJoints(q) {
  for (const [name, value] of Object.entries(q)) {
    if (robot.joints[name]) robot.setJointValue(name, value);
    const cell = document.getElementById(`q-${name}`);
    if (cell) cell.textContent = fmt(value, 3);
  }
  robot.updateMatrixWorld(true);
}

function writeGoalInputs(p) {
  $('goal-x').value = fmt(p.x); $('goal-y').value = fmt(p.y); $('goal-z').value = fmt(p.z);
}

function setGoal(g) {
  goalMarker.position.set(...g);
  writeGoalInputs(goalMarker.position);
}

function readGoal() {
  const g = ['x', 'y', 'z'].map((k) => Number($(`goal-${k}`).value));
  if (g.some((v) => !Number.isFinite(v))) throw new Error('goal: x, y and z must be numbers (m, frame W)');
  return g;
}

// ---- the answer ----
function drawMarginPlot(steps, upTo) {
  const canvas = $('margin'), ctx = canvas.getContext('2d');
  const w = canvas.width, h = canvas.height;
  ctx.clearRect(0, 0, w, h);
  if (!steps.length) return;
  const mm = steps.map((s) => s.margin * 1000);
  const hi = Math.max(...mm, 1), lo = Math.min(...mm, 0);
  const x = (i) => 30 + (w - 36) * (steps.length > 1 ? i / (steps.length - 1) : 0);
  const y = (v) => h - 14 - (h - 24) * (v - lo) / (hi - lo || 1);
  ctx.strokeStyle = '#c33'; ctx.beginPath(); ctx.moveTo(30, y(0)); ctx.lineTo(w - 6, y(0)); ctx.stroke();
  ctx.strokeStyle = '#1b9e3a'; ctx.lineWidth = 2; ctx.beginPath();
  mm.forEach((v, i) => (i ? ctx.lineTo(x(i), y(v)) : ctx.moveTo(x(i), y(v))));
  ctx.stroke(); ctx.lineWidth = 1;
  ctx.fillStyle = '#222'; ctx.font = '10px sans-serif';
  ctx.fillText(fmt(hi, 0), 2, y(hi) + 4); ctx.fillText(fmt(lo, 0), 2, y(lo)); ctx.fillText('step', w - 30, h - 2);
  if (upTo >= 0) { ctx.strokeStyle = '#888'; ctx.beginPath(); ctx.moveTo(x(upTo), 4); ctx.lineTo(x(upTo), h - 14); ctx.stroke(); }
}

function showStep(answer, i) {
  const s = answer.steps[i];
  setJoints(s.q);
  zmpMarker.position.set(s.zmp_W[0], s.zmp_W[1], 0.002);
  zmpMarker.material.color.set(s.margin > 0 ? 0x1b9e3a : 0xcc2222);
  comMarker.position.set(s.com_W[0], s.com_W[1], 0.003);
  view.step = i;
  drawMarginPlot(answer.steps, i);
  setStatus(`${answer.status}  step ${i + 1}/${answer.steps.length}  margin ${fmt(s.margin * 1000, 1)} mm  ` +
            `clearance ${fmt(s.clearance * 1000, 1)} mm`);
}

function replacePaths(answer) {
  if (handPath) scene.remove(handPath);
  if (zmpPath) scene.remove(zmpPath);
  handPath = new THREE.Line(new THREE.BufferGeometry().setFromPoints(answer.steps.map((s) => new THREE.Vector3(...s.hand_W))),
                            new THREE.LineBasicMaterial({ color: 0xd43d3d }));
  zmpPath = new THREE.Line(new THREE.BufferGeometry().setFromPoints(answer.steps.map((s) => new THREE.Vector3(s.zmp_W[0], s.zmp_W[1], 0.0015))),
                           new THREE.LineBasicMaterial({ color: 0x0b5e1f, depthTest: false, depthWrite: false, transparent: true }));
  zmpPath.renderOrder = ON_TOP.path;
  scene.add(handPath, zmpPath);
}

function animate(answer) {
  const period = model.served.control_period_s * 1000 / Number($('speed').value || 1);
  view.animating = true;
  const t0 = performance.now();
  return new Promise((resolve) => {
    const tick = () => {
      const i = Math.min(answer.steps.length - 1, Math.floor((performance.now() - t0) / period));
      if (i !== view.step) showStep(answer, i);
      if (i < answer.steps.length - 1) requestAnimationFrame(tick);
      else resolve();
    };
    tick();
  });
}

async function solve() {
  if (!view.ready) { setStatus('still loading: solve once the robot is drawn', true); return; }
  view.done = false; view.error = null;
  clearAnswer();
  try {
    const goal = readGoal();
    setGoal(goal);
    const body = { hand: $('hand').value, goal, route: $('route').value, tolerance: Number($('tolerance').value) / 1000 };
    setStatus('solving ...');
    const answer = await getJson('/api/solve', { method: 'POST', headers: { 'Content-Type': 'application/json' }, body: JSON.stringify(body) });
    view.answer = answer;
    if (!answer.steps.length) throw new Error('answer: no trajectory');
    replacePaths(answer);
    await animate(answer);
    const hand = view.drawnHand();
    setStatus(`${answer.status}  error ${fmt(answer.final_error * 1000, 3)} mm in ${answer.steps.length - 1} steps ` +
              `(policy ${answer.policy_steps}, refinement ${answer.refine_steps})\n` +
              `min ZMP margin ${fmt(answer.min_stability_margin * 1000, 1)} mm, min clearance ${fmt(answer.min_collision_distance * 1000, 1)} mm\n` +
              `hand drawn at ${hand.map((v) => fmt(v, 4)).join(', ')} m` + (answer.message ? `\n${answer.message}` : ''));
  } catch (e) {
    clearAnswer();
    view.error = e.message;
    setStatus(e.message, true);
  }
  view.animating = false;
  view.done = true;
}

view.drawnHand = (name) => {
  const marker = handMarkers[name || (view.answer ? view.answer.hand : model.hands[0].name)];
  const p = marker.getWorldPosition(new THREE.Vector3());
  return [p.x, p.y, p.z];
};
view.drawnZmp = () => [zmpMarker.position.x, zmpMarker.position.y];
view.drawnPaths = () => ({ hand: !!handPath, zmp: !!zmpPath });
// The colour drawn at a point of W (RGBA, 0-255), for the browser test: renders a frame, reads one pixel.
view.pixelAt = (p) => {
  const v = new THREE.Vector3(...p).project(camera);
  const canvas = renderer.domElement;
  const x = Math.round((v.x + 1) / 2 * canvas.width), y = Math.round((1 - v.y) / 2 * canvas.height);
  renderer.render(scene, camera);
  const gl = renderer.getContext(), px = new Uint8Array(4);
  gl.readPixels(x, canvas.height - 1 - y, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, px);
  return [...px];
};
view.marks = { zmpRing: ZMP_RING, comRadius: COM_RADIUS };

let goalSeed = 0;
async function randomGoal() {
  try {
    goalSeed += 1;
    const g = await getJson(`/api/goal?hand=${encodeURIComponent($('hand').value)}&seed=${goalSeed}`);
    setGoal(g.goal);
    setStatus(`goal: the ${g.hand} hand of a random stable posture (seed ${g.seed})`);
  } catch (e) {
    setStatus(e.message, true);
  }
}

$('solve').addEventListener('click', solve);
$('hand').addEventListener('change', () => updateRoutes());
$('random-goal').addEventListener('click', randomGoal);
resize();
renderer.setAnimationLoop(() => {
  const info = document.getElementById('mesh-info');
  if (info) info.textContent = `URDF visuals: ${view.meshes.loaded} meshes loaded, ${view.meshes.missing} mesh files not shipped (capsules shown)`;
  renderer.render(scene, camera);
});
loadModel().then(() => { view.ready = true; }).catch((e) => { view.error = e.message; setStatus(e.message, true); });
