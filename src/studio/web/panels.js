// The regions list (select, lock) and the selected region's sliders. A rig's shapes are listed in
// groups by name, with sliders over each shape's own range and no locks (nothing propagates).

import { change, keyAtFrame, loadKeys, sendOp } from './edits.js?token={{TOKEN}}';
import { $, S, easeSeconds, easeSuffix, fmt, frameTime, newGesture, weightAt } from './state.js?token={{TOKEN}}';
import { buildLegend, fitValues } from './curves.js?token={{TOKEN}}';
import { updateColors } from './view.js?token={{TOKEN}}';

// The regions list is a listbox: one Tab stop, arrow keys move between the regions, Enter or
// Space selects the focused one, L locks it.
function setupRegionKeys(ul) {
  const items = () => [...ul.children];
  const focusAt = (i) => {
    const list = items();
    const j = Math.max(0, Math.min(list.length - 1, i));
    list.forEach((li, k) => { li.tabIndex = k === j ? 0 : -1; });
    list[j].focus();
  };
  ul.addEventListener('keydown', (e) => {
    const list = items(), at = list.indexOf(document.activeElement);
    if (at < 0) return;
    if (e.key === 'ArrowDown' || e.key === 'ArrowUp') { e.preventDefault(); focusAt(at + (e.key === 'ArrowDown' ? 1 : -1)); }
    else if (e.key === 'Home' || e.key === 'End') { e.preventDefault(); focusAt(e.key === 'Home' ? 0 : list.length - 1); }
    else if (e.key === 'Enter' || e.key === ' ') { e.preventDefault(); select(at); }
    else if (e.key.toLowerCase() === 'l') { const lock = list[at].querySelector('input'); if (lock) lock.click(); }
  });
}

export function buildRegions() {
  const ul = $('regions');
  ul.setAttribute('role', 'listbox');
  ul.setAttribute('aria-label', 'regions (arrow keys move, Enter selects, L locks)');
  setupRegionKeys(ul);
  // A window or panel of another size keeps the selected region in the list's view.
  new ResizeObserver(() => { if (S.selected >= 0) ul.children[S.selected]?.scrollIntoView({ block: 'nearest' }); }).observe(ul);
  if (!S.info.propagation) {
    $('regions-title').textContent = 'Shapes';
    $('propagation').hidden = true;
  }
  S.info.regions.forEach((r, i) => {
    const li = document.createElement('li');
    li.dataset.name = r.name;
    li.setAttribute('role', 'option');
    li.setAttribute('aria-selected', 'false');
    li.tabIndex = i === 0 ? 0 : -1;
    const name = document.createElement('span');
    name.className = 'name';
    name.textContent = r.name;
    li.addEventListener('click', () => select(i));
    ul.append(li);
    if (!S.info.propagation) { li.append(name); return; }
    const lock = document.createElement('input');
    lock.type = 'checkbox';
    lock.title = `lock ${r.name}`;
    lock.setAttribute('aria-label', `lock ${r.name}`);
    // Locked from the list with L: the boxes are not Tab stops of their own.
    lock.tabIndex = -1;
    lock.addEventListener('click', (e) => e.stopPropagation());
    lock.addEventListener('change', () => {
      const locked = new Set(S.view.settings.locked);
      if (lock.checked) locked.add(r.name); else locked.delete(r.name);
      const order = S.info.regions.map((x) => x.name).filter((n) => locked.has(n));
      change('/api/settings', { ...S.view.settings, locked: order });
    });
    li.append(lock, name);
  });
}

export async function select(i) {
  S.selected = i;
  S.active = 0;
  S.selKey = null;
  for (const [j, li] of [...$('regions').children].entries()) {
    li.classList.toggle('selected', j === i);
    li.setAttribute('aria-selected', String(j === i));
    // Picked on the face or the list, the region is scrolled into the list's view.
    if (j === i) li.scrollIntoView({ block: 'nearest' });
  }
  $('whole-region').disabled = S.info.regions[i].pattern === null;
  await loadKeys();
  buildSliders();
  buildLegend();
  fitValues();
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
  $('sliders-hint').textContent = 'Drag to edit this frame, blended in and out over the ease (Alt: this frame alone), or to offset the selected range; the blue tick is the captured value.';
  $('sliders').scrollTop = 0;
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
    const [lo, hi] = target === null ? [-4, 4] : S.info.ranges[target];
    // Any value: the keys below step it by tenths and hundredths of the unit, from where it is.
    input.min = lo; input.max = hi; input.step = 'any';
    input.setAttribute('aria-label', name);
    const tick = document.createElement('div');
    tick.className = 'captured';
    track.append(input, tick);
    div.append(top, track);
    // What + does, from the marker that moves most.
    const what = target === null ? null : S.info.descriptions[target];
    if (what) {
      const line = document.createElement('div');
      line.className = 'what';
      line.textContent = `+1σ: ${what}`;
      input.setAttribute('aria-description', line.textContent);
      div.append(line);
    }
    box.append(div);
    if (target === null) { div.classList.add('disabled'); input.disabled = true; continue; }
    // Built while the server is away: off until it is back, as the others.
    if (!S.online) { input.disabled = true; input.dataset.blocked = '1'; }
    let gesture = null, start = 0, hard = false;
    input.addEventListener('input', () => {
      const t0 = performance.now();
      if (gesture === null) { gesture = newGesture(); start = weightAt(S.weights, S.frame, target); input.dataset.active = '1'; }
      const v = Number(input.value);
      value.textContent = fmt(v);
      sendFrameEdit(name, v, start, hard, gesture, t0);
    });
    // A pointer drag is one gesture (one undo step), and so is a run of keys on one slider at
    // one frame: it ends when the slider loses focus or the frame changes. Alt at its start
    // makes it a hard key at this frame alone.
    const end = () => { gesture = null; delete input.dataset.active; };
    input.addEventListener('pointerdown', (e) => { end(); hard = e.altKey; });
    input.addEventListener('pointerup', end);
    input.addEventListener('blur', end);
    input.addEventListener('keydown', (e) => {
      if (gesture !== null && input.dataset.frame !== String(S.frame)) end();
      input.dataset.frame = String(S.frame);
      const next = keyStep(e, Number(input.value), lo, hi);
      if (next === null) return;
      e.preventDefault();
      if (gesture === null) hard = e.altKey;
      input.value = String(next);
      input.dispatchEvent(new Event('input'));
    });
  }
  updateSliders();
}

// A slider's value after key `e`: arrows a tenth of the unit (a sigma, or a rig's weight),
// Shift+arrows a hundredth, Page Up and Page Down a whole one, Home and End the ends; `null` for
// other keys.
function keyStep(e, v, lo, hi) {
  const sign = { ArrowUp: 1, ArrowRight: 1, ArrowDown: -1, ArrowLeft: -1, PageUp: 1, PageDown: -1 }[e.key];
  if (e.key === 'Home' || e.key === 'End') return e.key === 'Home' ? lo : hi;
  if (sign === undefined || e.ctrlKey || e.metaKey) return null;
  const step = e.key.startsWith('Page') ? 1 : e.shiftKey ? 0.01 : 0.1;
  return Math.max(lo, Math.min(hi, Math.round((v + sign * step) * 1e4) / 1e4));
}

// A slider's edit at the shown frame, `v` the value it moves to from `start`. With a range
// selected the range moves by the change (`--offset`, eased inside the range). Otherwise the
// change blends in and out over the ease on either side of the frame (`--offset NAME=D@T-E..T+E~E`),
// or, hard (Alt, or an ease of 0), sets this frame's key alone (or keys a Catmull-Rom curve here).
function sendFrameEdit(name, v, start, hard, gesture, t0) {
  if (S.range) {
    sendOp('offset', `${name}=${fmt(v - start)}@${S.range[0]}..${S.range[1]}${easeSuffix()}`, gesture, t0);
    return;
  }
  const kt = keyAtFrame(S.frame), e = hard ? 0 : easeSeconds();
  if (e > 0) {
    const t = kt ?? frameTime(S.frame);
    sendOp('offset', `${name}=${fmt(v - start)}@${fmt(t - e)}..${fmt(t + e)}~${e}`, gesture, t0);
  } else if (kt !== null) {
    sendOp('set', `${name}=${fmt(v)}@${kt}..${kt}`, gesture, t0);
  } else {
    sendOp('key', `${name}@${frameTime(S.frame)}=${fmt(v)}`, gesture, t0);
  }
}

export function updateSliders() {
  if (S.selected < 0 || !S.weights) return;
  for (const div of $('sliders').children) {
    const target = S.info.names.indexOf(div.dataset.name);
    if (target < 0) continue;
    const v = weightAt(S.weights, S.frame, target);
    const input = div.querySelector('input');
    if (!input.dataset.active) input.value = v;
    const [lo, hi] = S.info.ranges[target];
    // A weight past the slider's span (the thumb stops at its end) says so beside its value.
    const past = v > hi ? ` > ${fmt(hi)}` : v < lo ? ` < ${fmt(lo)}` : '';
    const shown = div.querySelector('.value');
    shown.textContent = `${fmt(v)}${past}`;
    shown.classList.toggle('past', past !== '');
    shown.title = past ? `past the slider's end: the thumb shows ${fmt(v > hi ? hi : lo)}` : '';
    const c = Math.max(lo, Math.min(hi, weightAt(S.original, S.frame, target)));
    const at = hi > lo ? (c - lo) / (hi - lo) : 0.5;
    div.querySelector('.captured').style.left = `calc(${at * 100}% - 1px)`;
  }
}
