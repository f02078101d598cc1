// End-to-end test of the web view in headless Chromium: the real raf-clock,
// raf-referee and raf-web on loopback, scripted detections from
// raf-web-test-camera, and Debian's /usr/bin/chromium driven by playwright-core.
//
//   node e2e.mjs --web BIN --referee BIN --clock BIN --camera BIN
//                --source DIR --node-dir DIR --out DIR
//
// Exit 0: pass; 1: fail; 77: skipped because Chromium cannot start at all.
import { spawn, execFileSync } from 'node:child_process';
import fs from 'node:fs';
import net from 'node:net';
import dgram from 'node:dgram';
import os from 'node:os';
import path from 'node:path';
import { createRequire } from 'node:module';

const SKIP = 77;
const CHROMIUM = '/usr/bin/chromium';
const TOKEN = 'e2e-operator-token-7f3a';

function parseArgs(argv) {
  const out = {};
  for (let i = 2; i < argv.length; i += 2) out[argv[i].replace(/^--/, '')] = argv[i + 1];
  for (const k of ['web', 'referee', 'clock', 'camera', 'source', 'node-dir', 'out']) {
    if (!out[k]) throw new Error(`missing --${k}`);
  }
  return out;
}

const args = parseArgs(process.argv);
const children = [];
let failures = 0;

function log(...a) {
  console.log(`[e2e ${new Date().toISOString().slice(11, 23)}]`, ...a);
}

function check(ok, what) {
  log(`${ok ? 'ok  ' : 'FAIL'} ${what}`);
  if (!ok) failures += 1;
  return ok;
}

const sleep = (ms) => new Promise((r) => setTimeout(r, ms));

async function waitFor(fn, timeoutMs, what) {
  const end = Date.now() + timeoutMs;
  let last;
  while (Date.now() < end) {
    try {
      last = await fn();
      if (last) return last;
    } catch (err) {
      last = err;
    }
    await sleep(100);
  }
  throw new Error(`timed out after ${timeoutMs} ms waiting for ${what} (last: ${last})`);
}

// --- ports and config ---------------------------------------------------------

// Ports are picked below the kernel's ephemeral range, where connect() takes
// its source ports: one handed out by listen(0) can be taken by a service's
// outgoing connection before the child binds it. Never the same one twice.
const handedOut = new Set();

function ephemeralRangeStart() {
  try {
    const low = Number(fs.readFileSync('/proc/sys/net/ipv4/ip_local_port_range', 'utf8').split(/\s+/)[0]);
    return low > 11000 ? low : 32768;
  } catch {
    return 32768;
  }
}

function canBind(port, udp) {
  return new Promise((resolve) => {
    const s = udp ? dgram.createSocket('udp4') : net.createServer();
    s.once('error', () => resolve(false));
    const done = () => s.close(() => resolve(true));
    if (udp) s.bind(port, '127.0.0.1', done);
    else s.listen(port, '127.0.0.1', done);
  });
}

async function freePort(udp) {
  const high = ephemeralRangeStart();
  for (let attempt = 0; attempt < 1000; ++attempt) {
    const port = 10000 + Math.floor(Math.random() * (high - 10000));
    if (handedOut.has(port) || !(await canBind(port, udp))) continue;
    handedOut.add(port);
    return port;
  }
  throw new Error('no free port on 127.0.0.1 below the ephemeral range');
}

const freeTcpPort = () => freePort(false);
const freeUdpPort = () => freePort(true);

async function writeConfig(dir) {
  const src = path.join(args.source, 'config');
  fs.cpSync(src, dir, { recursive: true });
  const p = {};
  for (const k of ['cameraPub', 'refPub', 'refCmd', 'clockPub', 'clockCmd']) p[k] = await freeTcpPort();
  p.display = await freeUdpPort();
  p.robot = await freeUdpPort();
  const services = JSON.parse(fs.readFileSync(path.join(dir, 'services.json')));
  services.camera.pub_bind = `tcp://127.0.0.1:${p.cameraPub}`;
  Object.assign(services.referee, {
    detections_connect: `tcp://127.0.0.1:${p.cameraPub}`,
    clock_connect: `tcp://127.0.0.1:${p.clockPub}`,
    pub_bind: `tcp://127.0.0.1:${p.refPub}`,
    cmd_bind: `tcp://127.0.0.1:${p.refCmd}`,
    journal: path.join(dir, 'referee.sqlite'),
  });
  Object.assign(services.clock, {
    referee_connect: `tcp://127.0.0.1:${p.refPub}`,
    pub_bind: `tcp://127.0.0.1:${p.clockPub}`,
    cmd_bind: `tcp://127.0.0.1:${p.clockCmd}`,
    journal: path.join(dir, 'clock.sqlite'),
    robot_udp_bind: '127.0.0.1',
  });
  services.clock.broadcast = {
    mode: 'unicast', address: '127.0.0.1', port: p.display, targets: [{ address: '127.0.0.1', port: p.display }], rate_hz: 10,
  };
  services.web.token_file = path.join(dir, 'operator.token');
  services.auth = { insecure: true }; // the page, not the keys (tests/auth covers those)
  fs.writeFileSync(path.join(dir, 'services.json'), JSON.stringify(services, null, 2));
  const rules = JSON.parse(fs.readFileSync(path.join(dir, 'rules.json')));
  rules.robot_protocol.port = p.robot;
  // Round 1 has no spacing between run starts; keep the machines quick.
  fs.writeFileSync(path.join(dir, 'rules.json'), JSON.stringify(rules, null, 2));
  fs.writeFileSync(path.join(dir, 'operator.token'), `${TOKEN}\n`);
  return p;
}

// --- processes ----------------------------------------------------------------

function start(name, cmd, argv, { onLine } = {}) {
  const child = spawn(cmd, argv, { stdio: ['ignore', 'pipe', 'pipe'] });
  child.name = name;
  children.push(child);
  const logFile = fs.createWriteStream(path.join(args.out, `${name}.log`), { flags: 'a' });
  let buf = '';
  child.stdout.on('data', (d) => {
    logFile.write(d);
    buf += d.toString();
    let nl;
    while ((nl = buf.indexOf('\n')) >= 0) {
      const line = buf.slice(0, nl);
      buf = buf.slice(nl + 1);
      if (onLine) onLine(line);
    }
  });
  child.stderr.on('data', (d) => logFile.write(d));
  child.on('exit', (code, sig) => log(`${name} exited (${code ?? sig})`));
  return child;
}

function stop(child) {
  return new Promise((resolve) => {
    if (child.exitCode !== null || child.signalCode !== null) return resolve();
    const t = setTimeout(() => child.kill('SIGKILL'), 3000);
    child.once('exit', () => {
      clearTimeout(t);
      resolve();
    });
    child.kill('SIGTERM');
  });
}

async function stopAll() {
  await Promise.all(children.map(stop));
}

function startWeb(configDir, port) {
  return new Promise((resolve, reject) => {
    const timer = setTimeout(() => reject(new Error('raf-web printed no port')), 10000);
    const child = start('raf-web', args.web, ['--config', configDir, '--bind', '127.0.0.1', '--port', String(port)], {
      onLine: (line) => {
        const m = /raf-web listening on port (\d+)/.exec(line);
        if (m) {
          clearTimeout(timer);
          resolve({ child, port: Number(m[1]) });
        }
      },
    });
    child.once('exit', () => reject(new Error('raf-web exited at start')));
  });
}

// --- browser --------------------------------------------------------------------

function ensurePlaywright() {
  const dir = args['node-dir'];
  const pkg = path.join(dir, 'node_modules', 'playwright-core', 'package.json');
  if (!fs.existsSync(pkg)) {
    log(`npm ci in ${dir}`);
    execFileSync('npm', ['ci', '--no-audit', '--no-fund'], {
      cwd: dir, stdio: 'inherit', env: { ...process.env, PLAYWRIGHT_SKIP_BROWSER_DOWNLOAD: '1' },
    });
  }
  return createRequire(path.join(dir, 'package.json'))('playwright-core');
}

async function launchBrowser(playwright) {
  const userDataDir = fs.mkdtempSync(path.join(os.tmpdir(), 'raf-web-e2e-chromium-'));
  if (!fs.existsSync(CHROMIUM)) return { skip: `${CHROMIUM} is not installed (apt-get install chromium)` };
  try {
    const context = await playwright.chromium.launchPersistentContext(userDataDir, {
      executablePath: CHROMIUM,
      headless: true,
      args: ['--headless', '--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run',
        '--disable-background-networking', '--disable-component-update', '--disable-sync'],
      viewport: { width: 1600, height: 900 },
      timeout: 30000,
    });
    return { context, userDataDir };
  } catch (err) {
    return { skip: `chromium cannot start: ${err.message.split('\n')[0]}` };
  }
}

// --- the test -----------------------------------------------------------------

async function partX(page, id) {
  const v = await page.getAttribute(`#layer-parts [data-part="${id}"]`, 'data-x', { timeout: 2000 });
  return v === null ? null : Number(v);
}

async function scoreOf(page) {
  const t = (await page.textContent('#score')).trim();
  return t === '-' ? null : Number(t);
}

async function run() {
  fs.mkdirSync(args.out, { recursive: true });
  for (const f of fs.readdirSync(args.out)) if (/\.(log|png)$/.test(f)) fs.rmSync(path.join(args.out, f));
  const configDir = fs.mkdtempSync(path.join(os.tmpdir(), 'raf-web-e2e-config-'));
  const ports = await writeConfig(configDir);
  log('config in', configDir, JSON.stringify(ports));

  const playwright = ensurePlaywright();
  const browser = await launchBrowser(playwright);
  if (browser.skip) {
    console.log(`SKIP: ${browser.skip}`);
    return SKIP;
  }
  const { context } = browser;
  try {
    start('raf-clock', args.clock, ['--config', configDir, '--log-level', 'info']);
    start('raf-referee', args.referee, ['--config', configDir, '--log-level', 'info']);
    start('raf-web-test-camera', args.camera, ['--bind', `tcp://127.0.0.1:${ports.cameraPub}`, '--rate', '20']);
    let web = await startWeb(configDir, 0);
    const base = `http://127.0.0.1:${web.port}`;
    log('gateway at', base);

    const page = await context.newPage();
    page.on('console', (m) => { if (m.type() === 'error') log('page error:', m.text()); });
    await page.goto(`${base}/referee.html`);
    await waitFor(async () => !(await page.evaluate(() => document.body.classList.contains('no-signal'))), 10000, 'the stream');
    check(true, 'referee page connected (no "no signal")');

    // Read-only without a token: controls disabled, the gateway refuses.
    check((await page.textContent('#mode')).includes('read-only'), 'read-only without a token');
    check(await page.isDisabled('#start-run'), 'start run disabled without a token');
    await page.click('#start-run', { force: true, timeout: 2000 }).catch(() => {});
    const refused = await page.evaluate(async () => {
      const r = await fetch('/api/command', { method: 'POST', headers: { 'Content-Type': 'application/json' },
        body: JSON.stringify({ command: 'start_trial' }) });
      return r.status;
    });
    check(refused === 403, `a command without the token gets 403 (got ${refused})`);
    await page.fill('#token', 'not-the-token');
    await page.click('#unlock');
    await waitFor(async () => (await page.textContent('#mode')).includes('wrong'), 5000, 'token refusal');
    check(await page.isDisabled('#score-plus'), 'score buttons stay disabled with a wrong token');
    await sleep(500);
    const clockBefore = await page.evaluate(async () => (await (await fetch('/api/snapshot')).json()).clock);
    check(!clockBefore || !clockBefore.trial_active, 'no trial started by the refused commands');

    // With the token: start a trial and a run through the clock.
    await page.fill('#token', TOKEN);
    await page.click('#unlock');
    // The refusal also says "operator token ... wrong": wait for the mode itself.
    await waitFor(async () => (await page.textContent('#mode')).startsWith('operator:'), 5000, 'operator mode');
    check(!(await page.isDisabled('#start-run')), 'controls enabled with the token');
    await page.click('button[data-cmd="start_trial"]');
    await waitFor(async () => (await page.textContent('#result')).includes('start_trial: ok'), 5000, 'start_trial ok');
    await page.click('#start-run');
    await waitFor(async () => (await page.textContent('#result')).includes('start_run: ok'), 5000, 'start_run ok');
    await waitFor(async () => page.evaluate(async () => {
      const s = await (await fetch('/api/snapshot')).json();
      return s.clock && s.clock.run_active && s.referee && s.referee.run_active;
    }), 5000, 'the run active at the clock and the referee');
    check(true, 'run started by the page (clock and referee agree)');

    // A part moves on the field drawing. It goes back and forth, so two
    // samples 1.5 s apart can straddle a turn and lie close together: the
    // span of several samples over that time says whether it moved.
    const xs = [await waitFor(() => partX(page, 41), 5000, 'part 41 on the field')];
    for (let i = 0; i < 6; ++i) {
      await sleep(250);
      xs.push(await partX(page, 41));
    }
    const seen = xs.filter((x) => x !== null);
    const span = Math.max(...seen) - Math.min(...seen);
    check(span > 50, `part 41 moved on the drawing (${seen.map((x) => x.toFixed(0)).join(' -> ')} mm)`);
    const reproj = await page.getAttribute('#camera-caption', 'data-reprojection');
    check(reproj && Math.abs(Number(reproj) - 0.4) < 0.06, `camera reprojection error shown (${reproj} px)`);

    // The score: a manual +1 with a reason, through the real referee.
    const before = await waitFor(async () => { const s = await scoreOf(page); return s === null ? false : { s }; }, 5000, 'a score');
    await page.fill('#reason', 'e2e: robot pushed by hand');
    await page.click('#score-plus');
    await waitFor(async () => (await scoreOf(page)) === before.s + 1, 5000, `score ${before.s + 1}`);
    check(true, `score went ${before.s} -> ${before.s + 1} on the page`);
    await waitFor(async () => (await page.textContent('#log')).includes('robot pushed by hand'), 5000, 'the event in the log');
    check(true, 'manual score event in the log');
    await sleep(300);
    await page.screenshot({ path: path.join(args.out, 'referee.png') });

    // The big-screen clock.
    const clock = await context.newPage();
    await clock.setViewportSize({ width: 1280, height: 720 });
    await clock.goto(`${base}/clock.html`);
    await waitFor(async () => /^\d\d:\d\d$/.test((await clock.textContent('#time-left')).trim()), 5000, 'time left');
    const left1 = (await clock.textContent('#time-left')).trim();
    check(/^(09|10):\d\d$/.test(left1), `clock shows the trial's time left (${left1})`);
    check(Number((await clock.textContent('#score')).trim()) === before.s + 1, 'clock shows the same score');
    const cards = await clock.locator('.part-card').count();
    check(cards === 4, `clock shows 4 parts (${cards})`);
    await clock.screenshot({ path: path.join(args.out, 'clock.png') });

    // Losing the gateway: "no signal", then it comes back by itself.
    await stop(web.child);
    await waitFor(async () => clock.evaluate(() => document.body.classList.contains('no-signal')), 8000, 'no signal');
    check(true, 'clock page shows "no signal" when the stream stops');
    await clock.screenshot({ path: path.join(args.out, 'clock-no-signal.png') });
    web = await startWeb(configDir, web.port);
    await waitFor(async () => !(await clock.evaluate(() => document.body.classList.contains('no-signal'))), 10000, 'reconnect');
    await waitFor(async () => !(await page.evaluate(() => document.body.classList.contains('no-signal'))), 10000, 'reconnect (referee page)');
    check(true, 'both pages reconnected by themselves');
    check(Number((await clock.textContent('#score')).trim()) === before.s + 1, 'score still right after reconnecting');
  } finally {
    await context.close().catch(() => {});
    await stopAll();
    fs.rmSync(configDir, { recursive: true, force: true });
    fs.rmSync(browser.userDataDir, { recursive: true, force: true });
  }
  log(failures ? `${failures} check(s) failed` : 'all checks passed', `; screenshots in ${args.out}`);
  return failures ? 1 : 0;
}

for (const sig of ['SIGINT', 'SIGTERM']) {
  process.on(sig, async () => {
    await stopAll();
    process.exit(1);
  });
}

run().then((code) => process.exit(code), async (err) => {
  console.error(`FAIL: ${err.stack || err}`);
  await stopAll();
  process.exit(1);
});
