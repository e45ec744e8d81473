// The guided placement of an uploaded face's feature points
// (web/features.html) in headless Chromium against a real sketchfaced: a
// face of a new topology is uploaded, its proposed FPs are shown least sure
// first with the reference face beside, the sketch page points a user there,
// a click on the face moves the selected FP, undo puts it back, and
// "Confirm and train" trains it.
import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import { execFileSync } from 'node:child_process';
import { mkdirSync, readFileSync } from 'node:fs';
import { join } from 'node:path';
import { Server, launchBrowser, ARTIFACTS } from './harness.mjs';

let server, browser, page;

before(async () => {
  server = await Server.start();
  browser = await launchBrowser();
  const glb = join(server.data, 'own-head.glb');
  execFileSync('python3', [new URL('../support/shuffled_face.py', import.meta.url).pathname,
    process.env.SKETCHFACE_CHARACTERS, glb]);
  const reply = await fetch(`${server.url}v1/characters?id=own-head&wait=1`, {
    method: 'POST', headers: { 'Content-Type': 'model/gltf-binary' }, body: readFileSync(glb),
  });
  const doc = await reply.json();
  assert.equal(reply.status, 202, JSON.stringify(doc));
  assert.equal(doc.status, 'needs_features');
});

after(async () => {
  await browser?.close();
  if (server) assert.equal(await server.stop(), 0, 'sketchfaced exits 0 on SIGTERM');
});

const call = (p, fn, ...args) => p.evaluate(fn, ...args);

test('the proposal is shown least sure first, beside the reference face', async () => {
  const context = await browser.newContext({ viewport: { width: 1024, height: 640 } });
  page = await context.newPage();
  page.errors = [];
  page.on('pageerror', (e) => page.errors.push(e.message));
  await page.goto(`${server.url}features.html?character=own-head`);
  await page.waitForFunction(() => window.sketchface?.ready, null, { timeout: 30000 });
  assert.equal(await page.locator('#fp-list li').count(), 46);
  assert.equal(await page.locator('#reference-name').textContent(), 'ict-generic');
  const { selected, least } = await call(page, () => {
    const p = window.sketchface.placement;
    return { selected: p.selected, least: p.fps.reduce((a, f, i) => (f.confidence < p.fps[a].confidence ? i : a), 0) };
  });
  assert.equal(selected, least, 'the least sure FP is selected first');
  assert.match(await page.locator('#fp-caption').textContent(), / on ict-generic$/);
  mkdirSync(ARTIFACTS(), { recursive: true });
  await page.screenshot({ path: join(ARTIFACTS(), 'features-page.png') });
  assert.deepEqual(page.errors, []);
});

test('the sketch page sends a waiting upload to the feature-point page', async () => {
  const other = await page.context().newPage();
  await other.goto(`${server.url}?character=own-head`);
  const link = other.locator('#notice a[href="/features.html?character=own-head"]');
  await link.waitFor({ timeout: 20000 });
  assert.match(await other.locator('#notice').textContent(), /own-head needs its feature points/);
  await other.close();
});

test('a click on the face moves the selected FP; undo puts it back', async () => {
  await page.locator('#fp-list li[data-id="9.3"]').click();
  const proposed = await call(page, () => window.sketchface.vertexOf('9.3'));
  // Another FP's vertex (the right nostril): a visible spot on the face.
  const target = await call(page, () => window.sketchface.vertexOf('9.2'));
  const [x, y] = await call(page, (v) => window.sketchface.pixelOf(v), target);
  await page.mouse.click(x, y);
  const moved = await call(page, () => window.sketchface.vertexOf('9.3'));
  assert.notEqual(moved, proposed);
  const dist = await call(page, ([a, b]) => window.sketchface.placement.vertexPosition(a)
    .distanceTo(window.sketchface.placement.vertexPosition(b)), [moved, target]);
  assert.ok(dist < 0.5, `the FP lands on the clicked spot (${dist.toFixed(3)} cm from it)`);
  assert.equal(await page.locator('#fp-list li[data-id="9.3"] small').textContent(), 'placed');
  await page.locator('#fp-reset').click();
  assert.equal(await call(page, () => window.sketchface.vertexOf('9.3')), proposed);
});

test('"Confirm and train" sends the table and trains the character', async () => {
  await page.locator('#fp-confirm').click();
  await page.waitForFunction(() => window.sketchface.trained, null, { timeout: 60000 });
  assert.equal(await page.locator('#fp-status').textContent(), 'ready');
  const doc = await (await fetch(`${server.url}v1/characters/own-head`)).json();
  assert.equal(doc.status, 'ready');
  const table = await (await fetch(`${server.url}v1/characters/own-head/features.tsv`)).text();
  assert.equal(table, await call(page, () => window.sketchface.placement.table()));
  assert.deepEqual(page.errors, []);
});
