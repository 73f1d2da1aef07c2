// Time to first stable full draw of a Rerun web viewer page (driven by bench_viewer.py).
//
//   NODE_PATH=<dir>/node_modules node bench_viewer.js URL OUT.png [TIMEOUT_MS] [W] [H] [CHROMIUM]
//
// Opens URL in headless Chromium (software GL: SwiftShader), screenshots the page every
// POLL_MS and reports, as one JSON line on stdout, when the picture last changed before it
// stayed the same for SETTLE_MS: that is the time to the first stable full draw, counted
// from the navigation's start.  The last screenshot is saved to OUT.png.  Console errors
// of the page are passed on to stderr.
const fs = require('fs');
const { chromium } = require('playwright-core');

const POLL_MS = 250;
const SETTLE_MS = 3000;
const SHOT_TIMEOUT_MS = 120000;

// CPU time (user + system, ms) of the descendants of process `root` (the browser's
// processes when root is this node process), from /proc
// (Linux; clock ticks of 10 ms): the browser's work, less sensitive to other load than
// wall time.
function treeCpuMs(root) {
  const stats = new Map();
  for (const d of fs.readdirSync('/proc')) {
    if (!/^\d+$/.test(d)) continue;
    try {
      const s = fs.readFileSync(`/proc/${d}/stat`, 'utf8');
      const f = s.slice(s.lastIndexOf(')') + 2).split(' ');
      stats.set(parseInt(d), { ppid: parseInt(f[1]), ticks: parseInt(f[11]) + parseInt(f[12]) });
    } catch (e) { /* gone */ }
  }
  const keep = new Set([root]);
  let grew = true;
  while (grew) {
    grew = false;
    for (const [pid, st] of stats) if (!keep.has(pid) && keep.has(st.ppid)) { keep.add(pid); grew = true; }
  }
  let ticks = 0;
  for (const pid of keep) if (pid !== root && stats.has(pid)) ticks += stats.get(pid).ticks;
  return ticks * 10;
}

(async () => {
  const [url, out, timeoutArg, w, h, exe] = process.argv.slice(2);
  if (!url || !out) {
    console.error('usage: bench_viewer.js URL OUT.png [TIMEOUT_MS] [W] [H] [CHROMIUM]');
    process.exit(2);
  }
  const timeout = parseInt(timeoutArg || '120000');
  const browser = await chromium.launch({
    executablePath: exe || '/usr/bin/chromium',
    args: ['--headless', '--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run',
           '--disable-background-networking', '--disable-component-update', '--disable-sync',
           '--use-angle=swiftshader', '--enable-unsafe-swiftshader'],
  });
  const page = await browser.newPage({ viewport: { width: parseInt(w || '1600'), height: parseInt(h || '1000') } });
  page.on('console', m => { if (m.type() === 'error') console.error('console:', m.text().slice(0, 200)); });
  const pid = fs.existsSync('/proc/self/stat') ? process.pid : null;
  const cpu0 = pid ? treeCpuMs(pid) : 0;
  let cpuAtChange = cpu0;
  const t0 = Date.now();
  await page.goto(url);
  const loaded = Date.now() - t0;
  let last = null, changedAt = 0, shots = 0, shotMs = 0, stable = false;
  const deadline = t0 + timeout;
  while (Date.now() < deadline) {
    await page.waitForTimeout(POLL_MS);
    const s0 = Date.now();
    const key = (await page.screenshot({ timeout: SHOT_TIMEOUT_MS })).toString('base64');
    shotMs += Date.now() - s0;
    shots += 1;
    if (key !== last) {
      last = key;
      changedAt = s0 - t0;
      if (pid) cpuAtChange = treeCpuMs(pid);
    } else if (s0 - t0 - changedAt >= SETTLE_MS) {
      stable = true;
      break;
    }
  }
  await page.screenshot({ path: out, timeout: SHOT_TIMEOUT_MS });
  console.log(JSON.stringify({ stable_after_ms: changedAt, cpu_ms: cpuAtChange - cpu0, stable, page_load_ms: loaded,
                               screenshots: shots,
                               mean_screenshot_ms: shots ? Math.round(shotMs / shots) : null }));
  await browser.close();
})().catch(e => { console.error(String(e).split('\n')[0]); process.exit(1); });
