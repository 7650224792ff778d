// The viewport: the face drawn from the asset's own morph targets with WebGL2, and the markers.

import { $, S, frameTime, width } from './state.js?token={{TOKEN}}';
import { lookAt, mul, perspective } from './matrix.js?token={{TOKEN}}';

export const gl = $('viewport').getContext('webgl2', { antialias: false, preserveDrawingBuffer: false });
export const V = { yaw: 0, pitch: 0.1, distance: 1, center: [0, 0, 0], radius: 1, headMotion: true };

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

export function setupGl() {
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
export function parseMesh(buffer) {
  const ints = new Set(['triangles', 'weld', 'vertex_regions', 'marker_regions']);
  const parts = {};
  let at = 0;
  for (const [name, words] of S.info.mesh_layout) {
    parts[name] = ints.has(name) ? new Int32Array(buffer, at * 4, words) : new Float32Array(buffer, at * 4, words);
    at += words;
  }
  const v = S.info.vertices, t = width(), m = S.info.markers;
  const mesh = { ...parts, vertices: v, targets: [], markerTargets: [], markers: m };
  for (let i = 0; i < t; i++) mesh.targets.push(sparse(parts.targets.subarray(i * v * 3, (i + 1) * v * 3)));
  for (let i = 0; i < t && m > 0; i++) mesh.markerTargets.push(sparse(parts.marker_targets.subarray(i * m * 3, (i + 1) * m * 3)));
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

// A target's offsets as the points it moves and their xyz: a region's blendshape moves a part of
// the face, and posing then costs what the targets move, not the whole mesh per target.
function sparse(d) {
  const points = [];
  for (let i = 0; i < d.length; i += 3) if (d[i] !== 0 || d[i + 1] !== 0 || d[i + 2] !== 0) points.push(i);
  const at = Uint32Array.from(points), xyz = new Float32Array(points.length * 3);
  for (let j = 0; j < at.length; j++) xyz.set(d.subarray(at[j], at[j] + 3), j * 3);
  return { at, xyz };
}

function morph(out, base, targets, w) {
  out.set(base);
  for (let t = 0; t < targets.length; t++) {
    const k = w[t];
    if (Math.abs(k) < 1e-6) continue;
    const { at, xyz } = targets[t];
    for (let j = 0; j < at.length; j++) {
      const i = at[j];
      out[i] += k * xyz[j * 3]; out[i + 1] += k * xyz[j * 3 + 1]; out[i + 2] += k * xyz[j * 3 + 2];
    }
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
    // Written out: a loop over [a, b, c] allocates an array per triangle.
    n[a] += nx; n[a + 1] += ny; n[a + 2] += nz;
    n[b] += nx; n[b + 1] += ny; n[b + 2] += nz;
    n[c] += nx; n[c + 1] += ny; n[c + 2] += nz;
  }
  for (let v = 0; v < m.vertices; v++) {
    const r = weld[v] * 3, x = n[r], y = n[r + 1], z = n[r + 2];
    const l = Math.sqrt(x * x + y * y + z * z) || 1;
    n[v * 3] = x / l; n[v * 3 + 1] = y / l; n[v * 3 + 2] = z / l;
  }
  if (m.markers > 0) {
    morph(m.markerPositions, m.marker_mean, m.markerTargets, frameWeights(S.weights, S.frame));
    morph(m.capturedPositions, m.marker_mean, m.markerTargets, frameWeights(S.original, S.frame));
  }
}

const SKIN = [0.78, 0.66, 0.6], SELECTED = [0.95, 0.62, 0.25], LOCKED = [0.45, 0.56, 0.72];

export function updateColors() {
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

const IDENTITY = new Float32Array([1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]);

export function headMatrix() {
  return V.headMotion ? S.mesh.head.subarray(S.frame * 16, S.frame * 16 + 16) : IDENTITY;
}

export function camera() {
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

export function draw() {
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
  S.drawn++;
  updateFrameLabel();
}

function updateFrameLabel() {
  $('scrub').value = S.frame;
  $('frame-label').textContent = `frame ${S.frame + 1} / ${S.info.frames}  ${frameTime(S.frame).toFixed(3)} s`;
}
