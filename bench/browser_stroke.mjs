// Stroke-to-pose latency in the browser client: headless Chromium
// (SwiftShader WebGL, no GPU) against a real sketchfaced, N mouse strokes
// along the upper lip, each undone (Z) before the next.
//   node bench/browser_stroke.mjs BUILD_DIR [N] [--stream | --blend=gpu|cpu] [--json]
//   (after bash web/build.sh)
// Prints the page's first-face time and, per stroke, p50/p90/max of: pointer
// up to the state's arrival (server posing + encoding + WebSocket), the
// frame's arrival to the frame with the new face drawn (weights set for the
// GPU by default; with --stream, ?mesh=stream: the Draco decode and geometry
// update), and pointer up to the posed face on screen. One JSON line with --json.
import { resolve, join, dirname } from 'node:path';
import { fileURLToPath } from 'node:url';

const root = resolve(dirname(fileURLToPath(import.meta.url)), '..');
const build = resolve(process.argv[2] || 'build');
const n = Number(process.argv[3]) > 0 ? Number(process.argv[3]) : 20;
const json = process.argv.includes('--json');
const stream = process.argv.includes('--stream');
const blend = (process.argv.find((a) => a.startsWith('--blend=')) || '').slice(8); // gpu | cpu
Object.assign(process.env, {
  SKETCHFACED: join(build, 'server', 'sketchfaced'), SKETCHFACE_CHARACTERS: join(root, 'characters'),
  SKETCHFACE_WEB: join(root, 'web'), SKETCHFACE_ARTIFACTS: join(root, 'tests', 'artifacts'),
});
const { Server, launchBrowser, openClient, drawStroke, densify } = await import('../tests/browser/harness.mjs');

const server = await Server.start();
const browser = await launchBrowser();
try {
  const context = await browser.newContext({ viewport: { width: 960, height: 640 } });
  const t0 = Date.now();
  const page = await openClient(context, server.url + (stream ? '?mesh=stream' : blend ? '?blend=' + blend : ''));
  const firstFace = Date.now() - t0;
  const ids = ['8.4', '8.6', '8.10', '8.1', '8.9', '8.5', '8.3'];
  const fps = await page.evaluate((ids) => ids.map((id) => window.sketchface.featurePoint(id)), ids);
  const timings = [];
  for (let i = 0; i < n; i++) {
    const lift = 0.3 + (0.6 * i) / n; // a different smile each time
    const stroke = densify(fps.map(([x, y, z], k) => [x, y + (k === 0 || k === 6 ? lift : lift / 4), z]));
    const seq = await page.evaluate(() => window.sketchface.seq);
    await page.evaluate(() => { window.sketchface_bench_prev = window.sketchface.lastStrokeTiming; });
    await drawStroke(page, stroke);
    await page.waitForFunction(() => window.sketchface.lastStrokeTiming &&
      window.sketchface.lastStrokeTiming !== window.sketchface_bench_prev, null, { timeout: 30000 });
    timings.push(await page.evaluate(() => window.sketchface.lastStrokeTiming));
    await page.keyboard.press('z');
    await page.waitForFunction((s) => window.sketchface.seq >= s + 2, seq, { timeout: 30000 });
  }
  const stat = (key) => {
    const v = timings.map((t) => t[key]).sort((a, b) => a - b);
    const q = (p) => v[Math.min(v.length - 1, Math.floor(p * v.length))];
    return { p50: +q(0.5).toFixed(1), p90: +q(0.9).toFixed(1), max: +v[v.length - 1].toFixed(1) };
  };
  const format = await page.evaluate(() => window.sketchface.meshFormat);
  const blended = await page.evaluate(() => window.sketchface.blend);
  const result = { strokes: n, mesh_format: format, blend: blended, first_face_ms: firstFace, server_ms: stat('server'), mesh_ms: stat('mesh'), total_ms: stat('total') };
  if (json) console.log(JSON.stringify(result));
  else {
    console.log(`frames of mesh format ${format}${blended ? ', blended on the ' + blended : ''}; first face on screen (new page): ${firstFace} ms`);
    console.log('stroke (ms)            p50     p90     max');
    for (const [label, key] of [['to state + frame', 'server_ms'], ['arrival to face drawn', 'mesh_ms'], ['to posed face shown', 'total_ms']])
      console.log(label.padEnd(22), ...['p50', 'p90', 'max'].map((q) => String(result[key][q]).padStart(7)));
  }
} finally {
  await browser.close();
  await server.stop();
}
