// The Khronos glTF validator (npm gltf-validator) on GLB files: prints each
// file's errors and warnings and exits 1 if any file has an error.
//   node tests/gltf_validate.mjs FILE.glb ...
import { readFileSync } from 'node:fs';
import { createRequire } from 'node:module';

const require = createRequire(new URL('../package.json', import.meta.url));
const validator = require('gltf-validator');
let bad = 0;
for (const path of process.argv.slice(2)) {
  const report = await validator.validateBytes(new Uint8Array(readFileSync(path)), { maxIssues: 50 });
  const { numErrors, numWarnings, messages } = report.issues;
  console.log(`${path}: ${numErrors} errors, ${numWarnings} warnings`);
  for (const m of messages.filter((m) => m.severity <= 1).slice(0, 20))
    console.log(`  ${m.severity === 0 ? 'error' : 'warning'} ${m.code} ${m.pointer || ''}: ${m.message}`);
  if (numErrors) bad = 1;
}
process.exit(bad);
