// The regions list (select, lock) and the selected region's sliders. A rig's shapes are listed in
// groups by name, with sliders over each shape's own range and no locks (nothing propagates).

import { change, keyAtFrame, loadKeys, sendOp } from './edits.js?token={{TOKEN}}';
import { $, S, easeSuffix, fmt, frameTime, newGesture, weightAt } from './state.js?token={{TOKEN}}';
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
    const [lo, hi] = target === null ? [-4, 4] : S.info.ranges[target];
    input.min = lo; input.max = hi; input.step = hi > lo ? (hi - lo) / 800 : 'any';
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
    let gesture = null, start = 0;
    input.addEventListener('input', () => {
      const t0 = performance.now();
      if (gesture === null) { gesture = newGesture(); start = weightAt(S.weights, S.frame, target); input.dataset.active = '1'; }
      const v = Number(input.value);
      value.textContent = fmt(v);
      if (S.range) {
        sendOp('offset', `${name}=${fmt(v - start)}@${S.range[0]}..${S.range[1]}${easeSuffix()}`, gesture, t0);
      } else {
        const kt = keyAtFrame(S.frame);
        if (kt !== null) sendOp('set', `${name}=${fmt(v)}@${kt}..${kt}`, gesture, t0);
        else sendOp('key', `${name}@${frameTime(S.frame)}=${fmt(v)}`, gesture, t0);
      }
    });
    // A pointer drag is one gesture (one undo step), and so is a run of arrow keys on one
    // slider at one frame: it ends when the slider loses focus or the frame changes.
    const end = () => { gesture = null; delete input.dataset.active; };
    input.addEventListener('pointerdown', end);
    input.addEventListener('pointerup', end);
    input.addEventListener('blur', end);
    input.addEventListener('keydown', () => { if (gesture !== null && input.dataset.frame !== String(S.frame)) end(); input.dataset.frame = String(S.frame); });
  }
  updateSliders();
}

export function updateSliders() {
  if (S.selected < 0 || !S.weights) return;
  for (const div of $('sliders').children) {
    const target = S.info.names.indexOf(div.dataset.name);
    if (target < 0) continue;
    const v = weightAt(S.weights, S.frame, target);
    const input = div.querySelector('input');
    if (!input.dataset.active) input.value = v;
    div.querySelector('.value').textContent = fmt(v);
    const [lo, hi] = S.info.ranges[target];
    const c = Math.max(lo, Math.min(hi, weightAt(S.original, S.frame, target)));
    const at = hi > lo ? (c - lo) / (hi - lo) : 0.5;
    div.querySelector('.captured').style.left = `calc(${at * 100}% - 1px)`;
  }
}
