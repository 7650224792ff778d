// Drives `orthoblend studio` in headless Debian Chromium (playwright-core) the way a user does,
// and writes what it saw for tests/clients/studio_browser.rs to check against the command line.
//
//   node studio_browser.mjs BIN FACE.glb OUT_DIR            the editing tour (OUT_DIR/tour.json)
//   node studio_browser.mjs --latency N [--propagate] BIN FACE.glb
//                                                            N slider moves, latency figures (with
//                                                            propagation on: the conditional estimator)
//   node studio_browser.mjs --playback SECONDS BIN FACE.glb  play SECONDS, faces drawn per second
//   node studio_browser.mjs --pick REGION BIN FACE.glb OUT_DIR   pick REGION on the face, move
//                                                            its first slider (OUT_DIR/pick.json)
//   node studio_browser.mjs --rig BIN RIG.glb OUT_DIR       a rig asset: pick the jaw's shapes on
//                                                            the face, move jaw_open (OUT_DIR/pick.json)
//   node studio_browser.mjs --clips BIN LIB.glb OUT_DIR     an asset of clips: edit the first, try
//                                                            the second, save, open the second (OUT_DIR/clips.json)
//   node studio_browser.mjs --curves BIN FACE.glb OUT_DIR    the jaw's curves at 800, 1024 and 1920 px
//                                                            wide and 1024 px at 2x: axis, time ticks, gaps
//                                                            (OUT_DIR/curves.json)
//   node studio_browser.mjs --keys BIN FACE.glb OUT_DIR      the keyboard alone: select the jaw, change
//                                                            jaw_1, undo, lock the upper lip, move a key
//                                                            on the curves, save (OUT_DIR/keys.json)
//   node studio_browser.mjs --layout BIN FACE.glb OUT_DIR [REGION]
//                                                            the page at 800x600, 1280x800 and 1920x1080: scrolling,
//                                                            controls cut off, the viewport's share; REGION (the jaw
//                                                            unless told) picked on the face, then every region, slider
//                                                            and legend entry reached and under the pointer; screenshots
//                                                            (OUT_DIR/layout.json, OUT_DIR/page_WxH.png)
//   node studio_browser.mjs --lost BIN FACE.glb OUT_DIR      edit, freeze the server (SIGSTOP) and wake it,
//                                                            stop it with unsaved edits (SIGINT), start it
//                                                            again and recover them, save (OUT_DIR/lost.json)
//   node studio_browser.mjs --unkept BIN FACE.glb OUT_DIR    the recovery file's folder made a file while
//                                                            the studio runs: an edit, the banner, a save
//                                                            (OUT_DIR/unkept.json)
//
// The studio runs in FACE.glb's folder; the tour saves there as studio.glb.
import { spawn } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { chromium } from 'playwright-core';

const args = process.argv.slice(2);
const propagated = args[0] === '--latency' && args[2] === '--propagate';
if (propagated) args.splice(2, 1);
const latencyRuns = args[0] === '--latency' ? Number(args[1]) : 0;
const playSeconds = args[0] === '--playback' ? Number(args[1]) : 0;
const rig = args[0] === '--rig';
const clips = args[0] === '--clips';
const keys = args[0] === '--keys';
const curvesAt = args[0] === '--curves';
const lost = args[0] === '--lost';
const layoutAt = args[0] === '--layout';
const unkept = args[0] === '--unkept';
const pickRegion = args[0] === '--pick' ? args[1] : rig ? 'jaw' : null;
const layoutRegion = layoutAt ? args[4] || 'jaw' : null;
const [binArg, glb, outDir] = rig || clips || keys || curvesAt || lost || layoutAt || unkept ? args.slice(1) : latencyRuns || playSeconds || pickRegion ? args.slice(2) : args;
// The studio runs in the asset's folder: a binary named by a path must not depend on ours.
const bin = binArg.includes('/') ? path.resolve(binArg) : binArg;

// The studio on FACE.glb; what it says on stderr is kept (and passed on), its exit code awaited.
// A bench's edits are kept out of the asset's folder, where the next run would find them.
const recoveryArgs = latencyRuns ? ['--recovery-file', path.join(fs.mkdtempSync(path.join(os.tmpdir(), 'orthoblend-bench-')), 'recovery.json')] : [];
// The unkept tour's recovery file, in a folder it turns into a file.
const keptFolder = unkept ? path.join(outDir, 'kept') : null;
if (keptFolder) fs.mkdirSync(keptFolder);
if (keptFolder) recoveryArgs.push('--recovery-file', path.join(keptFolder, 'recovery.json'));
function startStudio() {
  const srv = spawn(bin, ['-q', 'studio', path.basename(glb), '--port', '0', ...recoveryArgs], {
    cwd: path.dirname(path.resolve(glb)), stdio: ['ignore', 'pipe', 'pipe'],
  });
  let said = '';
  srv.stderr.on('data', (d) => { said += d; process.stderr.write(d); });
  const exited = new Promise((resolve) => srv.once('exit', (code, signal) => resolve({ code, signal })));
  const url = new Promise((resolve, reject) => {
    let text = '';
    srv.stdout.on('data', (d) => { text += d; if (text.includes('\n')) resolve(text.split('\n')[0].trim()); });
    srv.once('exit', (code) => reject(new Error(`orthoblend studio exited with ${code}`)));
  });
  return { srv, url, exited, stderr: () => said };
}

const studio = startStudio();
const { srv, url } = studio;
const others = [];
const udd = fs.mkdtempSync(path.join(os.tmpdir(), 'orthoblend-chromium-'));
const ctx = await chromium.launchPersistentContext(udd, {
  executablePath: process.env.CHROMIUM || '/usr/bin/chromium', headless: true,
  viewport: { width: 1400, height: 900 },
  args: ['--no-sandbox', '--disable-gpu', '--enable-unsafe-swiftshader', '--disable-quic', '--no-first-run',
    '--disable-background-networking', '--disable-component-update', '--disable-sync'],
});
const errors = [];
const dialogs = [];
try {
  const page = ctx.pages()[0] || await ctx.newPage();
  // The page asks before replacing a file: say yes, and remember the question.
  page.on('dialog', (d) => { dialogs.push(d.message()); d.accept(); });
  page.on('pageerror', (e) => errors.push(e.message));
  // Console errors other than Chromium's own line for each HTTP error status (the page handles those).
  page.on('console', (m) => { if (m.type() === 'error' && !m.text().startsWith('Failed to load resource')) errors.push(m.text()); });
  await page.goto(await url);
  await page.waitForFunction(() => window.studio && window.studio.ready, null, { timeout: 60000 });
  const idle = () => page.waitForFunction(() => window.studio.idle, null, { timeout: 30000 });
  const view = () => page.evaluate(() => window.studio.view);

  if (layoutAt) {
    const sizes = {};
    for (const [width, height] of [[800, 600], [1280, 800], [1920, 1080]]) {
      await page.setViewportSize({ width, height });
      await page.waitForTimeout(300);
      const reach = await reachable(page, layoutRegion);
      sizes[`${width}x${height}`] = { ...await layoutFigures(page), reach };
      await page.screenshot({ path: path.join(outDir, `page_${width}x${height}.png`) });
    }
    fs.writeFileSync(path.join(outDir, 'layout.json'), JSON.stringify({ sizes, errors }));
  } else if (unkept) {
    fs.rmSync(keptFolder, { recursive: true });
    fs.writeFileSync(keptFolder, '');
    const banner = () => page.evaluate(() => {
      const b = document.getElementById('unkept');
      return { hidden: b.hidden, role: b.getAttribute('role'), text: b.textContent };
    });
    const before = await banner();
    await page.click('li[data-name="jaw"]');
    await page.waitForFunction(() => window.studio.selected === 'jaw', null, { timeout: 10000 });
    const box = await page.locator('.slider[data-name="jaw_1"] input').boundingBox();
    await page.mouse.click(box.x + box.width * 0.8, box.y + box.height / 2);
    await idle();
    const edited = await banner();
    await page.fill('#save-path', 'studio.glb');
    await page.click('#save');
    await page.waitForFunction(() => document.getElementById('status').textContent.startsWith('wrote'), null, { timeout: 20000 });
    await idle();
    const saved = await banner();
    fs.writeFileSync(path.join(outDir, 'unkept.json'), JSON.stringify({ before, edited, saved, kept: path.join(keptFolder, 'recovery.json'), errors }));
  } else if (lost) {
    fs.writeFileSync(path.join(outDir, 'lost.json'), JSON.stringify({ ...await lostTour(page, idle, view), errors }));
  } else if (keys) {
    fs.writeFileSync(path.join(outDir, 'keys.json'), JSON.stringify({ ...await keyboardTour(page, idle, view), errors }));
  } else if (curvesAt) {
    await page.click('li[data-name="jaw"]');
    await page.waitForFunction(() => window.studio.selected === 'jaw', null, { timeout: 10000 });
    const widths = {};
    for (const width of [800, 1024, 1920]) {
      await page.setViewportSize({ width, height: 800 });
      await page.waitForTimeout(300);
      widths[width] = await curveGaps(page);
      await page.locator('#curves').screenshot({ path: path.join(outDir, `curves_${width}.png`) });
    }
    // Playback redraws the playhead over the curves as drawn: they stay whole, the playhead is
    // where the frame is, and not where it was.
    await page.evaluate(() => window.studio.setFrame(100));
    await page.waitForTimeout(200);
    const before = await page.evaluate(() => window.studio.curveAxis().playhead);
    await page.click('#play');
    await page.waitForTimeout(700);
    await page.click('#play');
    await page.waitForTimeout(200);
    widths.played = { ...await curveGaps(page), playheads: await playheadColumns(page, before) };
    // A screen of two device pixels per CSS pixel, at 1024 px (no screenshot: Playwright's does
    // not know of the emulated ratio and clips the canvas).
    const cdp = await page.context().newCDPSession(page);
    await cdp.send('Emulation.setDeviceMetricsOverride', { width: 1024, height: 800, deviceScaleFactor: 2, mobile: false });
    await page.waitForTimeout(300);
    widths['1024@2x'] = { ...await curveGaps(page), ratio: await page.evaluate(() => window.devicePixelRatio) };
    await cdp.send('Emulation.clearDeviceMetricsOverride');
    // A reload keeps the selection, the frame and the file name.
    await page.evaluate(() => window.studio.setFrame(300));
    await page.fill('#save-path', 'kept.glb');
    await page.reload();
    await page.waitForFunction(() => window.studio && window.studio.ready, null, { timeout: 60000 });
    const reloaded = await page.evaluate(() => ({ selected: window.studio.selected, frame: window.studio.frame, save: document.getElementById('save-path').value }));
    fs.writeFileSync(path.join(outDir, 'curves.json'), JSON.stringify({ widths, reloaded, errors }));
  } else {
    // Pick a region (the jaw unless told) by clicking the face where it is drawn.
    const region = pickRegion || 'jaw';
    const at = await page.evaluate((r) => window.studio.screenPointOf(r), region);
    if (!at) throw new Error(`no point of the face picks ${region}`);
    await page.mouse.click(at.x, at.y);
    await page.waitForFunction((r) => window.studio.selected === r, region, { timeout: 10000 });
    const slider = page.locator(`.slider[data-name="${rig ? 'jaw_open' : `${region}_1`}"] input`);

    if (clips) {
      const picker = () => page.evaluate(() => ({
        visible: !document.getElementById('clip-box').hidden,
        options: [...document.getElementById('clip').options].map((o) => o.value),
        value: document.getElementById('clip').value,
        animation: window.studio.animation,
        file: document.getElementById('file').textContent,
        status: document.getElementById('status').textContent,
      }));
      const opened = await picker();
      const box = await slider.boundingBox();
      await page.mouse.click(box.x + box.width * 0.8, box.y + box.height / 2);
      await idle();
      await page.selectOption('#clip', opened.options[1]);
      await page.waitForFunction(() => document.getElementById('status').classList.contains('error'), null, { timeout: 10000 });
      const refused = await picker();
      await page.fill('#save-path', 'first.glb');
      await page.click('#save');
      await page.waitForFunction(() => document.getElementById('status').textContent.startsWith('wrote'), null, { timeout: 20000 });
      await page.selectOption('#clip', opened.options[1]);
      await page.waitForFunction((a) => window.studio && window.studio.ready && window.studio.animation === a, opened.options[1], { timeout: 60000 });
      const switched = await picker();
      fs.writeFileSync(path.join(outDir, 'clips.json'), JSON.stringify({ opened, refused, switched, errors }));
    } else if (pickRegion) {
      await page.waitForTimeout(100);
      await page.locator('#viewport').screenshot({ path: path.join(outDir, 'before.png') });
      const box = await slider.boundingBox();
      await page.mouse.click(box.x + box.width * 0.9, box.y + box.height / 2);
      await idle();
      const sliderValue = Number(await slider.inputValue());
      await page.waitForTimeout(100);
      await page.locator('#viewport').screenshot({ path: path.join(outDir, 'after.png') });
      // How the page lays out the asset: a rig's shapes, each slider over its own range.
      const layout = await page.evaluate(() => ({
        loading: { hidden: document.getElementById('loading').hidden, role: document.getElementById('loading').getAttribute('role') },
        description: document.querySelector('.slider .what')?.textContent ?? null,
        title: document.getElementById('regions-title').textContent,
        propagationHidden: document.getElementById('propagation').hidden,
        locks: document.querySelectorAll('#regions li input').length,
        sliders: [...document.querySelectorAll('.slider')].map((d) => {
          const i = d.querySelector('input');
          return { name: d.dataset.name, min: Number(i.min), max: Number(i.max) };
        }),
      }));
      const picked = { picked: await page.evaluate(() => window.studio.selected), view: await view(), sliderValue, layout, errors };
      if (rig) {
        // An offset past the shape's range: the rig's weights are put back at its end, and the
        // page says so, as `orthoblend edit` does.
        await page.fill('#offset-value', '5');
        await page.click('#offset');
        await idle();
        picked.clamped = await page.evaluate(() => ({
          status: document.getElementById('status').textContent, clamped: window.studio.view.report.clamped,
        }));
      }
      fs.writeFileSync(path.join(outDir, 'pick.json'), JSON.stringify(picked));
    } else if (playSeconds) {
      // Playback: the faces drawn per second and how far the take moved on, once the page
      // has settled (the whole take's weights fetched, its code compiled).
      await idle();
      await page.waitForTimeout(1000);
      const [drawn0, frame0] = await page.evaluate(() => [window.studio.drawn, window.studio.frame]);
      await page.click('#play');
      const t0 = Date.now();
      await page.waitForTimeout(playSeconds * 1000);
      const [drawn1, frame1] = await page.evaluate(() => [window.studio.drawn, window.studio.frame]);
      const seconds = (Date.now() - t0) / 1000;
      await page.click('#play');
      const rate = await page.evaluate(() => window.studio.rate);
      console.log(JSON.stringify({ asset: path.basename(glb), seconds, fps: (drawn1 - drawn0) / seconds, take_rate: rate, frames_advanced: frame1 - frame0 }));
    } else if (latencyRuns) {
      // Each move is one edit: event to the frame drawn with the server's answer.
      if (propagated) {
        await page.check('#propagate');
        await idle();
        await page.selectOption('#estimator', 'conditional');
        await idle();
      }
      const box = await slider.boundingBox();
      await page.evaluate(() => window.studio.setFrame(300));
      for (let i = 0; i < latencyRuns; i++) {
        const x = box.x + box.width * (0.3 + 0.4 * ((i * 7) % 10) / 10);
        await page.mouse.click(x, box.y + box.height / 2);
        await idle();
        await page.waitForTimeout(50);
      }
      const l = (await page.evaluate(() => window.studio.latencies.slice())).sort((a, b) => a - b);
      const q = (p) => l[Math.min(l.length - 1, Math.floor(p * l.length))];
      const settings = await page.evaluate(() => window.studio.view.settings);
      console.log(JSON.stringify({
        asset: path.basename(glb), propagate: settings.propagate, estimator: settings.estimator,
        moves: l.length, median_ms: q(0.5), p90_ms: q(0.9), max_ms: l[l.length - 1],
      }));
    } else {
      // Transport: step three frames, play a moment, pause.
      await page.evaluate(() => window.studio.setFrame(600));
      for (let i = 0; i < 3; i++) await page.click('#next');
      const stepped = await page.evaluate(() => window.studio.frame);
      await page.click('#play');
      await page.waitForTimeout(400);
      await page.click('#play');
      const played = await page.evaluate(() => window.studio.frame);
      await page.evaluate((f) => window.studio.setFrame(f), stepped);
      await page.waitForTimeout(100);
      await page.locator('#viewport').screenshot({ path: path.join(outDir, 'before.png') });

      // Drag the jaw_1 slider from its thumb to three quarters of its track.
      const box = await slider.boundingBox();
      const value0 = Number(await slider.inputValue());
      const thumb = box.x + ((value0 + 4) / 8) * box.width;
      await page.mouse.move(thumb, box.y + box.height / 2);
      await page.mouse.down();
      for (let s = 1; s <= 8; s++) await page.mouse.move(thumb + ((box.x + box.width * 0.75 - thumb) * s) / 8, box.y + box.height / 2);
      await page.mouse.up();
      await idle();
      const sliderValue = Number(await slider.inputValue());
      const afterSlider = await view();
      const afterSliderCommand = await page.evaluate(() => document.getElementById('command').textContent);
      const frameEase = Number(await page.inputValue('#ease-value'));
      await page.waitForTimeout(100);
      await page.locator('#viewport').screenshot({ path: path.join(outDir, 'after.png') });

      // Lock the upper lip, propagate.
      await page.click('li[data-name="upper_lip"] input');
      await idle();
      await page.click('#propagate');
      await idle();
      await page.waitForFunction(() => window.studio.view.settings.propagate, null, { timeout: 10000 });
      await idle();
      const propagated = await view();
      const propagatedWeights = await page.evaluate(() => window.studio.allWeights());

      // Zoom the curves around the current frame until keys show, then drag a jaw_2 key down.
      const curves = await page.locator('#curves').boundingBox();
      const now = await page.evaluate(() => window.studio.keyPoint('jaw_2', window.studio.frameTime(window.studio.frame)));
      await page.mouse.move(now.x, curves.y + curves.height / 2);
      await page.mouse.wheel(0, -800);
      await page.waitForTimeout(200);
      const keyTime = await page.evaluate(() => window.studio.keyPoint('jaw_2', window.studio.frameTime(window.studio.frame + 20)).time);
      const key = await page.evaluate((t) => window.studio.keyPoint('jaw_2', t), keyTime);
      await page.mouse.move(key.x, key.y);
      await page.mouse.down();
      for (let s = 1; s <= 5; s++) await page.mouse.move(key.x, key.y + 8 * s);
      await page.mouse.up();
      await idle();
      const dragged = await view();

      // Undo the drag.
      await page.click('#undo');
      await idle();
      await page.waitForFunction((n) => window.studio.view.ops.length === n, propagated.ops.length, { timeout: 10000 });
      const undone = await view();
      const undoneWeights = await page.evaluate(() => window.studio.allWeights());

      // Select a range by shift-dragging over the curves, offset the active curve (jaw_2) there;
      // click a jaw_3 key and delete it with the keyboard.
      const frameAt = (df) => page.evaluate((d) => window.studio.keyPoint('jaw_3', window.studio.frameTime(window.studio.frame + d)), df);
      const [r0, r1] = [await frameAt(30), await frameAt(90)];
      await page.keyboard.down('Shift');
      await page.mouse.move(r0.x, curves.y + 20);
      await page.mouse.down();
      await page.mouse.move((r0.x + r1.x) / 2, curves.y + 20);
      await page.mouse.move(r1.x, curves.y + 20);
      await page.mouse.up();
      await page.keyboard.up('Shift');
      await page.click('#offset');
      await idle();
      const offsetWeights = await page.evaluate(() => window.studio.allWeights());
      const del = await frameAt(40);
      await page.mouse.click(del.x, del.y);
      await page.keyboard.press('Delete');
      await idle();
      await page.waitForFunction((n) => window.studio.view.ops.length === n, propagated.ops.length + 2, { timeout: 10000 });
      const ranged = await view();
      const deletedTime = del.time;

      // Save.
      await page.fill('#save-path', 'studio.glb');
      await page.click('#save');
      await page.waitForFunction(() => document.getElementById('status').textContent.startsWith('wrote'), null, { timeout: 20000 });
      await page.screenshot({ path: path.join(outDir, 'page.png') });

      const tour = {
        picked: await page.evaluate(() => window.studio.selected),
        stepped, played, frame: stepped, sliderBefore: value0, sliderValue, afterSlider, afterSliderCommand, frameEase, propagated, propagatedWeights,
        keyTime, dragged, undone, undoneWeights, offsetWeights, ranged, deletedTime, range: [r0.time, r1.time], names: await page.evaluate(() => window.studio.names()),
        latencies: await page.evaluate(() => window.studio.latencies.slice()), errors, dialogs,
      };
      fs.writeFileSync(path.join(outDir, 'tour.json'), JSON.stringify(tour));
    }
  }
} finally {
  await ctx.close();
  srv.kill();
  for (const o of others) o.srv.kill();
  fs.rmSync(udd, { recursive: true, force: true });
}
if (errors.length) { console.error(errors.join('\n')); process.exit(1); }

// The keyboard alone, from the page's first Tab stop.
async function keyboardTour(page, idle, view) {
  const focused = () => page.evaluate(() => {
    const a = document.activeElement;
    return { id: a.id, tag: a.tagName, role: a.getAttribute('role'), name: a.dataset.name || a.closest('.slider')?.dataset.name || null, outline: getComputedStyle(a).outlineStyle };
  });
  const tabTo = async (test, back = false) => {
    for (let i = 0; i < 80; i++) {
      await page.keyboard.press(back ? 'Shift+Tab' : 'Tab');
      const f = await focused();
      if (test(f)) return f;
    }
    throw new Error('Tab never reached the control');
  };
  const moveTo = async (name) => {
    for (let i = 0; i < 20 && (await focused()).name !== name; i++) await page.keyboard.press('ArrowDown');
    if ((await focused()).name !== name) throw new Error(`the list never reached ${name}`);
  };
  const list = await tabTo((f) => f.role === 'option');
  await moveTo('jaw');
  await page.keyboard.press('Enter');
  await page.waitForFunction(() => window.studio.selected === 'jaw', null, { timeout: 10000 });
  const slider = await tabTo((f) => f.name === 'jaw_1' && f.tag === 'INPUT');
  for (let i = 0; i < 3; i++) { await page.keyboard.press('ArrowRight'); await idle(); }
  const changed = await view();
  // Space on the focused slider is the slider's, not playback's.
  await page.keyboard.press(' ');
  const play = await page.evaluate(() => document.getElementById('play').textContent);
  await page.keyboard.press('Control+z');
  await page.waitForFunction(() => window.studio.view.ops.length === 0, null, { timeout: 10000 });
  const undone = await view();
  await page.waitForFunction(() => document.getElementById('status').textContent.startsWith('undone'), null, { timeout: 10000 });
  const undoStatus = await page.evaluate(() => document.getElementById('status').textContent);
  await tabTo((f) => f.role === 'option', true);
  for (let i = 0; i < 20 && (await focused()).name !== 'upper_lip'; i++) await page.keyboard.press('ArrowUp');
  await page.keyboard.press('l');
  await page.waitForFunction(() => window.studio.view.settings.locked.length === 1, null, { timeout: 10000 });
  await idle();
  const locked = await view();
  // The curves: to the active curve's next key, then move it up two steps (one operation).
  const curves = await tabTo((f) => f.id === 'curves');
  // Shift+arrows select a range from the playhead, Escape clears it.
  const frame0 = await page.evaluate(() => window.studio.frame);
  for (let i = 0; i < 4; i++) await page.keyboard.press('Shift+ArrowRight');
  await page.keyboard.press('Shift+ArrowLeft');
  const ranged = await page.evaluate(() => ({ range: window.studio.range, frame: window.studio.frame }));
  await page.keyboard.press('Escape');
  const cleared = await page.evaluate(() => window.studio.range);
  await page.evaluate((f) => window.studio.setFrame(f), frame0);
  // Period: the active curve's next key.
  await page.keyboard.press('.');
  const keyFrame = await page.evaluate(() => window.studio.frame);
  await page.keyboard.press('ArrowUp');
  await idle();
  await page.keyboard.press('ArrowUp');
  await idle();
  await page.waitForFunction(() => window.studio.view.ops.length === 1, null, { timeout: 10000 });
  const nudged = await view();
  // The legend follows the curves in Tab order; Enter on an entry makes its curve the active one.
  const legend = await tabTo((f) => f.name === 'jaw_3' && f.tag === 'BUTTON');
  await page.keyboard.press('Enter');
  const active = await page.evaluate(() => window.studio.active);
  // `?` shows the keys; Escape closes them.
  await page.keyboard.press('?');
  const help = await page.evaluate(() => ({ open: document.getElementById('keys-help').open, rows: document.querySelectorAll('#keys-help td').length }));
  await page.keyboard.press('Escape');
  const helpClosed = await page.evaluate(() => !document.getElementById('keys-help').open);
  await tabTo((f) => f.id === 'save-path', true);
  await page.keyboard.press('Control+a');
  await page.keyboard.type('keys.glb');
  const save = await tabTo((f) => f.id === 'save');
  await page.keyboard.press('Enter');
  await page.waitForFunction(() => document.getElementById('status').textContent.startsWith('wrote'), null, { timeout: 20000 });
  const status = await page.evaluate(() => document.getElementById('status').textContent);
  // Saved, edited, undone: nothing is unsaved, and the page says so.
  const saved = () => page.evaluate(() => ({ unsaved: window.studio.view.unsaved, mark: document.getElementById('saved-state').textContent, title: document.title }));
  await page.focus('.slider[data-name="jaw_1"] input');
  await page.keyboard.press('ArrowRight');
  await idle();
  const editedAfterSave = await saved();
  await page.keyboard.press('Control+z');
  await idle();
  await page.waitForFunction(() => !window.studio.view.unsaved, null, { timeout: 10000 }).catch(() => {});
  const undoneToSave = await saved();
  // An offset of 9 sigma on the active curve (jaw_3) over the whole take: its slider says the
  // weight is past its end.
  await page.fill('#offset-value', '9');
  await page.click('#offset');
  await idle();
  const past = await page.evaluate(() => {
    const v = document.querySelector('.slider[data-name="jaw_3"] .value');
    return { text: v.textContent, past: v.classList.contains('past') };
  });
  // Tab through the whole page once: the stops, in order, with their places.
  const order = [];
  await page.evaluate(() => document.activeElement.blur());
  for (let i = 0; i < 60; i++) {
    await page.keyboard.press('Tab');
    const f = await page.evaluate(() => {
      const a = document.activeElement, r = a.getBoundingClientRect();
      const zone = a.closest('header') ? 'header' : a.closest('#side') ? 'side' : a.closest('#view-panel') ? 'view' : a.closest('#curves-panel') ? 'curves' : 'other';
      // Its place in the page: within a scrolled list, where it is in the list.
      const top = r.top + (a.closest('#sliders, #regions, #legend')?.scrollTop ?? 0);
      return { id: a.id || a.dataset.name || a.closest('.slider')?.dataset.name || a.tagName, zone, top, left: r.left, outline: getComputedStyle(a).outlineStyle };
    });
    if (order.length && f.id === order[0].id && f.zone === order[0].zone) break;
    order.push(f);
  }
  // The selected region focused: its ring against the selection's orange.
  await page.focus('#regions li.selected');
  const selectedRing = await page.evaluate(() => { const st = getComputedStyle(document.activeElement); return { style: st.outlineStyle, color: st.outlineColor, background: st.backgroundColor, shadow: st.boxShadow }; });
  return { list, slider, save, curves, changed, play, undone, undoStatus, locked, ranged, cleared, frame0, keyFrame, nudged, legend, active, help, helpClosed, status, editedAfterSave, undoneToSave, past, order, selectedRing };
}

// The active curve on the canvas: the value axis against the curves' extent, the time ticks,
// and the pixel columns of the plot where the curve's colour is missing (a broken line).
async function curveGaps(page) {
  return page.evaluate(() => {
    const a = window.studio.curveAxis();
    const cv = document.getElementById('curves'), d = window.devicePixelRatio || 1;
    const img = cv.getContext('2d').getImageData(0, 0, cv.width, cv.height).data;
    const rgb = [1, 3, 5].map((i) => parseInt(a.color.slice(i, i + 2), 16));
    const at = [];
    const [x0, x1] = [Math.ceil(a.left * d) + 1, Math.floor(a.right * d) - 1];
    for (let x = x0; x <= x1; x++) {
      // The playhead is drawn over the curves.
      if (Math.abs(x - a.playhead) <= 2 * d) continue;
      let found = false;
      for (let y = 0; y < cv.height && !found; y++) {
        const i = (y * cv.width + x) * 4;
        found = rgb.every((c, k) => Math.abs(img[i + k] - c) < 40);
      }
      if (!found) at.push(x);
    }
    return { ...a, columns: x1 - x0 + 1, gaps: at.length, at: at.slice(0, 20), canvasWidth: cv.width };
  });
}

// How much of the curves canvas's column at the playhead, and at `before`, is the playhead's
// colour (a share of the plot's height).
async function playheadColumns(page, before) {
  return page.evaluate((was) => {
    const cv = document.getElementById('curves'), cx = cv.getContext('2d');
    const share = (x) => {
      const col = cx.getImageData(Math.floor(x - 0.5), 0, 1, cv.height).data;
      let white = 0;
      for (let y = 0; y < cv.height; y++) if (col[y * 4] > 225 && col[y * 4 + 1] > 225 && col[y * 4 + 2] > 225) white++;
      return white / cv.height;
    };
    const now = window.studio.curveAxis().playhead;
    return { now: share(now), before: share(was), moved: now - was };
  }, before);
}

// The server frozen and woken, then stopped with unsaved edits and started again: what the page
// shows and which controls it leaves on, what the server says, and the edits recovered.
async function lostTour(page, idle, view) {
  const controls = () => page.evaluate(() => {
    const off = (sel) => document.querySelector(sel).disabled;
    const banner = document.getElementById('lost');
    return {
      banner: banner.hidden ? null : { role: banner.getAttribute('role'), text: banner.textContent },
      online: window.studio.online,
      save: off('#save'), undo: off('#undo'), slider: off('.slider[data-name="jaw_1"] input'),
      propagate: off('#propagate'), offset: off('#offset'), play: off('#play'),
    };
  });
  const bannerShown = (shown) => page.waitForFunction((s) => document.getElementById('lost').hidden !== s, shown, { timeout: 20000 });
  const moveTo = async (at) => {
    const box = await page.locator('.slider[data-name="jaw_1"] input').boundingBox();
    await page.mouse.click(box.x + box.width * at, box.y + box.height / 2);
    await idle();
  };
  await page.click('li[data-name="jaw"]');
  await page.waitForFunction(() => window.studio.selected === 'jaw', null, { timeout: 10000 });
  await moveTo(0.8);
  const edited = await view();
  const kept = edited.recovery.path;
  const keptAfterEdit = fs.existsSync(kept);
  process.kill(srv.pid, 'SIGSTOP');
  const t0 = Date.now();
  await bannerShown(true);
  const frozen = { ...await controls(), after_ms: Date.now() - t0 };
  process.kill(srv.pid, 'SIGCONT');
  await bannerShown(false);
  const woken = await controls();
  await moveTo(0.3);
  const editedAgain = await view();
  process.kill(srv.pid, 'SIGINT');
  const exit = await studio.exited;
  await bannerShown(true);
  const stopped = { ...await controls(), stderr: studio.stderr(), exit, kept: fs.existsSync(kept) };
  // Started again on the same asset: the page offers the edits.
  const again = startStudio();
  others.push(again);
  await page.goto(await again.url);
  await page.waitForFunction(() => window.studio && window.studio.ready, null, { timeout: 60000 });
  const offered = await page.evaluate(() => ({
    visible: !document.getElementById('recovery-box').hidden,
    role: document.getElementById('recovery-box').getAttribute('role'),
    text: document.getElementById('recovery-text').textContent,
    focused: document.activeElement.id,
    save: document.querySelector('#save').disabled,
  }));
  await page.click('#recover');
  await page.waitForFunction((n) => window.studio && window.studio.ready && window.studio.view.ops.length === n, editedAgain.ops.length, { timeout: 60000 });
  const recovered = await view();
  await page.fill('#save-path', 'recovered.glb');
  await page.click('#save');
  await page.waitForFunction(() => document.getElementById('status').textContent.startsWith('wrote'), null, { timeout: 20000 });
  await idle();
  return { kept, keptAfterEdit, edited, frozen, woken, editedAgain, stopped, offered, recovered, keptAfterSave: fs.existsSync(kept) };
}

// Whether the element `sel` is usable where it is now: inside the window, and the element under
// its centre is itself (or inside it), not something over it.
function under(sel) {
  const el = document.querySelector(sel);
  if (!el) return { sel, found: false };
  const r = el.getBoundingClientRect(), x = r.left + r.width / 2, y = r.top + r.height / 2;
  const inside = r.width > 0 && r.left >= -0.5 && r.top >= -0.5 && r.right <= window.innerWidth + 0.5 && r.bottom <= window.innerHeight + 0.5;
  const hit = document.elementFromPoint(x, y);
  const on = hit !== null && (el === hit || el.contains(hit));
  return { sel, inside, on, hit: on || !hit ? null : hit.id || hit.tagName };
}

// At the window's size: `region` picked on the face is scrolled into the list's view; then every
// region, as a user scrolls the list to it and clicks it, and every slider and legend entry of
// `region`, scrolled to, are under the pointer. Each entry is what `under` says, with what failed.
async function reachable(page, region) {
  const at = await page.evaluate((r) => window.studio.screenPointOf(r), region);
  if (!at) throw new Error(`no point of the face picks ${region}`);
  await page.mouse.click(at.x, at.y);
  await page.waitForFunction((r) => window.studio.selected === r, region, { timeout: 10000 });
  await page.waitForTimeout(100);
  const picked = await page.evaluate(under, `#regions li[data-name="${region}"]`);
  const names = await page.evaluate(() => [...document.querySelectorAll('#regions li')].map((li) => li.dataset.name));
  const regions = [];
  for (const name of names) {
    const sel = `#regions li[data-name="${name}"]`;
    await page.evaluate((q) => document.querySelector(q).scrollIntoView({ block: 'nearest' }), sel);
    const u = await page.evaluate(under, sel);
    if (u.inside && u.on) {
      const box = await page.locator(sel).boundingBox();
      // Clicked at the name, clear of the lock's box.
      await page.mouse.click(box.x + box.width * 0.75, box.y + box.height / 2);
      await page.waitForFunction((n) => window.studio.selected === n, name, { timeout: 10000 });
    }
    regions.push({ ...u, selected: await page.evaluate(() => window.studio.selected) });
  }
  await page.click(`#regions li[data-name="${region}"]`);
  // Selected at once; its sliders and legend once its keys are in (the title comes with them).
  await page.waitForFunction((r) => window.studio.selected === r && document.getElementById('sliders-title').textContent === r, region, { timeout: 10000 });
  const count = await page.evaluate(() => document.querySelectorAll('#sliders > .slider').length);
  const sliderInputs = [];
  for (let i = 0; i < count; i++) {
    const sel = `#sliders > .slider:nth-child(${i + 1}) input`;
    await page.evaluate((q) => document.querySelector(q).scrollIntoView({ block: 'nearest' }), sel);
    sliderInputs.push(await page.evaluate(under, sel));
  }
  const legend = [];
  for (const name of await page.evaluate(() => [...document.querySelectorAll('#legend button')].map((b) => b.dataset.name))) {
    const sel = `#legend button[data-name="${name}"]`;
    await page.evaluate((q) => document.querySelector(q).scrollIntoView({ block: 'nearest' }), sel);
    legend.push(await page.evaluate(under, sel));
  }
  return { picked, regions, sliders: sliderInputs, legend };
}

// The page as laid out now: whether it scrolls sideways, the controls cut off (outside the
// window, or clipped by a box that does not scroll that way), the rows of the bars, and the
// viewport's share of the window.
async function layoutFigures(page) {
  return page.evaluate(() => {
    const win = { w: window.innerWidth, h: window.innerHeight };
    const scrolls = (el, axis) => {
      const o = getComputedStyle(el)[axis === 'x' ? 'overflowX' : 'overflowY'];
      return o === 'auto' || o === 'scroll';
    };
    const cut = [];
    for (const c of document.querySelectorAll('button, input, select, label, #frame-label, #range-label, h2')) {
      if (c.closest('[hidden]') || c.closest('.banner')) continue;
      const r = c.getBoundingClientRect();
      if (r.width === 0 && r.height === 0) continue;
      const out = (b) => r.left < b.left - 0.5 || r.right > b.right + 0.5 || r.top < b.top - 0.5 || r.bottom > b.bottom + 0.5;
      // Clipped by a box that scrolls that way is in reach (scrolled to); by one that does not,
      // or by the window's edge, it is cut off.
      let why = null, scrolledAway = false;
      for (let a = c.parentElement; a && !why; a = a.parentElement) {
        const st = getComputedStyle(a);
        if (st.overflowX === 'visible' && st.overflowY === 'visible') continue;
        const b = a.getBoundingClientRect();
        const x = r.left < b.left - 0.5 || r.right > b.right + 0.5, y = r.top < b.top - 0.5 || r.bottom > b.bottom + 0.5;
        if ((x && !scrolls(a, 'x')) || (y && !scrolls(a, 'y'))) why = a.id || a.tagName;
        else if (x || y) { scrolledAway = true; break; }
      }
      if (!why && !scrolledAway && out({ left: 0, top: 0, right: win.w, bottom: win.h })) why = 'window';
      if (why) cut.push({ what: c.id || c.textContent.trim().slice(0, 30) || c.tagName, by: why });
    }
    // Rows of a bar: its items' tops, apart by more than half an item.
    const rows = (sel) => {
      const items = [...document.querySelector(sel).children].map((e) => e.getBoundingClientRect()).filter((r) => r.width > 0);
      const tops = items.map((r) => r.top).sort((x, y) => x - y);
      return tops.filter((t, i) => i === 0 || t - tops[i - 1] > 12).length;
    };
    const v = document.getElementById('viewport').getBoundingClientRect();
    const d = document.documentElement;
    return {
      sideways: d.scrollWidth > win.w || document.body.scrollWidth > win.w,
      // The page itself never scrolls (its lists do).
      scrolled: window.scrollY !== 0 || d.scrollTop !== 0 || document.body.scrollTop !== 0,
      cut,
      rows: { header: rows('header'), transport: rows('#transport'), tools: rows('#curve-tools') },
      viewport: { w: Math.round(v.width), h: Math.round(v.height), share: (v.width * v.height) / (win.w * win.h) },
    };
  });
}
