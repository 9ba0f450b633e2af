#!/usr/bin/env node
// Joint world positions of a BVH file as three.js sees it: the file is read
// by three.js's own BVHLoader (from src/web/node_modules) and played with an
// AnimationMixer, as a page would play it; each frame's world matrices give
// the joints' positions in the file's units and axes (mocapd: cm, Y up).
//
//   node src/web/tools/bvh_positions.mjs TAKE.bvh [--frames 0,10,20]
//
// prints one JSON object: {"file", "frame_time_s", "frames" (the clip's
// frame count), "joints" (names, HIERARCHY order, end sites left out),
// "positions": {"FRAME": {"JOINT": [x, y, z], ...}, ...}}.
// Exit status 1 with a message naming the file on a file that cannot be
// read or that the loader rejects.
import { readFileSync } from 'node:fs';
import * as THREE from 'three';
import { BVHLoader } from 'three/examples/jsm/loaders/BVHLoader.js';

function fail(message) {
  process.stderr.write(`bvh_positions: ${message}\n`);
  process.exit(1);
}

function parseArgs(argv) {
  const args = { file: null, frames: null };
  for (let i = 0; i < argv.length; i++) {
    const arg = argv[i];
    if (arg === '--frames') {
      const list = argv[++i];
      if (list === undefined) fail('--frames needs a list, e.g. --frames 0,10,20');
      args.frames = list.split(',').map((f) => {
        const n = Number(f);
        if (!Number.isInteger(n) || n < 0) fail(`--frames: "${f}" is not a frame index`);
        return n;
      });
    } else if (arg === '-h' || arg === '--help') {
      process.stdout.write('usage: bvh_positions.mjs FILE.bvh [--frames 0,10,20]\n');
      process.exit(0);
    } else if (args.file === null) {
      args.file = arg;
    } else {
      fail(`unexpected argument "${arg}"`);
    }
  }
  if (args.file === null) fail('usage: bvh_positions.mjs FILE.bvh [--frames 0,10,20]');
  return args;
}

const args = parseArgs(process.argv.slice(2));
let text;
try {
  text = readFileSync(args.file, 'utf8');
} catch (error) {
  fail(`${args.file}: ${error.message}`);
}

// The loader reports a malformed file on console.error and carries on (or
// throws on worse): either way the file is refused, named.
const loaderErrors = [];
const consoleError = console.error;
console.error = (...parts) => loaderErrors.push(parts.join(' '));
let result;
try {
  result = new BVHLoader().parse(text);
} catch (error) {
  loaderErrors.push(error.message);
} finally {
  console.error = consoleError;
}
if (loaderErrors.length) fail(`${args.file}: BVHLoader: ${loaderErrors.join('; ')}`);

const frameTimeMatch = text.match(/Frame Time:\s*([0-9.eE+-]+)/);
const frameTime = frameTimeMatch ? Number(frameTimeMatch[1]) : NaN;
if (!(frameTime > 0)) fail(`${args.file}: no positive "Frame Time:"`);

const bones = result.skeleton.bones;
const joints = bones.filter((b) => b.name !== 'ENDSITE');
const root = bones[0];
const rootTrack = result.clip.tracks.find((t) => t.name === `${root.name}.position`);
const frameCount = rootTrack ? rootTrack.times.length : 0;
if (frameCount === 0) fail(`${args.file}: no motion frames`);

const frames = args.frames ?? [...Array(frameCount).keys()];
for (const f of frames) {
  if (f >= frameCount) fail(`${args.file}: frame ${f} asked, the clip has ${frameCount}`);
}

// Played once and held at the end: with the default loop the last frame's
// time would wrap round to the first frame.
const scene = new THREE.Group();
scene.add(root);
const mixer = new THREE.AnimationMixer(root);
const action = mixer.clipAction(result.clip);
action.setLoop(THREE.LoopOnce, 1);
action.clampWhenFinished = true;
action.play();

const positions = {};
const world = new THREE.Vector3();
for (const f of frames) {
  // The clip's keyframe times are frame * frameTime: sampling there gives
  // the keyframes themselves, no interpolation between frames.
  mixer.setTime(rootTrack.times[f]);
  scene.updateMatrixWorld(true);
  const atFrame = {};
  for (const joint of joints) {
    joint.getWorldPosition(world);
    atFrame[joint.name] = [world.x, world.y, world.z];
  }
  positions[String(f)] = atFrame;
}

process.stdout.write(
  JSON.stringify({
    file: args.file,
    frame_time_s: frameTime,
    frames: frameCount,
    joints: joints.map((j) => j.name),
    positions,
  }) + '\n',
);
