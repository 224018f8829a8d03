// adit live view (server/web/index.html): long-polls /api/watch (server/web_server.h) and draws
// the tiled global map, every robot's pose and trajectory tail, and the loop closures on a canvas
// with pan and zoom. Tiles arrive zlib-compressed (256 x 256 cells, row 0 at the bottom, one byte
// a cell: 0 unknown, 1..255 = 1 + 254 p); each is decoded once into an offscreen canvas in ROS
// map_server's greys (unknown 205, free 254, occupied 0, as /map.png). What a test needs is on
// #status as data-* attributes (pixels = canvas pixels other than the unknown grey: the known
// map and what is drawn over it).
'use strict';

// Unknown cells (and those between the thresholds) stay transparent over this grey, which is
// map_server's "unknown": the page looks like /map.png, and a tile's empty part shows no edge.
const BACKGROUND = [205, 205, 205];
const ROBOT_COLOURS = ['#e6194b', '#1f78d1', '#2e9e44', '#f58231', '#911eb4', '#0aa8b8',
                       '#d6338f', '#8c6d1f'];
const LOOP_COLOURS = {
  CONSTRAINT_STATUS_ACTIVE: '#22a63a',
  CONSTRAINT_STATUS_REJECTED: '#e0352b',
  CONSTRAINT_STATUS_CANDIDATE: '#f08c00',
};

const state = {
  token: null,
  version: 0,          // of the last update applied
  component: '',       // the component shown (its root robot's name)
  follow: '',          // robot whose component to show ('' = the largest)
  resolution: 0.05,
  tileSize: 256,
  tiles: new Map(),    // "x,y" -> {tx, ty, version, canvas}
  robots: [],
  loops: [],
  components: [],
  updates: 0,
  joinsVersion: -1,   // of the joins table shown (/api/joins)
  fitted: false,
  showLoops: true,
  scale: 20,           // pixels per metre
  centre: [0, 0],      // world point at the canvas centre
  abort: null,
  error: '',
};

const $ = (id) => document.getElementById(id);
const canvas = $('map');
const ctx = canvas.getContext('2d', {willReadFrequently: true});
const statusEl = $('status');

// Map byte -> grey, as core::RenderMap (trinary, thresholds 0.65 / 0.196).
const GREY = new Uint8ClampedArray(256);
for (let b = 0; b < 256; ++b) {
  const p = (b - 1) / 254;
  GREY[b] = b === 0 ? 205 : p > 0.65 ? 0 : p < 0.196 ? 254 : 205;
}

// ---- token -------------------------------------------------------------------------------

function takeToken() {
  const m = /(?:^#|&)token=([^&]*)/.exec(location.hash);
  if (m) {
    sessionStorage.setItem('adit-token', decodeURIComponent(m[1]));
    history.replaceState(null, '', location.pathname + location.search);  // not in the URL bar
  }
  return sessionStorage.getItem('adit-token');
}

function askToken(why) {
  setState('token', why);
  $('token-why').textContent = why;
  $('token-form').hidden = false;
  $('token-input').focus();
}

$('token-form').addEventListener('submit', (e) => {
  e.preventDefault();
  state.token = $('token-input').value.trim();
  sessionStorage.setItem('adit-token', state.token);
  $('token-form').hidden = true;
  poll();
});

function headers() {
  return state.token ? {Authorization: 'Bearer ' + state.token} : {};
}

// ---- updates -----------------------------------------------------------------------------

const delay = (ms) => new Promise((resolve) => setTimeout(resolve, ms));

let polling = false;
async function poll() {
  if (polling) return;
  polling = true;
  try {
    for (;;) {
      const params = new URLSearchParams({since: String(state.version), tail: '400'});
      if (state.component) params.set('component', state.component);
      if (state.follow) params.set('robot', state.follow);
      state.abort = new AbortController();
      const t0 = performance.now();
      let response;
      try {
        response = await fetch('/api/watch?' + params, {headers: headers(), cache: 'no-store',
                                                        signal: state.abort.signal});
      } catch (e) {
        if (e.name === 'AbortError') continue;  // the component changed: ask again
        setState('error', 'connection lost, retrying');
        await delay(1000);
        continue;
      }
      if (response.status === 401) {
        askToken((await response.text()).trim() || 'a token is needed');
        return;
      }
      if (!response.ok) {
        setState('error', `${response.status}: ${(await response.text()).trim()}`);
        await delay(response.status === 503 ? 1000 : 3000);
        continue;
      }
      let update;
      try {
        update = await response.json();
      } catch (e) {
        if (e.name === 'AbortError') continue;
        setState('error', 'bad answer: ' + e);
        await delay(1000);
        continue;
      }
      await apply(update, performance.now() - t0);
      if (update.version !== undefined && Number(update.version) !== state.joinsVersion) {
        await loadJoins(Number(update.version));
      }
      // An empty server answers version 0 at once (since=0 asks for a first answer): ask again
      // in a second rather than at once.
      if (state.version === 0) await delay(1000);
    }
  } finally {
    polling = false;
  }
}

async function apply(u, rttMs) {
  const t0 = performance.now();
  if (u.full) state.tiles.clear();
  if (u.resolution_m > 0) state.resolution = u.resolution_m;
  if (u.tile_size_cells > 0) state.tileSize = u.tile_size_cells;
  const decoded = await Promise.all(u.tiles.map(decodeTile));
  for (const t of decoded) {
    const key = t.tx + ',' + t.ty;
    if (!t.canvas) state.tiles.delete(key);
    else state.tiles.set(key, t);
  }
  state.version = Number(u.version);
  state.component = u.component;
  state.robots = u.robots;
  state.loops = u.loop_closures;
  state.components = u.components;
  state.updates += 1;
  if (!state.fitted && state.tiles.size > 0) {
    fit();
    state.fitted = true;
  }
  showPanel(u, rttMs);
  draw();
  countPixels();  // after updates only: a pan redraws without reading the canvas back
  const ms = performance.now() - t0;
  statusEl.dataset.applyMs = ms.toFixed(1);
  $('info-drawn').textContent = `${ms.toFixed(0)} ms`;
  setState('live', '');
}

function base64Bytes(text) {
  const raw = atob(text);
  const bytes = new Uint8Array(raw.length);
  for (let i = 0; i < raw.length; ++i) bytes[i] = raw.charCodeAt(i);
  return bytes;
}

async function decodeTile(t) {
  const tile = {tx: t.tile_x, ty: t.tile_y, version: Number(t.version), canvas: null, known: null};
  if (!t.cells_zlib) return tile;  // cleared
  const n = state.tileSize;
  const stream = new Blob([base64Bytes(t.cells_zlib)]).stream()
      .pipeThrough(new DecompressionStream('deflate'));
  const cells = new Uint8Array(await new Response(stream).arrayBuffer());
  if (cells.length !== n * n) throw new Error(`tile ${tile.tx},${tile.ty}: ${cells.length} cells`);
  const image = new ImageData(n, n);  // transparent black
  const px = image.data;
  let i0 = n, j0 = n, i1 = -1, j1 = -1;  // cells drawn (free or occupied)
  for (let j = 0; j < n; ++j) {
    const src = j * n;
    const dst = (n - 1 - j) * n * 4;  // row 0 is the bottom one
    for (let i = 0; i < n; ++i) {
      const g = GREY[cells[src + i]];
      if (g === 205) continue;
      const o = dst + 4 * i;
      px[o] = px[o + 1] = px[o + 2] = g;
      px[o + 3] = 255;
      if (i < i0) i0 = i;
      if (i > i1) i1 = i;
      if (j < j0) j0 = j;
      if (j > j1) j1 = j;
    }
  }
  if (i1 >= 0) tile.known = [i0, j0, i1 + 1, j1 + 1];
  tile.canvas = document.createElement('canvas');
  tile.canvas.width = tile.canvas.height = n;
  tile.canvas.getContext('2d').putImageData(image, 0, 0);
  return tile;
}

// ---- drawing -----------------------------------------------------------------------------

function resize() {
  const dpr = window.devicePixelRatio || 1;
  const w = Math.max(1, Math.round(canvas.clientWidth * dpr));
  const h = Math.max(1, Math.round(canvas.clientHeight * dpr));
  if (canvas.width !== w || canvas.height !== h) {
    canvas.width = w;
    canvas.height = h;
  }
}

// World (metres, y up) <-> canvas pixels (y down).
function toScreen(x, y) {
  return [canvas.width / 2 + (x - state.centre[0]) * state.scale,
          canvas.height / 2 - (y - state.centre[1]) * state.scale];
}
function toWorld(px, py) {
  return [state.centre[0] + (px - canvas.width / 2) / state.scale,
          state.centre[1] - (py - canvas.height / 2) / state.scale];
}

function mapBounds() {
  const m = state.tileSize * state.resolution, r = state.resolution;
  let b = null;
  for (const t of state.tiles.values()) {
    if (!t.known) continue;
    const x0 = t.tx * m + t.known[0] * r, y0 = t.ty * m + t.known[1] * r;
    const x1 = t.tx * m + t.known[2] * r, y1 = t.ty * m + t.known[3] * r;
    b = b ? [Math.min(b[0], x0), Math.min(b[1], y0), Math.max(b[2], x1), Math.max(b[3], y1)]
          : [x0, y0, x1, y1];
  }
  for (const r of state.robots) {
    for (const p of r.trajectory_tail) {
      const x = p.pose.x_m, y = p.pose.y_m;
      b = b ? [Math.min(b[0], x), Math.min(b[1], y), Math.max(b[2], x), Math.max(b[3], y)]
            : [x, y, x, y];
    }
  }
  return b;
}

function fit() {
  resize();
  const b = mapBounds();
  if (!b) return;
  state.centre = [(b[0] + b[2]) / 2, (b[1] + b[3]) / 2];
  const w = Math.max(b[2] - b[0], 1), h = Math.max(b[3] - b[1], 1);
  state.scale = 0.95 * Math.min(canvas.width / w, canvas.height / h);
}

function colourOf(robot) {
  return ROBOT_COLOURS[((robot.robot_id % ROBOT_COLOURS.length) + ROBOT_COLOURS.length) %
                       ROBOT_COLOURS.length];
}

let drawQueued = false;
function requestDraw() {
  if (drawQueued) return;
  drawQueued = true;
  requestAnimationFrame(() => {
    drawQueued = false;
    draw();
  });
}

function draw() {
  resize();
  ctx.setTransform(1, 0, 0, 1, 0, 0);
  ctx.fillStyle = `rgb(${BACKGROUND.join(',')})`;
  ctx.fillRect(0, 0, canvas.width, canvas.height);
  // Tiles.
  const m = state.tileSize * state.resolution;
  const side = m * state.scale;
  ctx.imageSmoothingEnabled = state.scale * state.resolution < 1;  // smooth only when shrinking
  let drawn = 0;
  for (const t of state.tiles.values()) {
    const [px, py] = toScreen(t.tx * m, (t.ty + 1) * m);
    if (px > canvas.width || py > canvas.height || px + side < 0 || py + side < 0) continue;
    // Whole pixels, one pixel of overlap: no seams between neighbouring tiles.
    const x0 = Math.floor(px), y0 = Math.floor(py);
    ctx.drawImage(t.canvas, x0, y0, Math.ceil(px + side) - x0 + 1, Math.ceil(py + side) - y0 + 1);
    ++drawn;
  }
  // Loop closures: submap to submap.
  if (state.showLoops) {
    ctx.lineWidth = 1;
    ctx.globalAlpha = 0.6;
    for (const l of state.loops) {
      ctx.strokeStyle = LOOP_COLOURS[l.status] || '#888';
      const [ax, ay] = toScreen(l.from_pose.x_m, l.from_pose.y_m);
      const [bx, by] = toScreen(l.to_pose.x_m, l.to_pose.y_m);
      ctx.beginPath();
      ctx.moveTo(ax, ay);
      ctx.lineTo(bx, by);
      ctx.stroke();
    }
    ctx.globalAlpha = 1;
  }
  // Trajectory tails, then poses on top.
  for (const r of state.robots) {
    const tail = r.trajectory_tail;
    if (tail.length < 2) continue;
    ctx.strokeStyle = colourOf(r);
    ctx.lineWidth = 2;
    ctx.globalAlpha = 0.85;
    ctx.beginPath();
    tail.forEach((p, i) => {
      const [x, y] = toScreen(p.pose.x_m, p.pose.y_m);
      if (i === 0) ctx.moveTo(x, y); else ctx.lineTo(x, y);
    });
    ctx.stroke();
    ctx.globalAlpha = 1;
  }
  for (const r of state.robots) {
    if (!r.pose) continue;
    const [x, y] = toScreen(r.pose.x_m, r.pose.y_m);
    const c = r.covariance && r.covariance.values;
    if (c && c.length === 9) drawEllipse(x, y, c, colourOf(r));
    drawArrow(x, y, r.pose.theta_rad, colourOf(r));
    ctx.font = '12px system-ui, sans-serif';
    ctx.fillStyle = '#fff';
    ctx.strokeStyle = '#000';
    ctx.lineWidth = 3;
    ctx.strokeText(r.robot, x + 10, y - 10);
    ctx.fillText(r.robot, x + 10, y - 10);
  }
  drawScaleBar();
  statusEl.dataset.tilesDrawn = String(drawn);
}

function drawArrow(x, y, theta, colour) {
  ctx.save();
  ctx.translate(x, y);
  ctx.rotate(-theta);  // y is down on the canvas
  ctx.beginPath();
  ctx.moveTo(13, 0);
  ctx.lineTo(-7, 7);
  ctx.lineTo(-3, 0);
  ctx.lineTo(-7, -7);
  ctx.closePath();
  ctx.fillStyle = colour;
  ctx.strokeStyle = '#fff';
  ctx.lineWidth = 1.5;
  ctx.fill();
  ctx.stroke();
  ctx.restore();
}

// 1-sigma ellipse of the (x, y) block of a row-major 3x3 covariance.
function drawEllipse(x, y, c, colour) {
  const a = c[0], b = c[1], d = c[4];
  const tr = (a + d) / 2, det = Math.sqrt(Math.max(0, ((a - d) / 2) ** 2 + b * b));
  const l1 = tr + det, l2 = Math.max(0, tr - det);
  const angle = Math.atan2(l1 - a, b || 1e-12);
  ctx.save();
  ctx.translate(x, y);
  ctx.rotate(-angle);
  ctx.beginPath();
  ctx.ellipse(0, 0, Math.max(2, Math.sqrt(l1) * state.scale), Math.max(2, Math.sqrt(l2) * state.scale),
              0, 0, 2 * Math.PI);
  ctx.strokeStyle = colour;
  ctx.lineWidth = 1;
  ctx.stroke();
  ctx.restore();
}

function drawScaleBar() {
  const target = 120 / state.scale;  // metres in ~120 px
  const step = [1, 2, 5].map((k) => k * 10 ** Math.floor(Math.log10(target)))
      .reduce((best, s) => (s <= target ? s : best), 10 ** Math.floor(Math.log10(target)));
  const w = step * state.scale;
  const x = canvas.width - w - 16, y = canvas.height - 16;
  ctx.fillStyle = '#1d232b';
  ctx.fillRect(x, y, w, 3);
  ctx.font = '12px system-ui, sans-serif';
  ctx.fillText(step >= 1 ? `${step} m` : `${Math.round(step * 100)} cm`, x, y - 5);
}

// Pixels that differ from the background, for tests (what a person would see drawn).
function countPixels() {
  const px = ctx.getImageData(0, 0, canvas.width, canvas.height).data;
  let count = 0;
  for (let o = 0; o < px.length; o += 4) {
    if (px[o] !== BACKGROUND[0] || px[o + 1] !== BACKGROUND[1] || px[o + 2] !== BACKGROUND[2]) ++count;
  }
  statusEl.dataset.pixels = String(count);
}

// ---- panel -------------------------------------------------------------------------------

function cell(row, text, cls) {
  const td = row.insertCell();
  td.textContent = text;
  if (cls) td.className = cls;
  return td;
}

function age(s, ms) {
  if (s < 0) return '–';
  if (ms && s < 10) return (1000 * s).toFixed(0) + ' ms';
  if (s < 60) return s.toFixed(1) + ' s';
  if (s < 3600) return Math.floor(s / 60) + ' min';
  return (s / 3600).toFixed(1) + ' h';
}

function showPanel(u, rttMs) {
  const body = $('robots').tBodies[0];
  body.replaceChildren();
  let submaps = 0;
  for (const r of u.robots) {
    const row = body.insertRow();
    row.dataset.robot = r.robot;
    const name = cell(row, '');
    const dot = document.createElement('span');
    dot.className = 'dot';
    dot.style.background = colourOf(r);
    name.append(dot, document.createTextNode(r.robot));
    cell(row, r.connected ? 'up' : 'down', r.connected ? 'link-up' : 'link-down');
    const inGraph = Number(r.submaps_in_graph), acked = Number(r.submaps_acknowledged);
    submaps += inGraph;
    cell(row, `${inGraph} / ${acked}`, 'num');
    cell(row, String(acked - inGraph), 'num');
    cell(row, age(r.last_ack_age_s), 'num');
  }
  // Components (several robots not joined yet): pick one.
  const select = $('component');
  $('components-section').hidden = u.components.length < 2;
  const wanted = ['', ...u.components];
  if ([...select.options].map((o) => o.value).join('\n') !== wanted.join('\n')) {
    select.replaceChildren();
    for (const c of wanted) select.add(new Option(c === '' ? 'largest' : c, c));
  }
  select.value = state.follow;
  const counts = {CONSTRAINT_STATUS_ACTIVE: 0, CONSTRAINT_STATUS_REJECTED: 0, CONSTRAINT_STATUS_CANDIDATE: 0};
  for (const l of u.loop_closures) counts[l.status] = (counts[l.status] || 0) + 1;
  $('loops-accepted').textContent = counts.CONSTRAINT_STATUS_ACTIVE;
  $('loops-rejected').textContent = counts.CONSTRAINT_STATUS_REJECTED;
  $('loops-candidate').textContent = counts.CONSTRAINT_STATUS_CANDIDATE;
  $('info-version').textContent = `${u.version}${u.full ? ' (full)' : ''}`;
  $('info-latency').textContent = age(u.seconds_since_optimized, true);
  $('info-rtt').textContent = `${rttMs.toFixed(0)} ms`;
  $('info-tiles').textContent = `${state.tiles.size} held, ${u.tiles.length} in the last update`;

  const d = statusEl.dataset;
  d.version = String(state.version);
  d.component = state.component;
  d.tiles = String(state.tiles.size);
  d.robots = String(u.robots.length);
  d.robotNames = u.robots.map((r) => r.robot).join(',');
  d.submaps = String(submaps);
  d.loops = String(u.loop_closures.length);
  d.updates = String(state.updates);
  statusEl.textContent = state.version === 0
      ? 'no submaps yet: waiting for the robots'
      : `map ${state.component} · version ${state.version} · ` +
        `${u.robots.length} robot${u.robots.length === 1 ? '' : 's'} · ${submaps} submaps · ` +
        `optimised ${age(u.seconds_since_optimized, true)} before this update`;
}

// The joins of the robots (/api/joins: GetGraph's joins), re-read when the map's version changes.
async function loadJoins(version) {
  let answer;
  try {
    const response = await fetch('/api/joins', {headers: headers(), cache: 'no-store'});
    if (!response.ok) return;
    answer = await response.json();
  } catch (e) {
    return;  // the next version tries again
  }
  state.joinsVersion = version;
  const joins = answer.joins || [];
  $('joins-section').hidden = joins.length === 0;
  const body = $('joins').tBodies[0];
  body.replaceChildren();
  const states = {JOIN_STATE_PENDING: 'pending', JOIN_STATE_ACCEPTED: 'accepted',
                  JOIN_STATE_REVISED: 'revised (split)'};
  for (const j of joins) {
    const row = body.insertRow();
    cell(row, `${j.robot_a} – ${j.robot_b}`);
    cell(row, states[j.state] || 'unknown');
    cell(row, String(j.matches || 0), 'num');
    cell(row, `${Number(j.spread_a_m || 0).toFixed(1)} / ${Number(j.spread_b_m || 0).toFixed(1)}`, 'num');
    cell(row, Number(j.structure_ratio || 0).toFixed(2), 'num');
  }
  statusEl.dataset.joins = joins.map((j) => `${j.robot_a}-${j.robot_b}:${states[j.state] || ''}:${j.matches || 0}`).join(',');
}

function setState(s, error) {
  statusEl.dataset.state = s;
  statusEl.dataset.error = error;
  if (error) statusEl.textContent = error;
}

// ---- interaction -------------------------------------------------------------------------

function zoomAt(factor, px, py) {
  const [wx, wy] = toWorld(px, py);
  state.scale = Math.min(2000, Math.max(0.05, state.scale * factor));
  // Keep (wx, wy) under (px, py).
  state.centre = [wx - (px - canvas.width / 2) / state.scale,
                  wy + (py - canvas.height / 2) / state.scale];
  requestDraw();
}

function canvasPoint(e) {
  const r = canvas.getBoundingClientRect();
  const dpr = window.devicePixelRatio || 1;
  return [(e.clientX - r.left) * dpr, (e.clientY - r.top) * dpr];
}

canvas.addEventListener('wheel', (e) => {
  e.preventDefault();
  const [px, py] = canvasPoint(e);
  zoomAt(Math.exp(-e.deltaY * 0.0015), px, py);
}, {passive: false});

let drag = null;
canvas.addEventListener('pointerdown', (e) => {
  drag = {point: canvasPoint(e), centre: state.centre.slice()};
  canvas.setPointerCapture(e.pointerId);
  canvas.classList.add('dragging');
});
canvas.addEventListener('pointermove', (e) => {
  const [px, py] = canvasPoint(e);
  const [wx, wy] = toWorld(px, py);
  $('cursor').textContent = `x ${wx.toFixed(2)} m, y ${wy.toFixed(2)} m`;
  if (!drag) return;
  state.centre = [drag.centre[0] - (px - drag.point[0]) / state.scale,
                  drag.centre[1] + (py - drag.point[1]) / state.scale];
  requestDraw();
});
const endDrag = () => {
  drag = null;
  canvas.classList.remove('dragging');
};
canvas.addEventListener('pointerup', endDrag);
canvas.addEventListener('pointercancel', endDrag);

$('zoom-in').addEventListener('click', () => zoomAt(1.5, canvas.width / 2, canvas.height / 2));
$('zoom-out').addEventListener('click', () => zoomAt(1 / 1.5, canvas.width / 2, canvas.height / 2));
$('zoom-fit').addEventListener('click', () => {
  fit();
  requestDraw();
});
$('show-loops').addEventListener('change', (e) => {
  state.showLoops = e.target.checked;
  requestDraw();
});
$('component').addEventListener('change', (e) => {
  state.follow = e.target.value;
  state.fitted = false;
  if (state.abort) state.abort.abort();  // the next poll names the component held: full answer
});
window.addEventListener('resize', requestDraw);

// ---- start -------------------------------------------------------------------------------

state.token = takeToken();
poll();
