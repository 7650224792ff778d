// The server's API: every request carries the session's token; errors come back as
// exceptions with the server's one-line message and the HTTP status.

const token = document.querySelector('meta[name=token]').content;

function url(path, params = {}) {
  const u = new URL(path, location.origin);
  u.searchParams.set('token', token);
  for (const [k, v] of Object.entries(params)) u.searchParams.set(k, v);
  return u;
}

async function reply(r) {
  if (r.ok) return r;
  let msg = r.statusText;
  try { msg = (await r.json()).error || msg; } catch { /* not JSON */ }
  const e = new Error(msg);
  e.status = r.status;
  throw e;
}

export const getJson = async (path, params, signal) => (await reply(await fetch(url(path, params), { signal }))).json();
export const getBytes = async (path) => (await reply(await fetch(url(path)))).arrayBuffer();
export const post = async (path, body = {}) =>
  (await reply(await fetch(url(path), {
    method: 'POST', headers: { 'Content-Type': 'application/json' }, body: JSON.stringify(body),
  }))).json();
