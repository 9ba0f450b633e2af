// The status panel: the daemon's /status JSON (sent every ~0.5 s over the
// live socket) and the page's own figures. Keys the page does not know are
// still shown, in the raw view, so a newer daemon's figures are not hidden.

const $ = (id) => document.getElementById(id);

/** p-th percentile (0..100) of a list of numbers, or null when empty. */
export function percentile(values, p) {
  if (!values.length) return null;
  const sorted = values.slice().sort((a, b) => a - b);
  const rank = Math.min(sorted.length - 1, Math.max(0, Math.ceil((p / 100) * sorted.length) - 1));
  return sorted[rank];
}

function fixed(value, digits, unit = '') {
  return typeof value === 'number' && Number.isFinite(value) ? value.toFixed(digits) + unit : '–';
}

function fillList(dl, rows) {
  dl.replaceChildren();
  for (const [key, value, title] of rows) {
    const dt = document.createElement('dt');
    dt.textContent = key;
    if (title) dt.title = title;
    const dd = document.createElement('dd');
    dd.textContent = value === null || value === undefined || value === '' ? '–' : String(value);
    dl.append(dt, dd);
  }
}

function words(key) {
  return key.replace(/_/g, ' ');
}

/** Why the daemon is in its state, from whichever key explains it. */
function reasonOf(status) {
  // The daemon's reason, unless it only repeats the state's name.
  if (status.reason && status.reason !== status.state) return status.reason;
  const init = status.init || {};
  if (status.state !== 'tracking') {
    if (init.refusal) return init.refusal;
    if (init.pose_refusal) return init.pose_refusal;
  }
  if (status.state === 'tracking' && init.accepted) {
    const a = init.accepted;
    return `initialised at frame ${a.frame}${a.pose ? ` (${words(String(a.pose))})` : ''}`;
  }
  return '';
}

/**
 * @param {object} status the /status JSON
 * @param {object} page {drawnAgesMs, skippedFrames, framesDrawn, takeLength}
 */
export function renderStatus(status, page) {
  const state = status.state || 'unknown';
  const stateEl = $('state');
  stateEl.textContent = state;
  stateEl.className = 'state-' + state;
  $('reason').textContent = reasonOf(status);

  const latency = status.latency_ms;
  const ages = page.drawnAgesMs.slice(-300);
  const rows = [
    ['fps', fixed(status.fps, 1), 'frames per second through the pipeline'],
    ['CPU', fixed(status.cpu_percent, 0, ' %'), 'the daemon\'s CPU use, % of one core'],
    ['latency p50 / p99', latency ? `${fixed(latency.p50, 1)} / ${fixed(latency.p99, 1)} ms` : '–',
      'capture → BVH stream socket'],
    ['drawn age p50 / p99', ages.length ? `${fixed(percentile(ages, 50), 0)} / ${fixed(percentile(ages, 99), 0)} ms` : '–',
      'capture → drawn on this page (wall clocks), last 300 frames'],
    ['frames', status.frames],
    ['stream clients', status.stream_clients],
  ];
  const live = status.live || {};
  if ('clients' in live) rows.push(['page clients', live.clients, 'browsers on /live, this one included']);
  for (const key of ['vmc_clients', 'page_clients', 'live_clients']) {
    if (key in status) rows.push([words(key), status[key]]);
  }
  rows.push(['session', status.session]);
  const take = status.take ? String(status.take).split(/[\\/]/).pop() : 'yes';
  const length = typeof status.take_length_s === 'number' ? `${status.take_length_s.toFixed(1)} s` : page.takeLength;
  rows.push(['recording', status.recording ? `${take}${length ? ` (${length})` : ''}` : 'no', status.take || '']);
  const init = status.init || {};
  rows.push(['initialisation', init.auto === undefined ? '' : init.auto ? 'automatic' : 'manual / file']);
  if (status.camera) {
    rows.push(['camera', `${status.camera.timeouts} timeouts, ${status.camera.reconnects} reconnects, ${status.camera.corrupt_frames} corrupt`]);
  }
  fillList($('figures'), rows);

  const drops = Object.entries(status.drops || {}).map(([cause, count]) => [words(cause), count]);
  if ('frames_dropped' in live) {
    drops.push(['page frames (server)', live.frames_dropped, 'live frames a slow page client lost (drop-oldest), of ' + (live.frames_sent ?? '?') + ' sent']);
  }
  drops.push(['page: frames not drawn', page.skippedFrames, 'replaced by a newer frame before this page decoded them']);
  fillList($('drops'), drops);

  const outputs = status.outputs || {};
  const outputRows = Object.entries(outputs).map(([key, value]) => [words(key), value === null ? 'off' : value]);
  fillList($('outputs'), outputRows.length ? outputRows : [['(not reported)', '']]);

  const error = $('last-error');
  error.hidden = !status.last_error;
  error.textContent = status.last_error ? `Last error: ${status.last_error}` : '';
  $('status-raw').textContent = JSON.stringify(status, null, 2);
}

export function renderConnection(connected, text) {
  const el = $('connection');
  el.textContent = text;
  el.className = 'conn ' + (connected ? 'conn-up' : 'conn-down');
}
