// The annotation page: the scan list (a review queue), the keypoint panel, editing
// (place, drag, undo/redo, accept the model's), saving, keyboard shortcuts, the open
// scan named in the URL (#scan=NAME). State lives here; drawing is viewer.js, the
// server's API is api.js.
import * as api from './api.js';
import { cameraColors, flatColors, heatColors, heightColors } from './colors.js';
import { History, sameState } from './history.js';
import { Viewer } from './viewer.js';

const $ = (id) => document.getElementById(id);
const CLICK_SLOP = 5;           // CSS px a press may move and still be a click (not an orbit)
const REFRESH_MS = 2000;        // list refresh while predictions or preprocessing run

const app = {
  info: null,                   // /api/info
  rows: [],                     // the list, in the chosen order
  scan: null,                   // the open scan: {name, row, cloud, heat, prediction, baseVersion}
  history: new History([]),
  saved: null,                  // the state last loaded or saved (unsaved = differs)
  chosen: 0,                    // the keypoint a click places
  colour: 'camera',
  forceNext: false,             // the last save met a conflict: the next one overwrites
  loadMs: {},                   // scan name -> ms from click to the cloud drawn
  opening: null,                // name of the scan being opened (a newer click wins)
};
window.annotate = app;          // for the browser test and the curious

const viewer = new Viewer($('canvas-box'), $('labels'));
app.viewer = viewer;

// ----------------------------------------------------------------------------- messages
function status(text) { $('status').textContent = text; }
function message(text, kind = 'error') {
  const box = $('message');
  box.textContent = text || '';
  box.className = text ? kind : '';
}

// ----------------------------------------------------------------------------- the list
const has = (v) => v !== null && v !== undefined;
const fmtConf = (c) => (has(c) ? c.toFixed(2) : '');
// a shape model's d2 in at most 4 characters: 7.3, 42.0 -> 42, 1234, 2e+5
const fmtD2 = (d) => (!has(d) ? '' : d < 10 ? d.toFixed(1) : d < 1e4 ? d.toFixed(0)
  : d.toExponential(0));
const D2_TITLE = 'shape d2: how unlike an animal the model\'s keypoints are ' +
  '(squared Mahalanobis distance under the checkpoint\'s shape model; higher is less plausible)';

async function refreshList() {
  const { scans, pending } = await api.listScans($('sort').value);
  app.rows = scans;
  const body = $('scan-rows');
  body.replaceChildren(...scans.map((r) => {
    const tr = document.createElement('tr');
    tr.dataset.name = r.name;
    tr.className = `${r.state}${app.scan && app.scan.name === r.name ? ' open' : ''}`;
    const why = r.error || r.prediction_error || '';
    const pre = r.preprocess ? `preprocess: ${r.preprocess.state}` +
      (r.preprocess.message ? ` (${r.preprocess.message})` : '') : '';
    tr.title = [why, pre].filter(Boolean).join('\n');
    const conf = r.prediction === 'pending' ? '…' : fmtConf(r.min_confidence);
    tr.innerHTML = '<td class="name"></td><td class="state"></td><td class="conf"></td>' +
                   '<td class="plaus"></td>';
    tr.children[0].textContent = r.name;
    tr.children[1].textContent = r.state + (r.preprocess ? ` · ${r.preprocess.state}` : '');
    tr.children[2].textContent = conf;
    if (r.low_confidence) tr.children[2].classList.add('low');
    if (r.doubtful_keypoint) tr.children[2].title = `lowest: ${r.doubtful_keypoint}`;
    tr.children[3].textContent = fmtD2(r.plausibility);
    if (has(r.plausibility)) tr.children[3].title = `${D2_TITLE}: ${r.plausibility}`;
    if (r.error) {
      const err = document.createElement('tr');
      err.className = 'error-line';
      err.innerHTML = '<td colspan="4"></td>';
      err.firstChild.textContent = r.error;
      return [tr, err];
    }
    return [tr];
  }).flat());
  // the plausibility column only where a shape model gave some row one
  $('scan-table').classList.toggle('shape', scans.some((r) => has(r.plausibility)));
  $('pending').textContent = pending ? `predicting ${pending} scan(s)…` : '';
  const busy = pending || scans.some((r) => r.preprocess &&
    ['queued', 'running'].includes(r.preprocess.state));
  if (busy) setTimeout(() => refreshList().catch(() => {}), REFRESH_MS);
}

$('scan-rows').addEventListener('click', (ev) => {
  const tr = ev.target.closest('tr[data-name]');
  if (tr) openScan(tr.dataset.name);
});
$('sort').addEventListener('change', () => refreshList());
document.querySelectorAll('th[data-sort]').forEach((th) => th.addEventListener('click', () => {
  $('sort').value = th.dataset.sort;
  refreshList();
}));

function step(delta) {
  const names = app.rows.map((r) => r.name);
  if (!names.length) return;
  const k = app.scan ? names.indexOf(app.scan.name) : -1;
  openScan(names[(k + delta + names.length) % names.length]);
}

// ----------------------------------------------------------------------------- the URL
// The open scan is named in the URL's fragment, #scan=NAME (URL-encoded): a reload or a
// copied link opens it again, and back / forward step through the scans opened.
const URL_KEY = 'scan=';

function scanInUrl() {
  const hash = window.location.hash.slice(1);
  if (!hash.startsWith(URL_KEY)) return null;
  try { return decodeURIComponent(hash.slice(URL_KEY.length)); } catch (e) { return null; }
}

/** Name the scan in the URL: 'push' (a history entry, for back), 'replace' or 'none'. */
function nameInUrl(name, how) {
  if (how === 'none' || scanInUrl() === name) return;
  const url = `#${URL_KEY}${encodeURIComponent(name)}`;
  if (how === 'replace') window.history.replaceState(null, '', url);
  else window.history.pushState(null, '', url);
}

// back / forward, or a fragment typed into the address bar
window.addEventListener('popstate', () => {
  const name = scanInUrl();
  if (name && name !== app.opening && app.rows.some((r) => r.name === name)) {
    openScan(name, 'none');
  }
});

// ----------------------------------------------------------------------------- a scan
const unsaved = () => app.scan && !sameState(app.history.state(), app.saved);

/** Open a scan; `url` says how the URL comes to name it (nameInUrl). */
async function openScan(name, url = 'push') {
  if (unsaved() && !window.confirm(`Unsaved keypoints on ${app.scan.name}: discard them?`)) {
    nameInUrl(app.scan.name, 'replace');  // back/forward moved the URL: it names the open one
    return;
  }
  app.opening = name;
  const t0 = performance.now();
  message('');
  status(`loading ${name}…`);
  let scan, cloud;
  try {
    scan = await api.getScan(name);
    cloud = scan.state === 'broken' && !scan.n_points ? null : await api.getCloud(name);
  } catch (e) {
    if (app.opening === name) { message(e.message); status(''); }
    return;
  }
  if (app.opening !== name) return;             // another scan was clicked meanwhile
  const m = app.info.keypoints.length;
  app.scan = { name, row: scan, cloud, heat: null, prediction: null,
               baseVersion: scan.annotation.version };
  nameInUrl(name, url);
  app.forceNext = false;
  const state = scan.annotation.keypoints || new Array(m).fill(null);
  app.history.reset(state);
  app.saved = app.history.state();
  app.chosen = Math.max(0, state.findIndex((p) => p === null));
  document.querySelectorAll('#scan-rows tr').forEach((tr) =>
    tr.classList.toggle('open', tr.dataset.name === name));
  $('scan-title').textContent = `${name} · ${cloud ? cloud.n : 0} points · ${scan.state}`;
  if (scan.error) message(scan.error);
  if (!cloud) { viewer.clear(); update(); status(''); return; }
  viewer.setCloud(cloud.points, colours());
  update();
  viewer.onNextRender(() => {                   // the cloud is on screen
    const ms = performance.now() - t0;
    app.loadMs[name] = ms;
    performance.measure(`scan-load:${name}`, { start: t0, end: t0 + ms });
    status(`${name}: ${cloud.n} points drawn in ${ms.toFixed(0)} ms`);
  });
  if (app.info.model) loadPrediction(name);
}

async function loadPrediction(name) {
  try {
    const prediction = await api.getPrediction(name);
    const heat = prediction.has_heat ? await api.getHeat(name) : null;
    if (!app.scan || app.scan.name !== name) return;
    Object.assign(app.scan, { prediction, heat });
  } catch (e) {
    if (app.scan && app.scan.name === name) message(`prediction: ${e.message}`);
    return;
  }
  if (app.colour === 'heat') viewer.setColors(colours());
  update();
}

function colours() {
  const { cloud, heat } = app.scan;
  if (app.colour === 'height') return heightColors(cloud.points).colors;
  if (app.colour === 'heat') {
    if (!heat) return flatColors(cloud.n).colors;
    const kp = app.info.keypoints[app.chosen];
    return heatColors(heat.heat, heat.m, app.chosen, kp.color).colors;
  }
  if (!cloud.hasCamera) return flatColors(cloud.n).colors;
  const { colors, legend } = cameraColors(cloud.camera);
  app.legend = legend;
  return colors;
}

function setColour(mode) {
  app.colour = mode;
  document.querySelectorAll('input[name=colour]').forEach((r) => { r.checked = r.value === mode; });
  if (app.scan && app.scan.cloud) viewer.setColors(colours());
  update();
}
document.querySelectorAll('input[name=colour]').forEach((r) =>
  r.addEventListener('change', () => setColour(r.value)));

// ----------------------------------------------------------------------------- drawing
function update() {
  const kps = app.info ? app.info.keypoints : [];
  const state = app.history.state();
  const pred = app.scan && app.scan.prediction;
  const markers = [];
  kps.forEach((k, j) => markers.push({ pos: state[j], color: k.color, kind: 'placed',
                                       chosen: j === app.chosen, label: `${j + 1} ${k.name}` }));
  if (pred && $('show-predicted').checked) {
    kps.forEach((k, j) => markers.push({ pos: pred.keypoints[j], color: k.color,
                                         kind: 'predicted', chosen: false, label: '' }));
  }
  viewer.setMarkers(markers);
  $('keypoints').replaceChildren(...kps.map((k, j) => {
    const li = document.createElement('li');
    li.className = `${j === app.chosen ? 'chosen' : ''}${state[j] ? ' placed' : ''}`;
    li.dataset.index = j;
    li.innerHTML = '<span class="swatch"></span><span class="kname"></span>' +
                   '<span class="where"></span><span class="kconf"></span>';
    li.querySelector('.swatch').style.background = k.color;
    li.querySelector('.kname').textContent = `${j + 1} ${k.name}`;
    li.querySelector('.where').textContent = state[j] ? 'placed' : '—';
    if (pred) {
      const c = li.querySelector('.kconf');
      c.textContent = pred.confidence[j].toFixed(2) + (pred.placed[j] ? '*' : '');
      c.title = 'the model\'s confidence (peak heat)' + (pred.placed[j] ? PLACED_TITLE : '');
      if (pred.low_confidence[j]) c.classList.add('low');
      if (pred.placed[j]) li.classList.add('shape-placed');
    }
    return li;
  }));
  shapeNote(pred, kps);
  $('undo').disabled = !app.history.canUndo;
  $('redo').disabled = !app.history.canRedo;
  $('accept').disabled = !pred;
  $('save').disabled = !app.scan || !app.scan.cloud;
  $('save').textContent = unsaved() ? 'save *' : 'save';
  document.querySelector('input[value=heat]').disabled = !(app.scan && app.scan.heat);
  drawLegend();
}

const PLACED_TITLE = '; * placed by the shape model from the other keypoints (its heat ' +
  'had no support): check it';

/** Under the keypoint list: the prediction's shape d2 and the keypoints the shape
 *  decoder placed from the others (nothing for a checkpoint without a shape model). */
function shapeNote(pred, kps) {
  const box = $('shape-note');
  const lines = [];
  if (pred && has(pred.plausibility)) {
    lines.push(`plausibility ${fmtD2(pred.plausibility)} (shape decoder's energy; higher: less like a hot animal)`);
  }
  const placed = pred ? kps.filter((k, j) => pred.placed[j]).map((k) => k.name) : [];
  if (placed.length) {
    lines.push(`* placed from the others (no heat support): ${placed.join(', ')}`);
  }
  box.textContent = lines.join('\n');
  box.title = lines.length ? D2_TITLE : '';
}

function drawLegend() {
  const box = $('legend');
  if (!app.scan || !app.scan.cloud || app.colour !== 'camera' || !app.scan.cloud.hasCamera) {
    box.textContent = app.colour === 'height' ? 'height: low (purple) to high (yellow)' : '';
    return;
  }
  box.replaceChildren(...(app.legend || []).map(([id, color]) => {
    const s = document.createElement('span');
    s.innerHTML = '<i></i>';
    s.firstChild.style.background = color;
    s.append(`cam ${id}`);
    return s;
  }));
}

$('keypoints').addEventListener('click', (ev) => {
  const li = ev.target.closest('li');
  if (li) choose(Number(li.dataset.index));
});
$('show-predicted').addEventListener('change', update);

// ----------------------------------------------------------------------------- editing
function choose(j) {
  if (!app.info || j < 0 || j >= app.info.keypoints.length) return;
  app.chosen = j;
  if (app.colour === 'heat' && app.scan && app.scan.heat) viewer.setColors(colours());
  update();
}

function pointAt(i) {
  const P = app.scan.cloud.points;
  return [P[3 * i], P[3 * i + 1], P[3 * i + 2]];
}

function place(i) {
  const state = app.history.state();
  state[app.chosen] = pointAt(i);
  app.history.push(state);
  const next = state.findIndex((p, j) => p === null && j > app.chosen);
  const any = state.findIndex((p) => p === null);
  if (next >= 0 || any >= 0) choose(next >= 0 ? next : any); else update();
}

function removeChosen() {
  const state = app.history.state();
  if (!state[app.chosen]) return;
  state[app.chosen] = null;
  app.history.push(state);
  update();
}

function accept() {
  const pred = app.scan && app.scan.prediction;
  if (!pred) { message('no prediction for this scan (start annotate with ckpt=PATH)'); return; }
  app.history.push(pred.keypoints.map((p) => p.slice()));
  status('the model\'s keypoints accepted: check them, then save');
  update();
}

function undo() { if (app.history.undo()) update(); }
function redo() { if (app.history.redo()) update(); }

async function save() {
  if (!app.scan || !app.scan.cloud) return;
  const { name } = app.scan;
  const state = app.history.state();
  try {
    const res = await api.saveAnnotation(name, state, app.scan.baseVersion, app.forceNext);
    app.scan.baseVersion = res.version;
    app.saved = state;
    app.forceNext = false;
    message(`saved annotations/${name}.csv` +
            (res.preprocess ? '; preprocessing in the background' : ''), 'ok');
    status(`saved ${name}`);
  } catch (e) {
    if (e.status === 409) {
      app.forceNext = true;
      message(`${e.message}. Press save again to overwrite.`);
    } else {
      message(e.message);
    }
  }
  update();
  refreshList().catch(() => {});
}

$('accept').addEventListener('click', accept);
$('undo').addEventListener('click', undo);
$('redo').addEventListener('click', redo);
$('save').addEventListener('click', save);

// Pointer: a press on a marker drags it; a press elsewhere that does not move is a
// click that places the chosen keypoint; anything else is OrbitControls' (capture
// phase: this runs before OrbitControls' own listener on the canvas).
let press = null;
const box = $('canvas-box');
box.addEventListener('pointerdown', (ev) => {
  if (!app.scan || !app.scan.cloud || ev.button !== 0) { press = null; return; }
  const k = viewer.markerAt(ev.clientX, ev.clientY);
  press = { x: ev.clientX, y: ev.clientY, drag: k >= 0 ? k : null,
            before: app.history.state() };
  if (k >= 0) {
    viewer.controls.enabled = false;
    choose(k);
  }
}, { capture: true });
box.addEventListener('pointermove', (ev) => {
  if (!press || press.drag === null) return;
  const i = viewer.pick(ev.clientX, ev.clientY);
  if (i < 0) return;
  const state = app.history.state();
  state[press.drag] = pointAt(i);
  app.history.replace(state);
  update();
});
window.addEventListener('pointerup', (ev) => {
  if (!press) return;
  const p = press;
  press = null;
  if (p.drag !== null) {
    viewer.controls.enabled = true;
    app.history.commitFrom(p.before);
    update();
    return;
  }
  if (Math.hypot(ev.clientX - p.x, ev.clientY - p.y) > CLICK_SLOP) return;  // an orbit
  const i = viewer.pick(ev.clientX, ev.clientY);
  if (i >= 0) place(i);
});

// ----------------------------------------------------------------------------- keys
const COLOURS = ['camera', 'height', 'heat'];
document.addEventListener('keydown', (ev) => {
  // typing in a field is not a shortcut (a checkbox or radio button keeps them working)
  if (ev.target.closest('select, textarea, input:not([type=checkbox]):not([type=radio])')) return;
  const key = ev.key.toLowerCase(), ctrl = ev.ctrlKey || ev.metaKey;
  if (ctrl && key === 'z') { ev.preventDefault(); return ev.shiftKey ? redo() : undo(); }
  if (ctrl && key === 'y') { ev.preventDefault(); return redo(); }
  if (ctrl && key === 's') { ev.preventDefault(); return save(); }
  if (ctrl || ev.altKey) return;
  if (/^[1-9]$/.test(key)) return choose(Number(key) - 1);
  const actions = {
    a: accept, n: () => step(1), p: () => step(-1),
    delete: removeChosen, backspace: removeChosen,
    c: () => {
      const usable = COLOURS.filter((c) => c !== 'heat' || (app.scan && app.scan.heat));
      setColour(usable[(usable.indexOf(app.colour) + 1) % usable.length]);
    },
    s: () => viewer.view('side'), t: () => viewer.view('top'),
    f: () => viewer.view('front'), r: () => viewer.view('reset'),
  };
  if (actions[key]) { ev.preventDefault(); actions[key](); }
});
window.addEventListener('beforeunload', (ev) => { if (unsaved()) ev.preventDefault(); });

// ----------------------------------------------------------------------------- start
async function start() {
  app.info = await api.getInfo();
  // the last part of each path in the header, the whole path on hover
  const last = (p) => (p ? p.split('/').filter(Boolean).pop() : '');
  $('root').textContent = last(app.info.root);
  $('root').title = app.info.root;
  const model = app.info.model;
  $('model').textContent = !model ? 'no model (ckpt=PATH gives first drafts)'
    : model.kind === 'model' ? `model: ${last(model.path)}` : `predictions: ${last(model.path)}`;
  $('model').title = model ? model.path || '' : '';
  $('sort').value = model ? 'doubt' : 'name';
  update();
  await refreshList();
  // the scan the URL names (a reload, a link), else the first of the queue
  const named = scanInUrl();
  const first = app.rows.find((r) => r.name === named) || app.rows[0];
  if (first) await openScan(first.name, 'replace');
  app.ready = true;
}
start().catch((e) => message(`cannot start: ${e.message}`));
