// Validates a glTF/GLB file with the Khronos glTF validator (npm package installed into .ci/node
// by .ci/install-oracles) and prints the JSON report on stdout.
// Usage: node raster/tests/validate_gltf.mjs FILE
import { createRequire } from 'node:module';
import { readFile } from 'node:fs/promises';
import path from 'node:path';
import { fileURLToPath } from 'node:url';

const here = path.dirname(fileURLToPath(import.meta.url));
const require = createRequire(path.join(here, '..', '..', '.ci', 'node', 'package.json'));
const validator = require('gltf-validator');

const file = process.argv[2];
if (!file) {
  console.error('usage: node validate_gltf.mjs FILE');
  process.exit(2);
}
const bytes = await readFile(file);
const dir = path.dirname(file);
const report = await validator.validateBytes(new Uint8Array(bytes), {
  uri: path.basename(file),
  maxIssues: 100,
  externalResourceFunction: (uri) =>
    readFile(path.join(dir, decodeURIComponent(uri))).then((b) => new Uint8Array(b)),
});
console.log(JSON.stringify(report));
