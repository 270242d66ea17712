// End to end in a real browser: the real `armop serve` (ARMOP_EXE) on the simulated robot, Debian's
// chromium driven by playwright-core. Upload scenario 1, plan, start, watch the plots grow, Stop,
// find the run in history as "stopped", download its CSV; then as viewer: Start disabled and the
// API answers 403. Screenshots of each state go to ${ARMOP_ARTIFACTS:-build/test-artifacts}/web/.
//
// Runs on Node 18 (node:test, no newer APIs). Nothing here skips: a missing chromium, playwright-core
// or ARMOP_EXE is a failure (install.sh installs them).
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { spawn } from 'node:child_process';
import { createRequire } from 'node:module';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { fileURLToPath } from 'node:url';

const root = path.resolve(path.dirname(fileURLToPath(import.meta.url)), '..', '..');
const CHROMIUM = process.env.ARMOP_CHROMIUM || '/usr/bin/chromium';
const artifacts = path.join(path.resolve(root, process.env.ARMOP_ARTIFACTS || 'build/test-artifacts'), 'web');
const CSV_PREFIX = 't,q1_des,q2_des,qd1_des,qd2_des,q1,q2,qd1,qd2,u1,u2,u1_ff,u2_ff,e_ee';

function loadPlaywright() {
  const require = createRequire(path.join(root, 'web', 'package.json'));
  try {
    return require('playwright-core');
  } catch (e) {
    throw new Error(`playwright-core is not installed in web/node_modules (run bash install.sh): ${e.message}`);
  }
}

/// Starts `armop serve --port 0 --data dir` and resolves with the printed operator and viewer URLs.
function startServer(exe, dataDir, extra = []) {
  const child = spawn(exe, ['serve', '--port', '0', '--data', dataDir, ...extra], { stdio: ['ignore', 'pipe', 'pipe'] });
  let out = '';
  const urls = new Promise((resolve, reject) => {
    const timer = setTimeout(() => reject(new Error(`armop serve printed no operator and viewer URL in 30 s:\n${out}`)), 30000);
    const scan = (chunk) => {
      out += chunk.toString();
      const op = out.match(/operator[^\n]*?(https?:\/\/[^\s]+[?&]token=[^\s&]+)/i);
      const vw = out.match(/viewer[^\n]*?(https?:\/\/[^\s]+[?&]token=[^\s&]+)/i);
      if (op && vw) {
        clearTimeout(timer);
        resolve({ operator: op[1], viewer: vw[1] });
      }
    };
    child.stdout.on('data', scan);
    child.stderr.on('data', scan);
    child.on('exit', (code, sig) => {
      clearTimeout(timer);
      reject(new Error(`armop serve exited (code ${code}, signal ${sig}) before printing its URLs:\n${out}`));
    });
  });
  return { child, urls, output: () => out };
}

function stopServer(child) {
  return new Promise((resolve) => {
    if (child.exitCode !== null || child.signalCode !== null) return resolve({ code: child.exitCode, signal: child.signalCode });
    const kill = setTimeout(() => child.kill('SIGKILL'), 15000);
    child.once('exit', (code, signal) => {
      clearTimeout(kill);
      resolve({ code, signal });
    });
    child.kill('SIGTERM');
  });
}

async function shot(page, name) {
  fs.mkdirSync(artifacts, { recursive: true });
  // A full-page shot draws the fixed header where the page is scrolled to: start from the top.
  await page.evaluate(() => window.scrollTo(0, 0));
  await page.screenshot({ path: path.join(artifacts, `${name}.png`), fullPage: true });
}

const points = (page, id) => page.$eval(`#${id}`, (el) => Number(el.dataset.points || 0));

// Waits for a toast whose text matches `pattern` and checks, in the same instant, that no toast's
// box intersects the camera panel's figures (image, measured angles, stage times, cycle doughnut
// and legend) or anything of the main column (workspace, camera, plots, history).
async function toastsClearOfPanels(page, what, pattern) {
  const handle = await page.waitForFunction((source) => {
    const box = (el) => { const r = el.getBoundingClientRect(); return { x: r.left, y: r.top, w: r.width, h: r.height }; };
    const toasts = [...document.querySelectorAll('#toasts .toast')];
    if (!toasts.some((el) => new RegExp(source).test(el.textContent))) return null;
    const camera = document.querySelector('#camera-card');
    const shown = (el) => el && el.getClientRects().length > 0 && getComputedStyle(el).visibility !== 'hidden';
    const figures = ['#camera-img', '#camera-note', '#camera-angles', '#camera-stages', '#camera-cycle', '#camera-cycle-legend', '#content']
      .map((sel) => [sel, document.querySelector(sel)]).filter(([, el]) => shown(el)).map(([sel, el]) => ({ sel, ...box(el) }));
    return { toasts: toasts.map((el) => ({ text: el.textContent, ...box(el) })), figures, camera: shown(camera) };
  }, pattern.source, { timeout: 20000 });
  const { toasts, figures, camera } = await handle.jsonValue();
  const meet = (a, b) => a.x < b.x + b.w && b.x < a.x + a.w && a.y < b.y + b.h && b.y < a.y + a.h;
  assert.ok(figures.some((f) => f.sel === '#content'), `${what}: the main column is not shown`);
  if (camera) assert.ok(figures.some((f) => f.sel === '#camera-cycle'), `${what}: the camera panel shows no cycle figure`);
  for (const t of toasts) {
    assert.ok(t.w > 0 && t.h > 0, `${what}: toast "${t.text}" has no size`);
    for (const f of figures) {
      assert.ok(!meet(t, f), `${what}: toast "${t.text}" at ${JSON.stringify(t)} covers ${f.sel} at ${JSON.stringify(f)}`);
    }
  }
  return toasts.length;
}

test('browser end to end: upload, plan, run, stop, history, CSV, viewer', { timeout: 240000 }, async (t) => {
  const exe = process.env.ARMOP_EXE;
  assert.ok(exe && fs.existsSync(exe), `ARMOP_EXE must name the armop executable (got "${exe}")`);
  assert.ok(fs.existsSync(CHROMIUM), `${CHROMIUM} is missing (bash install.sh installs Debian's chromium)`);
  const { chromium } = loadPlaywright();

  const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'armop-web-e2e-'));
  const server = startServer(exe, path.join(tmp, 'data'));
  let context = null;
  try {
    const urls = await server.urls;
    context = await chromium.launchPersistentContext(path.join(tmp, 'profile'), {
      executablePath: CHROMIUM,
      headless: true,
      acceptDownloads: true,
      viewport: { width: 1440, height: 900 },
      args: ['--headless', '--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run',
        '--disable-background-networking', '--disable-component-update', '--disable-sync'],
    });
    const problems = [];
    const watch = (page, who) => {
      page.on('pageerror', (e) => problems.push(`${who}: uncaught ${e.message}`));
      page.on('console', (m) => {
        const text = m.text();
        if (/Content Security Policy|Refused to/i.test(text)) problems.push(`${who}: ${text}`);
      });
    };
    const page = context.pages()[0] || (await context.newPage());
    watch(page, 'operator');
    let planId = '';

    await t.test('the printed operator URL opens the UI, connected, token out of the address bar', async () => {
      await page.goto(urls.operator);
      await page.waitForSelector('#st-conn[data-level="ok"]', { timeout: 15000 });
      assert.ok(!page.url().includes('token='), `the token stays in the address bar: ${page.url()}`);
      assert.match(await page.textContent('#st-role'), /operator/);
      assert.ok(await page.isVisible('#stop'), 'Stop is not visible');
      assert.match(await page.textContent('#stop'), /STOP/);
      assert.ok(await page.isDisabled('#start-btn'), 'Start is enabled with nothing planned');
      await page.waitForFunction(() => document.querySelector('#st-mode').textContent !== '–');
      await shot(page, '1-idle');
    });

    await t.test('upload scenario 1 through the file input: candidates and preview', async () => {
      await page.setInputFiles('#file-input', path.join(root, 'scenes', 'powercube-2dof', 'scenario1.svg'));
      await page.waitForSelector('#upload-info:not([hidden])', { timeout: 15000 });
      assert.equal(await page.isVisible('#upload-error'), false, await page.textContent('#upload-error'));
      const options = await page.$$eval('#candidate-select option', (os) => os.map((o) => o.textContent));
      assert.ok(options.length >= 1, 'no candidate listed');
      const scenario = options.findIndex((o) => /scenario 1/i.test(o));
      assert.ok(scenario >= 0, `scenario 1 not among the candidates: ${options}`);
      // The file also holds the obstacle (a rectangle): choose the drawn path.
      await page.selectOption('#candidate-select', String(scenario));
      await shot(page, '2-uploaded');
    });

    await t.test('plan it (30 s, so the run is still moving when we stop it)', async () => {
      await page.selectOption('#plan-timing', 'duration');
      await page.fill('#plan-timing-value', '30');
      const answer = page.waitForResponse((r) => r.url().endsWith('/api/plans') && r.request().method() === 'POST');
      await page.click('#plan-btn');
      assert.equal((await answer).status(), 202);
      await page.waitForSelector('#plan-summary:not([hidden])', { timeout: 90000 });
      assert.equal(await page.isVisible('#plan-error'), false, await page.textContent('#plan-error'));
      const figures = await page.textContent('#plan-figures');
      assert.match(figures, /duration/);
      assert.match(figures, /min \|det J\|/);
      // A drawn path shows the drawing's length and the deviation from it (not the tool travel).
      const drawnLength = figures.match(/path length\s*([0-9]+) mm/);
      assert.ok(drawnLength && Number(drawnLength[1]) > 0, `no drawn path length: ${figures}`);
      assert.match(figures, /max deviation\s*[0-9.]+ mm/);
      assert.doesNotMatch(figures, /tool travel/);
      assert.ok(await page.isEnabled('#start-btn'), `Start stays disabled: ${await page.getAttribute('#start-btn', 'title')}`);
      planId = (await page.textContent('#plan-status')).split('·').pop().trim();
      await shot(page, '3-planned');
    });

    await t.test('start on the simulated robot: the plots grow', async () => {
      const answer = page.waitForResponse((r) => r.url().endsWith('/api/runs') && r.request().method() === 'POST');
      await page.click('#start-btn');
      assert.equal((await answer).status(), 201);
      // The run's toasts ("Run … started", "Approach done") keep clear of the panels.
      await toastsClearOfPanels(page, 'running', /started|Approach done/);
      await page.waitForFunction(() => Number(document.querySelector('#plot-e').dataset.points || 0) > 5, null, { timeout: 30000 });
      const n1 = await points(page, 'plot-q');
      await page.waitForTimeout(1500);
      const n2 = await points(page, 'plot-q');
      assert.ok(n2 > n1, `the q plot did not grow (${n1} then ${n2} points)`);
      assert.ok((await points(page, 'plot-timing')) > 0, 'the timing plot is empty');
      assert.match(await page.textContent('#st-mode'), /running/);
      assert.ok(await page.isDisabled('#start-btn'), 'Start is enabled while a run is active');
      await shot(page, '4-running');
    });

    await t.test('Stop (Escape) ends the run; history shows it stopped', async () => {
      await page.keyboard.press('Escape');
      await page.waitForFunction(() => !/running|stopping/.test(document.querySelector('#st-mode').textContent), null, { timeout: 20000 });
      await shot(page, '5-stopped-live');
      await page.click('#view-history');
      await page.waitForSelector('#history-table tbody tr .badge.stopped', { timeout: 20000 });
      // The run's feedback mode is in its row (the encoders here: no camera on this server).
      const stoppedRow = page.locator('#history-table tbody tr', { has: page.locator('.badge.stopped') }).first();
      assert.equal(await stoppedRow.locator('.feedback').getAttribute('data-feedback'), 'encoder');
      assert.match(await stoppedRow.locator('.feedback').textContent(), /encoders/);
      await shot(page, '5-stopped-history');
    });

    await t.test('download the stopped run\'s CSV from history', async () => {
      const row = page.locator('#history-table tbody tr', { has: page.locator('.badge.stopped') }).first();
      const [download] = await Promise.all([
        page.waitForEvent('download', { timeout: 20000 }),
        row.locator('button', { hasText: 'CSV' }).click(),
      ]);
      const file = path.join(tmp, 'run.csv');
      await download.saveAs(file);
      const lines = fs.readFileSync(file, 'utf8').split('\n').filter((l) => l.length);
      assert.ok(lines[0].startsWith(CSV_PREFIX), `CSV header is "${lines[0]}"`);
      assert.ok(lines.length > 10, `the CSV has only ${lines.length - 1} rows`);
      const cols = lines[0].split(',').length;
      assert.equal(lines[1].split(',').length, cols, 'first row has a different column count than the header');
    });

    await t.test('a malformed SVG is refused and the error says so next to the upload', async () => {
      await page.click('#view-live');
      const bad = path.join(tmp, 'broken.svg');
      fs.writeFileSync(bad, '<svg xmlns="http://www.w3.org/2000/svg"><path d="M 0 0 L 10 10"</svg>\n');
      const answer = page.waitForResponse((r) => r.url().includes('/api/paths') && r.request().method() === 'POST');
      await page.setInputFiles('#file-input', bad);
      assert.equal((await answer).status(), 400);
      await page.waitForSelector('#upload-error:not([hidden])', { timeout: 10000 });
      assert.match(await page.textContent('#upload-error'), /could not be read/);
      // Stop with nothing moving toasts "Nothing is moving."; the toasts keep clear of the panels.
      await page.keyboard.press('Escape');
      // Several at once here (the stop's own toasts may still show): the dock stacks them.
      await toastsClearOfPanels(page, 'after the error', /Nothing is moving/);
      // Scrolled down to the plots, the dock stays in view below the header and still covers
      // nothing of the main column.
      await page.evaluate(() => window.scrollTo(0, document.body.scrollHeight));
      await page.keyboard.press('Escape');
      await toastsClearOfPanels(page, 'scrolled to the plots', /Nothing is moving/);
      const dock = await page.$eval('#toasts', (el) => {
        const r = el.getBoundingClientRect();
        const header = document.querySelector('#topbar').getBoundingClientRect();
        return { top: r.top, bottom: r.bottom, header: header.bottom, height: window.innerHeight, scrolled: window.scrollY };
      });
      assert.ok(dock.scrolled > 0, 'the page did not scroll');
      assert.ok(dock.top >= dock.header && dock.bottom <= dock.height, `the toast dock is out of view: ${JSON.stringify(dock)}`);
      await shot(page, '6-error');
    });

    await t.test('as viewer: Start disabled with a reason, the API refuses POST /api/runs with 403', async () => {
      const viewer = await context.newPage();
      watch(viewer, 'viewer');
      await viewer.goto(urls.viewer);
      await viewer.waitForSelector('#st-conn[data-level="ok"]', { timeout: 15000 });
      assert.match(await viewer.textContent('#st-role'), /viewer/);
      assert.ok(await viewer.isDisabled('#start-btn'), 'Start is enabled for a viewer');
      assert.match(await viewer.getAttribute('#start-btn', 'title'), /operator/);
      assert.ok(await viewer.isEnabled('#stop'), 'a viewer must be able to stop');
      const status = await viewer.evaluate(async (plan) => {
        const res = await fetch('/api/runs', {
          method: 'POST',
          headers: { Authorization: `Bearer ${sessionStorage.getItem('armop.token')}`, 'Content-Type': 'application/json' },
          body: JSON.stringify({ plan_id: plan }),
        });
        return res.status;
      }, planId);
      assert.equal(status, 403);
      // With nothing running, the page shows the last run, filled from GET /api/runs/{id}/samples.
      await viewer.waitForFunction(() => Number(document.querySelector('#plot-q').dataset.points || 0) > 10, null, { timeout: 15000 });
      await shot(viewer, '7-viewer');
      await viewer.close();
    });

    assert.deepEqual(problems, [], 'the page reported errors');
    await page.close();
  } finally {
    if (context) await context.close();
    const exit = await stopServer(server.child);
    fs.rmSync(tmp, { recursive: true, force: true });
    assert.equal(exit.code, 0, `armop serve did not exit cleanly on SIGTERM (${JSON.stringify(exit)}):\n${server.output()}`);
  }
});

const BROWSER_ARGS = ['--headless', '--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run',
  '--disable-background-networking', '--disable-component-update', '--disable-sync'];

// `armop serve extra...` and a browser on it: body({ urls, context, page, problems }) runs the
// steps; afterwards no page error may have been reported and the server must stop cleanly.
async function withServedBrowser(prefix, extra, body) {
  const exe = process.env.ARMOP_EXE;
  assert.ok(exe && fs.existsSync(exe), `ARMOP_EXE must name the armop executable (got "${exe}")`);
  const { chromium } = loadPlaywright();
  const tmp = fs.mkdtempSync(path.join(os.tmpdir(), prefix));
  const server = startServer(exe, path.join(tmp, 'data'), extra);
  let context = null;
  try {
    const urls = await server.urls;
    context = await chromium.launchPersistentContext(path.join(tmp, 'profile'), {
      executablePath: CHROMIUM, headless: true, viewport: { width: 1440, height: 900 }, args: BROWSER_ARGS,
    });
    const problems = [];
    const page = context.pages()[0] || (await context.newPage());
    page.on('pageerror', (e) => problems.push(`operator: uncaught ${e.message}`));
    await body({ urls, context, page, problems });
    assert.deepEqual(problems, [], 'the page reported errors');
    await page.close();
  } finally {
    if (context) await context.close();
    const exit = await stopServer(server.child);
    fs.rmSync(tmp, { recursive: true, force: true });
    assert.equal(exit.code, 0, `armop serve did not exit cleanly on SIGTERM (${JSON.stringify(exit)}):\n${server.output()}`);
  }
}

// The same UI on `armop serve --backend emulated`: PowerCube modules on the in-process virtual bus.
test('browser on the emulated backend: backend, module states in words, reset and home, I/O share', { timeout: 180000 }, async (t) => {
  await withServedBrowser('armop-web-e2e-hw-', ['--backend', 'emulated'], async ({ urls, context, page, problems }) => {
    await t.test('the status bar names the backend, its I/O share and both modules in words', async () => {
      await page.goto(urls.operator);
      await page.waitForSelector('#st-conn[data-level="ok"]', { timeout: 15000 });
      await page.waitForFunction(() => /emulated/.test(document.querySelector('#st-backend').textContent), null, { timeout: 15000 });
      await page.waitForFunction(() => /% of the cycle/.test(document.querySelector('#st-backend').textContent), null, { timeout: 15000 });
      await page.waitForSelector('#st-modules:not([hidden]) .module[data-module="2"]', { timeout: 15000 });
      for (const id of ['1', '2']) {
        const words = await page.textContent(`.module[data-module="${id}"] .module-state`);
        assert.match(words, /homed/, `module ${id}: ${words}`);
        assert.match(words, /halted/, `module ${id}: ${words}`);
      }
      await shot(page, 'hw-1-modules');
    });

    await t.test('camera feedback is offered on the emulated modules (the synthetic camera renders their plant)', async () => {
      await page.waitForSelector('#run-feedback[data-camera="offered"]', { timeout: 15000 });
      const options = await page.$$eval('#run-feedback option', (os) => os.map((o) => [o.value, o.disabled]));
      assert.deepEqual(options, [['encoder', false], ['vision', false], ['fused', false]]);
      assert.equal(await page.inputValue('#run-feedback'), 'encoder');
    });

    await t.test('an operator resets and homes a module from the status bar', async () => {
      let answer = page.waitForResponse((r) => r.url().endsWith('/api/modules/2/reset'));
      await page.click('.module[data-module="2"] .module-reset');
      assert.equal((await answer).status(), 200);
      answer = page.waitForResponse((r) => r.url().endsWith('/api/modules/1/home'));
      await page.click('.module[data-module="1"] .module-home');
      assert.equal((await answer).status(), 200);
      await page.waitForFunction(() => /homed, halted/.test(document.querySelector('.module[data-module="1"] .module-state').textContent), null, { timeout: 15000 });
    });

    await t.test('a run on the modules: the timing breakdown states the I/O share of the period', async () => {
      const runId = await page.evaluate(async () => {
        const auth = { Authorization: `Bearer ${sessionStorage.getItem('armop.token')}`, 'Content-Type': 'application/json' };
        const plan = await (await fetch('/api/plans', { method: 'POST', headers: auth, body: JSON.stringify({ from: [0.6, 0.2], to: [0.0, 1.0636], duration: 2 }) })).json();
        for (let i = 0; i < 600; i++) {
          const p = await (await fetch(`/api/plans/${plan.id}`, { headers: auth })).json();
          if (p.status === 'done') break;
          await new Promise((r) => setTimeout(r, 100));
        }
        const run = await (await fetch('/api/runs', { method: 'POST', headers: auth, body: JSON.stringify({ plan_id: plan.id }) })).json();
        return run.id;
      });
      assert.match(runId || '', /^run_/);
      await page.waitForFunction(() => /I\/O mean [0-9.]+ ms per cycle, [0-9]+ % of the 20 ms period/.test(document.querySelector('#plot-note').textContent), null, { timeout: 60000 });
      await page.waitForFunction(() => !/running|stopping/.test(document.querySelector('#st-mode').textContent), null, { timeout: 60000 });
      await shot(page, 'hw-2-run');
    });

    await t.test('a vision run on the modules, then an encoder run: both complete, history shows the frames', async () => {
      const ids = await page.evaluate(async () => {
        const auth = { Authorization: `Bearer ${sessionStorage.getItem('armop.token')}`, 'Content-Type': 'application/json' };
        const call = async (method, url, body) => {
          const r = await fetch(url, { method, headers: auth, body: body && JSON.stringify(body) });
          const j = await r.json();
          if (!r.ok) throw new Error(`${method} ${url}: ${r.status} ${JSON.stringify(j)}`);
          return j;
        };
        const plan = await call('POST', '/api/plans', { from: [0.6, 0.2], to: [0.0, 1.0636], duration: 3 });
        for (let i = 0; i < 600; i++) {
          if ((await call('GET', `/api/plans/${plan.id}`)).status === 'done') break;
          await new Promise((r) => setTimeout(r, 100));
        }
        const ended = async (id) => {
          for (let i = 0; i < 600; i++) {
            const r = await call('GET', `/api/runs/${id}`);
            if (r.outcome !== 'running') return r;
            await new Promise((res) => setTimeout(res, 100));
          }
          throw new Error(`run ${id} did not end`);
        };
        // The run before may still be going (the page's mode can read idle before it shows it).
        for (let i = 0; i < 600 && (await call('GET', '/api/status')).run; i++) {
          await new Promise((r) => setTimeout(r, 100));
        }
        // A run before may have left a latched fault (the emulated modules' watchdog under a
        // loaded host): the operator clears it first, as in the UI.
        await fetch('/api/robot/clear-fault', { method: 'POST', headers: auth });
        const out = [];
        for (const feedback of ['vision', 'encoder']) {
          const run = await call('POST', '/api/runs', { plan_id: plan.id, feedback });
          const r = await ended(run.id);
          out.push([run.id, r.outcome, r.stop_reason || '', (r.metrics || {}).max_e_ee]);
        }
        return out;
      });
      // Under the sanitizers the camera thread renders several times slower and the vision run may
      // end in a safe stop (with its reason); the encoder run after it must complete either way.
      assert.ok(ids[0][1] === 'completed' || (ids[0][1] === 'stopped' && ids[0][2] !== ''), `${ids[0]}`);
      // The encoder run after it completes. Under the sanitizers the loop may also stall past the
      // emulated modules' 100 ms communication watchdog (CI's ASan stage saw it): the modules then
      // fault the run, saying so. Either way it tracks (a state left over from the vision run made
      // the next encoder run flail, hundreds of millimetres off, before issue 19).
      assert.ok(ids[1][1] === 'completed' || (ids[1][1] === 'faulted' && /communication error \(watchdog\)/.test(ids[1][2])), `${ids[1]}`);
      assert.ok(Number(ids[1][3]) < 0.02, `the encoder run after the vision run is ${ids[1][3]} m off: ${ids[1]}`);
      await page.click('#view-history');
      const row = page.locator(`#history-table tbody tr[data-run="${ids[0][0]}"]`);
      await row.locator('.feedback[data-feedback="vision"]').waitFor({ timeout: 20000 });
      assert.match(await row.locator('.feedback').textContent(), /vision: [1-9][0-9]* frames, 0 lost/);
      await shot(page, 'hw-3-vision-history');
      await page.click('#view-live');
    });

    await t.test('a viewer sees the modules but no reset or home', async () => {
      const viewer = await context.newPage();
      viewer.on('pageerror', (e) => problems.push(`viewer: uncaught ${e.message}`));
      await viewer.goto(urls.viewer);
      await viewer.waitForSelector('#st-modules:not([hidden]) .module[data-module="1"]', { timeout: 15000 });
      assert.equal(await viewer.locator('.module-reset, .module-home').count(), 0);
      await viewer.close();
    });
  });
});

test('browser on the obstacle scene: obstacles drawn, auto plan around the post, a colliding move refused', { timeout: 120000 }, async (t) => {
  const scene = path.join(root, 'scenes', 'powercube-2dof', 'scene-obstacles.yaml');
  await withServedBrowser('armop-web-e2e-obst-', ['--scene', scene], async ({ urls, page }) => {
    await t.test('the workspace draws the shelf, the post and the rock; avoid obstacles is on', async () => {
      await page.goto(urls.operator);
      await page.waitForSelector('#st-conn[data-level="ok"]', { timeout: 15000 });
      await page.waitForSelector('canvas[data-obstacles="shelf,post,rock"]', { timeout: 15000 });
      await page.click('#mode-p2p');
      assert.ok(await page.isChecked('#plan-auto'), 'avoid obstacles is off on a scene with obstacles');
    });

    await t.test('start and goal picked by clicking the workspace: the plan around the post is drawn with its minimum clearance marked', async () => {
      // World metres to canvas pixels as the workspace view reports its transform.
      const clickWorld = async ([x, y]) => {
        const v = JSON.parse(await page.$eval('#workspace', (el) => el.dataset.view));
        await page.click('#workspace', { position: { x: v.ox + v.scale * x, y: v.oy - v.scale * y } });
      };
      await clickWorld([0.6, 0.5]);
      await clickWorld([-0.2, 0.7]);
      // The clicks filled in the points (to a pixel, a few millimetres).
      for (const [id, want] of [['from-x', 0.6], ['from-y', 0.5], ['to-x', -0.2], ['to-y', 0.7]]) {
        const got = Number(await page.inputValue(`#${id}`));
        assert.ok(Math.abs(got - want) < 0.01, `#${id} is ${got} after the click, expected about ${want}`);
      }
      await page.selectOption('#plan-planner', 'rrtconnect');
      await page.click('#plan-btn');
      await page.waitForSelector('#plan-summary:not([hidden])', { timeout: 60000 });
      const figures = await page.textContent('#plan-figures');
      const shown = figures.match(/min clearance\s*([0-9.]+) mm/);
      assert.ok(shown, `no minimum clearance in the plan figures: ${figures}`);
      assert.ok(Number(shown[1]) >= 10, `clearance ${shown[1]} mm is below the 10 mm margin`);
      // The planned tool path is drawn, and the marker carries the same clearance.
      await page.waitForFunction(() => Number(document.querySelector('#workspace').dataset.pathPoints) > 10, null, { timeout: 10000 });
      const marker = await page.$eval('#workspace', (el) => el.dataset.clearance);
      assert.match(marker, new RegExp(`^min clearance ${shown[1].replace('.', '\\.')} mm \\(`));
      await shot(page, 'obstacles-0-clicked-plan');
    });

    await t.test('an auto plan around the post: done, with the minimum clearance', async () => {
      await page.fill('#from-x', '0.6');
      await page.fill('#from-y', '0.5');
      await page.fill('#to-x', '-0.2');
      await page.fill('#to-y', '0.7');
      await page.selectOption('#plan-planner', 'rrtconnect');
      await page.click('#plan-btn');
      await page.waitForSelector('#plan-summary:not([hidden])', { timeout: 60000 });
      const figures = await page.textContent('#plan-figures');
      assert.match(figures, /min clearance\s*[0-9.]+ mm/);
      assert.match(figures, /rrtconnect/);
      // No drawing, so none of the drawn-path figures (they were "0 mm" here); the tool's travel
      // and the joint path instead, both longer than the straight line between the two points.
      assert.doesNotMatch(figures, /path length|max deviation/);
      const travel = figures.match(/tool travel\s*([0-9]+) mm/);
      assert.ok(travel, `no tool travel in the plan figures: ${figures}`);
      assert.ok(Number(travel[1]) > Math.hypot(0.8, 0.2) * 1e3, `tool travel ${travel[1]} mm is shorter than the straight line`);
      const joints = figures.match(/joint path\s*([0-9]+)° through ([0-9]+) waypoints/);
      assert.ok(joints, `no joint path in the plan figures: ${figures}`);
      assert.ok(Number(joints[1]) > 0 && Number(joints[2]) >= 2, figures);
      await shot(page, 'obstacles-1-auto-plan');
    });

    await t.test('without avoid obstacles the direct move is refused naming the post', async () => {
      await page.uncheck('#plan-auto');
      await page.click('#plan-btn');
      await page.waitForFunction(() => /collides/.test(document.querySelector('#plan-error').textContent), null, { timeout: 60000 });
      assert.match(await page.textContent('#plan-error'), /obstacle 'post'/);
      await shot(page, 'obstacles-2-refused');
    });
  });
});

// The camera panel on `armop serve --camera synthetic`: the newest frame loads as an image of the
// camera's size, the overlay toggles the annotated snapshot, the measured angles and the cycle's
// parts (the paper's Figure 9) are shown, and the run controls offer the feedback choice.
test('browser camera panel: live image, overlay toggle, measured angles, cycle doughnut', { timeout: 120000 }, async (t) => {
  await withServedBrowser('armop-web-e2e-cam-', ['--camera', 'synthetic'], async ({ urls, page }) => {
    await page.goto(urls.operator);
    await page.waitForSelector('#st-conn[data-level="ok"]', { timeout: 15000 });

    await t.test('the panel shows a loaded frame of the camera size, overlay on', async () => {
      await page.waitForSelector('#camera-card[data-camera="synthetic"]', { timeout: 15000 });
      await page.waitForFunction(() => {
        const img = document.querySelector('#camera-img');
        return !img.hidden && img.complete && img.naturalWidth > 0 && img.dataset.annotated === '1';
      }, null, { timeout: 30000 });
      const size = await page.$eval('#camera-img', (img) => [img.naturalWidth, img.naturalHeight]);
      assert.deepEqual(size, [1936, 1216]);
      await page.waitForFunction(() => /α [-0-9.]+°, β [-0-9.]+°/.test(document.querySelector('#camera-angles').textContent), null, { timeout: 15000 });
      await page.waitForSelector('#camera-cycle-legend li[data-part="image_processing"]', { timeout: 15000 });
      assert.ok(Number(await page.$eval('#camera-cycle', (c) => c.dataset.total)) > 0, 'the doughnut has no total');
      assert.match(await page.textContent('#camera-cycle-legend'), /acquisition [0-9.]+ ms/);
      // No run: the camera parts are the preview camera's (a camera run shows its own).
      assert.equal(await page.$eval('#camera-cycle', (c) => c.dataset.source), 'preview');
      await page.$eval('#camera-card', (el) => el.scrollIntoView());
      await shot(page, 'camera-1-overlay');
    });

    await t.test('the overlay toggle switches to the plain frame and back; frames keep coming', async () => {
      let plain = page.waitForResponse((r) => r.url().endsWith('/api/camera/snapshot.jpg') && r.status() === 200);
      await page.uncheck('#camera-overlay');
      assert.equal((await plain).headers()['content-type'], 'image/jpeg');
      await page.waitForFunction(() => document.querySelector('#camera-img').dataset.annotated === '0', null, { timeout: 15000 });
      const before = Number(await page.$eval('#camera-img', (img) => img.dataset.frames));
      await page.waitForFunction((n) => Number(document.querySelector('#camera-img').dataset.frames) > n + 2, before, { timeout: 15000 });
      const annotated = page.waitForResponse((r) => r.url().endsWith('/api/camera/snapshot.jpg?annotate=1') && r.status() === 200);
      await page.check('#camera-overlay');
      await annotated;
      await page.waitForFunction(() => document.querySelector('#camera-img').dataset.annotated === '1', null, { timeout: 15000 });
    });

    await t.test('the run controls offer encoder, vision and fused feedback', async () => {
      const options = await page.$$eval('#run-feedback option', (os) => os.map((o) => [o.value, o.disabled]));
      assert.deepEqual(options, [['encoder', false], ['vision', false], ['fused', false]]);
      assert.equal(await page.getAttribute('#run-feedback', 'data-camera'), 'offered');
      assert.equal(await page.inputValue('#run-feedback'), 'encoder');
    });

    await t.test('a vision run: the doughnut shows the run\'s own camera, history its feedback and frames', async () => {
      // Plan and start through the API (same origin, the operator's token), watch in the page.
      const token = new URL(urls.operator).searchParams.get('token');
      const id = await page.evaluate(async (tok) => {
        const call = async (method, url, body) => {
          const r = await fetch(url, { method, headers: { Authorization: `Bearer ${tok}`, 'Content-Type': 'application/json' }, body: body && JSON.stringify(body) });
          const j = await r.json();
          if (!r.ok) throw new Error(`${method} ${url}: ${r.status} ${JSON.stringify(j)}`);
          return j;
        };
        const plan = await call('POST', '/api/plans', { from: [0.6, 0.2], to: [0.0, 1.0636], duration: 6 });
        for (let i = 0; i < 600; i++) {
          const p = await call('GET', `/api/plans/${plan.id}`);
          if (p.status === 'done') break;
          await new Promise((res) => setTimeout(res, 100));
        }
        return (await call('POST', '/api/runs', { plan_id: plan.id, feedback: 'vision' })).id;
      }, token);
      await page.waitForFunction(() => document.querySelector('#camera-cycle').dataset.source === 'run', null, { timeout: 30000 });
      await page.$eval('#camera-card', (el) => el.scrollIntoView());
      await shot(page, 'camera-2-vision-run');
      await page.waitForFunction(() => !/running|stopping/.test(document.querySelector('#st-mode').textContent), null, { timeout: 60000 });
      await page.click('#view-history');
      const row = page.locator(`#history-table tbody tr[data-run="${id}"]`);
      await row.locator('.feedback[data-feedback="vision"]').waitFor({ timeout: 20000 });
      assert.match(await row.locator('.feedback').textContent(), /vision: [1-9][0-9]* frames, 0 lost/);
      await shot(page, 'camera-3-vision-history');
    });
  });
});
