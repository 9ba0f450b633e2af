// The daemon's HTTP API as seen from the page: the token, JSON requests and
// the live socket's URL.

// Given once in the page's URL (`/?token=TOKEN`); a browser cannot put a
// header on a WebSocket or a download link, so those carry it as a query
// parameter and fetches as the Authorization header.
export const token = new URLSearchParams(location.search).get('token') || '';

/** `path` with `?token=` appended when the page has a token. */
export function withToken(path) {
  if (!token) return path;
  return path + (path.includes('?') ? '&' : '?') + 'token=' + encodeURIComponent(token);
}

/** The live socket's URL on the page's own host. */
export function liveUrl() {
  const scheme = location.protocol === 'https:' ? 'wss:' : 'ws:';
  return withToken(`${scheme}//${location.host}/live`);
}

/**
 * A request to the API. Resolves to {ok, status, body} (body parsed JSON,
 * or null); never throws for an HTTP error, only for a network failure, so
 * callers can show the daemon's own {"error": ...} message.
 */
export async function request(method, path, body) {
  const headers = {};
  if (token) headers.Authorization = 'Bearer ' + token;
  const init = { method, headers };
  if (body !== undefined) {
    headers['Content-Type'] = 'application/json';
    init.body = JSON.stringify(body);
  }
  const response = await fetch(path, init);
  const text = await response.text();
  let parsed = null;
  try {
    parsed = text ? JSON.parse(text) : null;
  } catch {
    parsed = { error: text };
  }
  return { ok: response.ok, status: response.status, body: parsed };
}

/** A one-line account of a failed request: `409: not tracking`. */
export function describeFailure(what, result) {
  const reason = result.body && result.body.error ? result.body.error : 'no reason given';
  return `${what} failed (${result.status}): ${reason}`;
}
