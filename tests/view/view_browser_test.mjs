// The web view in a real browser (issue: the robot in the browser). For each robot config given:
// starts poise-ik-server and `poise view` on loopback (free ports), drives Debian's Chromium
// headless through playwright-core to load the page, types a goal and presses Solve, waits for
// the animation to end, and checks what was drawn against what was answered:
//   - the hand marker at the nominal pose, placed by urdf-loader's forward kinematics of the URDF
//     under the model's root pose, equals the model's own p_W_nominal;
//   - after the animation, the drawn hand equals the answer's hand_final (the server's physics),
//     the drawn ZMP equals the last step's, and every step's margin is inside the polygon;
//   - a bad request is answered 400 with the field named, and the page still works.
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
    await page.close();
  } finally {
    for (const c of children.reverse()) await stop(c);
  }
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
