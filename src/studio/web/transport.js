// The transport (play, step, scrub, speed), the display toggles and the keyboard.

import { $, S, frameTime, showCommand, status } from './state.js?token={{TOKEN}}';
import { change, refresh } from './edits.js?token={{TOKEN}}';
import { updateSliders } from './panels.js?token={{TOKEN}}';
import { V, draw } from './view.js?token={{TOKEN}}';
import { deleteKey, drawCurves, drawPlayhead } from './curves.js?token={{TOKEN}}';
import { getJson, post } from './api.js?token={{TOKEN}}';

export function setFrame(f) {
  S.frame = Math.max(0, Math.min(S.info.frames - 1, f));
  S.time = frameTime(S.frame);
  S.dirty = true;
  updateSliders();
  S.playheadDirty = true;
}

export function loop(last) {
  requestAnimationFrame((now) => {
    if (S.playing) {
      S.time += ((now - last) / 1000) * S.speed;
      const end = S.info.frames / S.info.rate;
      if (S.time >= end) S.time %= end;
      const f = Math.floor(S.time * S.info.rate);
      if (f !== S.frame) { S.frame = f; S.dirty = true; updateSliders(); S.playheadDirty = true; }
    }
    if (S.dirty) draw();
    if (S.curvesDirty) drawCurves();
    else if (S.playheadDirty) drawPlayhead();
    // The frame just drawn shows every edit that arrived before it.
    for (const started of S.shown.splice(0)) S.latencies.push(performance.now() - started);
    loop(now);
  });
}

export function setupControls() {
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
  $('undo').addEventListener('click', undo);
  $('redo').addEventListener('click', redo);
  $('propagate').addEventListener('change', () => change('/api/settings', { ...S.view.settings, propagate: $('propagate').checked }));
  $('estimator').addEventListener('change', () => change('/api/settings', { ...S.view.settings, estimator: $('estimator').value }));
  $('shrinkage').addEventListener('change', () => {
    const v = Number($('shrinkage').value);
    if ($('shrinkage').value === '' || !(v >= 0 && v <= 1)) { $('shrinkage').value = String(S.view.settings.shrinkage ?? S.info.shrinkage); return; }
    // The model's own shrinkage is no setting of the edit's: the saved command leaves it out.
    change('/api/settings', { ...S.view.settings, shrinkage: v === S.info.shrinkage ? null : v });
  });
  $('save').addEventListener('click', () => write('/api/save', $('save-path').value));
  $('export').addEventListener('click', () => write('/api/export', $('export-path').value));
  $('save-path').addEventListener('input', showCommand);
  window.addEventListener('resize', () => { S.dirty = true; S.curvesDirty = true; });
  window.addEventListener('keydown', (e) => {
    const t = e.target;
    // Text fields keep every key, their own undo included.
    if (t instanceof HTMLTextAreaElement || (t instanceof HTMLInputElement && t.type !== 'range' && t.type !== 'checkbox')) return;
    const mod = e.ctrlKey || e.metaKey;
    if (mod && e.key.toLowerCase() === 'z') { e.preventDefault(); (e.shiftKey ? redo : undo)(); return; }
    if (mod && e.key.toLowerCase() === 'y') { e.preventDefault(); redo(); return; }
    // A focused control takes its own keys (Space presses a button, arrows move a slider, a list
    // or a select): the transport's shortcuts are for the page, the face and the curves.
    if (t instanceof Element && t.closest('button, select, input, [role="listbox"], [role="option"]')) return;
    if (e.key === ' ') { e.preventDefault(); $('play').click(); }
    else if (e.key === 'ArrowLeft') setFrame(S.frame - 1);
    else if (e.key === 'ArrowRight') setFrame(S.frame + 1);
    else if ((e.key === 'Delete' || e.key === 'Backspace') && S.selKey) deleteKey();
    else if (e.key === 'Escape') { S.range = null; S.selKey = null; S.curvesDirty = true; }
  });
}

// Undo and redo, saying what the session holds after them.
const count = (v) => `${v.ops.length} operation${v.ops.length === 1 ? '' : 's'}`;
function undo() {
  if (!S.view.can_undo) return status('nothing to undo');
  change('/api/undo', undefined, (v) => `undone: ${count(v)} left`);
}
function redo() {
  if (!S.view.can_redo) return status('nothing to redo');
  change('/api/redo', undefined, (v) => `redone: ${count(v)}`);
}

async function write(path, file, overwrite = false) {
  if (!file) return status('give a file name', true);
  const inPlace = path === '/api/save' && $('in-place').checked;
  S.busy++;
  try {
    const r = await post(path, { path: inPlace ? S.info.input : file, overwrite, in_place: inPlace });
    status(path === '/api/save' ? `wrote ${r.path}` : `wrote ${r.path} (${r.frames} frames, ${r.markers} markers)`);
    // A save leaves nothing unsaved, and the recovery file gone: the page shows the session so.
    if (path === '/api/save') await refresh(await getJson('/api/state'));
  } catch (e) {
    if (e.status === 409 && window.confirm(`${e.message}?`)) return write(path, file, true);
    status(e.message, true);
  } finally {
    S.busy--;
  }
}
