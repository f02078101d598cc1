// The referee view: the field to scale (from /api/field), every part at its
// live position, the camera's pose and reprojection error, the event log, and
// the operator's controls (enabled only once the gateway accepts the token).
import {
  connectLive, clockNow, currentScore, formatClock, formatSeconds, sourceFresh, COLORS, el,
} from './live.js';

const $ = (id) => document.getElementById(id);
const SVG = 'http://www.w3.org/2000/svg';
const CAMERA_FRESH_MS = 1000; // camera positions win over the referee's while this fresh

let field = null;
let token = sessionStorage.getItem('raf-token') || '';
let operator = false;

function svg(tag, attrs = {}, text) {
  const n = document.createElementNS(SVG, tag);
  for (const [k, v] of Object.entries(attrs)) n.setAttribute(k, v);
  if (text !== undefined) n.textContent = text;
  return n;
}

// Field y points up, SVG y down: every drawing uses (x, -y).
function rectFromMinMax(min, max, cls) {
  return svg('rect', { x: min[0], y: -max[1], width: max[0] - min[0], height: max[1] - min[1], class: cls });
}

function drawField(f, camera) {
  const root = $('field');
  const [w, h] = f.size_mm;
  const m = 60;
  let [x0, x1, y0, y1] = [-w / 2 - m, w / 2 + m, -h / 2 - m, h / 2 + m];
  // Grow the view to include the camera (it usually stands outside the field).
  if (camera && camera.position_mm) {
    const [cx, cy] = camera.position_mm;
    const lim = 3000;
    const r = 160; // room for the camera's symbol and its label
    x0 = Math.min(x0, Math.max(-lim, cx - r)); x1 = Math.max(x1, Math.min(lim, cx + r));
    y0 = Math.min(y0, Math.max(-lim, cy - r)); y1 = Math.max(y1, Math.min(lim, cy + r));
  }
  root.setAttribute('viewBox', `${x0} ${-y1} ${x1 - x0} ${y1 - y0}`);
  root.replaceChildren();
  root.append(svg('rect', { x: -w / 2, y: -h / 2, width: w, height: h, class: 'f-floor' }));
  for (const z of f.zones) {
    root.append(rectFromMinMax(z.min_mm, z.max_mm, `f-zone ${z.kind}`));
    root.append(svg('text', { x: z.min_mm[0] + 6, y: -z.min_mm[1] - 8, class: 'f-label' }, z.name));
  }
  for (const wall of f.walls) {
    const [cx, cy] = wall.center_mm;
    const [sx, sy] = wall.size_mm;
    root.append(svg('rect', { x: cx - sx / 2, y: -(cy + sy / 2), width: sx, height: sy, class: 'f-wall' }));
  }
  for (const mk of f.markers) {
    const pts = mk.corners_xy_mm.map(([x, y]) => `${x},${-y}`).join(' ');
    root.append(svg('polygon', { points: pts, class: `f-marker ${mk.kind}` }));
    if (mk.kind === 'floor') {
      root.append(svg('text', { x: mk.center_mm[0] - 12, y: -mk.center_mm[1] + 8, class: 'f-mlabel' }, String(mk.id)));
    }
  }
  root.append(svg('g', { id: 'layer-camera' }));
  root.append(svg('g', { id: 'layer-parts' }));
}

// Where each part is: the camera's (smoothed) position while fresh, else the referee's.
function partPositions(state) {
  const pos = new Map();
  for (const p of (state.referee && state.referee.parts) || []) {
    if (p.x_mm !== null && p.x_mm !== undefined) pos.set(p.id, { x: p.x_mm, y: p.y_mm, yaw: 0 });
  }
  const camFresh = state.camera && performance.now() - (state.received.camera || 0) < CAMERA_FRESH_MS;
  if (camFresh) {
    for (const p of state.camera.parts || []) {
      if (p.smoothing !== 'invalid') pos.set(p.id, { x: p.x_mm, y: p.y_mm, yaw: p.yaw_deg || 0 });
    }
  }
  return pos;
}

function drawParts(state) {
  const layer = $('layer-parts');
  if (!layer || !field) return;
  const [bw, bd] = field.part_body_mm;
  const info = new Map(((state.referee && state.referee.parts) || []).map((p) => [p.id, p]));
  const nodes = [];
  for (const [id, p] of partPositions(state)) {
    const r = info.get(id) || { color: 'White', state: 'OnField' };
    const g = svg('g', {
      class: `f-part ${r.state}`, 'data-part': String(id), 'data-x': p.x.toFixed(1), 'data-y': p.y.toFixed(1),
      'data-color': r.color, 'data-state': r.state,
      transform: `translate(${p.x} ${-p.y}) rotate(${-p.yaw})`,
    });
    g.append(svg('rect', { x: -bw / 2, y: -bd / 2, width: bw, height: bd, fill: COLORS[r.color] || '#999' }));
    g.append(svg('text', { x: -20, y: 11 }, String(id)));
    nodes.push(g);
  }
  layer.replaceChildren(...nodes);
}

function drawCamera(state) {
  const layer = $('layer-camera');
  const cam = state.camera;
  const caption = $('camera-caption');
  if (!cam) {
    caption.textContent = 'camera: no data';
    return;
  }
  const err = cam.reprojection_error_px;
  caption.textContent = `camera ${cam.camera_id}: ${cam.pose_valid ? 'pose ok' : 'NO POSE'}` +
    (cam.position_mm ? ` at (${cam.position_mm.map((v) => v.toFixed(0)).join(', ')}) mm` : '') +
    (err !== null && err !== undefined ? `, reprojection error ${err.toFixed(2)} px` : '') +
    (cam.markers_used !== null ? `, ${cam.markers_used} markers` : '') + `, frame ${cam.frame}`;
  caption.dataset.reprojection = err === null || err === undefined ? '' : String(err);
  if (!layer || !cam.position_mm) return;
  const [x, y] = cam.position_mm;
  const g = svg('g', { class: 'f-cam', id: 'camera' });
  if (cam.view_dir) {
    const [dx, dy] = cam.view_dir;
    const n = Math.hypot(dx, dy) || 1;
    g.append(svg('line', { x1: x, y1: -y, x2: x + (dx / n) * 220, y2: -(y + (dy / n) * 220) }));
  }
  g.append(svg('circle', { cx: x, cy: -y, r: 28 }));
  if (err !== null && err !== undefined) g.append(svg('text', { x: x - 60, y: -y - 44 }, `${err.toFixed(2)} px`));
  layer.replaceChildren(g);
}

// Each camera's clock as the referee maps it: offset against the referee
// host, jitter, and a warning when frames were dropped or its clock stepped.
function renderCameraClocks(state) {
  const box = $('camera-clock');
  if (!box) return;
  const cams = (state.referee && state.referee.cameras) || [];
  const sign = (v) => (v >= 0 ? '+' : '') + v.toFixed(3);
  box.textContent = cams.map((c) => `camera ${c.camera_id} clock ` +
    (c.offset_s === null || c.offset_s === undefined ? 'unknown' : `${sign(c.offset_s)} s`) +
    `, jitter ${c.jitter_ms.toFixed(1)} ms` + (c.warning ? ` - WARNING: ${c.warning}` : '')).join('; ');
  box.classList.toggle('warn', cams.some((c) => c.warning));
}

function renderHeader(state) {
  const c = clockNow(state);
  if (c) {
    $('round').textContent = c.round;
    $('run').textContent = c.run || '-';
    $('time-left').textContent = formatClock(c.trial_left_s);
    $('run-time').textContent = c.run_active || c.run_time_s ? formatClock(c.run_time_s) : '--:--';
  } else if (state.referee) {
    $('round').textContent = state.referee.round;
    $('run').textContent = state.referee.run || '-';
  }
  const score = currentScore(state);
  $('score').textContent = score === null ? '-' : score;
  $('delivered').textContent = state.referee ? state.referee.delivered : '-';
  const b = (name, key) => el('span', {
    class: `badge ${sourceFresh(state, key) ? 'ok' : 'bad'}`, text: name, 'data-source': key,
  });
  $('badges').replaceChildren(b('referee', 'referee'), b('clock', 'clock'), b('datagram', 'clock_udp'), b('camera', 'camera'));
}

function renderParts(state) {
  const rows = ((state.referee && state.referee.parts) || []).map((p) => el('tr', { 'data-part': String(p.id) },
    el('td', { text: String(p.id) }),
    el('td', {}, Object.assign(el('span', { class: 'swatch' }), { style: `background:${COLORS[p.color] || '#999'}` })),
    el('td', { text: p.type }), el('td', { text: p.state }), el('td', { text: p.zone || '' }),
    el('td', { text: String(p.points) }), el('td', { text: formatSeconds(p.arrival_s) })));
  $('parts').replaceChildren(...rows);
}

function describe(e) {
  const bits = [e.type];
  if (e.part_id !== null && e.part_id !== undefined) bits.push(`part ${e.part_id}`);
  if (e.zone) bits.push(`at ${e.zone}`);
  if (e.points) bits.push(`${e.points > 0 ? '+' : ''}${e.points}`);
  if (e.reason) bits.push(`"${e.reason}"`);
  // The audit: who made a manual change (the referee journals the key's name).
  if (e.detail && e.detail.by) bits.push(`by ${e.detail.by}`);
  if (e.detail && e.detail.team) bits.push(`team ${e.detail.team}`);
  if (e.source === 'clock') bits.push(`round ${e.round} run ${e.run}`);
  return bits.join(' ');
}

function renderLog(state) {
  const items = state.events.slice(-100).reverse().map((e) => el('li', { class: `${e.source} ${e.type}` },
    el('span', { class: 't', text: formatClock(e.run_time_s) }), ` ${describe(e)}`));
  $('log').replaceChildren(...items);
}

// --- controls ---------------------------------------------------------------

function setOperator(on, message) {
  operator = on;
  const mode = $('mode');
  mode.className = `mode ${on ? 'op' : 'ro'}`;
  mode.textContent = message;
  for (const b of document.querySelectorAll('#controls button[data-cmd], #controls button[data-delta]')) b.disabled = !on;
}

async function checkToken() {
  if (!token) {
    setOperator(false, 'read-only: enter the operator token');
    return;
  }
  try {
    const r = await fetch('/api/auth', { headers: { 'X-Raf-Token': token } });
    const body = await r.json().catch(() => ({}));
    if (r.ok) setOperator(true, 'operator: controls enabled');
    else setOperator(false, `read-only: ${body.error || `token refused (${r.status})`}`);
  } catch (err) {
    setOperator(false, `read-only: gateway unreachable (${err})`);
  }
}

async function send(command, args = {}) {
  const result = $('result');
  result.className = 'result';
  result.textContent = `${command}...`;
  try {
    const r = await fetch('/api/command', {
      method: 'POST',
      headers: { 'Content-Type': 'application/json', 'X-Raf-Token': token },
      body: JSON.stringify({ command, args }),
    });
    const body = await r.json().catch(() => ({}));
    result.className = `result ${r.ok ? 'okay' : 'err'}`;
    result.textContent = r.ok ? `${command}: ok` : `${command}: ${body.error || r.status} (${r.status})`;
    if (r.status === 403) setOperator(false, `read-only: ${body.error || 'token refused'}`);
  } catch (err) {
    result.className = 'result err';
    result.textContent = `${command}: ${err}`;
  }
}

function setupControls() {
  $('token').value = token;
  $('unlock').addEventListener('click', () => {
    token = $('token').value.trim();
    sessionStorage.setItem('raf-token', token);
    checkToken();
  });
  for (const b of document.querySelectorAll('#controls button[data-cmd]')) {
    b.addEventListener('click', () => send(b.dataset.cmd));
  }
  for (const b of document.querySelectorAll('#controls button[data-delta]')) {
    b.addEventListener('click', () => {
      const reason = $('reason').value.trim();
      if (!reason) {
        $('result').className = 'result err';
        $('result').textContent = 'a score change needs a reason';
        return;
      }
      send('score', { delta: Number(b.dataset.delta), reason });
    });
  }
  checkToken();
}

// --- wiring -----------------------------------------------------------------

let lastCamera = null;
function render(state, what) {
  renderHeader(state);
  if (what === 'camera' || what === 'snapshot' || what === undefined) {
    const moved = field && state.camera && state.camera.position_mm &&
      JSON.stringify(state.camera.position_mm) !== JSON.stringify(lastCamera);
    if (moved) {
      lastCamera = state.camera.position_mm;
      drawField(field, state.camera);
    }
    drawCamera(state);
  }
  drawParts(state);
  if (what === 'referee' || what === 'snapshot' || what === undefined) {
    renderParts(state);
    renderCameraClocks(state);
  }
  if (what === 'event' || what === 'snapshot' || what === undefined) renderLog(state);
}

async function loadField(state) {
  for (;;) {
    try {
      const r = await fetch('/api/field');
      if (r.ok) {
        field = await r.json();
        drawField(field, state.camera);
        lastCamera = state.camera && state.camera.position_mm;
        render(state);
        return;
      }
    } catch (err) {
      console.warn('field', err);
    }
    await new Promise((res) => setTimeout(res, 2000));
  }
}

setupControls();
const state = connectLive({
  onChange: (s, what) => render(s, what),
  onSignal: (on) => document.body.classList.toggle('no-signal', !on),
});
loadField(state);
setInterval(() => { renderHeader(state); drawParts(state); }, 250);
