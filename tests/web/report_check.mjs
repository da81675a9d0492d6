// Opens an eval report in headless Chromium and checks it works offline:
//   node tests/web/report_check.mjs REPORT.html SCREENSHOT.png [CHROMIUM]
// Fails (exit 1) on any console error or page error, when the WebGL canvas is missing, or when it
// has drawn nothing (a uniform canvas); saves a full-page screenshot. playwright-core comes from
// web/node_modules (npm ci in web/).
import { createRequire } from 'node:module';
import { mkdtempSync, rmSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join, resolve, dirname } from 'node:path';
import { fileURLToPath, pathToFileURL } from 'node:url';

const here = dirname(fileURLToPath(import.meta.url));
const require = createRequire(join(here, '..', '..', 'web', 'package.json'));
const { chromium } = require('playwright-core');

const [report, screenshot, executable = '/usr/bin/chromium'] = process.argv.slice(2);
if (!report || !screenshot) {
  console.error('usage: node report_check.mjs REPORT.html SCREENSHOT.png [CHROMIUM]');
  process.exit(2);
}

const userDataDir = mkdtempSync(join(tmpdir(), 'robustcap-report-'));
const problems = [];
let context;
try {
  context = await chromium.launchPersistentContext(userDataDir, {
    executablePath: executable,
    headless: true,
    viewport: { width: 1280, height: 900 },
    args: ['--headless', '--no-sandbox', '--disable-gpu', '--use-angle=swiftshader', '--enable-unsafe-swiftshader',
           '--disable-quic', '--no-first-run', '--disable-background-networking', '--disable-component-update',
           '--disable-sync'],
  });
  const page = await context.newPage();
  page.on('console', msg => { if (msg.type() === 'error') problems.push('console error: ' + msg.text()); });
  page.on('pageerror', err => problems.push('page error: ' + err.message));
  // Offline: any request leaving file:// or blob: is a failure.
  await page.route('**/*', route => {
    const url = route.request().url();
    if (url.startsWith('file:') || url.startsWith('blob:') || url.startsWith('data:')) return route.continue();
    problems.push('network request: ' + url);
    return route.abort();
  });
  await page.goto(pathToFileURL(resolve(report)).href);
  await page.waitForFunction(() => window.__robustcapViewerReady === true && (window.__robustcapFramesDrawn || 0) > 2,
                             null, { timeout: 20000 }).catch(e => problems.push('viewer never drew: ' + e.message));
  const canvas = await page.evaluate(() => {
    const c = document.querySelector('#view canvas');
    if (!c) return { found: false };
    const gl = c.getContext('webgl2') || c.getContext('webgl');
    const copy = document.createElement('canvas');
    copy.width = c.width;
    copy.height = c.height;
    const ctx = copy.getContext('2d');
    ctx.drawImage(c, 0, 0);
    const pixels = ctx.getImageData(0, 0, c.width, c.height).data;
    const colours = new Set();
    for (let i = 0; i < pixels.length; i += 16) colours.add((pixels[i] << 16) | (pixels[i + 1] << 8) | pixels[i + 2]);
    return { found: true, webgl: !!gl, width: c.width, height: c.height, colours: colours.size,
             svgs: document.querySelectorAll('svg').length };
  });
  if (!canvas.found) problems.push('no WebGL canvas in #view');
  else {
    if (!canvas.webgl) problems.push('canvas has no WebGL context');
    if (canvas.colours < 8) problems.push(`canvas looks blank: ${canvas.colours} distinct colours`);
    if (canvas.svgs < 1) problems.push('no inline SVG plots');
  }
  await page.screenshot({ path: screenshot, fullPage: true });
  console.log(JSON.stringify(canvas));
} catch (e) {
  problems.push('exception: ' + e.message);
} finally {
  if (context) await context.close();
  rmSync(userDataDir, { recursive: true, force: true });
}
if (problems.length) {
  for (const p of problems) console.error(p);
  process.exit(1);
}
console.log('report ok');
