// The weight curves of the selected region: drawn on a 2D canvas with the captured curves
// behind, their keys dragged, ranges selected, keys inserted and deleted.

import { $, S, easeSuffix, fmt, frameTime, newGesture, rangeOf, status, unitSign, weightAt } from './state.js?token={{TOKEN}}';
import { sendOp } from './edits.js?token={{TOKEN}}';
import { setFrame } from './transport.js?token={{TOKEN}}';

const COLORS = ['#e0a050', '#60b0e0', '#a0d070', '#d070b0', '#e06060', '#70d0c0', '#c0a0f0', '#f0e070'];
// Past eight curves the colours come round again with a dash: solid, dashed, dotted. The active
// curve is solid and thicker, on top; a hovered or focused legend entry lifts its curve too.
const DASHES = [[], [6, 3], [1.5, 2.5]];
const DASH_NAMES = ['solid', 'dashed', 'dotted'];
const colorOf = (i) => COLORS[i % COLORS.length];
const dashOf = (i) => Math.floor(i / COLORS.length) % DASHES.length;
let lifted = -1;
// The time span and value axis shown, the key the axis was fitted for, and how many time ticks
// the last drawing labelled.
const C = { t0: 0, t1: 1, lo: -3, hi: 3, fitted: '', dragging: false, timeTicks: 0 };
const cv = $('curves');
const cx = cv.getContext('2d');
const ratio = () => window.devicePixelRatio || 1;
// Margins in canvas pixels: the value labels on the left, the time axis below.
const margins = () => { const d = ratio(); return { left: 40 * d, right: 8 * d, top: 8 * d, bottom: 22 * d }; };

function curveNames() {
  if (S.selected < 0) return [];
  return S.info.regions[S.selected].blendshapes.filter((b) => b[1] !== null);
}

const plotWidth = () => { const m = margins(); return cv.width - m.left - m.right; };
const plotHeight = () => { const m = margins(); return cv.height - m.top - m.bottom; };
const tx = (t) => margins().left + ((t - C.t0) / (C.t1 - C.t0)) * plotWidth();
const ty = (v) => margins().top + ((C.hi - v) / (C.hi - C.lo)) * plotHeight();
const xt = (x) => C.t0 + ((x - margins().left) / plotWidth()) * (C.t1 - C.t0);
const yv = (y) => C.hi - ((y - margins().top) / plotHeight()) * (C.hi - C.lo);

// The legend: a button per curve that makes it the active one. A rig's group names its shapes'
// common start once (`mouth…` then `Close`, `Dimple_L`, ...), so that a big group wraps in few rows.
export function buildLegend() {
  const legend = $('legend');
  legend.replaceChildren();
  lifted = -1;
  const names = curveNames();
  if (!names.length) return;
  const group = S.info.unit === 'sigma' ? '' : S.info.regions[S.selected].name;
  const cut = group && names.length > 1 && names.every(([n]) => n.startsWith(group) && n.length > group.length) ? group.length : 0;
  if (cut) {
    const g = document.createElement('span');
    g.className = 'group';
    g.textContent = `${group}…`;
    legend.append(g);
  }
  names.forEach(([name], i) => {
    const b = document.createElement('button');
    b.type = 'button';
    b.dataset.name = name;
    b.title = `${name} (${DASH_NAMES[dashOf(i)]}): make it the active curve`;
    b.setAttribute('aria-label', name);
    const swatch = document.createElement('span');
    swatch.className = 'swatch';
    swatch.style.borderTopColor = colorOf(i);
    swatch.style.borderTopStyle = DASH_NAMES[dashOf(i)];
    const label = document.createElement('span');
    label.textContent = cut ? name.slice(cut).replace(/^[_.-]/, '') : name;
    label.style.color = colorOf(i);
    b.append(swatch, label);
    b.addEventListener('click', () => { S.active = i; S.curvesDirty = true; });
    const lift = (on) => () => { lifted = on ? i : -1; S.curvesDirty = true; };
    b.addEventListener('pointerenter', lift(true));
    b.addEventListener('pointerleave', lift(false));
    b.addEventListener('focus', lift(true));
    b.addEventListener('blur', lift(false));
    legend.append(b);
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
  // Each column's span reaches the previous column's last value, so the columns join up.
  let col = -1, lo = 0, hi = 0, last = null;
  // Whole rows: a flat run is one full row of pixels, not two half-covered ones.
  const flush = () => {
    if (col < 0) return;
    const y0 = Math.floor(ty(hi));
    ctx.moveTo(col + 0.5, y0); ctx.lineTo(col + 0.5, Math.max(Math.ceil(ty(lo)), y0 + 1));
  };
  for (let f = f0; f <= f1; f++) {
    const x = Math.floor(tx(frameTime(f))), v = weightAt(arr, f, target);
    if (x !== col) {
      flush();
      col = x;
      lo = hi = v;
      if (last !== null) { lo = Math.min(lo, last); hi = Math.max(hi, last); }
    } else { lo = Math.min(lo, v); hi = Math.max(hi, v); }
    last = v;
  }
  flush();
}

// The captured curves never change: drawn once per view into a layer of their own.
const originalLayer = { canvas: document.createElement('canvas'), key: '' };

// Everything of the curves but the playhead, as last drawn: playing or scrubbing redraws the
// playhead over it instead of stroking every curve again (which halved the frame rate of
// playback on the ICT head).
const drawnLayer = document.createElement('canvas');

export function drawCurves() {
  S.curvesDirty = false;
  S.playheadDirty = false;
  const dpr = window.devicePixelRatio || 1;
  const w = Math.round(cv.clientWidth * dpr), h = Math.round(cv.clientHeight * dpr);
  if (cv.width !== w || cv.height !== h) { cv.width = w; cv.height = h; }
  cx.fillStyle = '#23262b'; cx.fillRect(0, 0, cv.width, cv.height);
  if (!S.info || !S.weights) return;
  const names = curveNames();
  for (const [i, b] of [...$('legend').querySelectorAll('button')].entries()) b.setAttribute('aria-pressed', String(i === S.active));
  if (S.range) { cx.fillStyle = 'rgba(224,160,80,0.15)'; cx.fillRect(tx(S.range[0]), 0, tx(S.range[1]) - tx(S.range[0]), cv.height); }
  const fitFor = `${S.selected}|${S.view ? S.view.version : 0}`;
  if (!C.dragging && C.fitted !== fitFor) fitValues(true);
  drawAxes(dpr);
  const key = [S.selected, C.t0, C.t1, cv.width, cv.height, C.lo, C.hi].join('|');
  if (originalLayer.key !== key) {
    const layer = originalLayer.canvas;
    layer.width = cv.width; layer.height = cv.height;
    const lx = layer.getContext('2d');
    lx.clearRect(0, 0, layer.width, layer.height);
    lx.globalAlpha = 0.35; lx.lineWidth = dpr;
    names.forEach(([, target], i) => { lx.strokeStyle = colorOf(i); curvePath(lx, S.original, target); lx.stroke(); });
    originalLayer.key = key;
  }
  cx.drawImage(originalLayer.canvas, 0, 0);
  const showKeys = keysVisible();
  // The lifted curve over the others and the active one last, on top.
  const rank = (i) => (i === S.active ? 2 : i === lifted ? 1 : 0);
  const order = names.map((b, i) => [b, i]).sort((a, b) => rank(a[1]) - rank(b[1]));
  order.forEach(([[name, target], i]) => {
    const color = colorOf(i), on = rank(i) > 0;
    cx.strokeStyle = color; cx.lineWidth = (on ? 2 : 1.2) * dpr;
    cx.setLineDash(i === S.active ? [] : DASHES[dashOf(i)].map((d) => d * dpr));
    cx.globalAlpha = lifted >= 0 && !on ? 0.35 : 1;
    curvePath(cx, S.weights, target);
    cx.stroke();
    cx.setLineDash([]);
    cx.globalAlpha = 1;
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
  drawnLayer.width = cv.width; drawnLayer.height = cv.height;
  drawnLayer.getContext('2d').drawImage(cv, 0, 0);
  strokePlayhead(dpr);
  $('range-label').textContent = S.range ? `range ${S.range[0].toFixed(3)}..${S.range[1].toFixed(3)} s` : 'no range: shift-drag the curves';
  $('range-label').title = 'Shift-drag the curves, or Shift+arrows on them from the playhead, to select a range; Escape clears it';
  $('delete-key').disabled = !S.selKey;
}

// The playhead moved and nothing else: the curves as last drawn, and the playhead over them.
export function drawPlayhead() {
  if (drawnLayer.width !== cv.width || drawnLayer.height !== cv.height || !S.weights) { drawCurves(); return; }
  S.playheadDirty = false;
  cx.drawImage(drawnLayer, 0, 0);
  strokePlayhead(window.devicePixelRatio || 1);
}

// The playhead's centre, on whole pixels (a line of `width` device pixels stays crisp).
function playheadX(width) {
  return Math.round(tx(frameTime(S.frame))) + (width % 2) / 2;
}

function strokePlayhead(dpr) {
  const width = Math.max(1, Math.round(dpr)), x = playheadX(width);
  cx.strokeStyle = '#f0f0f0'; cx.lineWidth = width;
  cx.beginPath(); cx.moveTo(x, 0); cx.lineTo(x, cv.height); cx.stroke();
}

// The value grid with its labels on the left and the time axis in seconds below, on whole
// pixels so that one-pixel lines stay crisp at any width and pixel ratio.
function drawAxes(dpr) {
  const m = margins(), crisp = (x) => Math.round(x) + 0.5;
  cx.strokeStyle = '#3a3f47'; cx.lineWidth = 1;
  cx.fillStyle = '#8b929c'; cx.font = `${11 * dpr}px system-ui`;
  // Value lines at least 16 CSS pixels apart, so their labels never overlap.
  const step = gridStep(C.hi - C.lo, Math.max(2, Math.min(10, plotHeight() / (16 * dpr))));
  for (let v = Math.ceil(C.lo / step) * step; v <= C.hi + 1e-9; v += step) {
    const y = crisp(ty(v));
    cx.beginPath(); cx.moveTo(m.left, y); cx.lineTo(cv.width - m.right, y); cx.stroke();
    cx.fillText(`${fmt(v)}${unitSign()}`, 4 * dpr, y + 4 * dpr);
  }
  const base = crisp(cv.height - m.bottom);
  cx.beginPath(); cx.moveTo(m.left, base); cx.lineTo(cv.width - m.right, base); cx.stroke();
  // Ticks far enough apart for their labels: at least 60 CSS pixels.
  const tstep = gridStep(C.t1 - C.t0, Math.max(2, plotWidth() / (60 * dpr)));
  cx.textAlign = 'center';
  C.timeTicks = 0;
  for (let t = Math.ceil(C.t0 / tstep) * tstep; t <= C.t1 + 1e-9; t += tstep) {
    const x = crisp(tx(t));
    cx.beginPath(); cx.moveTo(x, base); cx.lineTo(x, base + 4 * dpr); cx.stroke();
    cx.fillText(`${fmt(t)} s`, x, cv.height - 5 * dpr);
    C.timeTicks++;
  }
  cx.textAlign = 'start';
}

// Key dots are drawn (and draggable) when they are at least 4 pixels apart.
function keysVisible() {
  if (!S.keys) return false;
  const n = S.keys.times.filter((t) => t >= C.t0 && t <= C.t1).length;
  return n > 0 && plotWidth() / n >= 4 * ratio();
}

export function fitCurves() {
  C.t0 = 0; C.t1 = Math.max(frameTime(S.info.frames - 1), 1e-3);
}

// Grid lines 1, 2 or 5 times a power of ten apart, at most `most` of them over `span`.
function gridStep(span, most = 10) {
  const p = 10 ** Math.floor(Math.log10(span / most));
  return [1, 2, 5, 10, 20].map((k) => k * p).find((s) => span / s <= most);
}

// The least and greatest value of the selected curves, edited and captured, over the take.
function curveExtent() {
  let lo = Infinity, hi = -Infinity;
  for (const [, target] of curveNames()) {
    for (const arr of [S.weights, S.original]) {
      if (!arr) continue;
      for (let f = 0; f < S.info.frames; f++) { const v = weightAt(arr, f, target); lo = Math.min(lo, v); hi = Math.max(hi, v); }
    }
  }
  return [lo, hi];
}

// The value axis for the selected curves: sigmas fitted to every value of the curves (at least
// -1 to 1), or a rig's ranges, with a margin. `grow`: only widened, so an edit never makes the
// axis jump in; a new selection fits it afresh.
export function fitValues(grow = false) {
  C.fitted = `${S.selected}|${S.view ? S.view.version : 0}`;
  let [lo, hi] = S.info.unit === 'sigma' ? curveExtent() : rangeOf(curveNames().map((b) => b[1]));
  if (S.info.unit === 'sigma') { lo = Math.min(lo, -1); hi = Math.max(hi, 1); }
  // A shape whose range is one value (held there by the layout) still gets an axis.
  const margin = hi > lo ? (hi - lo) * 0.06 : 0.5;
  [lo, hi] = [lo - margin, hi + margin];
  if (grow && S.info.unit === 'sigma') { if (lo >= C.lo && hi <= C.hi) return; lo = Math.min(lo, C.lo); hi = Math.max(hi, C.hi); }
  C.lo = lo; C.hi = hi;
  S.curvesDirty = true;
}

// What the curves show, for tests: the value axis, the curves' extent, the plot's left and
// right ends (CSS pixels) and the time ticks labelled.
export function curveAxis() {
  const [min, max] = curveExtent(), r = cv.getBoundingClientRect(), d = ratio();
  return { lo: C.lo, hi: C.hi, min, max, left: tx(C.t0) / d, right: tx(C.t1) / d, top: r.top, height: r.height, timeTicks: C.timeTicks, color: colorOf(S.active), playhead: playheadX(Math.max(1, Math.round(window.devicePixelRatio || 1))) };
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
export function keyPoint(name, time) {
  const k = S.keys.names.indexOf(name);
  const j = S.keys.times.findIndex((t) => Math.abs(t - time) < 1e-6);
  const rect = cv.getBoundingClientRect(), dpr = window.devicePixelRatio || 1;
  return { x: rect.left + tx(S.keys.times[j]) / dpr, y: rect.top + ty(S.keys.values[k][j]) / dpr, time: S.keys.times[j] };
}

function snapFrame(t) {
  return Math.max(0, Math.min(S.info.frames - 1, Math.round(t * S.info.rate)));
}

export function setupCurveInput() {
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
      C.dragging = true;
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
    C.dragging = false;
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
    const whole = $('whole-region').checked && r.pattern !== null;
    const pattern = whole ? r.pattern : (names[S.active] ?? names[0])[0];
    const range = S.range ? `${S.range[0]}..${S.range[1]}${easeSuffix()}` : '..';
    sendOp(kind, `${pattern}=${value}@${range}`);
  };
  $('offset').addEventListener('click', () => rangeOp('offset', Number($('offset-value').value)));
  $('scale').addEventListener('click', () => rangeOp('scale', Number($('scale-value').value)));
  $('delete-key').addEventListener('click', deleteKey);
  setupCurveKeys();
}

// With the curves focused: Shift+arrows select a range from the playhead, a frame at a time
// (the range's far end stays, its near end follows the playhead); comma and period go to the
// active curve's previous or next key and select it; Up and Down move the selected key (a run of
// them is one undo step), Alt for finer steps. Plain arrows step frames, Delete takes the key
// out and Escape clears the range, as on the page.
function setupCurveKeys() {
  let nudge = null;
  cv.addEventListener('blur', () => { nudge = null; });
  cv.addEventListener('keydown', (e) => {
    const step = e.key === 'ArrowRight' ? 1 : e.key === 'ArrowLeft' ? -1 : 0;
    if (e.shiftKey && step && S.info) {
      e.preventDefault(); e.stopPropagation();
      extendRange(step);
      return;
    }
    const names = curveNames();
    if (!names.length || !S.keys) return;
    if ((e.key === ',' || e.key === '.') && !e.ctrlKey && !e.metaKey) {
      e.preventDefault(); e.stopPropagation();
      const [name] = names[S.active] ?? names[0], now = frameTime(S.frame), times = S.keys.times;
      const t = e.key === '.' ? times.find((x) => x > now + 1e-6) : times.findLast((x) => x < now - 1e-6);
      if (t === undefined) return;
      S.selKey = { name, time: t };
      nudge = null;
      setFrame(snapFrame(t));
      S.curvesDirty = true;
    } else if ((e.key === 'ArrowUp' || e.key === 'ArrowDown') && S.selKey) {
      e.preventDefault(); e.stopPropagation();
      const k = S.keys.names.indexOf(S.selKey.name), j = S.keys.times.indexOf(S.selKey.time);
      if (k < 0 || j < 0) return;
      if (!nudge || nudge.name !== S.selKey.name || nudge.time !== S.selKey.time) {
        nudge = { ...S.selKey, gesture: newGesture(), value: S.keys.values[k][j] };
      }
      const target = S.info.names.indexOf(nudge.name), [lo, hi] = S.info.ranges[target];
      nudge.value += (e.key === 'ArrowUp' ? 1 : -1) * ((hi - lo) / 80) * (e.altKey ? 0.1 : 1);
      sendOp('key', `${nudge.name}@${nudge.time}=${fmt(nudge.value)}`, nudge.gesture);
    }
  });
}

// The range grows or shrinks by a frame at the playhead's end: its other end stays (the playhead
// itself when there was no range). A range back to one frame is none.
function extendRange(step) {
  const now = frameTime(S.frame);
  const anchor = !S.range ? now : Math.abs(S.range[1] - now) <= Math.abs(S.range[0] - now) ? S.range[0] : S.range[1];
  setFrame(S.frame + step);
  const t = frameTime(S.frame);
  S.range = Math.abs(t - anchor) < 1e-9 ? null : [Math.min(anchor, t), Math.max(anchor, t)];
  S.curvesDirty = true;
}

export function deleteKey() {
  if (!S.selKey) return;
  sendOp('delete', `${S.selKey.name}@${S.selKey.time}`);
  S.selKey = null;
}
