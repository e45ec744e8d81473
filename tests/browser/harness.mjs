// The real parts for the browser tests: sketchfaced on ephemeral loopback
// ports (as tests/test_server.py starts it) and Debian's Chromium, headless,
// driven by playwright-core. Paths come from the environment meson sets.
import { spawn } from 'node:child_process';
import { mkdtempSync, mkdirSync, rmSync, symlinkSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join } from 'node:path';
import { createRequire } from 'node:module';

const env = (name) => {
  const v = process.env[name];
  if (!v) throw new Error(`${name} is not set (run through meson test -C BUILD --suite browser)`);
  return v;
};

export const SERVER = () => env('SKETCHFACED');
export const ARTIFACTS = () => env('SKETCHFACE_ARTIFACTS');

// playwright-core is a devDependency in the root package.json (npm ci in web/build.sh).
export function loadPlaywright() {
  const require = createRequire(new URL('../../package.json', import.meta.url));
  try {
    return require('playwright-core');
  } catch {
    throw new Error('playwright-core is missing: run `bash web/build.sh` (npm ci in web/)');
  }
}

export class Server {
  static async start() {
    const s = new Server();
    s.data = mkdtempSync(join(tmpdir(), 'sketchface-browser-'));
    // One character (ict-generic), trained afresh: ~1.5 s.
    const models = join(s.data, 'models'), characters = join(s.data, 'characters');
    mkdirSync(models);
    mkdirSync(characters);
    symlinkSync(join(env('SKETCHFACE_CHARACTERS'), 'ict-generic'), join(characters, 'ict-generic'));
    s.proc = spawn(SERVER(), ['--listen', '127.0.0.1:0', '--listen-binary', '127.0.0.1:0',
      '--characters', characters, '--models', models, '--web', env('SKETCHFACE_WEB'),
      '--data', s.data, '--access-log', 'off'], { stdio: ['ignore', 'ignore', 'pipe'] });
    s.log = '';
    await new Promise((resolve, reject) => {
      const timer = setTimeout(() => reject(new Error('sketchfaced did not start:\n' + s.log)), 120000);
      s.proc.on('exit', (code) => { clearTimeout(timer); reject(new Error(`sketchfaced exited ${code}:\n${s.log}`)); });
      s.proc.stderr.setEncoding('utf8');
      s.proc.stderr.on('data', (chunk) => {
        s.log += chunk;
        const m = s.log.match(/HTTP on port (\d+)/);
        if (m) s.port = Number(m[1]);
        if (s.port && /ready/.test(s.log)) { clearTimeout(timer); resolve(); }
      });
    });
    s.url = `http://127.0.0.1:${s.port}/`;
    return s;
  }

  async stop() {
    if (this.proc.exitCode === null) {
      const exited = new Promise((resolve) => this.proc.once('exit', resolve));
      this.proc.kill('SIGTERM');
      await exited;
    }
    rmSync(this.data, { recursive: true, force: true });
    return this.proc.exitCode;
  }
}

export async function launchBrowser() {
  const { chromium } = loadPlaywright();
  return chromium.launch({
    executablePath: process.env.CHROMIUM || '/usr/bin/chromium',
    headless: true,
    // No GPU here: WebGL through SwiftShader.
    args: ['--no-sandbox', '--use-angle=swiftshader', '--enable-unsafe-swiftshader'],
  });
}

// A page on url that fails the test on uncaught page errors, once its face is drawn.
export async function openClient(context, url) {
  const page = await context.newPage();
  page.errors = [];
  page.on('pageerror', (e) => page.errors.push(e.message));
  await page.goto(url);
  await page.waitForFunction(() => window.sketchface && window.sketchface.seq >= 0, null, { timeout: 30000 });
  return page;
}

// Drag the mouse through model points (projected by the page's camera).
export async function drawStroke(page, modelPoints) {
  const px = await page.evaluate((pts) => pts.map(([x, y, z]) => window.sketchface.project(x, y, z)), modelPoints);
  await page.mouse.move(px[0].x, px[0].y);
  await page.mouse.down();
  for (const p of px.slice(1)) await page.mouse.move(p.x, p.y);
  await page.mouse.up();
}

// Points every ~step cm along the polyline through pts.
export function densify(pts, step = 0.25) {
  const out = [pts[0]];
  for (let i = 1; i < pts.length; i++) {
    const a = pts[i - 1], b = pts[i];
    const n = Math.max(1, Math.ceil(Math.hypot(b[0] - a[0], b[1] - a[1], b[2] - a[2]) / step));
    for (let k = 1; k <= n; k++) out.push(a.map((v, j) => v + ((b[j] - v) * k) / n));
  }
  return out;
}

// The same stroke from a pen or a finger, through the DevTools protocol's
// input events (the page sees pointerType "pen" / "touch").
export async function drawStrokeAs(page, cdp, kind, modelPoints) {
  const px = await page.evaluate((pts) => pts.map(([x, y, z]) => window.sketchface.project(x, y, z)), modelPoints);
  const last = px[px.length - 1];
  if (kind === 'pen') {
    const ev = (type, p, buttons) => cdp.send('Input.dispatchMouseEvent',
      { type, x: p.x, y: p.y, button: 'left', buttons, clickCount: 1, pointerType: 'pen' });
    await ev('mousePressed', px[0], 1);
    for (const p of px.slice(1)) await ev('mouseMoved', p, 1);
    await ev('mouseReleased', last, 0);
  } else {
    const ev = (type, p) => cdp.send('Input.dispatchTouchEvent', { type, touchPoints: p ? [{ x: p.x, y: p.y }] : [] });
    await ev('touchStart', px[0]);
    for (const p of px.slice(1)) await ev('touchMove', p);
    await ev('touchEnd', null);
  }
}
