// The live view: the camera's JPEG frames with the tracker's overlays, the
// manual placement (frozen frame, draggable points) and the correction drag.
// The canvas holds input pixels (width x height of the hello), so overlays
// are drawn in the coordinates the daemon sends; CSS scales it to fit.

// How near (CSS px) a press must be to a point to pick it up: about a
// fingertip, and the protocol's figure for the correction drag.
const PICK_RADIUS_CSS_PX = 12;
// Point and line sizes in CSS px, so they look the same at any zoom.
const POINT_RADIUS_CSS_PX = 5;
const PLACEMENT_POINT_RADIUS_CSS_PX = 7;
const BONE_WIDTH_CSS_PX = 3;
const OUTLINE_WIDTH_CSS_PX = 2;

// The subject's own left is drawn cool, their right warm, the midline white,
// so a swapped pair is visible at a glance (the fill shows confidence).
const SIDE_COLOURS = { left: '#4fc3f7', right: '#ff8a65', centre: '#ffffff' };
const SKIN_COLOURS = { face: '#ffd54f', left_hand: '#4fc3f7', right_hand: '#ff8a65' };

function sideOf(name) {
  if (name.startsWith('Left')) return 'left';
  if (name.startsWith('Right')) return 'right';
  return 'centre';
}

/** Confidence 0..1 as colour: red (0) through yellow to green (1). */
function confidenceColour(confidence, alpha) {
  const c = Math.max(0, Math.min(1, Number.isFinite(confidence) ? confidence : 0));
  return `hsla(${Math.round(120 * c)}, 90%, 50%, ${alpha})`;
}

export class LiveView {
  /**
   * @param {HTMLCanvasElement} canvas
   * @param {object} hooks onShown(meta) after a frame is drawn (or received
   *   while frozen: the pipeline keeps running), onCorrect(joint, [x, y]),
   *   onPlacementChange(), overlays() -> {outline, skin, points, labels}
   */
  constructor(canvas, hooks) {
    this.canvas = canvas;
    this.ctx = canvas.getContext('2d');
    this.hooks = hooks;
    this.width = canvas.width;
    this.height = canvas.height;
    this.parents = {};
    this.bitmap = null;
    this.meta = null;
    this.decoding = false;
    this.inbox = []; // frames received, not yet handled (nor acknowledged)
    document.addEventListener('visibilitychange', () => this.pump());
    this.skippedFrames = 0; // frames replaced by a newer one before decode
    this.frozen = null; // {bitmap, meta, points: {name: [x, y]}, origin}
    this.drag = null; // {joint, point: [x, y], mode: 'place'|'correct'}
    canvas.addEventListener('pointerdown', (e) => this.onPointerDown(e));
    canvas.addEventListener('pointermove', (e) => this.onPointerMove(e));
    canvas.addEventListener('pointerup', (e) => this.onPointerUp(e));
    canvas.addEventListener('pointercancel', () => {
      this.drag = null;
      this.redraw();
    });
    this.redraw();
  }

  /** The hello message: image size and the joints' parents. */
  setHello(hello) {
    // Before the first camera frame the daemon may not know the size yet:
    // the first JPEG tells it then (see sizeFromFrame).
    this.sizeKnown = hello.width > 0 && hello.height > 0;
    if (this.sizeKnown) this.setSize(hello.width, hello.height);
    this.parents = {};
    for (const bone of hello.skeleton || []) this.parents[bone.name] = bone.parent;
    this.redraw();
  }

  setSize(width, height) {
    this.width = width;
    this.height = height;
    this.canvas.width = width;
    this.canvas.height = height;
  }

  /** Input size from a frame's JPEG when the hello had none. */
  sizeFromFrame(bitmap, meta) {
    if (this.sizeKnown || !bitmap) return;
    const scale = meta.jpeg_scale > 0 ? meta.jpeg_scale : 1;
    this.setSize(Math.round(bitmap.width / scale), Math.round(bitmap.height / scale));
    this.sizeKnown = true;
  }

  /**
   * A binary frame message: the JSON part and the JPEG bytes. Every frame
   * is acknowledged exactly once (`ack`, on the socket it came by) when the
   * page is done with it:
   * drawn, used while frozen, failed, or skipped for a newer one. The
   * daemon sends only a couple of frames ahead of the acks, so the page's
   * pace is the socket's pace.
   */
  pushFrame(meta, jpeg, ack) {
    this.inbox.push({ meta, jpeg, ack });
    this.pump();
  }

  /** Starts on the newest waiting frame unless busy or hidden. */
  pump() {
    // A hidden tab keeps its frames unacknowledged: the daemon then sends
    // nothing more until it is shown again (and drops, counting, meanwhile).
    if (this.decoding || document.hidden || !this.inbox.length) return;
    const next = this.inbox.pop();
    for (const older of this.inbox) {
      // Newest wins: a slow decoder shows fewer frames, never older ones.
      this.skippedFrames += 1;
      older.ack();
    }
    this.inbox = [];
    this.decoding = true;
    this.show(next).finally(() => {
      this.decoding = false;
      this.pump();
    });
  }

  async show({ meta, jpeg, ack: sendAck }) {
    let acked = false;
    const ack = () => {
      if (!acked) sendAck();
      acked = true;
    };
    try {
      const bitmap = !this.frozen && jpeg.byteLength
        ? await createImageBitmap(new Blob([jpeg], { type: 'image/jpeg' }))
        : null;
      if (this.frozen) {
        // Nothing to draw: the frozen frame stays on screen, but the
        // character and the status follow the running pipeline.
        if (bitmap) bitmap.close();
        ack();
        this.hooks.onShown(meta, false);
        return;
      }
      if (this.bitmap && this.bitmap !== bitmap) this.bitmap.close();
      this.bitmap = bitmap;
      this.sizeFromFrame(bitmap, meta);
      this.meta = meta;
      this.redraw();
      // Acknowledged as soon as it is drawn, before the 3D work, so that
      // the next frame is already on its way meanwhile.
      ack();
      this.hooks.onShown(meta, true);
    } catch (error) {
      console.warn('live frame not shown:', error);
    } finally {
      ack();
    }
  }

  /** Manual placement: keep the current frame on screen. */
  freeze() {
    if (!this.meta) return false;
    this.frozen = { bitmap: this.bitmap, meta: this.meta, points: {} };
    this.drag = null;
    this.redraw();
    return true;
  }

  /** The draggable points of the placement: {name: [x, y]}. */
  setPlacementPoints(points) {
    if (!this.frozen) return;
    const placed = {};
    for (const [name, xy] of Object.entries(points)) placed[name] = [xy[0], xy[1]];
    this.frozen.points = placed;
    this.redraw();
  }

  /** The frozen frame's number and the placed points, or null. */
  placement() {
    if (!this.frozen) return null;
    return { frame: this.frozen.meta.frame, points: this.frozen.points };
  }

  /** The placement's points as they are now, or null before they arrive. */
  placementPoints() {
    if (!this.frozen || !Object.keys(this.frozen.points).length) return null;
    return this.frozen.points;
  }

  unfreeze() {
    this.frozen = null;
    this.drag = null;
    this.redraw();
  }

  /** Client (viewport CSS px) coordinates of input pixel (x, y). */
  clientPointFor(x, y) {
    const rect = this.canvas.getBoundingClientRect();
    return {
      x: rect.left + (x * rect.width) / this.width,
      y: rect.top + (y * rect.height) / this.height,
    };
  }

  /** Input pixel of a pointer event. */
  inputPointOf(event) {
    const rect = this.canvas.getBoundingClientRect();
    return [
      ((event.clientX - rect.left) * this.width) / rect.width,
      ((event.clientY - rect.top) * this.height) / rect.height,
    ];
  }

  /** Input pixels per CSS pixel (the canvas is scaled to fit). */
  pxPerCss() {
    const rect = this.canvas.getBoundingClientRect();
    return rect.width > 0 ? this.width / rect.width : 1;
  }

  /** Points that can be picked up now: {name: [x, y]} and the mode. */
  draggablePoints() {
    if (this.frozen) return { mode: 'place', points: this.frozen.points };
    const meta = this.meta;
    if (!meta || meta.state !== 'tracking' || !Array.isArray(meta.points)) return null;
    const points = {};
    for (const p of meta.points) points[p.name] = [p.x, p.y];
    return { mode: 'correct', points };
  }

  onPointerDown(event) {
    if (event.button !== 0) return;
    const candidates = this.draggablePoints();
    if (!candidates) return;
    const at = this.inputPointOf(event);
    const limit = PICK_RADIUS_CSS_PX * this.pxPerCss();
    let best = null;
    let bestDistance = Infinity;
    for (const [name, xy] of Object.entries(candidates.points)) {
      const d = Math.hypot(xy[0] - at[0], xy[1] - at[1]);
      if (d < bestDistance) {
        bestDistance = d;
        best = name;
      }
    }
    if (best === null || bestDistance > limit) return;
    event.preventDefault();
    try {
      // Keeps the drag when the pointer leaves the canvas.
      this.canvas.setPointerCapture(event.pointerId);
    } catch {
      // A synthetic pointer (some drivers) cannot be captured: drag anyway.
    }
    this.drag = {
      joint: best,
      mode: candidates.mode,
      from: candidates.points[best].slice(),
      point: candidates.points[best].slice(),
    };
    this.redraw();
  }

  onPointerMove(event) {
    if (!this.drag) return;
    const at = this.inputPointOf(event);
    // The point goes where the cursor is (the cursor's tip is what the
    // user aims with), not kept at the offset where it was picked up.
    this.drag.point = this.clampToImage(at);
    if (this.drag.mode === 'place' && this.frozen) {
      this.frozen.points[this.drag.joint] = this.drag.point.slice();
      this.hooks.onPlacementChange();
    }
    this.redraw();
  }

  onPointerUp(event) {
    if (!this.drag) return;
    this.onPointerMove(event);
    const drag = this.drag;
    this.drag = null;
    if (drag.mode === 'correct') this.hooks.onCorrect(drag.joint, drag.point);
    this.redraw();
  }

  clampToImage([x, y]) {
    // Inside the image: the API refuses a point outside it.
    const inside = (v, size) => Math.max(0, Math.min(size - 0.5, v));
    return [inside(x, this.width), inside(y, this.height)];
  }

  redraw() {
    const ctx = this.ctx;
    const { width, height } = this;
    const shown = this.frozen || { bitmap: this.bitmap, meta: this.meta };
    ctx.setTransform(1, 0, 0, 1, 0, 0);
    ctx.fillStyle = '#101418';
    ctx.fillRect(0, 0, width, height);
    if (shown.bitmap) ctx.drawImage(shown.bitmap, 0, 0, width, height);
    else {
      ctx.fillStyle = '#8a96a3';
      ctx.font = `${16 * this.pxPerCss()}px sans-serif`;
      ctx.textAlign = 'center';
      ctx.fillText('waiting for frames…', width / 2, height / 2);
      ctx.textAlign = 'start';
    }
    const meta = shown.meta;
    if (!meta) return;
    const css = this.pxPerCss();
    const overlays = this.hooks.overlays();
    if (overlays.outline && Array.isArray(meta.outline) && meta.outline.length > 1) {
      ctx.beginPath();
      meta.outline.forEach(([x, y], i) => (i ? ctx.lineTo(x, y) : ctx.moveTo(x, y)));
      ctx.closePath();
      ctx.strokeStyle = 'rgba(0, 230, 255, 0.9)';
      ctx.lineWidth = OUTLINE_WIDTH_CSS_PX * css;
      ctx.stroke();
      ctx.fillStyle = 'rgba(0, 230, 255, 0.08)';
      ctx.fill();
    }
    if (overlays.skin && Array.isArray(meta.skin)) {
      for (const blob of meta.skin) {
        const colour = SKIN_COLOURS[blob.label] || '#e1bee7';
        ctx.beginPath();
        ctx.arc(blob.x, blob.y, Math.max(blob.r || 0, 3 * css), 0, 2 * Math.PI);
        ctx.setLineDash([4 * css, 3 * css]);
        ctx.strokeStyle = colour;
        ctx.lineWidth = 1.5 * css;
        ctx.stroke();
        ctx.setLineDash([]);
        if (overlays.labels) this.label(blob.label, blob.x, blob.y - (blob.r || 0) - 4 * css, colour);
      }
    }
    if (this.frozen) {
      this.drawPlacement(this.frozen.points, css, overlays);
      return;
    }
    if (overlays.points && Array.isArray(meta.points)) this.drawTracked(meta.points, css, overlays);
    if (this.drag && this.drag.mode === 'correct') {
      const { from, point, joint } = this.drag;
      ctx.beginPath();
      ctx.moveTo(from[0], from[1]);
      ctx.lineTo(point[0], point[1]);
      ctx.setLineDash([5 * css, 4 * css]);
      ctx.strokeStyle = '#ffffff';
      ctx.lineWidth = 2 * css;
      ctx.stroke();
      ctx.setLineDash([]);
      this.dot(point, PLACEMENT_POINT_RADIUS_CSS_PX * css, 'rgba(255,255,255,0.85)', '#000');
      this.label(joint, point[0] + 9 * css, point[1] - 9 * css, '#ffffff');
    }
  }

  drawTracked(points, css, overlays) {
    const ctx = this.ctx;
    const byName = {};
    for (const p of points) byName[p.name] = p;
    ctx.lineCap = 'round';
    for (const p of points) {
      const parent = byName[this.parents[p.name]];
      if (!parent) continue;
      const confidence = Math.min(p.confidence ?? 0, parent.confidence ?? 0);
      ctx.beginPath();
      ctx.moveTo(parent.x, parent.y);
      ctx.lineTo(p.x, p.y);
      ctx.strokeStyle = confidenceColour(confidence, 0.35 + 0.55 * confidence);
      ctx.lineWidth = BONE_WIDTH_CSS_PX * css;
      ctx.stroke();
    }
    for (const p of points) {
      const c = p.confidence ?? 0;
      this.dot([p.x, p.y], POINT_RADIUS_CSS_PX * css, confidenceColour(c, 0.45 + 0.55 * c),
        SIDE_COLOURS[sideOf(p.name)]);
      if (overlays.labels) this.jointLabel(p.name, [p.x, p.y], css);
    }
  }

  drawPlacement(points, css) {
    const ctx = this.ctx;
    ctx.lineCap = 'round';
    for (const [name, xy] of Object.entries(points)) {
      const parent = points[this.parents[name]];
      if (!parent) continue;
      ctx.beginPath();
      ctx.moveTo(parent[0], parent[1]);
      ctx.lineTo(xy[0], xy[1]);
      ctx.strokeStyle = 'rgba(255, 255, 255, 0.7)';
      ctx.lineWidth = 2 * css;
      ctx.stroke();
    }
    for (const [name, xy] of Object.entries(points)) {
      const active = this.drag && this.drag.joint === name;
      this.dot(xy, PLACEMENT_POINT_RADIUS_CSS_PX * css, active ? '#ffffff' : SIDE_COLOURS[sideOf(name)], '#000');
      // Names always show while placing: the user must know which is which.
      this.jointLabel(name, xy, css);
    }
  }

  dot([x, y], radius, fill, stroke) {
    const ctx = this.ctx;
    ctx.beginPath();
    ctx.arc(x, y, radius, 0, 2 * Math.PI);
    ctx.fillStyle = fill;
    ctx.fill();
    ctx.lineWidth = 1.5 * this.pxPerCss();
    ctx.strokeStyle = stroke;
    ctx.stroke();
  }

  label(text, x, y, colour, align = 'left') {
    const ctx = this.ctx;
    const css = this.pxPerCss();
    ctx.font = `${11 * css}px sans-serif`;
    ctx.textAlign = align;
    ctx.lineWidth = 3 * css;
    ctx.strokeStyle = 'rgba(0,0,0,0.75)';
    ctx.strokeText(text, x, y);
    ctx.fillStyle = colour;
    ctx.fillText(text, x, y);
    ctx.textAlign = 'left';
  }

  /** A joint's name beside its point: the subject's right (image left) to the left. */
  jointLabel(name, [x, y], css) {
    const side = sideOf(name);
    const right = side === 'right';
    const dx = (right ? -9 : 9) * css;
    this.label(name, x + dx, y - 7 * css, SIDE_COLOURS[side], right ? 'right' : 'left');
  }
}
