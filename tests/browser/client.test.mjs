// The browser client in a real headless Chromium against a real sketchfaced:
// the face is drawn, a mouse stroke along the upper lip poses it with labels,
// a second browser context on the same session follows live, keyframes play,
// exports download, errors show in the page. Run by `meson test --suite browser`.
import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import { mkdirSync, readFileSync } from 'node:fs';
import { join } from 'node:path';
import { Server, launchBrowser, openClient, drawStroke, drawStrokeAs, densify, ARTIFACTS } from './harness.mjs';

let server, browser, context, page;

before(async () => {
  server = await Server.start();
  browser = await launchBrowser();
  context = await browser.newContext({ viewport: { width: 820, height: 560 }, acceptDownloads: true });
});

after(async () => {
  await browser?.close();
  if (server) assert.equal(await server.stop(), 0, 'sketchfaced exits 0 on SIGTERM');
});

const seq = (p) => p.evaluate(() => window.sketchface.seq);
// Waits for state n; a timeout reports what the page showed (a refused edit).
const waitSeq = (p, n) => p.waitForFunction((n) => window.sketchface.seq >= n, n, { timeout: 20000 })
  .catch(async (e) => { throw new Error(`${e.message}; page errors: ${await p.locator('#errors').textContent()}`); });

// The upper outer lip, corner to corner, with the corners pulled up into a smile.
async function smileStroke(p) {
  const ids = ['8.4', '8.6', '8.10', '8.1', '8.9', '8.5', '8.3'];
  const lift = [0.9, 0.45, 0.15, 0.1, 0.15, 0.45, 0.9];
  const fps = await p.evaluate((ids) => ids.map((id) => window.sketchface.featurePoint(id)), ids);
  return densify(fps.map(([x, y, z], i) => [x * (i === 0 || i === 6 ? 1.08 : 1), y + lift[i], z]));
}

test('the page loads and draws the neutral face', async () => {
  page = await openClient(context, server.url);
  assert.match(page.url(), /\?session=[0-9a-f]+/, 'a new session and its share link');
  const { opaque, total } = await page.evaluate(() => window.sketchface.opaquePixels());
  assert.ok(opaque > 0.05 * total, `the face covers ${opaque} of ${total} pixels`);
  assert.ok(await page.evaluate(() => window.sketchface.vertexCount()) >= 9409, 'the decoded mesh has the character\'s vertices');
  assert.equal(await page.evaluate(() => window.sketchface.meshFormat), 4,
    'the morph basis loaded: the welcome frame is its weights');
  assert.equal(await page.evaluate(() => window.sketchface.blend), 'cpu', 'blended on the CPU under SwiftShader');
  assert.equal(await page.locator('#connection').textContent(), 'live');
  assert.match(await page.locator('#participants').textContent(), /\(you\)/);
  assert.deepEqual(page.errors, []);
});

test('a mouse stroke along the upper lip poses the face and shows its labels', async () => {
  await page.evaluate(() => window.sketchface.snapshot('neutral'));
  const cornerBefore = await page.evaluate(() => window.sketchface.featurePoint('8.4'));
  const before = await seq(page);
  await drawStroke(page, await smileStroke(page));
  await waitSeq(page, before + 1);
  const state = await page.evaluate(() => window.sketchface.state);
  assert.equal(state.edit, 'stroke');
  assert.equal(state.input.strokes.length, 1);
  assert.equal(state.pose.strokes[0].group, 'lips_outer', 'the stroke is read as the outer lips');
  const moved = await page.evaluate(() => window.sketchface.diffFrom('neutral'));
  assert.ok(moved > 0.2, `the mesh moved (max ${moved.toFixed(3)} cm)`);
  assert.equal(await page.evaluate(() => window.sketchface.meshFormat), 4, 'each pose is its weights');
  assert.equal(await page.evaluate(() => window.sketchface.vertexCount()), 9409, 'the basis has the character\'s vertices');
  const sid = new URL(page.url()).searchParams.get('session');
  const off = await page.evaluate((u) => window.sketchface.diffFromRaw(u), `/v1/sessions/${sid}/mesh`);
  assert.ok(off < 1e-3, `the weights rebuild the session's mesh (max ${off.toExponential(2)} cm)`);
  const corner = await page.evaluate(() => window.sketchface.featurePoint('8.4'));
  assert.ok(corner[1] > cornerBefore[1] + 0.3, 'the lip corner went up');
  assert.ok(await page.evaluate(() => window.sketchface.labelledPointsShown()) > 10, 'labelled stroke points drawn');
  // The stroke's reading, first in its menu of readings.
  assert.match(await page.locator('#stroke-list select.reading').first().locator('option').first().textContent(),
    /^lips_outer lip_corner_. → lip_corner_.$/);
  mkdirSync(ARTIFACTS(), { recursive: true });
  await page.screenshot({ path: join(ARTIFACTS(), 'posed-face.png') });
  // The labels layer toggles off with L.
  await page.keyboard.press('l');
  assert.equal(await page.evaluate(() => window.sketchface.labelledPointsShown()), 0);
  await page.keyboard.press('f');
  await page.screenshot({ path: join(ARTIFACTS(), 'posed-face-clean.png') });
  await page.keyboard.press('f');
  await page.keyboard.press('l');
  // Undo (z) goes back to the neutral mesh: within Draco's quantisation step,
  // since the joining full mesh is quantised on its own box and stream frames
  // on the character's fixed grid.
  await page.keyboard.press('z');
  await waitSeq(page, before + 2);
  const back = await page.evaluate(() => window.sketchface.diffFrom('neutral'));
  assert.ok(back < 0.003, `undo restores neutral (max ${back.toFixed(4)} cm)`);
  await page.keyboard.press('Shift+Z');
  await waitSeq(page, before + 3);
  assert.deepEqual(page.errors, []);
});

test('a stroke the server refuses is reported in the page', async () => {
  const box = await page.locator('#gl').boundingBox();
  await page.mouse.move(box.x + 20, box.y + 20);
  await page.mouse.down();
  await page.mouse.move(box.x + 80, box.y + 30, { steps: 8 });
  await page.mouse.up();
  await page.locator('#errors div').first().waitFor({ timeout: 10000 });
  assert.match(await page.locator('#errors').textContent(), /edit refused/i);
});

test('a second browser on the share link sees the first one\'s edits live', async () => {
  const other = await browser.newContext({ viewport: { width: 640, height: 480 } });
  const page2 = await openClient(other, page.url());
  await page.waitForFunction(() => document.querySelectorAll('#participants li').length === 2);
  assert.equal(await page2.locator('#participants li').count(), 2);
  const n = await seq(page);
  assert.equal(await seq(page2), n, 'the late joiner gets the current state');
  // A brow raise in the first; the second decodes the same mesh.
  const brow = await page.evaluate(() => ['4.6', '4.4', '4.2'].map((id) => window.sketchface.featurePoint(id)));
  await drawStroke(page, densify(brow.map(([x, y, z]) => [x, y + 0.8, z])));
  await waitSeq(page2, n + 1);
  await waitSeq(page, n + 1);
  // A session edit keeps the rest (the lips the first test drew): the state
  // shows the edit's own stroke, read as the brow.
  const seen = await page2.evaluate(() => window.sketchface.state);
  assert.equal(seen.input.strokes.length, 1);
  assert.equal(seen.pose.strokes[0].group, 'brow_r');
  assert.equal(await page.evaluate(() => window.sketchface.inkShown()), false, 'the 2D ink gives way to the posed stroke');
  assert.equal(await page2.evaluate(() => window.sketchface.meshHash()),
    await page.evaluate(() => window.sketchface.meshHash()), 'the same mesh in both');
  // And back: a keyframe added in the second shows on the first's timeline.
  await page2.keyboard.press('k');
  await waitSeq(page, n + 2);
  await page.locator('#keys .key').first().waitFor({ timeout: 5000 });
  assert.deepEqual(page2.errors, []);
  await other.close();
  await page.waitForFunction(() => document.querySelectorAll('#participants li').length === 1);
});

test('with ?mesh=stream the page poses by Draco frames, as where WebGL cannot blend the basis', async () => {
  const other = await browser.newContext({ viewport: { width: 640, height: 480 } });
  const page2 = await openClient(other, server.url + '?mesh=stream');
  assert.equal(await page2.evaluate(() => window.sketchface.meshFormat), 1, 'a full Draco mesh on joining');
  await page2.evaluate(() => window.sketchface.snapshot('neutral'));
  const n = await seq(page2);
  await drawStroke(page2, await smileStroke(page2));
  await waitSeq(page2, n + 1);
  assert.equal(await page2.evaluate(() => window.sketchface.meshFormat), 3, 'then positions only (pose stream mode)');
  assert.ok(await page2.evaluate(() => window.sketchface.vertexCount()) >= 9409, 'the stream frame fits the mesh');
  assert.ok(await page2.evaluate(() => window.sketchface.diffFrom('neutral')) > 0.2, 'the face moved');
  assert.deepEqual(page2.errors, []);
  await other.close();
});

test('with ?blend=gpu the vertex shader blends the weights (the default on a GPU)', async () => {
  const other = await browser.newContext({ viewport: { width: 480, height: 360 } });
  const page2 = await openClient(other, server.url + '?blend=gpu');
  assert.equal(await page2.evaluate(() => window.sketchface.blend), 'gpu');
  const neutral = await page2.evaluate(() => window.sketchface.opaquePixels());
  assert.ok(neutral.opaque > 0.05 * neutral.total, 'the face is drawn');
  const n = await seq(page2);
  await drawStroke(page2, await smileStroke(page2));
  await waitSeq(page2, n + 1);
  const posed = await page2.evaluate(() => window.sketchface.opaquePixels());
  assert.notEqual(posed.hash, neutral.hash, 'the picture changed with the weights alone');
  const sid = new URL(page2.url()).searchParams.get('session');
  const off = await page2.evaluate((u) => window.sketchface.diffFromRaw(u), `/v1/sessions/${sid}/mesh`);
  assert.ok(off < 1e-3, `the weights are the session's mesh (max ${off.toExponential(2)} cm)`);
  assert.deepEqual(page2.errors, []);
  await other.close();
});

test('strokes in the side view and in an orbited view go with their axes', async () => {
  // The subject's left side (key 2): the left brow, raised.
  await page.keyboard.press('2');
  assert.equal(await page.locator('#view-name').textContent(), 'left view');
  let n0 = await seq(page);
  const side = await page.evaluate(() => ['4.1', '4.3', '4.5'].map((id) => window.sketchface.featurePoint(id)));
  await drawStroke(page, densify(side.map(([x, y, z]) => [x, y + 0.7, z])));
  await waitSeq(page, n0 + 1);
  const sideState = await page.evaluate(() => window.sketchface.state);
  assert.deepEqual(sideState.input.view, { right: [0, 0, -1], up: [0, 1, 0] });
  assert.equal(sideState.pose.strokes[0].group, 'brow_l');
  // Drawn on the face, not in front of it: after turning to the front the
  // stroke lies on the skin (x within the face's box), not in mid-air.
  const drawn = await page.evaluate(() => window.sketchface.strokePoints(0));
  const face = await page.evaluate(() => window.sketchface.faceBox());
  const xs = drawn.filter((_, j) => j % 3 === 0);
  assert.ok(xs.every((x) => x <= face.max[0] + 0.1), `the side stroke on the skin (x up to ${Math.max(...xs).toFixed(2)}, face to ${face.max[0].toFixed(2)})`);
  await page.keyboard.press('1');
  const box = await page.locator('#gl').boundingBox();
  const cx = box.x + box.width / 2, cy = box.y + box.height / 2;
  await page.mouse.move(cx, cy);
  await page.mouse.down({ button: 'right' }); // right drag orbits in the sketch tool
  await page.mouse.move(cx + 60, cy + 25, { steps: 6 });
  await page.mouse.up({ button: 'right' });
  assert.match(await page.locator('#view-name').textContent(), /current view/);
  const n = await seq(page);
  const brow = await page.evaluate(() => ['4.1', '4.3', '4.5'].map((id) => window.sketchface.featurePoint(id)));
  await drawStroke(page, densify(brow.map(([x, y, z]) => [x, y + 0.5, z])));
  await waitSeq(page, n + 1);
  const { input, pose } = await page.evaluate(() => window.sketchface.state);
  assert.equal(input.strokes.length, 1, 'a new view starts a new set of strokes');
  assert.ok(Math.abs(input.view.right[2]) > 0.05, `an oblique view (right ${input.view.right})`);
  assert.equal(pose.strokes[0].group, 'brow_l');
  await page.keyboard.press('1');
  assert.equal(await page.locator('#view-name').textContent(), 'front view');
});

test('pen and touch strokes pose the face too', async () => {
  const cdp = await context.newCDPSession(page);
  const lower = await page.evaluate(() => ['8.4', '8.8', '8.2', '8.7', '8.3'].map((id) => window.sketchface.featurePoint(id)));
  let n = await seq(page);
  await drawStrokeAs(page, cdp, 'pen', densify(lower.map(([x, y, z]) => [x, y - 0.4, z])));
  await waitSeq(page, n + 1);
  assert.equal(await page.evaluate(() => window.sketchface.lastPointerType), 'pen');
  const lipAfterPen = await page.evaluate(() => ['8.2', '8.4', '4.1'].map((id) => window.sketchface.featurePoint(id)));
  const brow = await page.evaluate(() => ['4.6', '4.4', '4.2'].map((id) => window.sketchface.featurePoint(id)));
  await drawStrokeAs(page, cdp, 'touch', densify(brow.map(([x, y, z]) => [x, y + 0.6, z])));
  await waitSeq(page, n + 2);
  assert.equal(await page.evaluate(() => window.sketchface.lastPointerType), 'touch');
  const groups = (await page.evaluate(() => window.sketchface.state)).pose.strokes.map((s) => s.group);
  assert.deepEqual(groups, ['brow_r']);
  // The lip stroke is still shown, fainter, as an earlier one.
  assert.match(await page.locator('#stroke-list li.earlier').first().textContent(), /lips_outer \(earlier\)/);
  // The brow stroke moved nothing of the lips, nor the other brow.
  assert.deepEqual(await page.evaluate(() => ['8.2', '8.4', '4.1'].map((id) => window.sketchface.featurePoint(id))),
    lipAfterPen);
  await cdp.detach();
});

test('with "whole expression" on, a stroke re-poses the whole face', async () => {
  let n = await seq(page);
  await page.keyboard.press('r');
  await waitSeq(page, n + 1);
  const still = await page.evaluate(() => ['8.2', '4.1'].map((id) => window.sketchface.featurePoint(id)));
  await page.keyboard.press('w');
  assert.equal(await page.locator('#whole-face').isChecked(), true);
  n = await seq(page);
  const brow = await page.evaluate(() => ['4.6', '4.4', '4.2'].map((id) => window.sketchface.featurePoint(id)));
  await drawStroke(page, densify(brow.map(([x, y, z]) => [x, y + 0.8, z])));
  await waitSeq(page, n + 1);
  const moved = await page.evaluate(() => ['8.2', '4.1'].map((id) => window.sketchface.featurePoint(id)));
  const dist = (a, b) => Math.hypot(a[0] - b[0], a[1] - b[1], a[2] - b[2]);
  // The examples raise both brows together: the left brow follows the right.
  assert.ok(dist(moved[1], still[1]) > 0.1, `the other brow moved ${dist(moved[1], still[1])} cm`);
  await page.keyboard.press('w');
  assert.equal(await page.locator('#whole-face').isChecked(), false);
});

test('two keyframes play as an animation whose frames change over time', async () => {
  // A keyframe at 0 s exists (from the previous test). Reset, scrub to 1 s, keyframe there.
  await page.keyboard.press('r');
  const track = await page.locator('#track').boundingBox();
  const duration = Number(await page.locator('#duration').inputValue());
  await page.mouse.click(track.x + (track.width * 1) / duration, track.y + track.height / 2);
  assert.equal(await page.locator('#time').textContent(), '1.00');
  await page.keyboard.press('k');
  await page.waitForFunction(() => window.sketchface.state.keyframes.length === 2, null, { timeout: 10000 });
  const shownCount = async () => (await page.evaluate(() => window.sketchface.shownFrames()))
    .reduce((m, x) => Math.max(m, x.n + 1), 0);
  const before = await shownCount();
  await page.keyboard.press(' ');
  // Decide from the frames the page reports it showed while playing, not from
  // samples taken on the wall clock (a slow frame can put every sample in one
  // frame): wait until playback has wrapped from the last keyframe back to the
  // first and shown three frames since, then check every frame it showed.
  const frames = await (await page.waitForFunction((from) => {
    const f = window.sketchface.shownFrames().filter((x) => x.n >= from && x.playing);
    const wrap = f.findIndex((x, i) => i > 0 && x.time < f[i - 1].time);
    return wrap > 0 && new Set(f.slice(wrap).map((x) => x.time)).size >= 3 ? f : null;
  }, before, { timeout: 60000 })).jsonValue();
  assert.ok((await page.evaluate(() => window.sketchface.animation())).playing, 'playing (loop is on)');
  const key = (f) => f.weights.map((w) => w.toFixed(3)).join();
  const wrap = frames.findIndex((x, i) => i > 0 && x.time < frames[i - 1].time);
  const distinct = (fs) => new Set(fs.map(key)).size;
  assert.ok(new Set(frames.map((f) => f.time)).size >= 3, 'the playhead moves');
  assert.ok(distinct(frames) >= 3, `the morph weights change (${distinct(frames)} distinct of ${frames.length})`);
  assert.ok(distinct(frames.slice(wrap)) >= 2, 'and still change after the loop wraps round');
  const atTime = new Map();
  for (const f of frames) {
    assert.ok(Math.abs(f.time * 24 - Math.round(f.time * 24)) < 1e-6, 'whole frames at 24 fps');
    if (!atTime.has(f.time)) atTime.set(f.time, key(f));
    assert.equal(key(f), atTime.get(f.time), `one time, one pose (t = ${f.time})`);
  }
  assert.ok(await page.evaluate(() => window.sketchface.previewing));
  await page.keyboard.press(' ');
  assert.equal((await page.evaluate(() => window.sketchface.animation())).playing, false);
  await page.screenshot({ path: join(ARTIFACTS(), 'animation-frame.png') });
  // Scrubbed to the last keyframe and back, the preview follows: three.js
  // pauses a LoopOnce action at its end, which froze it on the first keyframe.
  // (A drag that starts between the keyframes: a click on one would select it.)
  const xAt = (t) => track.x + (track.width * t) / duration, y = track.y + track.height / 2;
  const mark = await shownCount();
  const shownAt = async (t) => (await page.waitForFunction(([at, from]) => window.sketchface.shownFrames()
    .findLast((x) => x.n >= from && Math.abs(x.time - at) < 1e-9), [t, mark], { timeout: 15000 })).jsonValue();
  await page.mouse.move(xAt(0.75), y);
  await page.mouse.down();
  await page.mouse.move(xAt(1), y, { steps: 3 });
  const atEnd = await shownAt(1);
  await page.mouse.move(xAt(0.5), y, { steps: 3 });
  await page.mouse.up();
  const midway = await shownAt(0.5);
  const atStart = frames.find((f) => f.time === 0);
  assert.notEqual(key(midway), key(atEnd), 'the preview at 0.5 s after showing 1 s is not the last keyframe');
  if (atStart) assert.notEqual(key(midway), key(atStart), 'nor the first keyframe');
  await page.keyboard.press('Escape');
  // Drag the second keyframe from 1 s to 2 s; select and delete the first.
  const n = await seq(page);
  const keys = page.locator('#keys .key');
  const k1 = await keys.nth(1).boundingBox();
  await page.mouse.move(k1.x + k1.width / 2, k1.y + k1.height / 2);
  await page.mouse.down();
  await page.mouse.move(track.x + (track.width * 2) / duration, k1.y + k1.height / 2, { steps: 5 });
  await page.mouse.up();
  await waitSeq(page, n + 1);
  assert.deepEqual((await page.evaluate(() => window.sketchface.state.keyframes)).map((k) => k.time), [0, 2]);
  // The selected keyframe's interpolation and easing, kept in the session.
  await keys.nth(0).click();
  assert.equal(await page.locator('#key-interp').isEnabled(), true);
  await page.selectOption('#key-interp', 'hold');
  await waitSeq(page, n + 2);
  await page.selectOption('#key-ease', 'in_out');
  await waitSeq(page, n + 3);
  assert.deepEqual((await page.evaluate(() => window.sketchface.state.keyframes))
    .map((k) => [k.interpolation, k.ease]), [['hold', 'in_out'], ['spline', 'none']]);
  await page.keyboard.press('Delete');
  await waitSeq(page, n + 4);
  assert.equal((await page.evaluate(() => window.sketchface.state.keyframes)).length, 1);
});

const fpsOf = (p, ids) => p.evaluate((ids) => ids.map((id) => window.sketchface.featurePoint(id)), ids);
const dist = (a, b) => Math.hypot(a[0] - b[0], a[1] - b[1], a[2] - b[2]);

test('the Points tool drags a lip corner, pins by click, mirrors; strokes can be read again or deleted', async () => {
  let n = await seq(page);
  await page.keyboard.press('r');
  await waitSeq(page, n + 1);
  await page.keyboard.press('d');
  assert.equal(await page.locator('#tool-points').getAttribute('class'), 'on');
  // Drag the left lip corner up 0.6 cm: it follows, nothing else of note moves.
  const others = ['8.4', '4.2', '4.1', '3.2', '3.1'];
  const before = await fpsOf(page, ['8.3', ...others]);
  const [x, y, z] = before[0];
  const path = await page.evaluate(([x, y, z]) => [0, 0.2, 0.4, 0.6].map((d) => window.sketchface.project(x, y + d, z)), [x, y, z]);
  await page.mouse.move(path[0].x, path[0].y);
  await page.mouse.down();
  for (const q of path.slice(1)) await page.mouse.move(q.x, q.y, { steps: 3 });
  await page.mouse.up();
  await page.waitForFunction((y0) => window.sketchface.featurePoint('8.3')[1] > y0 + 0.45, y, { timeout: 20000 });
  await page.waitForFunction(() => !window.sketchface.dragging, null, { timeout: 20000 });
  const after = await fpsOf(page, ['8.3', ...others]);
  assert.ok(Math.abs(after[0][1] - (y + 0.6)) < 0.1, `the corner at ${after[0][1] - y} cm up`);
  others.forEach((id, i) => assert.ok(dist(after[i + 1], before[i + 1]) < 0.05, `${id} moved ${dist(after[i + 1], before[i + 1])}`));
  // Mirror it onto the right: the right corner rises as much.
  n = await seq(page);
  await page.click('#mirror-right');
  await waitSeq(page, n + 1);
  const [l, r] = await fpsOf(page, ['8.3', '8.4']);
  assert.ok(Math.abs((r[1] - before[1][1]) - (l[1] - y)) < 0.05, 'the right corner mirrors the left');
  // A click pins an FP: shown to everyone, and a stroke leaves it.
  const brow = await fpsOf(page, ['4.2']);
  const at = await page.evaluate(([x, y, z]) => window.sketchface.project(x, y, z), brow[0]);
  n = await seq(page);
  await page.mouse.click(at.x, at.y);
  await waitSeq(page, n + 1);
  assert.deepEqual((await page.evaluate(() => window.sketchface.state)).pins, ['4.2']);
  await page.keyboard.press('s');
  const line = await fpsOf(page, ['4.6', '4.4', '4.2']);
  n = await seq(page);
  await drawStroke(page, densify(line.map(([x, y, z]) => [x, y + 0.8, z])));
  await waitSeq(page, n + 1);
  assert.ok(dist((await fpsOf(page, ['4.2']))[0], brow[0]) < 0.02, 'the pinned inner end stayed');
  n = await seq(page);
  await page.keyboard.press('p');
  await waitSeq(page, n + 1);
  assert.deepEqual((await page.evaluate(() => window.sketchface.state)).pins, []);
  // The stroke's reading menu: pick another reading, then delete the stroke.
  const menu = page.locator('#stroke-list select.reading').first();
  assert.ok(await menu.count() > 0, 'a reading menu');
  const options = await menu.locator('option').count();
  assert.ok(options > 1);
  n = await seq(page);
  await menu.selectOption('1');
  await waitSeq(page, n + 1);
  const picked = (await page.evaluate(() => window.sketchface.state)).pose.strokes[0];
  const was = await menu.locator('option').nth(0).textContent();
  assert.ok(picked.alternatives.length > 0);
  n = await seq(page);
  await page.locator('#stroke-list button.delete-stroke').first().click();
  await waitSeq(page, n + 1);
  assert.equal((await page.evaluate(() => window.sketchface.state)).input.strokes.length, 0);
  assert.ok(was.length > 0);
  assert.deepEqual(page.errors, []);
});

test('one stroke drawn down onto the lower lid closes the eye; another reading can be picked', async () => {
  let n = await seq(page);
  await page.keyboard.press('r');
  await waitSeq(page, n + 1);
  await page.keyboard.press('s');
  const lower = await fpsOf(page, ['3.8', '3.4', '3.12']);
  n = await seq(page);
  await drawStroke(page, densify(lower.map(([x, y, z]) => [x, y + 0.02, z]), 0.1));
  await waitSeq(page, n + 1);
  const [upper, low] = await fpsOf(page, ['3.2', '3.4']);
  assert.ok(Math.abs(upper[1] - low[1]) < 0.2, `the upper lid came down onto the lower (${(upper[1] - low[1]).toFixed(2)} cm apart)`);
  // The reading menu offers the others; picking one poses the stroke so.
  const menu = page.locator('#stroke-list select.reading').first();
  n = await seq(page);
  await menu.selectOption('1');
  await waitSeq(page, n + 1);
  assert.notDeepEqual(await fpsOf(page, ['3.2', '3.4']), [upper, low]);
});

test('the pose library: save, apply, keyframe, delete; a second browser sees it', async () => {
  const other = await browser.newContext({ viewport: { width: 640, height: 480 } });
  const page2 = await openClient(other, page.url());
  const shown = await fpsOf(page, ['8.3', '8.4']);
  let n = await seq(page);
  await page.fill('#pose-name', 'both corners');
  await page.click('#pose-save button');
  await waitSeq(page, n + 1);
  await page2.locator('#pose-list .pose-item', { hasText: 'both corners' }).waitFor({ timeout: 10000 });
  n = await seq(page);
  await page.keyboard.press('r');
  await waitSeq(page, n + 1);
  n = await seq(page);
  await page.locator('#pose-list .pose-item', { hasText: 'both corners' }).locator('button', { hasText: 'Apply' }).click();
  await waitSeq(page, n + 1);
  assert.deepEqual(await fpsOf(page, ['8.3', '8.4']), shown);
  await waitSeq(page2, n + 1);
  assert.deepEqual(await fpsOf(page2, ['8.3', '8.4']), shown);
  // Rename it (the page asks for the new name).
  page.once('dialog', (d) => d.accept('both up'));
  n = await seq(page);
  await page.locator('#pose-list .pose-item').first().locator('button', { hasText: '✎' }).click();
  await waitSeq(page, n + 1);
  assert.deepEqual((await page.evaluate(() => window.sketchface.state)).poses, ['both up']);
  // A legend entry pins its group: the other browser sees the pins.
  n = await seq(page);
  await page.locator('#legend li', { hasText: 'brow_l' }).click();
  await waitSeq(page2, n + 1);
  await waitSeq(page, n + 1);
  assert.deepEqual((await page2.evaluate(() => window.sketchface.state)).pins.sort(), ['4.1', '4.3', '4.5']);
  n = await seq(page);
  await page.locator('#legend li', { hasText: 'brow_l' }).click();
  await waitSeq(page, n + 1);
  assert.deepEqual((await page.evaluate(() => window.sketchface.state)).pins, []);
  const keys = (await page.evaluate(() => window.sketchface.state.keyframes)).length;
  n = await seq(page);
  await page.locator('#pose-list .pose-item').first().locator('button', { hasText: 'Key' }).click();
  await waitSeq(page, n + 1);
  assert.equal((await page.evaluate(() => window.sketchface.state.keyframes)).length, keys + 1);
  n = await seq(page);
  await page.locator('#pose-list .pose-item').first().locator('button', { hasText: '×' }).click();
  await waitSeq(page, n + 1);
  assert.deepEqual((await page.evaluate(() => window.sketchface.state)).poses, []);
  await page.keyboard.press('?');
  assert.equal(await page.locator('#help').isVisible(), true);
  await page.screenshot({ path: join(ARTIFACTS(), 'editing-tools.png') });
  await page.keyboard.press('Escape');
  assert.equal(await page.locator('#help').isVisible(), false);
  assert.deepEqual(page2.errors, []);
  await other.close();
});

test('at 1280×800 and 1024×640 every panel is reachable and the view stays; orbiting is gentle', async () => {
  for (const [w, h] of [[1280, 800], [1024, 640]]) {
    await page.setViewportSize({ width: w, height: h });
    const fits = await page.evaluate(() => document.documentElement.scrollHeight <= window.innerHeight &&
      document.documentElement.scrollWidth <= window.innerWidth);
    assert.ok(fits, `the page itself does not scroll at ${w}×${h}`);
    for (const heading of ['People', 'Export', 'Pose library', 'Strokes']) {
      const section = page.locator('#tools section', { has: page.locator('h2', { hasText: heading }) });
      await section.scrollIntoViewIfNeeded();
      const box = await section.boundingBox(), view = await page.locator('#viewport').boundingBox();
      assert.ok(box.y >= 0 && box.y + Math.min(box.height, 60) <= h, `${heading} shown at ${w}×${h}`);
      assert.ok(view.y <= 50 && view.y + view.height >= h - 120, `the view stays in place at ${w}×${h}`);
    }
    await page.screenshot({ path: join(ARTIFACTS(), `layout-${w}x${h}.png`) });
  }
  // A 150 px right drag turns the view by tens of degrees, not most of a turn.
  const box = await page.locator('#gl').boundingBox();
  const before = await page.evaluate(() => window.sketchface.viewBasis());
  await page.mouse.move(box.x + box.width / 2, box.y + box.height / 2);
  await page.mouse.down({ button: 'right' });
  await page.mouse.move(box.x + box.width / 2 + 150, box.y + box.height / 2, { steps: 10 });
  await page.mouse.up({ button: 'right' });
  const after = await page.evaluate(() => window.sketchface.viewBasis());
  const dot = before.right.reduce((s, v, i) => s + v * after.right[i], 0);
  const degrees = (Math.acos(Math.min(1, dot)) * 180) / Math.PI;
  assert.ok(degrees > 10 && degrees < 45, `a 150 px drag turned ${degrees.toFixed(1)}°`);
  await page.keyboard.press('1');
  await page.setViewportSize({ width: 820, height: 560 });
});

test('the pose and the animation export as files', async () => {
  const [obj] = await Promise.all([page.waitForEvent('download'), page.click('#export-obj')]);
  const text = readFileSync(await obj.path(), 'utf8');
  assert.ok(text.split('\n').filter((l) => l.startsWith('v ')).length === 9409, 'an OBJ of the face');
  const [glb] = await Promise.all([page.waitForEvent('download'), page.click('#export-anim')]);
  assert.equal(readFileSync(await glb.path()).subarray(0, 4).toString(), 'glTF');
});

test('missing vendored modules and a lost server are explained in the page', async () => {
  const bare = await browser.newContext();
  const p = await bare.newPage();
  await p.route('**/vendor/versions.json', (r) => r.fulfill({ status: 404, body: '' }));
  await p.goto(server.url);
  await p.locator('#notice').waitFor({ state: 'visible', timeout: 10000 });
  assert.match(await p.locator('#notice').textContent(), /web\/build\.sh/);
  await bare.close();
  assert.equal(await server.stop(), 0);
  await page.locator('#errors', { hasText: 'Connection to the server lost' }).waitFor({ timeout: 10000 });
  assert.equal(await page.locator('#connection').textContent(), 'offline');
});
