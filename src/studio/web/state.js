// The page's state: the session as the server last described it, what is shown and selected,
// and the small helpers every part of the page shares.

export const $ = (id) => document.getElementById(id);

export const S = {
  info: null, view: null, mesh: null,
  weights: null, original: null, // frames x targets, in S.info.unit (sigmas, or a rig's weights)
  keys: null, // keys of the selected region's curves
  frame: 0, time: 0, playing: false, speed: 1, drawn: 0, // faces drawn so far
  playheadDirty: false, // the frame moved: the curves' playhead wants drawing again
  selected: -1, active: 0, // selected region, active curve within it
  range: null, // [t0, t1] seconds
  selKey: null, // { name, time }
  latencies: [], shown: [], // edits (their start times) waiting for the frame that shows them
  dirty: true, curvesDirty: true, ready: false, lockedKey: '', refreshing: 0,
  online: true, // false while the server is lost or a recovery waits for an answer
  busy: 0, // long requests of our own in flight (a save)
};

export function status(text, error = false) {
  $('status').textContent = text;
  $('status').classList.toggle('error', error);
}

export const fmt = (x) => String(Math.round(x * 1e4) / 1e4);
export const frameTime = (f) => f / S.info.rate;
export const width = () => S.info.names.length;
export const weightAt = (arr, f, c) => arr[f * width() + c];
/** The unit's sign after a value: σ for sigmas, nothing for a rig's own weights. */
export const unitSign = () => (S.info.unit === 'sigma' ? 'σ' : '');
/** The span of the sliders and curves of `targets`: the least and greatest of their ranges. */
export function rangeOf(targets) {
  if (!targets.length) return [-4, 4];
  return [Math.min(...targets.map((t) => S.info.ranges[t][0])), Math.max(...targets.map((t) => S.info.ranges[t][1]))];
}

/** The ease field's seconds (0 when it holds no positive number). */
export function easeSeconds() {
  const e = Number($('ease-value').value);
  return Number.isFinite(e) && e > 0 ? e : 0;
}

/** The ease of a range edit as its spec's suffix (`~SECONDS`), from the ease field. */
export function easeSuffix() {
  const e = easeSeconds();
  return e > 0 ? `~${e}` : '';
}

function quote(a) {
  return /^[\w@.,=:/+-]+$/.test(a) ? a : `'${a.replace(/'/g, `'\\''`)}'`;
}

export function showCommand() {
  const out = $('save-path').value || 'EDITED.glb';
  const args = ['orthoblend', 'edit', S.info.input, '-o', out, ...S.view.command];
  $('command').textContent = args.map(quote).join(' ');
}

let gestureCounter = Date.now();
/** A new gesture id: the operations of one drag replace each other on the server. */
export const newGesture = () => ++gestureCounter;
