// node validate.mjs FILE: runs the Khronos glTF-Validator on FILE and prints its report as JSON
// (issue counts and messages) for tests/clients/clients.rs to judge.
import fs from 'node:fs';
import path from 'node:path';
import { createRequire } from 'node:module';

const require = createRequire(import.meta.url);
const validator = require('gltf-validator');
const file = process.argv[2];
const report = await validator.validateBytes(new Uint8Array(fs.readFileSync(file)), {
  uri: path.basename(file),
  maxIssues: 0,
  externalResourceFunction: (uri) =>
    fs.promises.readFile(path.resolve(path.dirname(file), decodeURIComponent(uri))).then((b) => new Uint8Array(b)),
});
console.log(JSON.stringify({ issues: report.issues, info: report.info, validatorVersion: report.validatorVersion }));
