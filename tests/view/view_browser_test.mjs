// The web view in a real browser (issue: the robot in the browser). For each robot config given:
// starts poise-ik-server and `poise view` on loopback (free ports), drives Debian's Chromium
// headless through playwright-core to load the page, types a goal and presses Solve, waits for
// the animation to end, and checks what was drawn against what was answered:
//   - the hand marker at the nominal pose, placed by urdf-loader's forward kinematics of the URDF
//     under the model's root pose, equals the model's own p_W_nominal;
//   - after the animation, the drawn hand equals the answer's hand_final (the server's physics),
//     the drawn ZMP equals the last step's, and every step's margin is inside the polygon;
//   - a bad request is answered 400 with the field named, and the page still works;
//   - the page says "loading" until the robot is drawn, then shows a legend of what is drawn;
//   - the support polygon is drawn over the feet (its inside is green on screen), the ZMP ring is
//     seen around the CoM dot where both coincide (at rest), read back from the canvas's pixels;
//   - route "policy" is offered only for a hand the server serves a policy for, and refused
//     naming the route where it is asked for anyway (a `--policy none` server);
//   - an error (a tolerance the server refuses) clears the previous answer: no paths, no plot,
//     the robot back at rest.
// Saves a screenshot per robot under --out. Exits 77 (ctest: skipped) only when Chromium is not
// installed or cannot start, saying why.
//   node tests/view/view_browser_test.mjs --bin build/bin --out DIR --robot CFG [--robot CFG ...]
import { spawn } from 'node:child_process';
import { existsSync, mkdirSync } from 'node:fs';
import { createRequire } from 'node:module';
import path from 'node:path';

const require = createRequire(import.meta.url);
const repo = path.resolve(path.dirname(new URL(import.meta.url).pathname), '../..');
const args = process.argv.slice(2);
const flag = (name, fallback) => { const i = args.indexOf(name); return i >= 0 ? args[i + 1] : fallback; };
const robots = args.flatMap((a, i) => (a === '--robot' ? [args[i + 1]] : []));
const bin = path.resolve(flag('--bin', path.join(repo, 'build/bin')));
const outDir = path.resolve(flag('--out', path.join(repo, 'build/test-artifacts/view')));
const chromiumPath = flag('--chromium', '/usr/bin/chromium');
const SKIP = 77;
const TOLERANCE_M = 5e-4;  // drawn vs answered hand: float32 three.js matrices over ~15 joints

function fail(message) { console.error(`view_browser_test: FAIL: ${message}`); process.exitCode = 1; throw new Error(message); }
function check(ok, message) { if (!ok) fail(message); console.log(`  ok: ${message}`); }

// Starts a process and resolves with the first stdout match of `pattern` (within timeoutMs).
function startProcess(command, argv, pattern, timeoutMs = 30000) {
  const child = spawn(command, argv, { stdio: ['ignore', 'pipe', 'pipe'] });
  let err = '';
  child.stderr.on('data', (d) => { err += d; });
  const found = new Promise((resolve, reject) => {
    let out = '';
    const timer = setTimeout(() => reject(new Error(`${path.basename(command)}: no '${pattern}' within ${timeoutMs} ms; stderr: ${err}`)), timeoutMs);
    child.stdout.on('data', (d) => {
      out += d;
      const m = out.match(pattern);
      if (m) { clearTimeout(timer); resolve(m); }
    });
    child.on('exit', (code) => { clearTimeout(timer); reject(new Error(`${path.basename(command)} exited ${code}: ${err}`)); });
  });
  return { child, found };
}

function stop(child) {
  return new Promise((resolve) => {
    if (child.exitCode !== null || child.signalCode !== null) return resolve();
    const timer = setTimeout(() => { child.kill('SIGKILL'); }, 5000);
    child.once('exit', () => { clearTimeout(timer); resolve(); });
    child.kill('SIGTERM');
  });
}

const dist = (a, b) => Math.hypot(a[0] - b[0], a[1] - b[1], (a[2] || 0) - (b[2] || 0));

async function testRobot(browser, robotConfig) {
  const name = path.basename(robotConfig, '.yaml');
  console.log(`robot ${robotConfig}`);
  const isDefault = name === 'poise_humanoid';
  const serverArgs = ['--port', '0', ...(isDefault ? [] : ['--robot', robotConfig, '--policy', 'none'])];
  const server = startProcess(path.join(bin, 'poise-ik-server'), serverArgs, /listening on (\S+)/);
  const children = [server.child];
  try {
    const address = (await server.found)[1];
    const viewer = startProcess(path.join(bin, 'poise'), ['view', '--server', address, '--robot', robotConfig, '--listen', '127.0.0.1:0'],
                                /view: (http:\/\/\S+)/);
    children.push(viewer.child);
    const url = (await viewer.found)[1];

    // Bad input over the page's own API: the field is named, the server keeps serving.
    const bad = await fetch(`${url}api/solve`, { method: 'POST', body: JSON.stringify({ hand: 'right', goal: [0.1, 'x', 0.5] }) });
    const badBody = await bad.json();
    check(bad.status === 400 && /goal\[1\]/.test(badBody.error), `bad goal answered 400 naming goal[1] ("${badBody.error}")`);
    const unknown = await fetch(`${url}api/solve`, { method: 'POST', body: JSON.stringify({ hand: 'nose', goal: [0.1, 0.0, 0.5] }) });
    check(unknown.status === 400, `unknown hand answered 400 ("${(await unknown.json()).error}")`);
    const huge = await fetch(`${url}api/solve`, { method: 'POST', body: 'x'.repeat(200000) });
    check(huge.status === 413, `a 200 kB body refused with 413 (got ${huge.status})`);
    const html = await (await fetch(url)).text();
    check(/<div id="status">[^<]*loading/.test(html), 'the page says "loading" until the model is drawn');

    const page = await browser.newPage({ viewport: { width: 1200, height: 760 } });
    const consoleErrors = [];
    // Console errors fail the test, with the stack of the call that printed them.
    await page.addInitScript(() => {
      const original = console.error;
      console.error = (...a) => original(...a, `\n    at ${new Error().stack.split('\n').slice(2, 6).join(' <- ')}`);
    });
    page.on('console', (m) => { if (m.type() === 'error') consoleErrors.push(m.text()); });
    page.on('pageerror', (e) => consoleErrors.push(e.message));
    await page.goto(url, { timeout: 30000 });
    await page.waitForFunction(() => window.poiseView && (window.poiseView.ready || window.poiseView.error), null, { timeout: 60000 });
    const loadError = await page.evaluate(() => window.poiseView.error);
    check(!loadError, `page loaded the model (${loadError || 'no error'})`);

    const model = await (await fetch(`${url}api/model`)).json();
    const hand = model.hands[0];
    const status = await page.evaluate(() => document.getElementById('status').textContent);
    check(!/loading/.test(status) && /ready/.test(status), `"loading" replaced once drawn ("${status.split(':')[0]}")`);
    const legend = await page.evaluate(() => document.getElementById('legend')?.innerText || '');
    for (const item of ['red spheres', 'hands\' tips', 'goal', 'gizmo', 'support polygon', 'ZMP', 'CoM', 'capsules']) {
      check(legend.includes(item), `the legend names ${item}`);
    }
    await checkGroundMarks(page, model);
    await checkPolicyRoute(page, url, model);
    const drawnNominal = await page.evaluate((h) => window.poiseView.drawnHand(h), hand.name);
    check(dist(drawnNominal, hand.p_W_nominal) < TOLERANCE_M,
          `${hand.name} hand drawn at the nominal pose where the model puts it (${(dist(drawnNominal, hand.p_W_nominal) * 1000).toFixed(3)} mm)`);

    // The README's goal on the default robot; on the others the page's own "Random goal" (the
    // hand of a random stable posture, seed 1).
    await page.selectOption('#hand', hand.name);
    await page.selectOption('#speed', '16');
    if (isDefault) {
      for (const [k, v] of [['x', 0.15], ['y', -0.12], ['z', 0.55]]) await page.fill(`#goal-${k}`, String(v));
    } else {
      await page.click('#random-goal');
      await page.waitForFunction(() => /seed 1/.test(document.getElementById('status').textContent), null, { timeout: 10000 });
    }
    const goal = await page.evaluate(() => ['x', 'y', 'z'].map((k) => Number(document.getElementById(`goal-${k}`).value)));
    await page.click('#solve');
    await page.waitForFunction(() => window.poiseView.done, null, { timeout: 60000 });
    const result = await page.evaluate(() => ({
      error: window.poiseView.error, answer: window.poiseView.answer, hand: window.poiseView.drawnHand(),
      zmp: window.poiseView.drawnZmp(), step: window.poiseView.step,
    }));
    check(!result.error, `solve answered (${result.error || result.answer.status})`);
    const a = result.answer;
    check(dist(a.goal, goal) < 1e-12, 'the answer is for the goal typed in the page');
    check(a.status === 'REACHED', `goal ${goal.map((v) => v.toFixed(3)).join(' ')} reached, error ${(a.final_error * 1000).toFixed(3)} mm`);
    check(result.step === a.steps.length - 1, `animation ended on the last of ${a.steps.length} steps`);
    const handGap = dist(result.hand, a.hand_final);
    check(handGap < TOLERANCE_M, `drawn hand within ${TOLERANCE_M * 1000} mm of hand_final (${(handGap * 1000).toFixed(3)} mm)`);
    const last = a.steps[a.steps.length - 1];
    check(dist(result.zmp, last.zmp_W) < 1e-9, 'drawn ZMP is the last step\'s');
    check(a.steps.every((s) => s.margin > 0), `every step's ZMP inside the polygon (min ${(Math.min(...a.steps.map((s) => s.margin)) * 1000).toFixed(1)} mm)`);
    check(consoleErrors.length === 0, `no console errors (${consoleErrors.join(' | ')})`);
    mkdirSync(outDir, { recursive: true });
    await page.screenshot({ path: path.join(outDir, `view_${name}.png`) });
    console.log(`  screenshot ${path.join(outDir, `view_${name}.png`)}`);

    // An error after an answer: the answer is cleared, not left drawn as if it were this goal's.
    const errorsBefore = consoleErrors.length;
    await page.fill('#tolerance', '500');
    await page.click('#solve');
    await page.waitForFunction(() => window.poiseView.done, null, { timeout: 30000 });
    const after = await page.evaluate(() => {
      const c = document.getElementById('margin');
      const pixels = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
      return { error: window.poiseView.error, answer: window.poiseView.answer, paths: window.poiseView.drawnPaths(),
               plotInk: pixels.some((v, i) => i % 4 === 3 && v > 0), zmp: window.poiseView.drawnZmp(),
               statusClass: document.getElementById('status').className };
    });
    check(after.error && /tolerance/.test(after.error), `a refused tolerance is an error naming it ("${after.error}")`);
    check(after.answer === null && !after.paths.hand && !after.paths.zmp && !after.plotInk,
          'the error cleared the previous answer (no answer, no paths, empty margin plot)');
    check(dist(after.zmp, model.com_W_nominal.slice(0, 2)) < 1e-9 && after.statusClass === 'error', 'robot back at rest, the status an error');
    await page.fill('#tolerance', '1');
    // Chromium logs the refused request itself ("... status of 400"); nothing else may be logged.
    const later = consoleErrors.slice(errorsBefore).filter((m) => !/status of 400/.test(m));
    check(later.length === 0, `no console errors but the refused request's (${later.join(' | ')})`);
    await page.close();
  } finally {
    for (const c of children.reverse()) await stop(c);
  }
}

// Pixels read back from the canvas at rest (the ZMP is the CoM's projection there): inside the
// support polygon, away from the marks, the screen is green-tinted even under the feet; around the
// CoM dot the ZMP ring shows; the dot itself is the CoM's blue.
async function checkGroundMarks(page, model) {
  const poly = model.support_polygon_W;
  const c = [poly.reduce((a, p) => a + p[0], 0) / poly.length, poly.reduce((a, p) => a + p[1], 0) / poly.length];
  const com = model.com_W_nominal;
  const inside = poly.map((v) => [c[0] + 0.6 * (v[0] - c[0]), c[1] + 0.6 * (v[1] - c[1]), 0.001])
    .filter((p) => Math.hypot(p[0] - com[0], p[1] - com[1]) > 0.03);
  const marks = await page.evaluate(() => window.poiseView.marks);
  const r = (marks.zmpRing.inner + marks.zmpRing.outer) / 2;
  const ring = [...Array(8).keys()].map((k) => [com[0] + r * Math.cos(k * Math.PI / 4), com[1] + r * Math.sin(k * Math.PI / 4), 0.002]);
  const px = await page.evaluate((pts) => pts.map((p) => window.poiseView.pixelAt(p)), [...inside, ...ring, [com[0], com[1], 0.003]]);
  const green = ([red, g, b], by) => g > red + by && g > b + by;
  const insideGreen = px.slice(0, inside.length).filter((p) => green(p, 12)).length;
  check(inside.length >= 3 && insideGreen >= inside.length - 1,
        `support polygon seen: ${insideGreen} of ${inside.length} points inside it are green on screen`);
  const ringGreen = px.slice(inside.length, inside.length + 8).filter((p) => green(p, 40)).length;
  check(ringGreen >= 6, `ZMP ring seen around the CoM dot at rest: ${ringGreen} of 8 points`);
  const [red, g, b] = px[px.length - 1];
  check(b > red + 40 && b > g + 20, `CoM dot seen inside the ring (rgb ${red} ${g} ${b})`);
}

// Route "policy" is offered for a hand only where the server serves a policy for it; asked for
// anyway, it is a 400 naming the route and why.
async function checkPolicyRoute(page, url, model) {
  for (const h of model.hands) {
    await page.selectOption('#hand', h.name);
    const option = await page.evaluate(() => {
      const o = document.querySelector('#route option[value=policy]');
      return { disabled: o.disabled, text: o.textContent };
    });
    const served = !!model.served.has_policy[h.name];
    check(option.disabled === !served && (served || /no policy/.test(option.text)),
          `${h.name} hand: route "policy" ${served ? 'offered' : `disabled ("${option.text}")`}`);
    if (!served) {
      const r = await fetch(`${url}api/solve`, { method: 'POST', body: JSON.stringify({ hand: h.name, goal: h.p_W_nominal, route: 'policy' }) });
      const e = (await r.json()).error || '';
      check(r.status === 400 && /route/.test(e) && /no policy/.test(e), `route "policy" asked for anyway: 400 "${e}"`);
    }
  }
  await page.selectOption('#hand', model.hands[0].name);
}

async function main() {
  if (!robots.length) { console.error('usage: view_browser_test.mjs --bin DIR --out DIR --robot CFG [--robot CFG ...]'); process.exit(2); }
  let chromium;
  try { ({ chromium } = require(path.join(repo, 'deploy/view/node_modules/playwright-core'))); } catch (e) {
    console.error(`view_browser_test: playwright-core missing (run scripts/setup.sh): ${e.message}`);
    process.exit(1);
  }
  if (!existsSync(chromiumPath)) { console.log(`SKIP: ${chromiumPath} is not installed (Debian package chromium)`); process.exit(SKIP); }
  let browser;
  try {
    browser = await chromium.launch({
      executablePath: chromiumPath, timeout: 60000,
      // The closed network refuses Chromium's background connections; WebGL runs on SwiftShader.
      args: ['--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run', '--disable-background-networking',
             '--disable-component-update', '--disable-sync', '--use-angle=swiftshader', '--enable-unsafe-swiftshader'],
    });
  } catch (e) {
    console.log(`SKIP: Chromium cannot start here: ${e.message.split('\n')[0]}`);
    process.exit(SKIP);
  }
  try {
    for (const r of robots) await testRobot(browser, r);
    console.log(`view_browser_test: ${robots.length} robots passed`);
  } finally {
    await browser.close();
  }
}

main().catch((e) => { console.error(`view_browser_test: ${e.message}`); process.exit(1); });
