// orthoblend studio: the page. Every edit is an `orthoblend edit` operation sent to the server,
// which applies it (and the propagation) with the library and answers with the session; the
// page draws the face from the asset's own morph targets with WebGL2.
'use strict';

const token = document.querySelector('meta[name=token]').content;
const $ = (id) => document.getElementById(id);

// ---- The server's API -------------------------------------------------------------------

function url(path, params = {}) {
  const u = new URL(path, location.origin);
  u.searchParams.set('token', token);
  for (const [k, v] of Object.entries(params)) u.searchParams.set(k, v);
  return u;
}

async function reply(r) {
  if (r.ok) return r;
  let msg = r.statusText;
  try { msg = (await r.json()).error || msg; } catch (_) { /* not JSON */ }
  const e = new Error(msg);
  e.status = r.status;
  throw e;
}

const getJson = async (path, params) => (await reply(await fetch(url(path, params)))).json();
const getBytes = async (path) => (await reply(await fetch(url(path)))).arrayBuffer();
const post = async (path, body = {}) =>
  (await reply(await fetch(url(path), {
    method: 'POST', headers: { 'Content-Type': 'application/json' }, body: JSON.stringify(body),
  }))).json();

// ---- Session state ----------------------------------------------------------------------

const S = {
  info: null, view: null, mesh: null,
  weights: null, original: null, // frames x targets, sigmas
  keys: null, // keys of the selected region's curves
  frame: 0, time: 0, playing: false, speed: 1,
  selected: -1, active: 0, // selected region, active curve within it
  range: null, // [t0, t1] seconds
  selKey: null, // { name, time }
  latencies: [], shown: [], // edits (their start times) waiting for the frame that shows them
  dirty: true, curvesDirty: true, ready: false, lockedKey: '', refreshing: 0,
};

function status(text, error = false) {
  $('status').textContent = text;
  $('status').classList.toggle('error', error);
}

const fmt = (x) => String(Math.round(x * 1e4) / 1e4);
const frameTime = (f) => f / S.info.rate;
const width = () => S.info.names.length;
const weightAt = (arr, f, c) => arr[f * width() + c];

function quote(a) {
  return /^[\w@.,=:\/+-]+$/.test(a) ? a : `'${a.replace(/'/g, `'\\''`)}'`;
}

function showCommand() {
  const out = $('save-path').value || 'EDITED.glb';
  const args = ['orthoblend', 'edit', S.info.input, '-o', out, ...S.view.command];
  $('command').textContent = args.map(quote).join(' ');
}

// ---- Edits --------------------------------------------------------------------------------

let gestureCounter = Date.now();
const newGesture = () => ++gestureCounter;

// One request in flight; the newest pending operation waits for it (older ones are dropped,
// which is right for the steps of one gesture).
let inFlight = false;
let pending = null;

function sendOp(kind, spec, gesture = null, started = performance.now()) {
  pending = { kind, spec, gesture, started };
  if (!inFlight) pump();
}

async function pump() {
  if (!pending) return;
  const op = pending;
  pending = null;
  inFlight = true;
  try {
    const frame = S.frame;
    const view = await post('/api/op', { kind: op.kind, spec: op.spec, gesture: op.gesture, frame });
    // The edited frame is drawn at once; the whole take follows.
    if (S.weights) S.weights.set(view.frame_weights, frame * width());
    S.dirty = true;
    S.shown.push(op.started);
    status(`${op.kind} ${op.spec}`);
    refresh(view);
  } catch (e) {
    status(e.message, true);
  } finally {
    inFlight = false;
    if (pending) pump();
  }
}

async function change(path, body) {
  S.refreshing++;
  try {
    await refresh(await post(path, body));
  } catch (e) {
    status(e.message, true);
  } finally {
    S.refreshing--;
  }
}

// The session changed: fetch the new weights and the selected region's keys.
// The session changed: show its state, then fetch its weights and the selected region's keys
// (dropped if a newer change came meanwhile).
async function refresh(view) {
  S.view = view;
  $('undo').disabled = !view.can_undo;
  $('redo').disabled = !view.can_redo;
  $('propagate').checked = view.settings.propagate;
  $('estimator').value = view.settings.estimator;
  for (const li of $('regions').children) {
    const locked = view.settings.locked.includes(li.dataset.name);
    li.classList.toggle('locked', locked);
    li.querySelector('input').checked = locked;
  }
  showCommand();
  const lockedKey = view.settings.locked.join(',');
  if (lockedKey !== S.lockedKey) { S.lockedKey = lockedKey; updateColors(); }
  S.refreshing++;
  try {
    const [weights, keys] = await Promise.all([getBytes('/api/weights'), fetchKeys()]);
    if (S.view.version !== view.version) return;
    S.weights = new Float32Array(weights);
    S.keys = keys;
    S.dirty = true;
    S.curvesDirty = true;
    updateSliders();
  } finally {
    S.refreshing--;
  }
}

async function fetchKeys() {
  if (S.selected < 0) return null;
  const names = S.info.regions[S.selected].blendshapes.filter((b) => b[1] !== null).map((b) => b[0]);
  const keys = await getJson('/api/keys', { names: names.join(',') });
  keys.names = names;
  return keys;
}

async function loadKeys() {
  S.keys = await fetchKeys();
}

// The key at frame `f`'s time, when the track has one (its exact stored time).
function keyAtFrame(f) {
  if (!S.keys) return null;
  const t = frameTime(f);
  const times = S.keys.times;
  let lo = 0, hi = times.length;
  while (lo < hi) { const m = (lo + hi) >> 1; if (times[m] < t - 1e-6) lo = m + 1; else hi = m; }
  return lo < times.length && Math.abs(times[lo] - t) <= 1e-6 ? times[lo] : null;
}

// ---- Regions and sliders ------------------------------------------------------------------

function buildRegions() {
  const ul = $('regions');
  S.info.regions.forEach((r, i) => {
    const li = document.createElement('li');
    li.dataset.name = r.name;
    const lock = document.createElement('input');
    lock.type = 'checkbox';
    lock.title = `lock ${r.name}`;
    lock.setAttribute('aria-label', `lock ${r.name}`);
    lock.addEventListener('click', (e) => e.stopPropagation());
    lock.addEventListener('change', () => {
      const locked = new Set(S.view.settings.locked);
      if (lock.checked) locked.add(r.name); else locked.delete(r.name);
      const order = S.info.regions.map((x) => x.name).filter((n) => locked.has(n));
      change('/api/settings', { ...S.view.settings, locked: order });
    });
    const name = document.createElement('span');
    name.className = 'name';
    name.textContent = r.name;
    li.append(lock, name);
    li.addEventListener('click', () => select(i));
    ul.append(li);
  });
}

async function select(i) {
  S.selected = i;
  S.active = 0;
  S.selKey = null;
  for (const [j, li] of [...$('regions').children].entries()) li.classList.toggle('selected', j === i);
  await loadKeys();
  buildSliders();
  buildLegend();
  updateColors();
  S.dirty = true;
  S.curvesDirty = true;
}

function buildSliders() {
  const box = $('sliders');
  box.replaceChildren();
  if (S.selected < 0) return;
  const r = S.info.regions[S.selected];
  $('sliders-title').textContent = r.name;
  $('sliders-hint').textContent = 'Drag to edit this frame (or offset the selected range); the blue tick is the captured value.';
  for (const [name, target] of r.blendshapes) {
    const div = document.createElement('div');
    div.className = 'slider';
    div.dataset.name = name;
    const top = document.createElement('div');
    top.className = 'top';
    const label = document.createElement('span');
    label.textContent = name;
    const value = document.createElement('span');
    value.className = 'value';
    top.append(label, value);
    const track = document.createElement('div');
    track.className = 'track';
    const input = document.createElement('input');
    input.type = 'range';
    input.min = -4; input.max = 4; input.step = 0.01;
    input.setAttribute('aria-label', name);
    const tick = document.createElement('div');
    tick.className = 'captured';
    track.append(input, tick);
    div.append(top, track);
    box.append(div);
    if (target === null) { div.classList.add('disabled'); input.disabled = true; continue; }
    let gesture = null, start = 0;
    input.addEventListener('input', () => {
      const t0 = performance.now();
      if (gesture === null) { gesture = newGesture(); start = weightAt(S.weights, S.frame, target); input.dataset.active = '1'; }
      const v = Number(input.value);
      value.textContent = fmt(v);
      if (S.range) {
        sendOp('offset', `${name}=${fmt(v - start)}@${S.range[0]}..${S.range[1]}`, gesture, t0);
      } else {
        const kt = keyAtFrame(S.frame);
        if (kt !== null) sendOp('set', `${name}=${fmt(v)}@${kt}..${kt}`, gesture, t0);
        else sendOp('key', `${name}@${frameTime(S.frame)}=${fmt(v)}`, gesture, t0);
      }
    });
    input.addEventListener('change', () => { gesture = null; delete input.dataset.active; });
  }
  updateSliders();
}

function updateSliders() {
  if (S.selected < 0 || !S.weights) return;
  for (const div of $('sliders').children) {
    const target = S.info.names.indexOf(div.dataset.name);
    if (target < 0) continue;
    const v = weightAt(S.weights, S.frame, target);
    const input = div.querySelector('input');
    if (!input.dataset.active) input.value = v;
    div.querySelector('.value').textContent = fmt(v);
    const c = Math.max(-4, Math.min(4, weightAt(S.original, S.frame, target)));
    div.querySelector('.captured').style.left = `calc(${((c + 4) / 8) * 100}% - 1px)`;
  }
}

// ---- The viewport (WebGL2) ----------------------------------------------------------------

const gl = $('viewport').getContext('webgl2', { antialias: false, preserveDrawingBuffer: false });
const V = { yaw: 0, pitch: 0.1, distance: 1, center: [0, 0, 0], radius: 1, headMotion: true };

function shader(type, src) {
  const s = gl.createShader(type);
  gl.shaderSource(s, src);
  gl.compileShader(s);
  if (!gl.getShaderParameter(s, gl.COMPILE_STATUS)) throw new Error(gl.getShaderInfoLog(s));
  return s;
}

function program(vs, fs) {
  const p = gl.createProgram();
  gl.attachShader(p, shader(gl.VERTEX_SHADER, vs));
  gl.attachShader(p, shader(gl.FRAGMENT_SHADER, fs));
  gl.linkProgram(p);
  if (!gl.getProgramParameter(p, gl.LINK_STATUS)) throw new Error(gl.getProgramInfoLog(p));
  return p;
}

const FACE_VS = `#version 300 es
layout(location = 0) in vec3 a_pos;
layout(location = 1) in vec3 a_nrm;
layout(location = 2) in vec3 a_col;
uniform mat4 u_viewproj, u_model;
out vec3 v_nrm; out vec3 v_col; out vec3 v_pos;
void main() {
  vec4 p = u_model * vec4(a_pos, 1.0);
  v_pos = p.xyz;
  v_nrm = mat3(u_model) * a_nrm;
  v_col = a_col;
  gl_Position = u_viewproj * p;
}`;
const FACE_FS = `#version 300 es
precision highp float;
in vec3 v_nrm; in vec3 v_col; in vec3 v_pos;
uniform vec3 u_eye;
out vec4 color;
void main() {
  vec3 n = normalize(v_nrm);
  vec3 l = normalize(u_eye - v_pos);
  float d = abs(dot(n, l));
  color = vec4(v_col * (0.25 + 0.75 * d), 1.0);
}`;
const POINT_VS = `#version 300 es
layout(location = 0) in vec3 a_pos;
uniform mat4 u_viewproj, u_model;
uniform float u_size;
void main() { gl_Position = u_viewproj * u_model * vec4(a_pos, 1.0); gl_PointSize = u_size; }`;
const POINT_FS = `#version 300 es
precision highp float;
uniform vec3 u_color;
out vec4 color;
void main() {
  vec2 c = gl_PointCoord - 0.5;
  if (dot(c, c) > 0.25) discard;
  color = vec4(u_color, 1.0);
}`;

const G = {};

function setupGl() {
  G.face = program(FACE_VS, FACE_FS);
  G.points = program(POINT_VS, POINT_FS);
  const buf = (target, data, usage) => {
    const b = gl.createBuffer();
    gl.bindBuffer(target, b);
    gl.bufferData(target, data, usage);
    return b;
  };
  const m = S.mesh;
  G.faceVao = gl.createVertexArray();
  gl.bindVertexArray(G.faceVao);
  G.pos = buf(gl.ARRAY_BUFFER, m.positions, gl.DYNAMIC_DRAW);
  gl.enableVertexAttribArray(0); gl.vertexAttribPointer(0, 3, gl.FLOAT, false, 0, 0);
  G.nrm = buf(gl.ARRAY_BUFFER, m.normals, gl.DYNAMIC_DRAW);
  gl.enableVertexAttribArray(1); gl.vertexAttribPointer(1, 3, gl.FLOAT, false, 0, 0);
  G.col = buf(gl.ARRAY_BUFFER, new Float32Array(m.vertices * 3), gl.DYNAMIC_DRAW);
  gl.enableVertexAttribArray(2); gl.vertexAttribPointer(2, 3, gl.FLOAT, false, 0, 0);
  buf(gl.ELEMENT_ARRAY_BUFFER, new Uint32Array(m.triangles.buffer, m.triangles.byteOffset, m.triangles.length), gl.STATIC_DRAW);
  G.markerVao = gl.createVertexArray();
  gl.bindVertexArray(G.markerVao);
  G.mpos = buf(gl.ARRAY_BUFFER, new Float32Array(Math.max(3, m.markers * 3)), gl.DYNAMIC_DRAW);
  gl.enableVertexAttribArray(0); gl.vertexAttribPointer(0, 3, gl.FLOAT, false, 0, 0);
  G.capturedVao = gl.createVertexArray();
  gl.bindVertexArray(G.capturedVao);
  G.cpos = buf(gl.ARRAY_BUFFER, new Float32Array(Math.max(3, m.markers * 3)), gl.DYNAMIC_DRAW);
  gl.enableVertexAttribArray(0); gl.vertexAttribPointer(0, 3, gl.FLOAT, false, 0, 0);
  gl.bindVertexArray(null);
  gl.enable(gl.DEPTH_TEST);
}

// The mesh arrays from /api/mesh, cut by the layout /api/info gives.
function parseMesh(buffer) {
  const ints = new Set(['triangles', 'weld', 'vertex_regions', 'marker_regions']);
  const parts = {};
  let at = 0;
  for (const [name, words] of S.info.mesh_layout) {
    parts[name] = ints.has(name) ? new Int32Array(buffer, at * 4, words) : new Float32Array(buffer, at * 4, words);
    at += words;
  }
  const v = S.info.vertices, t = width(), m = S.info.markers;
  const mesh = { ...parts, vertices: v, targets: [], markerTargets: [], markers: m };
  for (let i = 0; i < t; i++) mesh.targets.push(parts.targets.subarray(i * v * 3, (i + 1) * v * 3));
  for (let i = 0; i < t && m > 0; i++) mesh.markerTargets.push(parts.marker_targets.subarray(i * m * 3, (i + 1) * m * 3));
  mesh.positions = new Float32Array(v * 3);
  mesh.normals = new Float32Array(v * 3);
  mesh.markerPositions = new Float32Array(m * 3);
  mesh.capturedPositions = new Float32Array(m * 3);
  // Bounds of the rest face, for the camera.
  const lo = [Infinity, Infinity, Infinity], hi = [-Infinity, -Infinity, -Infinity];
  for (let i = 0; i < v * 3; i++) { lo[i % 3] = Math.min(lo[i % 3], parts.mean[i]); hi[i % 3] = Math.max(hi[i % 3], parts.mean[i]); }
  V.center = lo.map((x, i) => (x + hi[i]) / 2);
  V.radius = Math.hypot(hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]) / 2 || 1;
  V.distance = V.radius * 3.2;
  return mesh;
}

function morph(out, base, targets, w) {
  out.set(base);
  for (let t = 0; t < targets.length; t++) {
    const k = w[t];
    if (Math.abs(k) < 1e-6) continue;
    const d = targets[t];
    for (let i = 0; i < out.length; i++) out[i] += k * d[i];
  }
}

function frameWeights(arr, f) {
  return arr.subarray(f * width(), (f + 1) * width());
}

function pose() {
  const m = S.mesh;
  morph(m.positions, m.mean, m.targets, frameWeights(S.weights, S.frame));
  // Smooth normals over vertices that share a rest position (UV seams).
  const n = m.normals, p = m.positions, tri = m.triangles, weld = m.weld;
  n.fill(0);
  for (let i = 0; i < tri.length; i += 3) {
    const a = weld[tri[i]] * 3, b = weld[tri[i + 1]] * 3, c = weld[tri[i + 2]] * 3;
    const ux = p[b] - p[a], uy = p[b + 1] - p[a + 1], uz = p[b + 2] - p[a + 2];
    const vx = p[c] - p[a], vy = p[c + 1] - p[a + 1], vz = p[c + 2] - p[a + 2];
    const nx = uy * vz - uz * vy, ny = uz * vx - ux * vz, nz = ux * vy - uy * vx;
    for (const j of [a, b, c]) { n[j] += nx; n[j + 1] += ny; n[j + 2] += nz; }
  }
  for (let v = 0; v < m.vertices; v++) {
    const r = weld[v] * 3;
    const l = Math.hypot(n[r], n[r + 1], n[r + 2]) || 1;
    n[v * 3] = n[r] / l; n[v * 3 + 1] = n[r + 1] / l; n[v * 3 + 2] = n[r + 2] / l;
  }
  if (m.markers > 0) {
    morph(m.markerPositions, m.marker_mean, m.markerTargets, frameWeights(S.weights, S.frame));
    morph(m.capturedPositions, m.marker_mean, m.markerTargets, frameWeights(S.original, S.frame));
  }
}

const SKIN = [0.78, 0.66, 0.6], SELECTED = [0.95, 0.62, 0.25], LOCKED = [0.45, 0.56, 0.72];

function updateColors() {
  if (!S.mesh) return;
  const locked = new Set((S.view?.settings.locked ?? []).map((n) => S.info.regions.findIndex((r) => r.name === n)));
  const col = new Float32Array(S.mesh.vertices * 3);
  const reg = S.mesh.vertex_regions;
  for (let v = 0; v < S.mesh.vertices; v++) {
    const r = reg[v];
    const c = r === S.selected && r >= 0 ? SELECTED : locked.has(r) ? LOCKED : SKIN;
    col.set(c, v * 3);
  }
  gl.bindBuffer(gl.ARRAY_BUFFER, G.col);
  gl.bufferData(gl.ARRAY_BUFFER, col, gl.DYNAMIC_DRAW);
  S.dirty = true;
}

// Column-major 4x4 matrices, as WebGL and the server's head track use.
function mul(a, b) {
  const o = new Float32Array(16);
  for (let c = 0; c < 4; c++) for (let r = 0; r < 4; r++) {
    let s = 0;
    for (let k = 0; k < 4; k++) s += a[k * 4 + r] * b[c * 4 + k];
    o[c * 4 + r] = s;
  }
  return o;
}

function perspective(fovy, aspect, near, far) {
  const f = 1 / Math.tan(fovy / 2), o = new Float32Array(16);
  o[0] = f / aspect; o[5] = f; o[10] = (far + near) / (near - far); o[11] = -1; o[14] = (2 * far * near) / (near - far);
  return o;
}

function lookAt(eye, at, up) {
  const sub = (a, b) => a.map((x, i) => x - b[i]);
  const norm = (a) => { const l = Math.hypot(...a) || 1; return a.map((x) => x / l); };
  const cross = (a, b) => [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
  const dot = (a, b) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
  const z = norm(sub(eye, at)), x = norm(cross(up, z)), y = cross(z, x);
  return new Float32Array([x[0], y[0], z[0], 0, x[1], y[1], z[1], 0, x[2], y[2], z[2], 0, -dot(x, eye), -dot(y, eye), -dot(z, eye), 1]);
}

function invert(m) {
  // General 4x4 inverse (cofactors), column-major.
  const a = m, o = new Float32Array(16);
  const b00 = a[0] * a[5] - a[1] * a[4], b01 = a[0] * a[6] - a[2] * a[4], b02 = a[0] * a[7] - a[3] * a[4];
  const b03 = a[1] * a[6] - a[2] * a[5], b04 = a[1] * a[7] - a[3] * a[5], b05 = a[2] * a[7] - a[3] * a[6];
  const b06 = a[8] * a[13] - a[9] * a[12], b07 = a[8] * a[14] - a[10] * a[12], b08 = a[8] * a[15] - a[11] * a[12];
  const b09 = a[9] * a[14] - a[10] * a[13], b10 = a[9] * a[15] - a[11] * a[13], b11 = a[10] * a[15] - a[11] * a[14];
  const det = b00 * b11 - b01 * b10 + b02 * b09 + b03 * b08 - b04 * b07 + b05 * b06 || 1;
  const d = 1 / det;
  o[0] = (a[5] * b11 - a[6] * b10 + a[7] * b09) * d; o[1] = (a[2] * b10 - a[1] * b11 - a[3] * b09) * d;
  o[2] = (a[13] * b05 - a[14] * b04 + a[15] * b03) * d; o[3] = (a[10] * b04 - a[9] * b05 - a[11] * b03) * d;
  o[4] = (a[6] * b08 - a[4] * b11 - a[7] * b07) * d; o[5] = (a[0] * b11 - a[2] * b08 + a[3] * b07) * d;
  o[6] = (a[14] * b02 - a[12] * b05 - a[15] * b01) * d; o[7] = (a[8] * b05 - a[10] * b02 + a[11] * b01) * d;
  o[8] = (a[4] * b10 - a[5] * b08 + a[7] * b06) * d; o[9] = (a[1] * b08 - a[0] * b10 - a[3] * b06) * d;
  o[10] = (a[12] * b04 - a[13] * b02 + a[15] * b00) * d; o[11] = (a[9] * b02 - a[8] * b04 - a[11] * b00) * d;
  o[12] = (a[5] * b07 - a[4] * b09 - a[6] * b06) * d; o[13] = (a[0] * b09 - a[1] * b07 + a[2] * b06) * d;
  o[14] = (a[13] * b01 - a[12] * b03 - a[14] * b00) * d; o[15] = (a[8] * b03 - a[9] * b01 + a[10] * b00) * d;
  return o;
}

const IDENTITY = new Float32Array([1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]);

function headMatrix() {
  return V.headMotion ? S.mesh.head.subarray(S.frame * 16, S.frame * 16 + 16) : IDENTITY;
}

function camera() {
  const canvas = gl.canvas;
  // The camera looks at the face where the head is at the first frame.
  const h = V.headMotion ? S.mesh.head.subarray(0, 16) : IDENTITY;
  const c = V.center;
  const at = [0, 1, 2].map((r) => h[r] * c[0] + h[4 + r] * c[1] + h[8 + r] * c[2] + h[12 + r]);
  const eye = [
    at[0] + V.distance * Math.sin(V.yaw) * Math.cos(V.pitch),
    at[1] + V.distance * Math.sin(V.pitch),
    at[2] + V.distance * Math.cos(V.yaw) * Math.cos(V.pitch),
  ];
  const proj = perspective(0.6, canvas.width / Math.max(1, canvas.height), V.radius * 0.05, V.radius * 20);
  return { eye, viewproj: mul(proj, lookAt(eye, at, [0, 1, 0])) };
}

function resize() {
  const c = gl.canvas, dpr = window.devicePixelRatio || 1;
  const w = Math.round(c.clientWidth * dpr), h = Math.round(c.clientHeight * dpr);
  if (c.width !== w || c.height !== h) { c.width = w; c.height = h; S.dirty = true; }
}

function draw() {
  if (!S.mesh || !S.weights) return;
  resize();
  pose();
  const m = S.mesh;
  gl.bindBuffer(gl.ARRAY_BUFFER, G.pos); gl.bufferSubData(gl.ARRAY_BUFFER, 0, m.positions);
  gl.bindBuffer(gl.ARRAY_BUFFER, G.nrm); gl.bufferSubData(gl.ARRAY_BUFFER, 0, m.normals);
  gl.viewport(0, 0, gl.canvas.width, gl.canvas.height);
  gl.clearColor(0.188, 0.204, 0.231, 1);
  gl.clear(gl.COLOR_BUFFER_BIT | gl.DEPTH_BUFFER_BIT);
  const cam = camera(), model = headMatrix();
  gl.useProgram(G.face);
  gl.uniformMatrix4fv(gl.getUniformLocation(G.face, 'u_viewproj'), false, cam.viewproj);
  gl.uniformMatrix4fv(gl.getUniformLocation(G.face, 'u_model'), false, model);
  gl.uniform3fv(gl.getUniformLocation(G.face, 'u_eye'), cam.eye);
  gl.bindVertexArray(G.faceVao);
  gl.drawElements(gl.TRIANGLES, m.triangles.length, gl.UNSIGNED_INT, 0);
  if (m.markers > 0) {
    gl.useProgram(G.points);
    gl.uniformMatrix4fv(gl.getUniformLocation(G.points, 'u_viewproj'), false, cam.viewproj);
    gl.uniformMatrix4fv(gl.getUniformLocation(G.points, 'u_model'), false, model);
    gl.uniform1f(gl.getUniformLocation(G.points, 'u_size'), 6 * (window.devicePixelRatio || 1));
    gl.disable(gl.DEPTH_TEST);
    const points = (vao, bufObj, data, color) => {
      gl.bindBuffer(gl.ARRAY_BUFFER, bufObj); gl.bufferSubData(gl.ARRAY_BUFFER, 0, data);
      gl.uniform3fv(gl.getUniformLocation(G.points, 'u_color'), color);
      gl.bindVertexArray(vao);
      gl.drawArrays(gl.POINTS, 0, m.markers);
    };
    if ($('captured').checked) points(G.capturedVao, G.cpos, m.capturedPositions, [0.45, 0.75, 0.95]);
    if ($('markers').checked) points(G.markerVao, G.mpos, m.markerPositions, [0.2, 0.9, 0.4]);
    gl.enable(gl.DEPTH_TEST);
  }
  gl.bindVertexArray(null);
  S.dirty = false;
  updateFrameLabel();
}

function updateFrameLabel() {
  $('scrub').value = S.frame;
  $('frame-label').textContent = `frame ${S.frame + 1} / ${S.info.frames}  ${frameTime(S.frame).toFixed(3)} s`;
}

// ---- Picking: the region under the cursor -------------------------------------------------

// The ray through canvas pixel (x, y) in the face's own frame.
function ray(x, y) {
  const c = gl.canvas, dpr = window.devicePixelRatio || 1;
  const nx = (2 * x * dpr) / c.width - 1, ny = 1 - (2 * y * dpr) / c.height;
  const inv = invert(mul(camera().viewproj, headMatrix()));
  const un = (z) => {
    const p = [0, 1, 2, 3].map((r) => inv[r] * nx + inv[4 + r] * ny + inv[8 + r] * z + inv[12 + r]);
    return [p[0] / p[3], p[1] / p[3], p[2] / p[3]];
  };
  const a = un(-1), b = un(1);
  return { o: a, d: [b[0] - a[0], b[1] - a[1], b[2] - a[2]] };
}

// The nearest triangle hit (Moller-Trumbore) and its region.
function pick(x, y) {
  const { o, d } = ray(x, y);
  const p = S.mesh.positions, tri = S.mesh.triangles;
  let best = Infinity, hit = -1;
  for (let i = 0; i < tri.length; i += 3) {
    const a = tri[i] * 3, b = tri[i + 1] * 3, c = tri[i + 2] * 3;
    const e1 = [p[b] - p[a], p[b + 1] - p[a + 1], p[b + 2] - p[a + 2]];
    const e2 = [p[c] - p[a], p[c + 1] - p[a + 1], p[c + 2] - p[a + 2]];
    const h = [d[1] * e2[2] - d[2] * e2[1], d[2] * e2[0] - d[0] * e2[2], d[0] * e2[1] - d[1] * e2[0]];
    const det = e1[0] * h[0] + e1[1] * h[1] + e1[2] * h[2];
    if (Math.abs(det) < 1e-12) continue;
    const f = 1 / det, s = [o[0] - p[a], o[1] - p[a + 1], o[2] - p[a + 2]];
    const u = f * (s[0] * h[0] + s[1] * h[1] + s[2] * h[2]);
    if (u < 0 || u > 1) continue;
    const q = [s[1] * e1[2] - s[2] * e1[1], s[2] * e1[0] - s[0] * e1[2], s[0] * e1[1] - s[1] * e1[0]];
    const v = f * (d[0] * q[0] + d[1] * q[1] + d[2] * q[2]);
    if (v < 0 || u + v > 1) continue;
    const t = f * (e2[0] * q[0] + e2[1] * q[1] + e2[2] * q[2]);
    if (t > 0 && t < best) { best = t; hit = i; }
  }
  if (hit < 0) return { triangle: -1, region: -1 };
  const regs = [0, 1, 2].map((k) => S.mesh.vertex_regions[tri[hit + k]]).filter((r) => r >= 0);
  const region = regs.length ? regs.sort((a, b) => regs.filter((x) => x === b).length - regs.filter((x) => x === a).length)[0] : -1;
  return { triangle: hit / 3, region };
}

// The canvas point over a vertex of `region` that picks it (for tests and tours).
function screenPointOf(regionName) {
  const r = S.info.regions.findIndex((x) => x.name === regionName);
  const reg = S.mesh.vertex_regions, p = S.mesh.positions;
  const cam = camera(), m = mul(cam.viewproj, headMatrix()), c = gl.canvas, dpr = window.devicePixelRatio || 1;
  const rect = c.getBoundingClientRect();
  // The region's vertices nearest the camera first: the front of the face, not the inside of
  // the mouth.
  const depth = (v) => m[3] * p[v * 3] + m[7] * p[v * 3 + 1] + m[11] * p[v * 3 + 2] + m[15];
  const candidates = [];
  for (let v = 0; v < S.mesh.vertices; v++) if (reg[v] === r) candidates.push([depth(v), v]);
  candidates.sort((a, b) => a[0] - b[0]);
  for (const [, v] of candidates.slice(0, 200)) {
    const q = [0, 1, 2, 3].map((row) => m[row] * p[v * 3] + m[4 + row] * p[v * 3 + 1] + m[8 + row] * p[v * 3 + 2] + m[12 + row]);
    const x = ((q[0] / q[3] + 1) / 2) * c.width / dpr, y = ((1 - q[1] / q[3]) / 2) * c.height / dpr;
    if (pick(x, y).region === r) return { x: rect.left + x, y: rect.top + y };
  }
  return null;
}

function setupViewportInput() {
  const c = gl.canvas;
  let down = null;
  c.addEventListener('pointerdown', (e) => { down = { x: e.clientX, y: e.clientY, yaw: V.yaw, pitch: V.pitch, moved: false }; c.setPointerCapture(e.pointerId); });
  c.addEventListener('pointermove', (e) => {
    if (!down) return;
    const dx = e.clientX - down.x, dy = e.clientY - down.y;
    if (Math.abs(dx) + Math.abs(dy) > 3) down.moved = true;
    if (down.moved) {
      V.yaw = down.yaw - dx * 0.01;
      V.pitch = Math.max(-1.5, Math.min(1.5, down.pitch + dy * 0.01));
      S.dirty = true;
    }
  });
  c.addEventListener('pointerup', (e) => {
    if (down && !down.moved) {
      const rect = c.getBoundingClientRect();
      const hit = pick(e.clientX - rect.left, e.clientY - rect.top);
      if (hit.region >= 0) select(hit.region);
      else status(hit.triangle >= 0 ? 'no region moves this part of the face' : 'nothing there');
    }
    down = null;
  });
  c.addEventListener('wheel', (e) => {
    e.preventDefault();
    V.distance = Math.max(V.radius * 0.5, Math.min(V.radius * 12, V.distance * Math.exp(e.deltaY * 0.001)));
    S.dirty = true;
  }, { passive: false });
}

// ---- Curves (Catmull-Rom keys) ----------------------------------------------------------

const COLORS = ['#e0a050', '#60b0e0', '#a0d070', '#d070b0', '#e06060', '#70d0c0', '#c0a0f0', '#f0e070'];
const C = { t0: 0, t1: 1, lo: -3, hi: 3, pad: 36 };
const cv = $('curves');
const cx = cv.getContext('2d');

function curveNames() {
  if (S.selected < 0) return [];
  return S.info.regions[S.selected].blendshapes.filter((b) => b[1] !== null);
}

const tx = (t) => C.pad + ((t - C.t0) / (C.t1 - C.t0)) * (cv.width - C.pad - 8);
const ty = (v) => 8 + ((C.hi - v) / (C.hi - C.lo)) * (cv.height - 24);
const xt = (x) => C.t0 + ((x - C.pad) / (cv.width - C.pad - 8)) * (C.t1 - C.t0);
const yv = (y) => C.hi - ((y - 8) / (cv.height - 24)) * (C.hi - C.lo);

function buildLegend() {
  const legend = $('legend');
  legend.replaceChildren();
  curveNames().forEach(([name], i) => {
    const span = document.createElement('span');
    span.textContent = name;
    span.style.color = COLORS[i % COLORS.length];
    span.addEventListener('click', () => { S.active = i; S.curvesDirty = true; });
    legend.append(span);
  });
}

// One curve over the visible frames: a polyline, or per pixel column its least and greatest
// value when there are more frames than columns.
function curvePath(ctx, arr, target) {
  const f0 = Math.max(0, Math.floor(C.t0 * S.info.rate)), f1 = Math.min(S.info.frames - 1, Math.ceil(C.t1 * S.info.rate));
  ctx.beginPath();
  if (f1 - f0 <= cv.width) {
    for (let f = f0; f <= f1; f++) {
      const x = tx(frameTime(f)), y = ty(weightAt(arr, f, target));
      if (f === f0) ctx.moveTo(x, y); else ctx.lineTo(x, y);
    }
    return;
  }
  let col = -1, lo = 0, hi = 0;
  const flush = () => { if (col >= 0) { ctx.moveTo(col + 0.5, ty(hi)); ctx.lineTo(col + 0.5, ty(lo) + 1); } };
  for (let f = f0; f <= f1; f++) {
    const x = Math.floor(tx(frameTime(f))), v = weightAt(arr, f, target);
    if (x !== col) { flush(); col = x; lo = hi = v; } else { lo = Math.min(lo, v); hi = Math.max(hi, v); }
  }
  flush();
}

// The captured curves never change: drawn once per view into a layer of their own.
const originalLayer = { canvas: document.createElement('canvas'), key: '' };

function drawCurves() {
  S.curvesDirty = false;
  const dpr = window.devicePixelRatio || 1;
  const w = Math.round(cv.clientWidth * dpr), h = Math.round(cv.clientHeight * dpr);
  if (cv.width !== w || cv.height !== h) { cv.width = w; cv.height = h; }
  cx.fillStyle = '#23262b'; cx.fillRect(0, 0, cv.width, cv.height);
  if (!S.info || !S.weights) return;
  const names = curveNames();
  for (const [i, span] of [...$('legend').children].entries()) span.classList.toggle('active', i === S.active);
  if (S.range) { cx.fillStyle = 'rgba(224,160,80,0.15)'; cx.fillRect(tx(S.range[0]), 0, tx(S.range[1]) - tx(S.range[0]), cv.height); }
  cx.strokeStyle = '#3a3f47'; cx.lineWidth = 1;
  cx.fillStyle = '#8b929c'; cx.font = `${11 * dpr}px system-ui`;
  for (let v = Math.ceil(C.lo); v <= Math.floor(C.hi); v++) {
    cx.beginPath(); cx.moveTo(C.pad, ty(v)); cx.lineTo(cv.width, ty(v)); cx.stroke();
    cx.fillText(`${v}σ`, 4, ty(v) + 4);
  }
  const key = [S.selected, C.t0, C.t1, cv.width, cv.height, C.lo, C.hi].join('|');
  if (originalLayer.key !== key) {
    const layer = originalLayer.canvas;
    layer.width = cv.width; layer.height = cv.height;
    const lx = layer.getContext('2d');
    lx.clearRect(0, 0, layer.width, layer.height);
    lx.globalAlpha = 0.35; lx.lineWidth = dpr;
    names.forEach(([, target], i) => { lx.strokeStyle = COLORS[i % COLORS.length]; curvePath(lx, S.original, target); lx.stroke(); });
    originalLayer.key = key;
  }
  cx.drawImage(originalLayer.canvas, 0, 0);
  const showKeys = keysVisible();
  names.forEach(([name, target], i) => {
    const color = COLORS[i % COLORS.length];
    cx.strokeStyle = color; cx.lineWidth = (i === S.active ? 2 : 1.2) * dpr;
    curvePath(cx, S.weights, target);
    cx.stroke();
    if (S.keys && showKeys) {
      const k = S.keys.names.indexOf(name);
      cx.fillStyle = color;
      S.keys.times.forEach((t, j) => {
        if (t < C.t0 || t > C.t1) return;
        const sel = S.selKey && S.selKey.name === name && S.selKey.time === t;
        cx.beginPath(); cx.arc(tx(t), ty(S.keys.values[k][j]), (sel ? 5 : 3) * dpr, 0, 7); cx.fill();
      });
    }
  });
  cx.strokeStyle = '#f0f0f0'; cx.lineWidth = dpr;
  cx.beginPath(); cx.moveTo(tx(frameTime(S.frame)), 0); cx.lineTo(tx(frameTime(S.frame)), cv.height); cx.stroke();
  $('range-label').textContent = S.range ? `range ${S.range[0].toFixed(3)}..${S.range[1].toFixed(3)} s` : 'no range (shift-drag on the curves to select one)';
  $('delete-key').disabled = !S.selKey;
}

// Key dots are drawn (and draggable) when they are at least 4 pixels apart.
function keysVisible() {
  if (!S.keys) return false;
  const n = S.keys.times.filter((t) => t >= C.t0 && t <= C.t1).length;
  return n > 0 && (cv.width - C.pad) / n >= 4 * (window.devicePixelRatio || 1);
}

function fitCurves() {
  C.t0 = 0; C.t1 = Math.max(frameTime(S.info.frames - 1), 1e-3);
}

// The key dot under canvas pixel (x, y): { name, time, index }.
function keyUnder(x, y) {
  if (!S.keys || !keysVisible()) return null;
  const dpr = window.devicePixelRatio || 1;
  let best = null, dist = 7 * dpr;
  curveNames().forEach(([name]) => {
    const k = S.keys.names.indexOf(name);
    S.keys.times.forEach((t, j) => {
      const d = Math.hypot(tx(t) - x, ty(S.keys.values[k][j]) - y);
      if (d < dist) { dist = d; best = { name, time: t, index: j }; }
    });
  });
  return best;
}

// Canvas pixel position of a key (for tests).
function keyPoint(name, time) {
  const k = S.keys.names.indexOf(name);
  const j = S.keys.times.findIndex((t) => Math.abs(t - time) < 1e-6);
  const rect = cv.getBoundingClientRect(), dpr = window.devicePixelRatio || 1;
  return { x: rect.left + tx(S.keys.times[j]) / dpr, y: rect.top + ty(S.keys.values[k][j]) / dpr, time: S.keys.times[j] };
}

function snapFrame(t) {
  return Math.max(0, Math.min(S.info.frames - 1, Math.round(t * S.info.rate)));
}

function setupCurveInput() {
  let drag = null;
  const pos = (e) => { const r = cv.getBoundingClientRect(), dpr = window.devicePixelRatio || 1; return [(e.clientX - r.left) * dpr, (e.clientY - r.top) * dpr]; };
  cv.addEventListener('pointerdown', (e) => {
    const [x, y] = pos(e);
    cv.setPointerCapture(e.pointerId);
    const key = keyUnder(x, y);
    if (key && !e.shiftKey) {
      S.selKey = { name: key.name, time: key.time };
      S.active = Math.max(0, curveNames().findIndex((b) => b[0] === key.name));
      drag = { kind: 'key', key, gesture: newGesture(), moved: false };
    } else if (e.shiftKey) {
      const t = frameTime(snapFrame(xt(x)));
      drag = { kind: 'range', start: t };
      S.range = [t, t];
    } else {
      S.selKey = null;
      drag = { kind: 'scrub' };
      setFrame(snapFrame(xt(x)));
    }
    S.curvesDirty = true;
  });
  cv.addEventListener('pointermove', (e) => {
    if (!drag) return;
    const [x, y] = pos(e);
    if (drag.kind === 'key') {
      drag.moved = true;
      sendOp('key', `${drag.key.name}@${drag.key.time}=${fmt(yv(y))}`, drag.gesture);
    } else if (drag.kind === 'range') {
      const t = frameTime(snapFrame(xt(x)));
      S.range = [Math.min(drag.start, t), Math.max(drag.start, t)];
      S.curvesDirty = true;
    } else {
      setFrame(snapFrame(xt(x)));
    }
  });
  cv.addEventListener('pointerup', () => {
    if (drag && drag.kind === 'range' && S.range[0] === S.range[1]) S.range = null;
    drag = null;
    S.curvesDirty = true;
  });
  cv.addEventListener('dblclick', (e) => {
    // Insert a key on the active curve where it is, at the nearest frame.
    const names = curveNames();
    if (!names.length) return;
    const [x] = pos(e);
    const f = snapFrame(xt(x));
    const [name, target] = names[S.active] ?? names[0];
    sendOp('key', `${name}@${frameTime(f)}=${fmt(weightAt(S.weights, f, target))}`);
  });
  cv.addEventListener('wheel', (e) => {
    e.preventDefault();
    const [x] = pos(e);
    const t = xt(x), k = Math.exp(e.deltaY * 0.002), end = frameTime(S.info.frames - 1);
    if (e.shiftKey) {
      const d = (C.t1 - C.t0) * (e.deltaY > 0 ? 0.1 : -0.1);
      C.t0 += d; C.t1 += d;
    } else {
      C.t0 = t - (t - C.t0) * k; C.t1 = t + (C.t1 - t) * k;
    }
    if (C.t1 - C.t0 > end) fitCurves();
    S.curvesDirty = true;
  }, { passive: false });
  const rangeOp = (kind, value) => {
    const names = curveNames();
    if (!names.length) return status('pick a region first', true);
    const r = S.info.regions[S.selected];
    const pattern = $('whole-region').checked ? `${r.name}_*` : (names[S.active] ?? names[0])[0];
    const range = S.range ? `${S.range[0]}..${S.range[1]}` : '..';
    sendOp(kind, `${pattern}=${value}@${range}`);
  };
  $('offset').addEventListener('click', () => rangeOp('offset', Number($('offset-value').value)));
  $('scale').addEventListener('click', () => rangeOp('scale', Number($('scale-value').value)));
  $('delete-key').addEventListener('click', deleteKey);
}

function deleteKey() {
  if (!S.selKey) return;
  sendOp('delete', `${S.selKey.name}@${S.selKey.time}`);
  S.selKey = null;
}

// ---- Transport ----------------------------------------------------------------------------

function setFrame(f) {
  S.frame = Math.max(0, Math.min(S.info.frames - 1, f));
  S.time = frameTime(S.frame);
  S.dirty = true;
  updateSliders();
  S.curvesDirty = true;
}

function loop(last) {
  requestAnimationFrame((now) => {
    if (S.playing) {
      S.time += ((now - last) / 1000) * S.speed;
      const end = S.info.frames / S.info.rate;
      if (S.time >= end) S.time %= end;
      const f = Math.floor(S.time * S.info.rate);
      if (f !== S.frame) { S.frame = f; S.dirty = true; updateSliders(); S.curvesDirty = true; }
    }
    if (S.dirty) draw();
    if (S.curvesDirty) drawCurves();
    // The frame just drawn shows every edit that arrived before it.
    for (const started of S.shown.splice(0)) S.latencies.push(performance.now() - started);
    loop(now);
  });
}

function setupControls() {
  $('play').addEventListener('click', () => { S.playing = !S.playing; $('play').textContent = S.playing ? 'Pause' : 'Play'; });
  $('prev').addEventListener('click', () => setFrame(S.frame - 1));
  $('next').addEventListener('click', () => setFrame(S.frame + 1));
  $('scrub').max = S.info.frames - 1;
  $('scrub').addEventListener('input', () => setFrame(Number($('scrub').value)));
  $('speed').addEventListener('change', () => { S.speed = Number($('speed').value); });
  $('head').addEventListener('change', () => { V.headMotion = $('head').checked; S.dirty = true; });
  $('head').disabled = !S.info.head_motion;
  $('markers').addEventListener('change', () => { S.dirty = true; });
  $('captured').addEventListener('change', () => { S.dirty = true; });
  $('undo').addEventListener('click', () => change('/api/undo'));
  $('redo').addEventListener('click', () => change('/api/redo'));
  $('propagate').addEventListener('change', () => change('/api/settings', { ...S.view.settings, propagate: $('propagate').checked }));
  $('estimator').addEventListener('change', () => change('/api/settings', { ...S.view.settings, estimator: $('estimator').value }));
  $('save').addEventListener('click', () => write('/api/save', $('save-path').value));
  $('export').addEventListener('click', () => write('/api/export', $('export-path').value));
  $('save-path').addEventListener('input', showCommand);
  window.addEventListener('resize', () => { S.dirty = true; S.curvesDirty = true; });
  window.addEventListener('keydown', (e) => {
    if (e.target instanceof HTMLInputElement && e.target.type !== 'range' && e.target.type !== 'checkbox') return;
    const mod = e.ctrlKey || e.metaKey;
    if (mod && e.key.toLowerCase() === 'z') { e.preventDefault(); change(e.shiftKey ? '/api/redo' : '/api/undo'); }
    else if (mod && e.key.toLowerCase() === 'y') { e.preventDefault(); change('/api/redo'); }
    else if (e.target.type === 'range') return;
    else if (e.key === ' ') { e.preventDefault(); $('play').click(); }
    else if (e.key === 'ArrowLeft') setFrame(S.frame - 1);
    else if (e.key === 'ArrowRight') setFrame(S.frame + 1);
    else if ((e.key === 'Delete' || e.key === 'Backspace') && S.selKey) deleteKey();
    else if (e.key === 'Escape') { S.range = null; S.selKey = null; S.curvesDirty = true; }
  });
}

async function write(path, file, overwrite = false) {
  if (!file) return status('give a file name', true);
  const inPlace = path === '/api/save' && $('in-place').checked;
  try {
    const r = await post(path, { path: inPlace ? S.info.input : file, overwrite, in_place: inPlace });
    status(path === '/api/save' ? `wrote ${r.path}` : `wrote ${r.path} (${r.frames} frames, ${r.markers} markers)`);
  } catch (e) {
    if (e.status === 409 && window.confirm(`${e.message}?`)) return write(path, file, true);
    status(e.message, true);
  }
}

// ---- Start --------------------------------------------------------------------------------

async function start() {
  if (!gl) { status('this browser has no WebGL2', true); return; }
  S.info = await getJson('/api/info');
  $('file').textContent = S.info.input + (S.info.reference ? ` (captured values from ${S.info.reference})` : '');
  const stem = S.info.input.replace(/\.(glb|gltf)$/i, '');
  $('save-path').value = `${stem}_edited.glb`;
  $('export-path').value = `${stem}_edited.c3d`;
  S.mesh = parseMesh(await getBytes('/api/mesh'));
  S.original = new Float32Array(await getBytes('/api/original'));
  setupGl();
  updateColors();
  buildRegions();
  setupControls();
  setupViewportInput();
  setupCurveInput();
  fitCurves();
  await refresh(await getJson('/api/state'));
  if (S.info.notes.length) status(S.info.notes.join('; '));
  loop(performance.now());
  S.ready = true;
}

// What the browser tests and scripted tours read and drive.
window.studio = {
  get ready() { return S.ready; },
  get selected() { return S.selected >= 0 ? S.info.regions[S.selected].name : null; },
  get frame() { return S.frame; },
  get view() { return S.view; },
  get idle() { return !inFlight && !pending && S.refreshing === 0; },
  latencies: S.latencies,
  allWeights: () => Array.from(S.weights),
  names: () => S.info.names.slice(),
  setFrame,
  frameTime: (f) => frameTime(f),
  screenPointOf,
  keyPoint,
};

start().catch((e) => status(`could not start: ${e.message}`, true));
