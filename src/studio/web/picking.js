// Picking: the region under the cursor, and orbiting and zooming the viewport.

import { S, status } from './state.js?token={{TOKEN}}';
import { camera, gl, headMatrix, V } from './view.js?token={{TOKEN}}';
import { invert, mul } from './matrix.js?token={{TOKEN}}';
import { select } from './panels.js?token={{TOKEN}}';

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
export function screenPointOf(regionName) {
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
    // Whole pixels (events arrive rounded), and their neighbours too: not a point on a border.
    const x = Math.round(rect.left + ((q[0] / q[3] + 1) / 2) * c.width / dpr) - rect.left;
    const y = Math.round(rect.top + ((1 - q[1] / q[3]) / 2) * c.height / dpr) - rect.top;
    const around = [[0, 0], [1, 0], [-1, 0], [0, 1], [0, -1]];
    if (around.every(([dx, dy]) => pick(x + dx, y + dy).region === r)) return { x: rect.left + x, y: rect.top + y };
  }
  return null;
}

export function setupViewportInput() {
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
