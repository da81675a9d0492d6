// What the headless Chromium checks in this folder share (report_check, viewer_check,
// capture_check): playwright-core from web/node_modules (npm ci in web/), one page in a fresh
// Chromium profile with software WebGL and no background network, the page's console errors and
// page errors collected as problems, every request outside what the check allows refused and
// named, reading the WebGL canvas, and the ending: each problem on stderr and exit code 1, or the
// check's "ok" line.
import { createRequire } from 'node:module';
import { mkdtempSync, rmSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join, dirname } from 'node:path';
import { fileURLToPath } from 'node:url';

const here = dirname(fileURLToPath(import.meta.url));
const require = createRequire(join(here, '..', '..', 'web', 'package.json'));
const { chromium } = require('playwright-core');

export const defaultChromium = '/usr/bin/chromium';

// Requests of a page opened from disk: only file:, blob: and data: URLs load.
export const offline = {
  allows: url => url.startsWith('file:') || url.startsWith('blob:') || url.startsWith('data:'),
  refused: 'network request: ',
};

// Requests of a page served by `robustcap serve` at `origin`: only the server, blob: and data:
// URLs load. `onServerRequest(url)`, when given, sees each request to the server.
export function fromServer(origin, onServerRequest = () => {}) {
  return {
    allows: url => {
      if (url.startsWith(origin + '/')) {
        onServerRequest(url);
        return true;
      }
      return url.startsWith('data:') || url.startsWith('blob:');
    },
    refused: 'request outside the server: ',
  };
}

// Opens one page in headless Chromium and runs `check(page)` on it. `name` names the temporary
// profile (removed afterwards); `requests` is `offline` or `fromServer(...)`; `args` are extra
// Chromium flags; `onConsoleError(text)` takes console errors (by default each is a problem).
// Returns the problems: console and page errors, refused requests, anything `check` pushes onto
// the array it is given, and an exception from Chromium or `check`.
export async function inChromium({ name, executable = defaultChromium, viewport, requests, args = [], onConsoleError },
                                 check) {
  const userDataDir = mkdtempSync(join(tmpdir(), `robustcap-${name}-`));
  const problems = [];
  let context;
  try {
    context = await chromium.launchPersistentContext(userDataDir, {
      executablePath: executable,
      headless: true,
      viewport,
      args: ['--headless', '--no-sandbox', '--disable-gpu', '--use-angle=swiftshader', '--enable-unsafe-swiftshader',
             '--disable-quic', '--no-first-run', '--disable-background-networking', '--disable-component-update',
             '--disable-sync', ...args],
    });
    const page = await context.newPage();
    const consoleError = onConsoleError || (text => problems.push('console error: ' + text));
    page.on('console', msg => { if (msg.type() === 'error') consoleError(msg.text()); });
    page.on('pageerror', err => problems.push('page error: ' + err.message));
    await page.route('**/*', route => {
      const url = route.request().url();
      if (requests.allows(url)) return route.continue();
      problems.push(requests.refused + url);
      return route.abort();
    });
    await check(page, problems);
  } catch (e) {
    problems.push('exception: ' + e.message);
  } finally {
    if (context) await context.close();
    rmSync(userDataDir, { recursive: true, force: true });
  }
  return problems;
}

// Runs in the page, as page.evaluate(sampleCanvas, { every, keepSamples, counter }): reads the WebGL
// canvas in #view through a 2D copy (the pages render with preserveDrawingBuffer, so the last frame
// stays readable) and counts the distinct colours of every `every`-th pixel; with keepSamples it also
// returns those pixels, to compare two pictures; `counter` names a window property (the page's frame
// count) returned as `frames`, read in the same instant as the pixels. { found: false } when there
// is no canvas.
export function sampleCanvas({ every, keepSamples = false, counter }) {
  const c = document.querySelector('#view canvas');
  if (!c) return { found: false };
  const copy = document.createElement('canvas');
  copy.width = c.width;
  copy.height = c.height;
  const ctx = copy.getContext('2d');
  ctx.drawImage(c, 0, 0);
  const pixels = ctx.getImageData(0, 0, c.width, c.height).data;
  const samples = [];
  const colours = new Set();
  for (let i = 0; i < pixels.length; i += 4 * every) {
    const rgb = (pixels[i] << 16) | (pixels[i + 1] << 8) | pixels[i + 2];
    if (keepSamples) samples.push(rgb);
    colours.add(rgb);
  }
  const canvas = { found: true, webgl: !!(c.getContext('webgl2') || c.getContext('webgl')), width: c.width,
                   height: c.height, colours: colours.size };
  if (keepSamples) canvas.samples = samples;
  if (counter) canvas.frames = window[counter];
  return canvas;
}

// Ends the check: every problem on stderr and exit code 1, or `okLine` on stdout.
export function finish(problems, okLine) {
  if (problems.length) {
    for (const p of problems) console.error(p);
    process.exit(1);
  }
  console.log(okLine);
}
