// The link to the server: a heartbeat notices a server that stopped or hangs within a few
// seconds, says so in a banner and turns off every control that needs the server until it is
// back; a recovery found at the start is answered (recover or discard) before any edit.

import { getJson, post } from './api.js?token={{TOKEN}}';
import { $, S, status } from './state.js?token={{TOKEN}}';
import { idle, refresh } from './edits.js?token={{TOKEN}}';

const BEAT_MS = 1000;
const TIMEOUT_MS = 2000;
const RETRY_MS = 300;

// Why the edit controls are off: 'lost' (no server), 'pending' (a recovery waits).
const reasons = new Set();
// The controls that need the server; the transport and the view stay the page's own.
const controls = () => document.querySelectorAll(
  'header button, header input, header select, #regions-panel input, #regions-panel select, '
  + '#sliders input, #curve-tools button, #curve-tools input, #recovery-box button');

function block(reason, on) {
  const was = S.online;
  if (on) reasons.add(reason); else reasons.delete(reason);
  S.online = reasons.size === 0;
  if (was === S.online) return;
  document.body.classList.toggle('blocked', !S.online);
  for (const c of controls()) {
    if (c.closest('#recovery-box')) continue;
    if (!S.online && !c.disabled) { c.disabled = true; c.dataset.blocked = '1'; }
    else if (S.online && c.dataset.blocked) { c.disabled = false; delete c.dataset.blocked; }
  }
  if (S.online && S.view) {
    $('undo').disabled = !S.view.can_undo;
    $('redo').disabled = !S.view.can_redo;
    $('delete-key').disabled = !S.selKey;
  }
}

function showLost(text) {
  const kept = S.view && S.view.recovery && !S.view.recovery.problem
    ? ` Unsaved edits are kept in ${S.view.recovery.path}.` : '';
  $('lost-text').textContent = text + kept;
  $('lost').hidden = false;
  block('lost', true);
}

async function back() {
  $('lost').hidden = true;
  block('lost', false);
  status('the server is back');
  // Whatever changed meanwhile (another page, a restart of the same session) is shown.
  await refresh(await getJson('/api/state'));
}

// Beats missed in a row: two make a lost server (one refused connection can be a full queue).
let misses = 0;

async function beat() {
  let next = BEAT_MS;
  try {
    const ping = await getJson('/api/ping', {}, AbortSignal.timeout(TIMEOUT_MS));
    misses = 0;
    if (reasons.has('lost')) await back();
    else if (S.view && ping.version !== S.view.version && idle()) await refresh(await getJson('/api/state'));
  } catch (e) {
    if (e.status === 403) {
      showLost('Another studio answers at this address (a new token): open the address it printed.');
    } else if (e.name !== 'TimeoutError' || S.busy === 0) {
      // A save of our own holds the server up: a slow beat then means nothing.
      misses++;
      next = RETRY_MS;
      if (misses >= 2) showLost('The studio server is not answering: edits, undo and save are off until it is back.');
    }
  } finally {
    setTimeout(beat, next);
  }
}

function when(seconds) {
  return new Date(seconds * 1000).toLocaleString();
}

// A recovery found at the start: what it holds, and the two answers.
function offerRecovery(pending) {
  $('recovery-text').textContent = `An earlier studio on this asset stopped with ${pending.ops} unsaved `
    + `operation${pending.ops === 1 ? '' : 's'} on the clip ${pending.animation} (kept ${when(pending.written)}).`;
  $('recovery-command').textContent = `orthoblend edit ${S.info.input} -o OUT ${pending.command.join(' ')}`;
  $('recovery-box').hidden = false;
  block('pending', true);
  $('recover').focus();
}

async function answer(action) {
  try {
    S.busy++;
    const view = await post('/api/recovery', { action }).finally(() => { S.busy--; });
    if (action === 'recover') { location.reload(); return; }
    $('recovery-box').hidden = true;
    block('pending', false);
    status('the earlier unsaved edit is discarded');
    await refresh(view);
  } catch (e) {
    status(e.message, true);
  }
}

/** Starts the heartbeat; offers a recovery the session found. */
export function setupConnection() {
  $('recover').addEventListener('click', () => answer('recover'));
  $('discard').addEventListener('click', () => answer('discard'));
  const pending = S.view.recovery && S.view.recovery.pending;
  if (pending) offerRecovery(pending);
  setTimeout(beat, BEAT_MS);
}
