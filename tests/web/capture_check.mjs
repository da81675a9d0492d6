// Runs the capture page of a running `robustcap serve` in headless Chromium on a video file:
//   node tests/web/capture_check.mjs http://127.0.0.1:PORT/capture VIDEO OUT_DIR [CHROMIUM]
// Waits for MediaPipe Pose to load (every file from the server), chooses VIDEO in the file input,
// starts, waits for the video to finish, then prints one JSON line {K, K_source, camera, frames,
// detected, sent, visibility, stats} (K: what the last packet carried; camera: what the page's
// GET /camera gave; stats: the server's /stats afterwards) and saves OUT_DIR/capture.png. Fails
// (exit 1) on a page error, a request outside the server, no frame processed or no packet sent.
// Console errors are reported but MediaPipe's wasm logs some harmless ones, so they are listed, not
// fatal. playwright-core comes from web/node_modules (npm ci in web/).
import { join, resolve } from 'node:path';
import { defaultChromium, finish, fromServer, inChromium } from './browser.mjs';

const [url, videoFile, outDir, executable = defaultChromium] = process.argv.slice(2);
if (!url || !videoFile || !outDir) {
  console.error('usage: node capture_check.mjs http://HOST:PORT/capture VIDEO OUT_DIR [CHROMIUM]');
  process.exit(2);
}
const origin = new URL(url).origin;
const consoleErrors = [];
const fetched = new Set();  // paths fetched from the server
const summary = {};

async function checkCapture(page, problems) {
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
  Object.assign(summary, { K: state.K, K_source: state.K_source, camera: state.camera,
                           frames: state.frames, detected: state.detected, sent: state.sent, visibility: state.lastVisibility,
                           errors: state.errors, stats: { received: stats.received, accepted: stats.accepted,
                           dropped: stats.dropped, rejected: stats.rejected },
                           mediapipe_files: [...fetched].filter(p => p.startsWith('/mediapipe/')).sort(),
                           console_errors: consoleErrors.slice(0, 5) });
  if (state.errors.length) problems.push('page reported: ' + state.errors.join('; '));
  if (!(state.frames > 0)) problems.push('no frame processed');
  if (!(state.sent > 0)) problems.push('no packet sent');
}

// MediaPipe's wasm logs some harmless console errors: they are listed in the summary, not fatal.
const problems = await inChromium({ name: 'capture', executable, viewport: { width: 1100, height: 620 },
                                    args: ['--autoplay-policy=no-user-gesture-required'],
                                    requests: fromServer(origin, u => fetched.add(new URL(u).pathname)),
                                    onConsoleError: text => consoleErrors.push(text) }, checkCapture);
console.log(JSON.stringify(summary));
finish(problems, 'capture ok');
