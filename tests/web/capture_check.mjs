// Runs the capture page of a running `robustcap serve` in headless Chromium on a video file:
//   node tests/web/capture_check.mjs http://127.0.0.1:PORT/capture VIDEO OUT_DIR [CHROMIUM]
// Waits for MediaPipe Pose to load (every file from the server), chooses VIDEO in the file input,
// starts, waits for the video to finish, then prints one JSON line {frames, detected, sent,
// visibility, stats} (stats: the server's /stats afterwards) and saves OUT_DIR/capture.png. Fails
// (exit 1) on a page error, a request outside the server, no frame processed or no packet sent.
// Console errors are reported but MediaPipe's wasm logs some harmless ones, so they are listed, not
// fatal. playwright-core comes from web/node_modules (npm ci in web/).
import { createRequire } from 'node:module';
import { mkdtempSync, rmSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join, dirname, resolve } from 'node:path';
import { fileURLToPath } from 'node:url';

const here = dirname(fileURLToPath(import.meta.url));
const require = createRequire(join(here, '..', '..', 'web', 'package.json'));
const { chromium } = require('playwright-core');

const [url, videoFile, outDir, executable = '/usr/bin/chromium'] = process.argv.slice(2);
if (!url || !videoFile || !outDir) {
  console.error('usage: node capture_check.mjs http://HOST:PORT/capture VIDEO OUT_DIR [CHROMIUM]');
  process.exit(2);
}
const origin = new URL(url).origin;
const userDataDir = mkdtempSync(join(tmpdir(), 'robustcap-capture-'));
const problems = [];
const consoleErrors = [];
const summary = {};
let context;
try {
  context = await chromium.launchPersistentContext(userDataDir, {
    executablePath: executable,
    headless: true,
    viewport: { width: 1100, height: 620 },
    args: ['--headless', '--no-sandbox', '--disable-gpu', '--use-angle=swiftshader', '--enable-unsafe-swiftshader',
           '--disable-quic', '--no-first-run', '--disable-background-networking', '--disable-component-update',
           '--disable-sync', '--autoplay-policy=no-user-gesture-required'],
  });
  const page = await context.newPage();
  page.on('console', msg => { if (msg.type() === 'error') consoleErrors.push(msg.text()); });
  page.on('pageerror', err => problems.push('page error: ' + err.message));
  const fetched = new Set();
  await page.route('**/*', route => {
    const u = route.request().url();
    if (u.startsWith(origin + '/')) { fetched.add(new URL(u).pathname); return route.continue(); }
    if (u.startsWith('data:') || u.startsWith('blob:')) return route.continue();
    problems.push('request outside the server: ' + u);
    return route.abort();
  });
  await page.goto(url);
  await page.waitForFunction(() => window.robustcapCapture && (window.robustcapCapture.ready || window.robustcapCapture.errors.length),
                             null, { timeout: 120000 });
  await page.selectOption('#complexity', '0');
  // Frames per second of video to process (software MediaPipe takes about a second per frame here).
  await page.fill('#file-fps', process.env.CAPTURE_FPS || '10');
  await page.setInputFiles('#file', resolve(videoFile));
  await page.click('#start');
  // The video plays in real time; MediaPipe in software may be slower than the video (frames are
  // then skipped, not queued). Done when the page stopped (video finished) or on an error.
  await page.waitForFunction(() => { const s = window.robustcapCapture; return s.errors.length || (s.frames > 0 && !s.running); },
                             null, { timeout: 180000 });
  await new Promise(r => setTimeout(r, 1500));  // the page's /stats refresh, for the screenshot
  const state = await page.evaluate(() => ({ ...window.robustcapCapture }));
  const stats = await page.evaluate(async () => (await fetch('/stats', { cache: 'no-store' })).json());
  await page.screenshot({ path: join(outDir, 'capture.png') });
  Object.assign(summary, { frames: state.frames, detected: state.detected, sent: state.sent, visibility: state.lastVisibility,
                           errors: state.errors, stats: { received: stats.received, accepted: stats.accepted,
                           dropped: stats.dropped, rejected: stats.rejected },
                           mediapipe_files: [...fetched].filter(p => p.startsWith('/mediapipe/')).sort(),
                           console_errors: consoleErrors.slice(0, 5) });
  if (state.errors.length) problems.push('page reported: ' + state.errors.join('; '));
  if (!(state.frames > 0)) problems.push('no frame processed');
  if (!(state.sent > 0)) problems.push('no packet sent');
} catch (e) {
  problems.push('exception: ' + e.message);
} finally {
  if (context) await context.close();
  rmSync(userDataDir, { recursive: true, force: true });
}
console.log(JSON.stringify(summary));
if (problems.length) {
  for (const p of problems) console.error(p);
  process.exit(1);
}
console.log('capture ok');
