// Opens an eval report in headless Chromium and checks it works offline:
//   node tests/web/report_check.mjs REPORT.html SCREENSHOT.png [CHROMIUM]
// Fails (exit 1) on any console error or page error, when the WebGL canvas is missing, or when it
// has drawn nothing (a uniform canvas); saves a full-page screenshot. playwright-core comes from
// web/node_modules (npm ci in web/).
import { resolve } from 'node:path';
import { pathToFileURL } from 'node:url';
import { defaultChromium, finish, inChromium, offline, sampleCanvas } from './browser.mjs';

const [report, screenshot, executable = defaultChromium] = process.argv.slice(2);
if (!report || !screenshot) {
  console.error('usage: node report_check.mjs REPORT.html SCREENSHOT.png [CHROMIUM]');
  process.exit(2);
}

async function checkReport(page, problems) {
  await page.goto(pathToFileURL(resolve(report)).href);
  await page.waitForFunction(() => window.__robustcapViewerReady === true && (window.__robustcapFramesDrawn || 0) > 2,
                             null, { timeout: 20000 }).catch(e => problems.push('viewer never drew: ' + e.message));
  const canvas = await page.evaluate(sampleCanvas, { every: 4 });
  if (canvas.found) canvas.svgs = await page.evaluate(() => document.querySelectorAll('svg').length);
  if (!canvas.found) problems.push('no WebGL canvas in #view');
  else {
    if (!canvas.webgl) problems.push('canvas has no WebGL context');
    if (canvas.colours < 8) problems.push(`canvas looks blank: ${canvas.colours} distinct colours`);
    if (canvas.svgs < 1) problems.push('no inline SVG plots');
  }
  await page.screenshot({ path: screenshot, fullPage: true });
  console.log(JSON.stringify(canvas));
}

// Offline: a request for anything but a file:, blob: or data: URL is a failure.
const problems = await inChromium({ name: 'report', executable, viewport: { width: 1280, height: 900 },
                                    requests: offline }, checkReport);
finish(problems, 'report ok');
