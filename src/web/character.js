// The 3D view: a mannequin on the daemon's 17-joint skeleton, driven by the
// BVH motion line exactly as a BVH client would read it. Units are cm, Y up,
// the subject faces +Z (the BVH rest pose), so world positions here are BVH
// positions.
import * as THREE from 'three';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';

const DEG = Math.PI / 180;
const RENDER_TIMES_KEPT = 300;
// On a software rasteriser (SwiftShader in headless Chromium, llvmpipe)
// the page's main thread waits for each WebGL frame (the compositor reads
// it back): measured there, a render with MSAA, shadow maps and PBR
// materials cost 94-130 ms, which delays the live view by as much. So the
// "low" quality, picked automatically on such a renderer: no MSAA, 0.75 of
// the CSS resolution, Lambert materials, a soft blob under the figure
// instead of a shadow map, and at most 5 renders a second (25 ms each
// there). `?quality=high` or `?quality=low` in the page's URL overrides.
const SOFTWARE_RENDERER = /swiftshader|llvmpipe|softpipe|software/i;
// A pose's render that the interval held back waits for the next live
// frame (renderPose, right after it is drawn, when the main thread has a
// frame period to spare) and runs by itself only once no frame has come
// for this long (longer than a 30 fps frame period): the live feed stopped.
// A render started at any other moment holds the next live frame for as
// long as it takes (25 ms on SwiftShader): the tail of capture -> drawn.
const LIVE_IDLE_MS = 100;
const QUALITY = {
  high: { antialias: true, pixelRatioCap: 2, shadows: true, lambert: false, minRenderIntervalMs: 0 },
  low: { antialias: false, pixelRatioCap: 0.75, shadows: false, lambert: true, minRenderIntervalMs: 200 },
};

/** The WebGL renderer's name (for the software check), or ''. */
function webglRendererName() {
  const probe = document.createElement('canvas').getContext('webgl2');
  if (!probe) return '';
  const info = probe.getExtension('WEBGL_debug_renderer_info');
  const name = String(probe.getParameter(info ? info.UNMASKED_RENDERER_WEBGL : probe.RENDERER) || '');
  const lose = probe.getExtension('WEBGL_lose_context');
  if (lose) lose.loseContext();
  return name;
}

// Limb thickness for a 170 cm subject (cm), scaled by the subject's stature;
// roughly an adult's: thigh 16 cm across at the top, forearm 7 cm.
const REFERENCE_STATURE_CM = 170;
// [parent, child-pattern] -> {r0, r1 radii at parent and child end, depth:
// flattening front to back (the torso is wider than deep), part}.
const SEGMENTS = [
  { from: 'Hips', to: 'Spine', r0: 13, r1: 12, depth: 0.66, part: 'torso' },
  { from: 'Spine', to: 'Chest', r0: 12, r1: 14.5, depth: 0.62, part: 'torso' },
  { from: 'Chest', to: 'Neck', r0: 14.5, r1: 9, depth: 0.6, part: 'torso' },
  { from: 'Chest', to: /UpperArm$/, r0: 6, r1: 5.5, depth: 0.85, part: 'torso' },
  { from: 'Neck', to: 'Head', r0: 5, r1: 4.5, depth: 1, part: 'skin' },
  { from: /UpperArm$/, to: /LowerArm$/, r0: 5.6, r1: 4.4, depth: 1, part: 'limb' },
  { from: /LowerArm$/, to: /Hand$/, r0: 4.3, r1: 3.1, depth: 1, part: 'limb' },
  { from: 'Hips', to: /UpperLeg$/, r0: 10, r1: 8.5, depth: 0.85, part: 'torso' },
  { from: /UpperLeg$/, to: /LowerLeg$/, r0: 8.6, r1: 5.8, depth: 1, part: 'limb' },
  { from: /LowerLeg$/, to: /Foot$/, r0: 5.4, r1: 3.8, depth: 1, part: 'limb' },
];
const HEAD_RADIUS_OF_TOP_OFFSET = 0.95; // the head's top end site is about one head radius above its centre
const HAND_WIDTH_CM = 4.2;
const HAND_THICKNESS_CM = 1.8;
const FOOT_WIDTH_CM = 4.5;
const FOOT_HEIGHT_CM = 3.2;

// A mannequin's colours: the subject's left cool and right warm, as in the
// live view, so a mirrored track is obvious in both.
const COLOURS = {
  torso: 0xd7dde2,
  skin: 0xe9d8c4,
  left: 0x86b6d8,
  right: 0xe9a586,
  joint: 0x5d6d7a,
};

/** A radial gradient, dark in the middle: the blob shadow's texture. */
function blobTexture() {
  const size = 64;
  const canvas = document.createElement('canvas');
  canvas.width = size;
  canvas.height = size;
  const ctx = canvas.getContext('2d');
  const gradient = ctx.createRadialGradient(size / 2, size / 2, 0, size / 2, size / 2, size / 2);
  gradient.addColorStop(0, 'rgba(0,0,0,0.55)');
  gradient.addColorStop(1, 'rgba(0,0,0,0)');
  ctx.fillStyle = gradient;
  ctx.fillRect(0, 0, size, size);
  const texture = new THREE.CanvasTexture(canvas);
  texture.colorSpace = THREE.SRGBColorSpace;
  return texture;
}

function matches(pattern, name) {
  return typeof pattern === 'string' ? pattern === name : pattern.test(name);
}

function sideOf(name) {
  if (name.startsWith('Left')) return 'left';
  if (name.startsWith('Right')) return 'right';
  return null;
}

export class Character {
  constructor(canvas) {
    this.canvas = canvas;
    this.renderedFrames = 0;
    this.dirty = true;
    this.viewDirty = true;
    this.follow = true;
    this.bones = {};
    this.joints = [];
    this.figure = null;
    this.restRootHeightCm = 90;

    this.rendererName = webglRendererName();
    const asked = new URLSearchParams(location.search).get('quality');
    this.quality = QUALITY[asked] ? asked : SOFTWARE_RENDERER.test(this.rendererName) ? 'low' : 'high';
    const quality = QUALITY[this.quality];
    this.minRenderIntervalMs = quality.minRenderIntervalMs;
    this.lambert = quality.lambert;
    // preserveDrawingBuffer: a test (or a user's "save image") can read
    // the canvas after it was shown.
    const renderer = new THREE.WebGLRenderer({ canvas, antialias: quality.antialias, preserveDrawingBuffer: true });
    renderer.setPixelRatio(Math.min(window.devicePixelRatio || 1, quality.pixelRatioCap));
    renderer.shadowMap.enabled = quality.shadows;
    renderer.shadowMap.type = THREE.PCFShadowMap;
    renderer.outputColorSpace = THREE.SRGBColorSpace;
    this.renderer = renderer;

    const scene = new THREE.Scene();
    scene.background = new THREE.Color(0x1c2229);
    scene.fog = new THREE.Fog(0x1c2229, 600, 1600);
    this.scene = scene;

    this.camera = new THREE.PerspectiveCamera(42, 1, 1, 5000);
    // In front of the subject (who faces +Z), a little to their left and above.
    this.camera.position.set(100, 130, 305);

    scene.add(new THREE.HemisphereLight(0xdfe9f3, 0x3a3328, 1.6));
    const sun = new THREE.DirectionalLight(0xffffff, 2.2);
    sun.position.set(150, 320, 220);
    sun.castShadow = quality.shadows;
    // 1024² over the 3.2 m box: 3 mm texels, sharp enough for a figure.
    sun.shadow.mapSize.set(1024, 1024);
    // The shadow box follows the figure (see followFigure), about 3 m wide.
    const box = sun.shadow.camera;
    box.left = -160;
    box.right = 160;
    box.top = 160;
    box.bottom = -160;
    box.near = 50;
    box.far = 900;
    sun.shadow.bias = -0.0005;
    sun.shadow.radius = 3; // soft edges (PCF)
    scene.add(sun, sun.target);
    this.sun = sun;
    this.sunOffset = sun.position.clone();

    const floor = new THREE.Mesh(
      new THREE.PlaneGeometry(4000, 4000),
      quality.lambert
        ? new THREE.MeshLambertMaterial({ color: 0x2a323a })
        : new THREE.MeshStandardMaterial({ color: 0x2a323a, roughness: 0.95 }),
    );
    floor.rotation.x = -Math.PI / 2;
    floor.receiveShadow = true;
    scene.add(floor);
    // Without a shadow map, a soft dark disc under the hips still puts the
    // figure on the floor.
    this.blob = null;
    if (!quality.shadows) {
      this.blob = new THREE.Mesh(
        new THREE.CircleGeometry(45, 32),
        new THREE.MeshBasicMaterial({ map: blobTexture(), transparent: true, depthWrite: false }),
      );
      this.blob.rotation.x = -Math.PI / 2;
      this.blob.position.y = 0.1;
      scene.add(this.blob);
    }
    // 50 cm squares, 10 m across: enough to see the figure travel.
    const grid = new THREE.GridHelper(1000, 20, 0x8fa3b5, 0x4a5866);
    grid.position.y = 0.05;
    scene.add(grid);

    this.controls = new OrbitControls(this.camera, canvas);
    this.controls.target.set(0, 88, 0);
    this.controls.minDistance = 60;
    this.controls.maxDistance = 2000;
    this.controls.maxPolarAngle = Math.PI * 0.495; // stay above the floor
    // followFigure moves the camera with the hips on every pose: that
    // change is the pose's, rendered after the live frame.
    this.following = false;
    this.controls.addEventListener('change', () => {
      if (!this.following) this.markView();
    });
    this.controls.update();

    this.materials = {};
    for (const [key, colour] of Object.entries(COLOURS)) {
      this.materials[key] = quality.lambert
        ? new THREE.MeshLambertMaterial({ color: colour })
        : new THREE.MeshStandardMaterial({ color: colour, roughness: 0.55, metalness: 0.05 });
    }

    new ResizeObserver(() => this.resize()).observe(canvas);
    this.resize();
    // Rendered only when something changed and the canvas is on screen:
    // a scrolled-away view costs nothing.
    this.onScreen = true;
    new IntersectionObserver((entries) => {
      this.onScreen = entries[entries.length - 1].isIntersecting;
      if (this.onScreen) this.markView();
    }).observe(canvas);
    this.renderMs = []; // the last renders' main-thread time
    this.lastRenderAt = -Infinity;
    this.trailingRender = null;
    // Orbiting, resizing: rendered on the next animation frame. A new pose
    // is rendered by renderPose, right after the live view drew its frame.
    const loop = () => {
      if (this.viewDirty) this.renderNow(0);
      requestAnimationFrame(loop);
    };
    requestAnimationFrame(loop);
  }

  /** Orbiting, resizing, scrolling back: rendered on an animation frame. */
  markView() {
    this.dirty = true;
    this.viewDirty = true;
  }

  /**
   * Renders now unless the last render is less than the quality's interval
   * ago; then once the interval is over plus `waitMs` (see LIVE_IDLE_MS),
   * unless a later call did it first.
   */
  renderNow(waitMs) {
    if (!this.onScreen) return;
    const start = performance.now();
    if (start - this.lastRenderAt < this.minRenderIntervalMs) {
      if (!this.trailingRender) {
        this.trailingRender = setTimeout(() => {
          this.trailingRender = null;
          if (this.dirty) this.renderNow(0);
        }, this.minRenderIntervalMs - (start - this.lastRenderAt) + waitMs);
      }
      return;
    }
    this.dirty = false;
    this.viewDirty = false;
    this.lastRenderAt = start;
    this.renderer.render(this.scene, this.camera);
    this.renderMs.push(performance.now() - start);
    if (this.renderMs.length > RENDER_TIMES_KEPT) this.renderMs.shift();
    this.renderedFrames += 1;
  }

  /**
   * Renders the pose just applied now, in the task that drew the live
   * frame, so that a 3D render never sits between a frame's arrival and
   * its drawing.
   */
  renderPose() {
    if (this.dirty) this.renderNow(LIVE_IDLE_MS);
  }

  resize() {
    const width = this.canvas.clientWidth || 640;
    const height = this.canvas.clientHeight || 480;
    this.renderer.setSize(width, height, false);
    this.camera.aspect = width / height;
    this.camera.updateProjectionMatrix();
    this.markView();
  }

  /**
   * Builds the bones and the mannequin from the hello's skeleton: a list of
   * {name, parent, offset_cm} in HIERARCHY order, end sites included.
   * `joints` are the 17 animated joints, in motion-column order.
   */
  setSkeleton(skeleton, joints) {
    if (this.figure) {
      this.scene.remove(this.figure);
      // Every reconnect sends a hello: free the old figure's buffers.
      this.figure.traverse((object) => object.geometry && object.geometry.dispose());
    }
    this.figure = null;
    this.root = null; // until the skeleton is whole, motion is ignored
    this.joints = [];
    this.bones = {};
    const children = {};
    let root = null;
    for (const entry of skeleton) {
      const bone = new THREE.Bone();
      bone.name = entry.name;
      bone.position.fromArray(entry.offset_cm);
      this.bones[entry.name] = bone;
      if (entry.parent === null || entry.parent === undefined) root = bone;
      else {
        if (!this.bones[entry.parent]) throw new Error(`${entry.name}'s parent ${entry.parent} comes later or not at all`);
        this.bones[entry.parent].add(bone);
        (children[entry.parent] ||= []).push(entry);
      }
    }
    if (!root) throw new Error('hello skeleton has no root');
    const missing = joints.filter((name) => !this.bones[name]);
    if (missing.length) throw new Error(`no bone for ${missing.join(', ')}`);
    this.figure = new THREE.Group();
    this.figure.add(root);
    this.scene.add(this.figure);

    // Stature from the rest pose: head top minus the lowest end site.
    this.figure.updateMatrixWorld(true);
    let lowest = Infinity;
    let highest = -Infinity;
    const p = new THREE.Vector3();
    for (const bone of Object.values(this.bones)) {
      bone.getWorldPosition(p);
      lowest = Math.min(lowest, p.y);
      highest = Math.max(highest, p.y);
    }
    const stature = highest - lowest + 1;
    const scale = stature > 30 ? stature / REFERENCE_STATURE_CM : 1;
    this.restRootHeightCm = -lowest;

    for (const entry of skeleton) {
      const bone = this.bones[entry.name];
      for (const child of children[entry.name] || []) this.addSegment(bone, entry.name, child, scale);
    }
    this.root = root;
    this.joints = joints.slice();
    this.rest();
  }

  /** One body part from `bone` towards its child's offset. */
  addSegment(bone, name, child, scale) {
    const offset = new THREE.Vector3().fromArray(child.offset_cm);
    const length = offset.length();
    const side = sideOf(name);
    if (length < 1e-3) return;
    const direction = offset.clone().normalize();
    const along = new THREE.Quaternion().setFromUnitVectors(new THREE.Vector3(0, 1, 0), direction);

    if (child.name.endsWith('_end') && name === 'Head') {
      const radius = length * HEAD_RADIUS_OF_TOP_OFFSET;
      const head = this.mesh(new THREE.SphereGeometry(radius, 32, 24), this.materials.skin);
      head.scale.set(0.8, 1.1, 0.92);
      // Centred a little below the top, so the face point sits mid-face.
      head.position.copy(offset).multiplyScalar(1 - (radius * 1.1) / length);
      bone.add(head);
      // A nose: which way the head faces must be visible from any side.
      const nose = this.mesh(new THREE.ConeGeometry(1.6 * scale, 4 * scale, 12), this.materials.skin);
      nose.rotation.x = Math.PI / 2;
      nose.position.set(head.position.x, head.position.y - 1.5 * scale, radius * 0.95 + 1.5 * scale);
      bone.add(nose);
      return;
    }
    if (child.name.endsWith('_end') && name.endsWith('Hand')) {
      const hand = this.mesh(new THREE.SphereGeometry(1, 20, 14), this.materials[side] || this.materials.skin);
      hand.scale.set(HAND_WIDTH_CM * scale, length * 0.62, HAND_THICKNESS_CM * scale);
      hand.quaternion.copy(along);
      hand.position.copy(offset).multiplyScalar(0.45);
      bone.add(hand);
      return;
    }
    if (child.name.endsWith('_end') && name.endsWith('Foot')) {
      // A wedge from heel to toe: the end site is the toe, the joint the ankle.
      const foot = this.mesh(new THREE.CapsuleGeometry(1, 1, 6, 16), this.materials[side] || this.materials.skin);
      const flat = new THREE.Vector3(offset.x, 0, offset.z);
      const footLength = flat.length() * 1.25;
      // CapsuleGeometry(1, 1) is 3 units long: radius + length + radius.
      foot.scale.set(FOOT_WIDTH_CM * scale, footLength / 3, FOOT_HEIGHT_CM * scale);
      foot.quaternion.setFromUnitVectors(new THREE.Vector3(0, 1, 0), flat.clone().normalize());
      foot.position.set(offset.x * 0.4, offset.y + FOOT_HEIGHT_CM * scale * 0.9, offset.z * 0.4);
      bone.add(foot);
      return;
    }
    if (child.name.endsWith('_end')) return;

    const spec = SEGMENTS.find((s) => matches(s.from, name) && matches(s.to, child.name));
    const r0 = (spec ? spec.r0 : 4) * scale;
    const r1 = (spec ? spec.r1 : 3.5) * scale;
    const depth = spec ? spec.depth : 1;
    const part = spec ? spec.part : 'limb';
    const material = part === 'limb' ? this.materials[sideOf(child.name)] || this.materials.torso : this.materials[part];

    const holder = new THREE.Group();
    holder.quaternion.copy(along);
    const body = this.mesh(new THREE.CylinderGeometry(r1, r0, length, 24, 1, true), material);
    body.position.y = length / 2;
    body.scale.z = depth;
    holder.add(body);
    // Rounded ends: a ball at each end hides the seam at the joints.
    const startBall = this.mesh(new THREE.SphereGeometry(r0, 24, 16), part === 'limb' ? this.materials.joint : material);
    startBall.scale.z = depth;
    const endBall = this.mesh(new THREE.SphereGeometry(r1, 24, 16), material);
    endBall.position.y = length;
    endBall.scale.z = depth;
    holder.add(startBall, endBall);
    bone.add(holder);
  }

  mesh(geometry, material) {
    const mesh = new THREE.Mesh(geometry, material);
    mesh.castShadow = true;
    mesh.receiveShadow = true;
    return mesh;
  }

  /** The rest pose (T-pose) standing on the floor, before any motion. */
  rest() {
    if (!this.root) return;
    for (const name of this.joints) this.bones[name].rotation.set(0, 0, 0);
    this.root.position.set(0, this.restRootHeightCm, 0);
    if (this.blob) this.blob.position.set(0, 0.1, 0);
    this.dirty = true;
  }

  /**
   * One BVH motion line: Hips X Y Z position (cm), then Z X Y rotation
   * (degrees) per joint in HIERARCHY order, R = Rz * Rx * Ry (intrinsic):
   * three.js's Euler order 'ZXY' is that product.
   */
  applyMotion(values) {
    if (!this.root || !Array.isArray(values) || values.length < 3 + 3 * this.joints.length) return false;
    // The position channels are the hips' absolute position (the root's
    // OFFSET is 0 0 0 in mocapd's BVH, so adding it would change nothing).
    this.root.position.set(values[0], values[1], values[2]);
    this.joints.forEach((name, i) => {
      const z = values[3 + 3 * i];
      const x = values[4 + 3 * i];
      const y = values[5 + 3 * i];
      this.bones[name].rotation.set(x * DEG, y * DEG, z * DEG, 'ZXY');
    });
    if (this.blob) this.blob.position.set(values[0], 0.1, values[2]);
    if (this.follow) this.followFigure();
    this.dirty = true;
    return true;
  }

  /** Keeps the orbit centre (and the shadow box) on the hips. */
  followFigure() {
    const hips = this.root.position;
    const target = this.controls.target;
    const delta = new THREE.Vector3(hips.x - target.x, 0, hips.z - target.z);
    target.add(delta);
    this.camera.position.add(delta);
    this.sun.target.position.set(hips.x, 0, hips.z);
    this.sun.position.copy(this.sun.target.position).add(this.sunOffset);
    this.following = true;
    this.controls.update();
    this.following = false;
  }

  /** World positions (cm) of the 17 joints: {name: [x, y, z]}. */
  jointWorld() {
    const out = {};
    if (!this.figure) return out;
    this.figure.updateMatrixWorld(true);
    const p = new THREE.Vector3();
    for (const name of this.joints) {
      this.bones[name].getWorldPosition(p);
      out[name] = [p.x, p.y, p.z];
    }
    return out;
  }

  /** Dims the figure when the pose is not live (not tracking). */
  setLive(live) {
    for (const material of Object.values(this.materials)) {
      const opacity = live ? 1 : 0.45;
      if (material.opacity !== opacity) {
        material.transparent = !live;
        material.opacity = opacity;
        material.needsUpdate = true;
        this.dirty = true;
      }
    }
  }
}
