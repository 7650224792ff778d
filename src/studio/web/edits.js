// Edits: each is an `orthoblend edit` operation sent to the server, which applies it (and the
// propagation) and answers with the session; one request in flight at a time.

import { getBytes, getJson, post } from './api.js?token={{TOKEN}}';
import { $, S, showCommand, status, width, frameTime } from './state.js?token={{TOKEN}}';
import { updateSliders } from './panels.js?token={{TOKEN}}';
import { updateColors } from './view.js?token={{TOKEN}}';

// One request in flight; the newest pending operation waits for it (older ones are dropped,
// which is right for the steps of one gesture).
let inFlight = false;
let pending = null;

export function sendOp(kind, spec, gesture = null, started = performance.now()) {
  if (!S.online) { status('no edit now: the server is not answering or a recovery waits', true); return; }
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
    // A rig's weights that the edit took out of their shape's range are put back at its end.
    const clamped = view.report.clamped;
    status(`${op.kind} ${op.spec}${clamped ? `: ${clamped} key values of the edit left their shape's range and are put back at its nearest end` : ''}`);
    refresh(view);
  } catch (e) {
    status(e.message, true);
    // The sliders go back to what the session holds.
    updateSliders();
  } finally {
    inFlight = false;
    if (pending) pump();
  }
}

// A change of the session: undo, redo or settings; `done` is said in the status line after it.
export async function change(path, body, done = null) {
  if (!S.online) { status('no change now: the server is not answering or a recovery waits', true); return; }
  S.refreshing++;
  try {
    await refresh(await post(path, body));
    if (done) status(done(S.view));
  } catch (e) {
    status(e.message, true);
  } finally {
    S.refreshing--;
  }
}

// The session changed: show its state, then fetch its weights and the selected region's keys
// (dropped if a newer change came meanwhile).
export async function refresh(view) {
  S.view = view;
  $('undo').disabled = !view.can_undo || !S.online;
  $('redo').disabled = !view.can_redo || !S.online;
  // The recovery file could not be written (the edits are not kept until it can be, or a save),
  // or, with nothing unsaved, not removed.
  const problem = view.recovery && view.recovery.problem;
  $('unkept').hidden = !problem;
  $('unkept').textContent = !problem ? ''
    : view.unsaved ? `Unsaved edits are not being kept for recovery: ${problem}. Save to keep them.`
      : `The recovery file could not be removed: ${problem}.`;
  // Unsaved: edits no save has written (undoing back to the saved state is saved).
  $('saved-state').textContent = view.unsaved ? '●' : '';
  $('saved-state').title = view.unsaved ? 'unsaved: edits that no save has written yet' : '';
  $('saved-state').setAttribute('aria-label', view.unsaved ? 'unsaved edits' : 'saved');
  document.title = `${view.unsaved ? '● ' : ''}orthoblend studio`;
  $('propagate').checked = view.settings.propagate;
  $('estimator').value = view.settings.estimator;
  $('shrinkage').value = String(view.settings.shrinkage ?? S.info.shrinkage);
  $('shrinkage').disabled = view.settings.estimator !== 'conditional' || !S.online;
  for (const li of $('regions').children) {
    const locked = view.settings.locked.includes(li.dataset.name);
    li.classList.toggle('locked', locked);
    const lock = li.querySelector('input');
    if (lock) lock.checked = locked;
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

export async function loadKeys() {
  S.keys = await fetchKeys();
}

// The key at frame `f`'s time, when the track has one (its exact stored time).
export function keyAtFrame(f) {
  if (!S.keys) return null;
  const t = frameTime(f);
  const times = S.keys.times;
  let lo = 0, hi = times.length;
  while (lo < hi) { const m = (lo + hi) >> 1; if (times[m] < t - 1e-6) lo = m + 1; else hi = m; }
  return lo < times.length && Math.abs(times[lo] - t) <= 1e-6 ? times[lo] : null;
}

/** Whether no edit is in flight or waiting. */
export function idle() {
  return !inFlight && !pending && S.refreshing === 0;
}
