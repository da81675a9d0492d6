// Opens the live viewer of a running `robustcap serve` in headless Chromium and checks it works:
//   node tests/web/viewer_check.mjs http://127.0.0.1:PORT/ OUT_DIR [CHROMIUM]
// Prints "viewer connected" on stdout once its WebSocket is open (the caller then starts streaming),
// and, with serve --record-dir, "viewer take started" once it has started a take (the caller streams again),
// waits for poses, takes two canvas snapshots and screenshots (OUT_DIR/viewer_1.png, viewer_2.png)
// some frames apart and fails (exit 1) when: a console or page error occurs, a request leaves the
// server's origin, the WebGL canvas is blank, the two snapshots are (nearly) the same picture (the
// body did not move), the HUD's counters never showed the server's packets, or the calibration
// panel does not go from idle to a running countdown with IMU 0's prompt when "Calibrate" is clicked
// (OUT_DIR/viewer_calibration.png), or, with serve --record-dir, the take panel does not record a
// named take from "Record" to "Stop" (OUT_DIR/viewer_take.png), or, in the output frame (serve --origin start), the first root is
// not at the origin or the lowest joint leaves the floor. playwright-core comes
// from web/node_modules (npm ci in web/).
import { join } from 'node:path';
import { defaultChromium, finish, fromServer, inChromium, sampleCanvas } from './browser.mjs';

const [url, outDir, executable = defaultChromium] = process.argv.slice(2);
if (!url || !outDir) {
  console.error('usage: node viewer_check.mjs http://HOST:PORT/ OUT_DIR [CHROMIUM]');
  process.exit(2);
}
const origin = new URL(url).origin;
const firstFrames = Number(process.env.VIEWER_FIRST_FRAMES || 10);  // poses before the first snapshot
const gapFrames = Number(process.env.VIEWER_GAP_FRAMES || 30);      // poses between the two snapshots
// A snapshot: every 7th pixel of the canvas and the number of poses the page had drawn.
const snapshot = { every: 7, keepSamples: true, counter: 'robustcapFrames' };

const summary = {};  // what the check saw, printed as one JSON line whatever the outcome

async function checkViewer(page, problems) {
  await page.goto(url);
  await page.waitForFunction(() => window.robustcapViewerReady === true && window.robustcapConnected === true, null,
                             { timeout: 20000 });
  console.log('viewer connected');
  await page.waitForFunction(n => window.robustcapFrames >= n, firstFrames, { timeout: 30000 });
  const a = await page.evaluate(sampleCanvas, snapshot);
  await page.screenshot({ path: join(outDir, 'viewer_1.png') });
  await page.waitForFunction(n => window.robustcapFrames >= n, a.frames + gapFrames, { timeout: 30000 });
  // Two animation frames so the canvas shows the latest pose.
  await page.evaluate(() => new Promise(r => requestAnimationFrame(() => requestAnimationFrame(r))));
  const b = await page.evaluate(sampleCanvas, snapshot);
  await page.screenshot({ path: join(outDir, 'viewer_2.png') });
  // The HUD's server counters come from /stats every 500 ms: wait for one refresh after the poses.
  await page.waitForFunction(() => window.robustcapStats && window.robustcapStats.poses > 0 &&
                                   Number(document.getElementById('n-received').textContent) > 0, null, { timeout: 5000 });
  const hud = await page.evaluate(() => ({
    status: document.getElementById('status-text').textContent,
    subject: document.getElementById('subject').textContent,
    frame: Number(document.getElementById('frame').textContent),
    confidence: Number(document.getElementById('conf').textContent),
    received: Number(document.getElementById('n-received').textContent),
    poses: Number(document.getElementById('n-poses').textContent),
    subjects: document.querySelectorAll('#subjects tr').length,
    root: window.robustcapRoot,
    placement: window.robustcapPlacement,
  }));
  // The take panel (serve --record-dir): "Record" starts a take named from the field, it shows its
  // name and length while poses arrive, "Stop" ends it and the panel shows the finished take.
  const takeEnabled = await page.evaluate(() => window.robustcapTake && window.robustcapTake.enabled === true);
  if (takeEnabled) {
    await page.fill('#take-name', 'viewer take');
    await page.click('#take-button');
    await page.waitForFunction(() => window.robustcapTake && window.robustcapTake.recording, null, { timeout: 5000 });
    console.log('viewer take started');  // the caller streams the clip again now
    await page.waitForFunction(() => window.robustcapTake && window.robustcapTake.recording && window.robustcapTake.poses >= 10,
                               null, { timeout: 20000 }).catch(async (e) => {
      throw new Error(e.message + ' (take state: ' + JSON.stringify(await page.evaluate(() => window.robustcapTake)) + ', panel: ' +
                      await page.evaluate(() => document.getElementById('take-now').textContent) + ')');
    });
    const during = await page.evaluate(() => document.getElementById('take-now').textContent);
    await page.screenshot({ path: join(outDir, 'viewer_take.png') });
    await page.click('#take-button');
    await page.waitForFunction(() => window.robustcapTake && !window.robustcapTake.recording && window.robustcapTake.last, null,
                               { timeout: 5000 });
    const last = await page.evaluate(() => window.robustcapTake.last);
    summary.take = { during, last };
    if (!during.startsWith('viewer_take:')) problems.push('take panel while recording: ' + during);
    if (!(last.name === 'viewer_take' && last.poses >= 10 && last.file.endsWith('viewer_take.rec')))
      problems.push('take panel after stop: ' + JSON.stringify(last));
  }
  // The calibration panel: idle, then "Calibrate" starts the flow on the server (POST /calibration)
  // and the panel shows step 1's prompt and its countdown.
  const before = await page.evaluate(() => document.getElementById('calib').dataset.phase);
  await page.click('#calib-start');
  await page.waitForFunction(() => ['countdown', 'holding'].includes(document.getElementById('calib').dataset.phase), null,
                             { timeout: 5000 });
  const calibration = await page.evaluate(() => ({
    phase: document.getElementById('calib').dataset.phase,
    step: document.getElementById('calib-step').textContent,
    prompt: document.getElementById('calib-prompt').textContent,
    count: document.getElementById('calib-count').textContent,
    button_disabled: document.getElementById('calib-start').disabled,
  }));
  await page.screenshot({ path: join(outDir, 'viewer_calibration.png') });
  summary.calibration = { before, ...calibration };
  if (before !== 'idle') problems.push('calibration panel before the click: ' + before);
  if (!calibration.step.startsWith('step 1/3')) problems.push('calibration step: ' + calibration.step);
  if (!calibration.prompt.includes('IMU 0')) problems.push('calibration prompt: ' + calibration.prompt);
  if (!(calibration.count === 'hold still' || Number(calibration.count) >= 1)) problems.push('calibration countdown: ' + calibration.count);
  if (!calibration.button_disabled) problems.push('the Calibrate button stays enabled while calibrating');
  let changed = 0;
  for (let i = 0; i < Math.min(a.samples.length, b.samples.length); ++i) if (a.samples[i] !== b.samples[i]) ++changed;
  Object.assign(summary, { width: a.width, height: a.height, webgl: a.webgl, colours: [a.colours, b.colours],
                           frames: [a.frames, b.frames], changed_samples: changed, total_samples: a.samples.length, hud });
  if (!a.found || !b.found) problems.push('no WebGL canvas in #view');
  else {
    if (!a.webgl) problems.push('canvas has no WebGL context');
    if (a.colours < 8 || b.colours < 8) problems.push(`canvas looks blank: ${a.colours}, ${b.colours} distinct colours`);
    // A moving body (and the camera following it) changes well over 0.2 % of the picture.
    if (changed < 0.002 * a.samples.length) problems.push(`the picture did not change: ${changed} of ${a.samples.length} samples`);
  }
  if (hud.status !== 'connected') problems.push('HUD status: ' + hud.status);
  if (!(hud.received > 0 && hud.poses > 0)) problems.push(`HUD counters: ${hud.received} packets, ${hud.poses} poses`);
  if (!Number.isFinite(hud.confidence)) problems.push('HUD confidence: ' + hud.confidence);
  // The output frame (serve --origin start, the default): the body on the grid at the origin. The
  // joints stand above the soles (the ball of the foot 2-5 cm up), so the lowest joint stays between
  // a little under the floor (the estimator's feet) and 15 cm above it.
  const place = hud.placement || {};
  if (place.origin === 'start') {
    const first = (place.first_root || {})[0], range = (place.lowest_joint || {})[0];
    if (!first || Math.hypot(first[0], first[2]) > 0.01) problems.push('first root not at the origin: ' + JSON.stringify(first));
    if (!range || range[0] < -0.03 || range[1] > 0.15) problems.push('lowest joint off the floor: ' + JSON.stringify(range));
  } else if (place.origin !== 'camera') {
    problems.push('no pose placement seen: ' + JSON.stringify(place));
  }
}

// Everything comes from the server: any other origin is a failure.
const problems = await inChromium({ name: 'viewer', executable, viewport: { width: 1280, height: 800 },
                                    requests: fromServer(origin) }, checkViewer);
console.log(JSON.stringify(summary));
finish(problems, 'viewer ok');
