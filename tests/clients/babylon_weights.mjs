// node babylon_weights.mjs FILE.glb CLIP t1 t2 ...: loads FILE with Babylon.js's glTF loader in
// plain Node (NullEngine: no browser, no GPU), plays the animation group CLIP at each time and
// prints, as JSON, each morphed mesh's target names and their influences at each time.
import fs from 'node:fs';
import { AbstractEngine, NullEngine, Scene, FreeCamera, Vector3, Logger } from '@babylonjs/core';
import { LoadAssetContainerAsync } from '@babylonjs/core/Loading/sceneLoader.js';
import '@babylonjs/loaders/glTF/index.js';

const [file, clipName, ...times] = process.argv.slice(2);
// The NullEngine has no morph-target textures and warns past 16 vertex attributes; the
// influences, which are what is read here, are exact all the same.
Logger.LogLevels = Logger.ErrorLogLevel;
const engine = new NullEngine();
const scene = new Scene(engine);
new FreeCamera('camera', new Vector3(0, 0, -1), scene);
const container = await LoadAssetContainerAsync(new Uint8Array(fs.readFileSync(file)), scene, {
  pluginExtension: '.glb',
});
container.addAllToScene();
// The loader starts the first group by itself: stop them all, then play only CLIP.
for (const g of container.animationGroups) g.stop();
const group = container.animationGroups.find((g) => g.name === clipName);
if (!group) {
  console.error(`no animation group '${clipName}'`);
  process.exit(2);
}
const meshes = container.meshes.filter((m) => m.morphTargetManager);
const out = { version: AbstractEngine.Version, meshes: {} };
for (const m of meshes) {
  const mtm = m.morphTargetManager;
  const names = [];
  for (let i = 0; i < mtm.numTargets; i++) names.push(mtm.getTarget(i).name);
  out.meshes[m.name] = { names, influences: [] };
}
// Babylon's glTF animations run at 60 frames a second: time t is frame 60 t.
for (const t of times.map(Number)) {
  group.start(false, 1.0);
  group.goToFrame(t * 60);
  group.pause();
  scene.render();
  for (const m of meshes) {
    const mtm = m.morphTargetManager;
    const v = [];
    for (let i = 0; i < mtm.numTargets; i++) v.push(mtm.getTarget(i).influence);
    out.meshes[m.name].influences.push(v);
  }
}
console.log(JSON.stringify(out));
