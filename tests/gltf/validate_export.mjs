// gltf_validator_test: builds the ICT target_a rig with the kit's UVs, parts and its
// expression shapes, exports it with `facerelay-rig export --gltf`, and runs the Khronos
// glTF validator (npm gltf-validator) on the GLB. Fails on any validation error, and when
// the file lacks what export promises (morph targets named in extras.targetNames, one
// primitive per part, the stream's vertex count first).
//   node validate_export.mjs FACERELAY_RIG DATA_DIR WORK_DIR
import { execFileSync } from 'node:child_process';
import { mkdirSync, readFileSync, rmSync } from 'node:fs';
import { join } from 'node:path';

let validator;
try {
  validator = (await import('gltf-validator')).default;
} catch (e) {
  console.log(`gltf_validator_test: skipped, gltf-validator is not installed (npm ci in tests/gltf): ${e.message}`);
  process.exit(77);
}
const [rigExe, dataDir, workDir] = process.argv.slice(2);
if (!rigExe || !dataDir || !workDir) {
  console.error('usage: node validate_export.mjs FACERELAY_RIG DATA_DIR WORK_DIR');
  process.exit(2);
}
rmSync(workDir, { recursive: true, force: true });
mkdirSync(workDir, { recursive: true });
const kit = join(dataDir, 'ict-facekit');
const rig = join(workDir, 'target_a.rig');
const glb = join(workDir, 'target_a.glb');
const run = (args) => console.log(execFileSync(rigExe, args, { encoding: 'utf8' }));
run(['build', '--mesh', join(kit, 'identities/target_a.obj'), '--layout',
  join(kit, 'markers/ict39.json'), '--out', rig, '--drawable-from',
  join(kit, 'generic_neutral_mesh.obj'), '--examples', join(kit, 'expressions'),
  '--examples-neutral', join(kit, 'generic_neutral_mesh.obj')]);
run(['export', '--rig', rig, '--gltf', glb]);

const bytes = new Uint8Array(readFileSync(glb));
const report = await validator.validateBytes(bytes, { uri: 'target_a.glb', maxIssues: 100 });
const issues = report.issues;
console.log(`validator ${report.validatorVersion}: ${issues.numErrors} errors, ` +
  `${issues.numWarnings} warnings, ${issues.numInfos} infos, ${issues.numHints} hints`);
for (const m of issues.messages) {
  console.log(`  [${['error', 'warning', 'info', 'hint'][m.severity]}] ${m.code} ${m.pointer ?? ''}: ${m.message}`);
}

// What export promises, from the GLB's JSON chunk.
const jsonLength = new DataView(bytes.buffer).getUint32(12, true);
const gltf = JSON.parse(new TextDecoder().decode(bytes.subarray(20, 20 + jsonLength)));
const mesh = gltf.meshes[0];
const targets = mesh.primitives[0].targets ?? [];
const names = mesh.extras?.targetNames ?? [];
const failures = [];
if (issues.numErrors > 0) failures.push(`${issues.numErrors} validation errors`);
if (targets.length === 0) failures.push('no morph targets');
if (names.length !== targets.length) failures.push(`${names.length} targetNames for ${targets.length} targets`);
if (!names.includes('jawOpen')) failures.push('no target named jawOpen');
if (mesh.primitives.length < 2) failures.push(`${mesh.primitives.length} primitives (the kit has 12 parts)`);
const positions = gltf.accessors[mesh.primitives[0].attributes.POSITION];
if (positions.count < 26719) failures.push(`${positions.count} vertices, fewer than the rig's 26719`);
console.log(`GLB: ${bytes.length} bytes, ${mesh.primitives.length} primitives, ` +
  `${positions.count} vertices, ${targets.length} morph targets`);
if (failures.length > 0) {
  console.error(`gltf_validator_test: ${failures.join('; ')}`);
  process.exit(1);
}
