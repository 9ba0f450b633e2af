// The studio page: wires the live socket, the live view, the 3D character,
// the status panel and the controls. Protocol: the README's "Studio page".
import { request, describeFailure, liveUrl, withToken } from './api.js';
import { LiveView } from './live.js';
import { Character } from './character.js';
import { renderStatus, renderConnection } from './status.js';

const $ = (id) => document.getElementById(id);

// Reconnect delays: quick at first (a daemon restart takes about a second),
// then no more than one attempt every 8 s while the daemon is away.
const RECONNECT_FIRST_MS = 250;
const RECONNECT_MAX_MS = 8000;
// The protocol's window for the drawn-age figures.
const DRAWN_AGES_KEPT = 2000;
// How often the takes list is refreshed while a take is being written (its
// size and frame count grow), and otherwise.
const TAKES_REFRESH_RECORDING_MS = 2000;
const TAKES_REFRESH_IDLE_MS = 15000;

// The hooks a browser test reads (the protocol's window.studio).
const studio = {
  framesDrawn: 0,
  lastFrame: null,
  drawnAgesMs: [], // Date.now() - capture_unix_ms when each frame was drawn
  drawnSinceSentMs: [], // Date.now() - sent_unix_ms, the same frames
  hello: null,
  status: null,
  frozenFrame: null, // the frame manual placement is on, or null
  placementReady: false, // the placement's suggested points have arrived
  characterJointWorld: () => (character ? character.jointWorld() : {}),
  clientPointFor: (x, y) => live.clientPointFor(x, y),
  // Manual placement's frame and points ({frame, points: {name: [x, y]}}), or null.
  placement: () => live.placement(),
  // The 17 placement points as they are now (input px, as #btn-start posts
  // them), or null when not placing or before they arrived.
  placementPoints: () => placedPoints(),
  lastStatus: null, // the last status JSON (socket or fetch)
};
window.studio = studio;

const overlayBoxes = {
  outline: $('ov-outline'),
  skin: $('ov-skin'),
  points: $('ov-points'),
  labels: $('ov-labels'),
};
const overlays = () => Object.fromEntries(Object.entries(overlayBoxes).map(([k, box]) => [k, box.checked]));

const live = new LiveView($('live'), {
  overlays,
  onShown(meta, drawn) {
    if (drawn) {
      studio.framesDrawn += 1;
      studio.lastFrame = meta;
      const now = Date.now();
      keep(studio.drawnAgesMs, now - meta.capture_unix_ms);
      // The page's and the socket's share of it (from the daemon's send).
      keep(studio.drawnSinceSentMs, now - meta.sent_unix_ms);
    }
    if (!character) return;
    const moved = character.applyMotion(meta.motion);
    character.setLive(moved && meta.state === 'tracking');
    character.renderPose();
  },
  onCorrect(joint, point) {
    command(`Correct ${joint}`, 'POST', '/correct', { joint, point: point.map(round1) });
  },
  onPlacementChange() {},
});
for (const box of Object.values(overlayBoxes)) box.addEventListener('change', () => live.redraw());

// Without WebGL the rest of the page still works: the 3D view says why.
let character = null;
try {
  character = new Character($('view3d'));
} catch (error) {
  $('view3d').hidden = true;
  $('view3d-error').hidden = false;
  $('view3d-error').textContent = `No 3D view: this browser could not start WebGL (${error.message}).`;
}
$('follow').addEventListener('change', (e) => character && (character.follow = e.target.checked));
Object.defineProperty(studio, 'renderedFrames3d', { get: () => (character ? character.renderedFrames : 0), enumerable: true });
// The last 3D renders' main-thread time (ms): what the character costs;
// the WebGL renderer's name (a software one renders less often).
Object.defineProperty(studio, 'render3dMs', { get: () => (character ? character.renderMs : []), enumerable: true });
studio.renderer3d = character ? character.rendererName : null;
studio.quality3d = character ? character.quality : null; // 'high' or 'low' (see character.js)

/** Appends a finite number to one of the age lists, keeping the last 2000. */
function keep(list, value) {
  if (!Number.isFinite(value)) return;
  list.push(value);
  if (list.length > DRAWN_AGES_KEPT) list.splice(0, list.length - DRAWN_AGES_KEPT);
}

/** The placement's points rounded as they are posted, or null. */
function placedPoints() {
  const points = live.placementPoints();
  if (!points) return null;
  return Object.fromEntries(Object.entries(points).map(([name, xy]) => [name, xy.map(round1)]));
}

function round1(v) {
  return Math.round(v * 10) / 10;
}

function say(text, isError = false) {
  const el = $('message');
  el.textContent = text;
  el.className = isError ? 'error' : '';
}

/** Sends a command; shows the daemon's answer. Resolves to the result or null. */
async function command(what, method, path, body) {
  try {
    const result = await request(method, path, body);
    if (result.ok) say(`${what}: done (${result.status})`);
    else say(describeFailure(what, result), true);
    return result;
  } catch (error) {
    say(`${what}: no answer from the daemon (${error.message})`, true);
    return null;
  }
}

// ---- live socket

let reconnectDelayMs = RECONNECT_FIRST_MS;
const decoder = new TextDecoder();

function connect() {
  renderConnection(false, 'connecting…');
  const socket = new WebSocket(liveUrl());
  socket.binaryType = 'arraybuffer';
  socket.onmessage = (event) => {
    if (typeof event.data === 'string') onText(event.data);
    else onBinary(event.data, socket);
  };
  socket.onclose = () => {
    renderConnection(false, `disconnected: retrying in ${(reconnectDelayMs / 1000).toFixed(1)} s`);
    setTimeout(connect, reconnectDelayMs);
    reconnectDelayMs = Math.min(RECONNECT_MAX_MS, reconnectDelayMs * 2);
  };
  socket.onerror = () => socket.close();
}

function onText(text) {
  let message;
  try {
    message = JSON.parse(text);
  } catch {
    console.warn('live: not JSON:', text.slice(0, 80));
    return;
  }
  if (message.type === 'hello') {
    reconnectDelayMs = RECONNECT_FIRST_MS;
    renderConnection(true, 'live');
    studio.hello = message;
    live.setHello(message);
    // A daemon with no subject yet may send no skeleton; a later hello (a
    // new session's bone lengths) rebuilds the character.
    if (character && Array.isArray(message.skeleton) && message.skeleton.length && Array.isArray(message.joints)) {
      try {
        character.setSkeleton(message.skeleton, message.joints);
      } catch (error) {
        say(`3D view: the daemon's skeleton is unusable (${error.message})`, true);
      }
    }
  } else if (message.type === 'status') {
    onStatus(message);
  }
}

function onBinary(buffer, socket) {
  // u32 little-endian J, J bytes of JSON, then the JPEG.
  const jsonLength = buffer.byteLength >= 4 ? new DataView(buffer).getUint32(0, true) : Infinity;
  let meta = null;
  try {
    if (4 + jsonLength <= buffer.byteLength) meta = JSON.parse(decoder.decode(new Uint8Array(buffer, 4, jsonLength)));
  } catch {
    meta = null;
  }
  if (!meta) {
    console.warn('live: a frame with a broken header');
    // Still acknowledged, or the daemon would wait for it for ever.
    if (socket.readyState === WebSocket.OPEN) socket.send(JSON.stringify({ type: 'ack', frame: null }));
    return;
  }
  // The daemon paces frames by these acks (a couple in flight): one per
  // frame, on the socket it came by (a frame from before a reconnect is
  // not the new socket's to acknowledge).
  const ack = () => {
    if (socket.readyState === WebSocket.OPEN) socket.send(JSON.stringify({ type: 'ack', frame: meta.frame }));
  };
  live.pushFrame(meta, new Uint8Array(buffer, 4 + jsonLength), ack);
}

// ---- status

let recordingSince = null;
let lastRecording;
function onStatus(status) {
  studio.status = status;
  studio.lastStatus = status;
  if (status.recording && recordingSince === null) recordingSince = Date.now();
  if (!status.recording) recordingSince = null;
  let takeLength = '';
  if (status.recording) {
    const recordingTake = takes.find((t) => t.recording);
    const parts = [];
    if (recordingSince !== null) parts.push(`${((Date.now() - recordingSince) / 1000).toFixed(0)} s seen here`);
    if (recordingTake && recordingTake.frames) parts.push(`${recordingTake.frames} frames`);
    takeLength = parts.join(', ');
  }
  renderStatus(status, {
    drawnAgesMs: studio.drawnAgesMs,
    skippedFrames: live.skippedFrames,
    takeLength,
  });
  const recordButton = $('btn-record');
  recordButton.textContent = status.recording ? 'Stop recording' : 'Start recording';
  recordButton.classList.toggle('recording', !!status.recording);
  $('record-info').textContent = status.recording ? `● ${String(status.take || '').split(/[\\/]/).pop()}` : '';
  if (status.recording !== lastRecording) {
    lastRecording = status.recording;
    refreshTakes();
  }
}

// ---- takes

let takes = [];
async function refreshTakes() {
  let result;
  try {
    result = await request('GET', '/takes');
  } catch {
    return;
  }
  if (!result.ok || !result.body || !Array.isArray(result.body.takes)) return;
  takes = result.body.takes;
  const list = $('takes');
  list.replaceChildren();
  if (!takes.length) {
    const li = document.createElement('li');
    li.className = 'empty';
    li.textContent = 'no takes yet';
    list.append(li);
  }
  for (const take of takes) {
    const li = document.createElement('li');
    // The take being written has no link: its frame count is patched only
    // when it closes, and the daemon refuses to serve it until then.
    const a = document.createElement(take.recording ? 'span' : 'a');
    if (!take.recording) {
      // A link cannot carry a header: the token goes in the query.
      a.href = withToken('/takes/' + encodeURIComponent(take.name));
      a.download = take.name;
    }
    a.textContent = take.name;
    const info = document.createElement('span');
    info.className = 'take-info';
    const when = take.modified_unix_s ? new Date(take.modified_unix_s * 1000).toLocaleString() : '';
    const frames = take.frames === null || take.frames === undefined ? '? frames' : `${take.frames} frames`;
    const size = Number.isFinite(take.bytes) ? `${(take.bytes / 1024).toFixed(0)} KiB` : '? KiB';
    info.textContent = ` ${frames}, ${size}${when ? ', ' + when : ''}${take.recording ? ' (recording)' : ''}`;
    li.append(a, info);
    list.append(li);
  }
}
function scheduleTakes() {
  const recording = studio.status && studio.status.recording;
  setTimeout(async () => {
    await refreshTakes();
    scheduleTakes();
  }, recording ? TAKES_REFRESH_RECORDING_MS : TAKES_REFRESH_IDLE_MS);
}

// ---- controls

$('btn-background').addEventListener('click', () => command('Relearn background', 'POST', '/background'));
$('btn-auto').addEventListener('click', () => command('Initialise', 'POST', '/init', { auto: true }));

function setPlacing(placing) {
  $('btn-freeze').disabled = placing;
  $('btn-start').disabled = !placing;
  $('btn-cancel').disabled = !placing;
  $('freeze-banner').hidden = !placing;
  $('live-hint').hidden = placing;
}

function cancelPlacement() {
  live.unfreeze();
  studio.frozenFrame = null;
  studio.placementReady = false;
  setPlacing(false);
}

$('btn-freeze').addEventListener('click', async () => {
  // Freeze at once, on the frame the user is looking at; the suggested
  // points fill in when the daemon answers.
  if (!live.freeze()) {
    say('Freeze: no frame yet', true);
    return;
  }
  studio.frozenFrame = live.placement().frame;
  studio.placementReady = false;
  $('freeze-frame').textContent = String(studio.frozenFrame);
  $('freeze-origin').textContent = '…';
  setPlacing(true);
  let result;
  try {
    result = await request('GET', '/init/suggest');
  } catch (error) {
    result = { ok: false, status: 'no answer', body: { error: error.message } };
  }
  if (!live.placement()) return; // cancelled meanwhile
  if (!result.ok || !result.body || !result.body.points) {
    say(describeFailure('Freeze (GET /init/suggest)', result), true);
    cancelPlacement();
    return;
  }
  live.setPlacementPoints(result.body.points);
  $('freeze-origin').textContent = result.body.origin || 'the daemon';
  studio.placementReady = true;
  say(`Frozen on frame ${studio.frozenFrame}: drag the points, then Start tracking`);
});

$('btn-start').addEventListener('click', async () => {
  const placement = live.placement();
  const points = placedPoints();
  if (!placement || !points) return;
  const result = await command('Start tracking', 'POST', '/init', { frame: placement.frame, points });
  if (result && result.ok) cancelPlacement();
});

$('btn-cancel').addEventListener('click', () => {
  cancelPlacement();
  say('Placement cancelled');
});

$('btn-record').addEventListener('click', async () => {
  const recording = !!(studio.status && studio.status.recording);
  const result = await command(recording ? 'Stop recording' : 'Start recording', 'POST',
    recording ? '/record/stop' : '/record/start');
  // Show the new state at once rather than at the next status message, so
  // a second click toggles back instead of repeating the first request.
  if (result && result.ok && studio.status) onStatus({ ...studio.status, recording: !recording });
  setTimeout(refreshTakes, 300);
});

// ---- start

setPlacing(false);
request('GET', '/status')
  .then((result) => result.ok && onStatus(result.body))
  .catch(() => {});
refreshTakes();
scheduleTakes();
connect();
