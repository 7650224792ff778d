// node three_weights.mjs FILE.glb CLIP t1 t2 ...: loads FILE with three.js GLTFLoader in plain
// Node, plays CLIP with an AnimationMixer and prints, as JSON, each morphed mesh's target names
// and its morphTargetInfluences at each time.
import fs from 'node:fs';
import * as THREE from 'three';
// Node 20 has no ProgressEvent, which three's FileLoader constructs.
globalThis.ProgressEvent ??= class ProgressEvent extends Event {
  constructor(type, init = {}) { super(type); Object.assign(this, init); }
};
import { GLTFLoader } from 'three/examples/jsm/loaders/GLTFLoader.js';

const [file, clipName, ...times] = process.argv.slice(2);
const bytes = fs.readFileSync(file);
const buffer = bytes.buffer.slice(bytes.byteOffset, bytes.byteOffset + bytes.byteLength);
const gltf = await new Promise((resolve, reject) => new GLTFLoader().parse(buffer, '', resolve, reject));
const clip = THREE.AnimationClip.findByName(gltf.animations, clipName);
if (!clip) { console.error(`no animation '${clipName}'`); process.exit(2); }
const meshes = [];
gltf.scene.traverse((o) => { if (o.isMesh || o.isPoints) if (o.morphTargetInfluences) meshes.push(o); });
const mixer = new THREE.AnimationMixer(gltf.scene);
mixer.clipAction(clip).play();
const out = { meshes: {}, duration: clip.duration };
for (const m of meshes) {
  const names = Object.entries(m.morphTargetDictionary).sort((a, b) => a[1] - b[1]).map((e) => e[0]);
  out.meshes[m.name] = { names, influences: [] };
}
for (const t of times.map(Number)) {
  mixer.setTime(t);
  for (const m of meshes) out.meshes[m.name].influences.push(Array.from(m.morphTargetInfluences));
}
console.log(JSON.stringify(out));
