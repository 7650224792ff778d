// orthoblend studio: the page. Every edit is an `orthoblend edit` operation sent to the server,
// which applies it (and the propagation) with the library and answers with the session; the
// page draws the face from the asset's own morph targets with WebGL2.

import { getBytes, getJson, post } from './api.js?token={{TOKEN}}';
import { $, S, frameTime, status } from './state.js?token={{TOKEN}}';
import { idle, refresh } from './edits.js?token={{TOKEN}}';
import { buildRegions, select } from './panels.js?token={{TOKEN}}';
import { gl, parseMesh, setupGl, updateColors } from './view.js?token={{TOKEN}}';
import { screenPointOf, setupViewportInput } from './picking.js?token={{TOKEN}}';
import { curveAxis, fitCurves, keyPoint, setupCurveInput } from './curves.js?token={{TOKEN}}';
import { loop, setFrame, setupControls } from './transport.js?token={{TOKEN}}';
import { setupConnection } from './connection.js?token={{TOKEN}}';

// The clip picker: every animation of the file; another clip is opened by the server (refused
// while the edits are unsaved) and the page starts again on it.
function setupClips() {
  const select = $('clip');
  for (const name of S.info.animations) select.append(new Option(name, name, false, name === S.info.animation));
  $('clip-box').hidden = S.info.animations.length < 2;
  select.addEventListener('change', async () => {
    try {
      await post('/api/clip', { name: select.value });
      location.reload();
    } catch (e) {
      select.value = S.info.animation;
      status(e.message, true);
    }
  });
}

// What a reload keeps, per asset and clip, for this tab: the selected region, the frame, the
// range, the file names and the ease.
const memoryKey = () => `orthoblend-studio:${S.info.input}:${S.info.animation}`;
const fields = ['save-path', 'export-path', 'ease-value'];

function remember() {
  const selected = S.selected >= 0 ? S.info.regions[S.selected].name : null;
  const values = Object.fromEntries(fields.map((id) => [id, $(id).value]));
  sessionStorage.setItem(memoryKey(), JSON.stringify({ selected, frame: S.frame, range: S.range, values }));
}

async function recall() {
  let m = null;
  try { m = JSON.parse(sessionStorage.getItem(memoryKey()) || 'null'); } catch { /* a stale entry */ }
  if (!m) return;
  for (const id of fields) if (typeof m.values?.[id] === 'string') $(id).value = m.values[id];
  const i = S.info.regions.findIndex((r) => r.name === m.selected);
  if (i >= 0) await select(i);
  if (Number.isInteger(m.frame)) setFrame(m.frame);
  if (Array.isArray(m.range) && m.range.length === 2) S.range = m.range;
}

// The keys overlay: `?` anywhere but in a text field, or its button; Escape closes it. On a rig
// asset the slider steps are in the rig's own weights.
function setupKeysHelp() {
  const dialog = $('keys-help');
  const unit = S.info.unit === 'sigma' ? ' σ' : ' (weight)';
  for (const [cls, step] of [['step-coarse', '0.1'], ['step-fine', '0.01'], ['step-page', '1']]) {
    for (const el of dialog.getElementsByClassName(cls)) el.textContent = step + unit;
  }
  $('keys').addEventListener('click', () => dialog.showModal());
  window.addEventListener('keydown', (e) => {
    const t = e.target;
    if (e.key !== '?' || dialog.open || e.ctrlKey || e.metaKey || e.altKey) return;
    if (t instanceof HTMLTextAreaElement || (t instanceof HTMLInputElement && !['range', 'checkbox'].includes(t.type))) return;
    e.preventDefault();
    dialog.showModal();
  });
}

async function start() {
  if (!gl) { status('this browser has no WebGL2', true); return; }
  $('loading').textContent = 'Loading the asset…';
  S.info = await getJson('/api/info');
  $('file').textContent = S.info.input + (S.info.reference ? ` (captured values from ${S.info.reference})` : '');
  $('file').title = $('file').textContent;
  setupClips();
  setupKeysHelp();
  // The ease's default from the asset's rate and key spacing (a reload keeps the user's own).
  $('ease-value').value = String(S.info.frame_ease);
  // Nothing to draw for the markers (a rig asset has none): no toggles for them.
  for (const id of ['markers', 'captured']) $(id).closest('label').hidden = S.info.markers === 0;
  const stem = S.info.input.replace(/\.(glb|gltf)$/i, '');
  $('save-path').value = `${stem}_edited.glb`;
  $('export-path').value = `${stem}_edited.c3d`;
  $('loading').textContent = `Loading the face (${S.info.vertices.toLocaleString()} vertices, ${S.info.names.length} targets)…`;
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
  await recall();
  setupConnection();
  window.addEventListener('pagehide', remember);
  if (S.info.notes.length) status(S.info.notes.join('; '));
  loop(performance.now());
  // Hidden once the first frame is drawn.
  requestAnimationFrame(() => requestAnimationFrame(() => { $('loading').hidden = true; }));
  S.ready = true;
}

// What the browser tests and scripted tours read and drive.
window.studio = {
  get ready() { return S.ready; },
  get selected() { return S.selected >= 0 ? S.info.regions[S.selected].name : null; },
  get range() { return S.range ? S.range.slice() : null; },
  get active() { const b = S.selected >= 0 ? S.info.regions[S.selected].blendshapes.filter((x) => x[1] !== null)[S.active] : null; return b ? b[0] : null; },
  get frame() { return S.frame; },
  get drawn() { return S.drawn; },
  get view() { return S.view; },
  get idle() { return idle(); },
  latencies: S.latencies,
  allWeights: () => Array.from(S.weights),
  names: () => S.info.names.slice(),
  get animation() { return S.info.animation; },
  get rate() { return S.info.rate; },
  get online() { return S.online; },
  setFrame,
  frameTime: (f) => frameTime(f),
  screenPointOf,
  keyPoint,
  curveAxis,
};

start().catch((e) => {
  $('loading').textContent = `could not start: ${e.message}`;
  status(`could not start: ${e.message}`, true);
});
