// armop operator UI: wires the API, the live stream, the workspace, the plots and the history.

import { Api, LiveStream, takeToken, setToken, clearToken } from './api.js';
import { $, h, showError, fmt, toast } from './dom.js';
import { Workspace, COLORS } from './workspace.js';
import { LivePlots, RunSamples } from './plots.js';
import { History, fetchAllSamples } from './history.js';
import { CameraPanel } from './camera.js';

const VIEWER_TIP = 'Viewers can watch and stop; uploads, planning, starting and deleting need the operator link printed by armop serve';

const app = {
  api: null,
  role: 'viewer',
  scene: null,
  status: null,
  connected: false,
  mode: 'drawing',          // path source: 'drawing' | 'p2p'
  upload: null,             // POST /api/paths answer
  candidate: 0,
  picks: { from: null, to: null },
  pickNext: 'from',
  plan: null,               // {id, status, progress, detail}
  planPoll: null,
  run: null,                // {id, samples, live, planId}
  fetchingGap: false,
  stopping: false,
};

const isOperator = () => app.role === 'operator';

// ---------------------------------------------------------------------------------------------
// Start-up

function boot() {
  installStop();
  const token = takeToken();
  if (!token) {
    askToken('');
    return;
  }
  start(token);
}

function askToken(message) {
  $('token-dialog').hidden = false;
  showError($('token-error'), message);
  $('token-input').focus();
}

$('token-form').addEventListener('submit', (e) => {
  e.preventDefault();
  let v = $('token-input').value.trim();
  try {
    const u = new URL(v);
    v = u.searchParams.get('token') || v;
  } catch (err) {
    // Not an address: the token itself.
  }
  if (!v) return;
  setToken(v);
  window.location.reload();
});

async function start(token) {
  const api = new Api(token);
  app.api = api;
  api.onUnauthorized = () => {
    clearToken();
    askToken('The server did not accept this token. Open the address armop serve printed, or paste it here.');
  };
  let info;
  try {
    info = await api.get('/api');
  } catch (e) {
    if (e.status !== 401) banner(`Cannot reach armop: ${e.message}. Retrying…`, 'error');
    if (e.status !== 401) setTimeout(() => start(token), 3000);
    return;
  }
  banner('');
  app.role = info.role === 'operator' ? 'operator' : 'viewer';
  applyRole();
  try {
    app.scene = await api.get('/api/scene');
  } catch (e) {
    banner(`Could not load the scene: ${e.message}`, 'error');
    return;
  }
  applyScene(app.scene);
  app.history = new History(api, { isOperator });
  app.camera = new CameraPanel(api);
  await refreshStatus();
  connectStream(token);
  setInterval(refreshStatus, 1000);
  await app.history.refresh();
  await restoreLatestPlan();
  const active = app.status && app.status.run;
  if (active) attachRun(active.id, { live: true });
  else if (app.history.runs.length) attachRun(app.history.runs[0].id, { live: false });
  else $('plot-note').textContent = 'No run yet: upload a drawing or pick two points, plan, then Start run.';
  updateControls();
}

function applyRole() {
  const pill = $('st-role');
  pill.hidden = false;
  pill.textContent = app.role === 'operator' ? 'operator' : 'viewer · read only';
  pill.dataset.level = app.role === 'operator' ? 'ok' : 'warn';
  pill.title = app.role === 'operator' ? 'You may upload, plan, start and delete' : VIEWER_TIP;
  document.body.classList.toggle('viewer', app.role !== 'operator');
  $('viewer-note').hidden = app.role === 'operator';
  updateControls();
}

function applyScene(scene) {
  ws.setScene(scene);
  const r = scene.robot;
  $('plan-elbow').value = r.elbow || 'up';
  $('ws-elbow').textContent = r.elbow || 'up';
  $('plan-tol').value = ((scene.planning && scene.planning.tolerance) || 0.001) * 1e3;
  $('plan-auto').checked = (scene.obstacles || []).length > 0;
  const c = scene.control || {};
  $('run-controller').value = c.controller || 'mpc';
  $('run-prediction').value = c.prediction === 'frozen' ? 'frozen' : 'varying';
  $('run-dt').value = Math.round((c.dt || 0.02) * 1e3);
  $('run-horizon').value = c.horizon || 20;
  document.title = `armop · ${scene.name || 'scene'}`;
  updateRunFields();
}

// ---------------------------------------------------------------------------------------------
// Stop: always visible, no confirmation, Esc or S.

function installStop() {
  $('stop').addEventListener('click', stopNow);
  window.addEventListener('keydown', (e) => {
    if (e.key === 'Escape') {
      e.preventDefault();
      stopNow();
      return;
    }
    if ((e.key === 's' || e.key === 'S') && !e.ctrlKey && !e.metaKey && !e.altKey) {
      const t = e.target;
      const typing = t && (t.isContentEditable || /^(INPUT|TEXTAREA|SELECT)$/.test(t.tagName));
      if (typing) return;
      e.preventDefault();
      stopNow();
    }
  });
  // A file dropped outside the workspace must not navigate away from the page (and its Stop).
  window.addEventListener('dragover', (e) => e.preventDefault());
  window.addEventListener('drop', (e) => e.preventDefault());
}

async function stopNow() {
  const btn = $('stop');
  btn.classList.add('pressed');
  setTimeout(() => btn.classList.remove('pressed'), 400);
  if (!app.api) {
    toast('Not connected to armop: the stop request could not be sent. Use the hardware emergency stop.');
    return;
  }
  try {
    const res = await app.api.post('/api/stop');
    toast(res && res.stopping ? 'Stopping the arm…' : 'Nothing is moving.', 'info', 2500);
    refreshStatus();
  } catch (e) {
    toast(`STOP FAILED: ${e.message}. Use the hardware emergency stop.`, 'error', 10000);
  }
}

// ---------------------------------------------------------------------------------------------
// Status bar and the live stream

function banner(message, level = 'warn') {
  const b = $('banner');
  b.textContent = message;
  b.dataset.level = level;
  b.hidden = !message;
}

function setConn(state) {
  const pill = $('st-conn');
  app.connected = state.state === 'connected';
  $('status').classList.toggle('stale', !app.connected);
  if (state.state === 'connected') {
    pill.textContent = 'live';
    pill.dataset.level = 'ok';
    pill.title = 'Receiving the live stream';
    banner('');
    onReconnected();
  } else if (state.state === 'down') {
    const s = Math.round(state.retryIn / 1000);
    pill.textContent = `offline · retry in ${s} s`;
    pill.dataset.level = 'error';
    banner(`Connection to armop lost (${state.error}). Reconnecting in ${s} s (attempt ${state.attempt}). `
      + 'Stop still tries the server; if the arm must stop now, use the hardware emergency stop.', 'error');
  } else {
    pill.textContent = state.state === 'reconnecting' ? 'reconnecting…' : 'connecting…';
    pill.dataset.level = 'warn';
  }
}

function connectStream(token) {
  app.stream = new LiveStream(token, {
    hello: (d) => { if (d.status) applyStatus(d.status); },
    state: onState,
    samples: onSamples,
    run: onRunEvent,
    plan: onPlanEvent,
    path: () => {},
  }, setConn);
  app.stream.connect();
}

function onReconnected() {
  // Whatever happened while we were away: catch up on the run's samples and the history.
  if (app.run) fillGap(true);
  if (app.history) app.history.refresh();
  if (app.plan && !isTerminal(app.plan.status)) pollPlan();
}

async function refreshStatus() {
  if (!app.api) return;
  try {
    applyStatus(await app.api.get('/api/status'));
  } catch (e) {
    // The connection state is reported by the stream; nothing to add here.
  }
}

const MODE_LEVEL = { idle: 'ok', holding: 'ok', running: 'run', stopping: 'warn', braked: 'warn', fault: 'error' };

function applyStatus(s) {
  app.status = s;
  const robot = s.robot || {};
  setMode(robot.mode);
  if (robot.q && !app.stateSeen) ws.setState(robot.q, robot.tool);
  const run = s.run;
  const wrap = $('st-progress-wrap');
  if (run) {
    $('st-run').textContent = `${fmt.short(run.id)} · ${run.phase === 'approach' ? 'approach' : 'path'} · ${Math.round((run.progress || 0) * 100)} %`;
    $('st-run').title = `${run.id}: ${fmt.secs(run.elapsed)} of ${fmt.secs(run.duration)}`;
    wrap.hidden = false;
    $('st-progress').style.width = `${Math.max(0, Math.min(1, run.progress || 0)) * 100}%`;
    $('st-eee').textContent = `${fmt.mm(run.e_ee)} mm`;
    $('st-eee').title = `tracking error now ${fmt.mm(run.e_ee, 3)} mm, max so far ${fmt.mm(run.max_e_ee, 3)} mm`;
    if (!app.run || app.run.id !== run.id) attachRun(run.id, { live: true });
  } else {
    $('st-run').textContent = s.last_stop_reason ? `none · last: ${s.last_stop_reason}` : 'none';
    $('st-run').title = '';
    wrap.hidden = true;
    $('st-eee').textContent = '–';
  }
  // API.md names lateness_p50/p99 and samples; a server may report the latest lateness and ticks.
  const l = s.loop || {};
  const p99 = Number.isFinite(l.lateness_p99);
  const late = p99 ? l.lateness_p99 : l.lateness;
  $('st-loop').textContent = l.period
    ? `${fmt.ms(l.period, 0)} ms · late ${p99 ? 'p99 ' : ''}${fmt.ms(late, 2)} ms · ${l.missed_deadlines ?? 0} missed`
    : '–';
  const parts = [];
  if (Number.isFinite(l.lateness_p50)) parts.push(`lateness p50 ${fmt.ms(l.lateness_p50, 3)} ms`);
  if (Number.isFinite(l.lateness_max)) parts.push(`lateness max ${fmt.ms(l.lateness_max, 3)} ms`);
  if (Number.isFinite(l.step_time_p50)) parts.push(`step time p50 ${fmt.ms(l.step_time_p50, 3)} ms`);
  if (Number.isFinite(l.step_time_max)) parts.push(`step time max ${fmt.ms(l.step_time_max, 3)} ms`);
  const ticks = l.samples ?? l.ticks;
  if (Number.isFinite(ticks)) parts.push(`${ticks} ticks`);
  if (l.dropped_samples) parts.push(`${l.dropped_samples} samples dropped`);
  $('st-loop').title = parts.join('; ');
  const faults = s.faults || [];
  $('st-faults').textContent = faults.length ? faults.join('; ') : 'none';
  $('st-faults-wrap').dataset.level = faults.length ? 'error' : 'ok';
  $('clear-fault').hidden = !(faults.length && isOperator());
  renderBackend(s.backend, l);
  renderFeedbackChoices(s.backend);
  if (app.camera) app.camera.update(s);
  updateControls();
}

// Camera feedback closes the loop through the synthetic camera rendering a simulated plant (the
// simulated or the emulated backend: status backend.camera_feedback); elsewhere the server refuses
// it, so vision and fused are not offered.
function renderFeedbackChoices(b) {
  const sim = !b || (b.camera_feedback ?? b.kind === 'sim');
  const select = $('run-feedback');
  for (const o of select.options) {
    if (o.value === 'encoder') continue;
    o.disabled = !sim;
    o.title = sim ? '' : `Camera feedback needs a simulated plant to render (sim or emulated; this server drives ${b.kind})`;
  }
  if (!sim && select.value !== 'encoder') select.value = 'encoder';
  select.dataset.camera = sim ? 'offered' : 'hardware';
}

// The backend in words, the cycle's CAN I/O share, and each PowerCube module's state bits with
// reset and home for operators (between runs).
function renderBackend(b, l) {
  const el = $('st-backend');
  if (!b) { el.textContent = '–'; return; }
  const io = Number.isFinite(l.io_time) && l.io_time > 0 && l.period
    ? ` · I/O ${fmt.ms(l.io_time, 2)} ms, ${Math.round((100 * l.io_time) / l.period)} % of the cycle` : '';
  el.textContent = `${b.kind}${io}`;
  el.title = b.description || '';
  const box = $('st-modules');
  const mods = b.modules || [];
  box.hidden = mods.length === 0;
  const key = JSON.stringify([mods, isOperator(), Boolean(app.status && app.status.run)]);
  if (box.dataset.key === key) return;
  box.dataset.key = key;
  box.replaceChildren();
  for (const m of mods) {
    const item = document.createElement('span');
    item.className = 'module';
    item.dataset.module = String(m.id);
    item.dataset.level = m.error ? 'error' : 'ok';
    const name = document.createElement('span');
    name.className = 'k';
    name.textContent = `module ${m.id}`;
    const words = document.createElement('b');
    words.className = 'module-state';
    words.textContent = m.state_text || 'state unknown';
    words.title = `state word ${m.state || '?'}; last ack: ${m.short_state_text}`;
    item.append(name, words);
    if (isOperator()) {
      for (const [action, label] of [['reset', 'Reset'], ['home', 'Home']]) {
        const btn = document.createElement('button');
        btn.className = `small secondary module-${action}`;
        btn.textContent = label;
        btn.disabled = Boolean(app.status && app.status.run);
        btn.title = btn.disabled ? 'Modules are reset or homed between runs' : `${label} module ${m.id} (it ends halted, on its brakes)`;
        btn.addEventListener('click', () => moduleCommand(m.id, action, btn));
        item.append(btn);
      }
    }
    box.append(item);
  }
}

async function moduleCommand(id, action, btn) {
  btn.disabled = true;
  try {
    await app.api.post(`/api/modules/${id}/${action}`);
    toast(`Module ${id}: ${action === 'reset' ? 'reset' : 'homed'} (halted, brakes on)`, 'info');
  } catch (e) {
    toast(`Module ${id} could not be ${action === 'reset' ? 'reset' : 'homed'}: ${e.message}`);
  } finally {
    btn.disabled = false;
    refreshStatus();
  }
}

function setMode(mode) {
  const el = $('st-mode');
  el.textContent = mode || '–';
  el.dataset.level = MODE_LEVEL[mode] || '';
}

function onState(d) {
  app.stateSeen = true;
  ws.setState(d.q, d.tool);
  setMode(d.mode);
  if (app.status && app.status.robot) app.status.robot.mode = d.mode;
  if (d.run_id && (!app.run || app.run.id !== d.run_id)) attachRun(d.run_id, { live: true });
}

$('clear-fault').addEventListener('click', async () => {
  try {
    await app.api.post('/api/robot/clear-fault');
    refreshStatus();
  } catch (e) {
    toast(`The fault could not be cleared: ${e.message}`);
  }
});

// ---------------------------------------------------------------------------------------------
// Workspace

const ws = new Workspace($('workspace'), {
  onPick: (p) => {
    if (app.mode !== 'p2p') {
      if (!app.upload) toast('Switch to "Point to point" to pick start and goal here, or drop an SVG drawing.', 'info', 3500);
      return;
    }
    const key = app.pickNext;
    app.picks[key] = p;
    $(`${key}-x`).value = p[0].toFixed(3);
    $(`${key}-y`).value = p[1].toFixed(3);
    app.pickNext = key === 'from' ? 'to' : 'from';
    showPaths();
    updateControls();
  },
  onCursor: (p) => {
    $('ws-cursor').textContent = p ? `x ${p[0].toFixed(3)} m  y ${p[1].toFixed(3)} m` : '';
  },
});

function showPaths() {
  const paths = [];
  const detail = app.plan && app.plan.detail;
  const req = (detail && detail.request) || {};
  // A fresh upload is previewed until it is planned; otherwise the plan's tool path is shown.
  const previewUpload = app.mode === 'drawing' && app.upload && req.path_id !== app.upload.id;
  if (previewUpload) {
    app.upload.candidates.forEach((c, i) => {
      if (i === app.candidate) return;
      paths.push({ points: c.points, color: 'rgba(148,163,184,0.6)', width: 1.5, dashed: true });
    });
    const c = app.upload.candidates[app.candidate];
    if (c) paths.push({ points: c.points, color: c.in_reach ? COLORS.path : COLORS.pathOut, width: 3 });
  } else if (detail && Array.isArray(detail.tool_path)) {
    paths.push({ points: detail.tool_path, color: COLORS.path, width: 3 });
  }
  ws.setPaths(paths);
  ws.setClearance(previewUpload ? null : clearanceMarker(detail));
  ws.fit();
  ws.setPicks(app.mode === 'p2p' ? app.picks : { from: null, to: null });
}

/// The plan's closest approach to an obstacle as a workspace marker (summary.clearance), or null.
function clearanceMarker(detail) {
  const c = detail && detail.status === 'done' && detail.summary && detail.summary.clearance;
  if (!c || !Array.isArray(c.arm_point) || !Array.isArray(c.obstacle_point)) return null;
  return {
    arm: c.arm_point.slice(0, 2),
    obstacle: c.obstacle_point.slice(0, 2),
    label: `min clearance ${fmt.mm(c.min, 1)} mm (${c.part}, '${c.obstacle}', t = ${fmt.secs(c.t)})`,
  };
}

/// Makes a finished plan the current one (restored on load, or the plan of the run on screen);
/// the path panel follows its kind unless the operator is busy with a new upload.
function adoptPlan(d) {
  app.plan = { id: d.id, status: d.status, progress: 1, detail: d };
  const req = d.request || {};
  if (Array.isArray(req.from) && Array.isArray(req.to)) {
    if (!app.upload) {
      setMode2('p2p');
      app.picks = { from: req.from, to: req.to };
      ['from', 'to'].forEach((k) => {
        $(`${k}-x`).value = req[k][0];
        $(`${k}-y`).value = req[k][1];
      });
    }
  } else if (req.path_id && !app.upload) {
    setMode2('drawing');
  }
  renderPlan();
}

// Drag and drop on the workspace.
const wrap = $('workspace-wrap');
let dragDepth = 0;
wrap.addEventListener('dragenter', (e) => {
  e.preventDefault();
  dragDepth++;
  $('drop-overlay').hidden = false;
  $('drop-overlay').textContent = isOperator() ? 'Drop the SVG drawing to upload it' : 'Viewers cannot upload drawings';
});
wrap.addEventListener('dragleave', () => {
  dragDepth = Math.max(0, dragDepth - 1);
  if (!dragDepth) $('drop-overlay').hidden = true;
});
wrap.addEventListener('drop', (e) => {
  e.preventDefault();
  dragDepth = 0;
  $('drop-overlay').hidden = true;
  const f = e.dataTransfer && e.dataTransfer.files && e.dataTransfer.files[0];
  if (f) uploadFile(f);
});

// ---------------------------------------------------------------------------------------------
// Path: upload, candidates, template, point to point

for (const b of document.querySelectorAll('#path-card .tab')) {
  b.addEventListener('click', () => setMode2(b.dataset.mode));
}

function setMode2(mode) {
  app.mode = mode;
  for (const b of document.querySelectorAll('#path-card .tab')) b.classList.toggle('active', b.dataset.mode === mode);
  $('drawing-pane').hidden = mode !== 'drawing';
  $('p2p-pane').hidden = mode !== 'p2p';
  for (const el of document.querySelectorAll('.drawing-only')) el.hidden = mode !== 'drawing';
  if (mode === 'p2p' && $('plan-timing').value === 'time_scale') $('plan-timing').value = 'fastest';
  updateTimingField();
  showPaths();
  updateControls();
}

$('file-input').addEventListener('change', (e) => {
  const f = e.target.files && e.target.files[0];
  if (f) uploadFile(f);
  e.target.value = '';
});

async function uploadFile(file) {
  const errEl = $('upload-error');
  if (!isOperator()) {
    showError(errEl, 'Viewers cannot upload drawings: open the operator link printed by armop serve.');
    return;
  }
  if (!/\.svg$/i.test(file.name) && file.type !== 'image/svg+xml') {
    showError(errEl, `"${file.name}" is not an SVG drawing. Save the path from Inkscape as Plain or Inkscape SVG (the template is a good start).`);
    return;
  }
  setMode2('drawing');
  showError(errEl, '');
  $('file-label').classList.add('busy');
  try {
    const res = await app.api.json('POST', `/api/paths?name=${encodeURIComponent(file.name)}`, {
      body: file, contentType: 'image/svg+xml',
    });
    app.upload = res;
    app.upload.name = res.name || file.name;
    const inReach = res.candidates.findIndex((c) => c.in_reach);
    app.candidate = inReach >= 0 ? inReach : 0;
    app.plan = null;
    renderPlan();
    renderUpload();
  } catch (e) {
    const what = e.status === 413 ? `"${file.name}" is too large for the server`
      : e.status === 400 ? `"${file.name}" could not be read` : `The upload of "${file.name}" failed`;
    const fix = e.status === 400
      ? ' Check that the file holds one path (an SVG path, line or polyline) and is saved from Inkscape; the template shows the reachable area.'
      : '';
    showError(errEl, `${what}: ${e.message}.${fix}`.replace(/\.\./g, '.'));
  } finally {
    $('file-label').classList.remove('busy');
  }
}

function renderUpload() {
  const u = app.upload;
  $('upload-info').hidden = !u;
  if (!u) return;
  $('upload-name').textContent = u.name;
  const sel = $('candidate-select');
  sel.textContent = '';
  u.candidates.forEach((c, i) => {
    const label = `${c.label || c.id} · ${(c.length * 1e3).toFixed(0)} mm${c.in_reach ? '' : ' · out of reach'}`;
    sel.append(h('option', { value: String(i), selected: i === app.candidate }, label));
  });
  sel.disabled = !isOperator() || u.candidates.length < 2;
  updateCandidateWarn();
  showPaths();
  updateControls();
}

function updateCandidateWarn() {
  const c = app.upload && app.upload.candidates[app.candidate];
  const w = $('candidate-warn');
  if (!app.upload) { w.hidden = true; return; }
  if (!app.upload.candidates.length) {
    w.textContent = 'The drawing holds no path to follow. Draw one path on the "draw here" layer of the template.';
    w.hidden = false;
  } else if (c && !c.in_reach) {
    w.textContent = 'This path leaves the reachable workspace (red): planning will fail. Pick another candidate or move the path inside the blue region.';
    w.hidden = false;
  } else {
    w.hidden = true;
  }
}

$('candidate-select').addEventListener('change', (e) => {
  app.candidate = Number(e.target.value);
  app.plan = null;
  renderPlan();
  updateCandidateWarn();
  showPaths();
  updateControls();
});

$('template-btn').addEventListener('click', async () => {
  try {
    await app.api.download('/api/scene/template.svg', `armop-template-${(app.scene && app.scene.name) || 'scene'}.svg`);
  } catch (e) {
    showError($('upload-error'), `The template could not be downloaded: ${e.message}`);
  }
});

for (const id of ['from-x', 'from-y', 'to-x', 'to-y']) {
  $(id).addEventListener('input', () => {
    const read = (k) => {
      const x = parseFloat($(`${k}-x`).value), y = parseFloat($(`${k}-y`).value);
      return Number.isFinite(x) && Number.isFinite(y) ? [x, y] : null;
    };
    app.picks = { from: read('from'), to: read('to') };
    showPaths();
    updateControls();
  });
}

$('swap-p2p').addEventListener('click', () => {
  app.picks = { from: app.picks.to, to: app.picks.from };
  for (const k of ['from', 'to']) {
    const p = app.picks[k];
    $(`${k}-x`).value = p ? p[0].toFixed(3) : '';
    $(`${k}-y`).value = p ? p[1].toFixed(3) : '';
  }
  showPaths();
  updateControls();
});

$('from-arm').addEventListener('click', () => {
  const tool = (app.status && app.status.robot && app.status.robot.tool) || ws.tool;
  if (!tool) return;
  app.picks.from = tool.slice();
  $('from-x').value = tool[0].toFixed(3);
  $('from-y').value = tool[1].toFixed(3);
  app.pickNext = 'to';
  showPaths();
  updateControls();
});

// ---------------------------------------------------------------------------------------------
// Plan

$('plan-timing').addEventListener('change', updateTimingField);
$('plan-elbow').addEventListener('change', (e) => {
  ws.setElbow(e.target.value);
  $('ws-elbow').textContent = e.target.value;
});

function updateTimingField() {
  const v = $('plan-timing').value;
  $('plan-timing-field').hidden = v === 'fastest';
  $('plan-timing-label').textContent = v === 'duration' ? 'Duration [s]' : 'Time scale ×';
  if (v === 'time_scale' && !$('plan-timing-value').value) $('plan-timing-value').value = '1.5';
  if (v === 'duration' && !$('plan-timing-value').value) $('plan-timing-value').value = '10';
}

const FIELD_INPUT = {
  tolerance_mm: 'plan-tol', duration: 'plan-timing-value', time_scale: 'plan-timing-value',
  elbow: 'plan-elbow', from: 'from-x', to: 'to-x', candidate: 'candidate-select',
  planner: 'plan-planner', auto: 'plan-auto',
  dt: 'run-dt', horizon: 'run-horizon', controller: 'run-controller', prediction: 'run-prediction',
  feedback: 'run-feedback',
};

function markField(field) {
  for (const el of document.querySelectorAll('.invalid')) el.classList.remove('invalid');
  const id = FIELD_INPUT[field];
  if (id) $(id).classList.add('invalid');
}

$('plan-btn').addEventListener('click', async () => {
  const body = {};
  const timing = $('plan-timing').value;
  const tv = parseFloat($('plan-timing-value').value);
  if (timing !== 'fastest') {
    if (!(tv > 0)) {
      showError($('plan-error'), `${timing === 'duration' ? 'The duration' : 'The time scale'} must be a positive number.`);
      markField(timing);
      return;
    }
    body[timing] = tv;
  }
  if (app.mode === 'p2p') {
    if (!app.picks.from || !app.picks.to) {
      showError($('plan-error'), 'Pick a start and a goal: click the workspace twice or type both points.');
      return;
    }
    body.from = app.picks.from;
    body.to = app.picks.to;
    if ($('plan-auto').checked) {
      body.auto = true;
      body.planner = $('plan-planner').value;
    }
  } else {
    if (!app.upload) {
      showError($('plan-error'), 'Upload a drawing first (or switch to point to point).');
      return;
    }
    body.path_id = app.upload.id;
    const c = app.upload.candidates[app.candidate];
    if (c) body.candidate = c.id;
    body.elbow = $('plan-elbow').value;
    const tol = parseFloat($('plan-tol').value);
    if (Number.isFinite(tol)) body.tolerance_mm = tol;
  }
  showError($('plan-error'), '');
  markField('');
  try {
    const res = await app.api.post('/api/plans', body);
    app.plan = { id: res.id, status: 'queued', progress: 0, detail: null };
    renderPlan();
    pollPlan();
  } catch (e) {
    showError($('plan-error'), `Planning was refused: ${e.message}`);
    markField(e.field);
  }
});

$('plan-cancel').addEventListener('click', async () => {
  if (!app.plan) return;
  try {
    await app.api.post(`/api/plans/${encodeURIComponent(app.plan.id)}/cancel`);
  } catch (e) {
    showError($('plan-error'), `Could not cancel: ${e.message}`);
  }
});

const isTerminal = (st) => st === 'done' || st === 'failed' || st === 'cancelled';

function onPlanEvent(d) {
  if (!app.plan || d.id !== app.plan.id) return;
  app.plan.status = d.status;
  if (Number.isFinite(d.progress)) app.plan.progress = d.progress;
  if (isTerminal(d.status)) pollPlan();
  else renderPlan();
}

/// Reads the plan until it is finished (the events carry progress; this is the safety net).
async function pollPlan() {
  clearTimeout(app.planPoll);
  const plan = app.plan;
  if (!plan) return;
  try {
    const d = await app.api.get(`/api/plans/${encodeURIComponent(plan.id)}`);
    if (app.plan !== plan) return;
    plan.status = d.status;
    if (Number.isFinite(d.progress)) plan.progress = d.progress;
    if (isTerminal(d.status)) plan.detail = d;
    renderPlan();
  } catch (e) {
    if (app.plan === plan) showError($('plan-error'), `Could not read the plan: ${e.message}`);
  }
  if (app.plan === plan && !isTerminal(plan.status)) app.planPoll = setTimeout(pollPlan, 700);
}

async function restoreLatestPlan() {
  try {
    const plans = await app.api.get('/api/plans');
    const done = plans.filter((p) => p.status === 'done').sort((a, b) => (b.created_ms || 0) - (a.created_ms || 0));
    if (!done.length || app.plan) return;
    const d = await app.api.get(`/api/plans/${encodeURIComponent(done[0].id)}`);
    if (!app.plan) adoptPlan(d);
  } catch (e) {
    // No plan to restore: the panel stays empty.
  }
}

function renderPlan() {
  const p = app.plan;
  const running = p && !isTerminal(p.status);
  $('plan-progress-wrap').hidden = !running;
  $('plan-cancel').hidden = !running;
  $('plan-status').hidden = !p;
  if (p) {
    $('plan-progress').style.width = `${Math.round((p.progress || 0) * 100)}%`;
    const words = { queued: 'queued…', running: `planning… ${Math.round((p.progress || 0) * 100)} %`,
      done: 'planned', failed: 'planning failed', cancelled: 'cancelled' };
    $('plan-status').textContent = `${words[p.status] || p.status} · ${fmt.short(p.id)}`;
  }
  const d = p && p.detail;
  if (d && d.status === 'failed') {
    const err = d.error || {};
    showError($('plan-error'), `Planning failed: ${err.error || 'no reason given'}${planAdvice(err)}`);
    markField(err.field);
  } else if (d && d.status === 'cancelled') {
    showError($('plan-error'), 'Planning was cancelled.');
  } else if (p) {
    showError($('plan-error'), '');
  }
  const sum = d && d.status === 'done' ? d.summary : null;
  $('plan-summary').hidden = !sum;
  if (sum) renderSummary(sum, d);
  showPaths();
  updateControls();
}

function planAdvice(err) {
  if (err.field === 'trajectory') return '. Tick "avoid obstacles" to plan around it.';
  if (err.field === 'time') return '. Try another planner, or move the start or the goal.';
  if (err.kind === 'infeasible') return '. Try the other elbow branch, a looser tolerance, a longer duration, or move the path inside the reachable region.';
  if (err.kind === 'invalid_input') return '. Correct the highlighted field and plan again.';
  return '';
}

/// Length of a polyline of [x, y] points (world metres or radians).
function polylineLength(points) {
  let len = 0;
  for (let i = 1; i < (points || []).length; ++i) {
    len += Math.hypot(points[i][0] - points[i - 1][0], points[i][1] - points[i - 1][1]);
  }
  return len;
}

function renderSummary(s, detail) {
  const dl = $('plan-figures');
  dl.textContent = '';
  const add = (k, v, title) => dl.append(h('div', { title }, h('dt', {}, k), h('dd', {}, v)));
  add('duration', fmt.secs(s.duration));
  // The drawing's length and the deviation from it exist for drawn paths only; a move between
  // two points (auto-planned or not) shows how far the tool travels instead.
  const drawn = !!(detail && detail.request && detail.request.path_id);
  if (drawn) {
    if (Number.isFinite(s.path_length)) add('path length', `${fmt.mm(s.path_length, 0)} mm`);
    if (Number.isFinite(s.max_path_deviation)) add('max deviation', `${fmt.mm(s.max_path_deviation, 2)} mm`, 'largest distance of the planned tool path from the drawing');
  } else if (detail && Array.isArray(detail.tool_path)) {
    add('tool travel', `${fmt.mm(polylineLength(detail.tool_path), 0)} mm`, 'length of the planned tool path');
  }
  if (s.auto && Array.isArray(s.auto.joint_waypoints)) {
    const deg = polylineLength(s.auto.joint_waypoints) * 180 / Math.PI;
    add('joint path', `${deg.toFixed(0)}° through ${s.auto.joint_waypoints.length} waypoints`,
      `length of the planned joint-space polyline (${s.auto.path_vertices} vertices from the planner, ${s.auto.recheck_rounds} re-check rounds); its corners are rounded when timed`);
  }
  add('min |det J|', Number.isFinite(s.min_manipulability) ? `${s.min_manipulability.toFixed(4)} m²` : '–',
    'smallest manipulability along the path: near 0 the arm is close to a singular (stretched or folded) pose');
  if (s.clearance) {
    add('min clearance', `${fmt.mm(s.clearance.min, 1)} mm`,
      `at t = ${fmt.secs(s.clearance.t)}: ${s.clearance.part} near '${s.clearance.obstacle}' (margin ${fmt.mm(s.clearance.margin, 0)} mm)`);
  }
  if (s.auto) add('planner', `${s.auto.planner}, ${(s.auto.planning_time * 1e3).toFixed(0)} ms`, 'OMPL planner and its planning time');
  add('waypoints / samples', `${s.waypoints ?? '–'} / ${s.samples ?? '–'}`);
  add('over current limit', `${s.samples_over_current_limit ?? 0} samples`, 'feed-forward samples beyond the motor current limit');
  const lim = $('plan-limits');
  lim.textContent = '';
  lim.append(h('div', { class: 'limits-title' }, 'limits used (peak / limit)'));
  for (const [name, arr] of [['q̇', s.qd_ratio], ['q̈', s.qdd_ratio], ['u', s.u_ratio]]) {
    if (!Array.isArray(arr)) continue;
    arr.forEach((r, j) => {
      const bar = h('span', { class: 'bar-fill' });
      bar.style.width = `${Math.min(100, Math.max(0, r * 100))}%`;
      if (r > 1) bar.classList.add('over');
      else if (r > 0.9) bar.classList.add('near');
      lim.append(h('div', { class: 'limit-row' }, h('span', { class: 'k' }, `${name}${j + 1}`),
        h('span', { class: 'bar' }, bar), h('span', { class: 'v' }, fmt.pct(r))));
    });
  }
  $('plan-text').textContent = s.text || '';
}

$('plan-csv').addEventListener('click', () => {
  if (!app.plan) return;
  app.api.download(`/api/plans/${encodeURIComponent(app.plan.id)}/trajectory.csv`, `${app.plan.id}-trajectory.csv`)
    .catch((e) => showError($('plan-error'), `Download failed: ${e.message}`));
});

// ---------------------------------------------------------------------------------------------
// Run

$('run-controller').addEventListener('change', updateRunFields);

function updateRunFields() {
  const mpc = $('run-controller').value === 'mpc';
  for (const el of document.querySelectorAll('.mpc-only')) el.hidden = !mpc;
}

$('start-btn').addEventListener('click', async () => {
  if (!app.plan || app.plan.status !== 'done') return;
  const body = { plan_id: app.plan.id, controller: $('run-controller').value, feedback: $('run-feedback').value };
  const dtMs = parseFloat($('run-dt').value);
  if (!(dtMs > 0)) {
    showError($('run-error'), 'The period dt must be a positive number of milliseconds.');
    markField('dt');
    return;
  }
  body.dt = dtMs / 1e3;
  if (body.controller === 'mpc') {
    body.prediction = $('run-prediction').value;
    const n = parseInt($('run-horizon').value, 10);
    if (!(n > 0)) {
      showError($('run-error'), 'The horizon N must be a positive whole number.');
      markField('horizon');
      return;
    }
    body.horizon = n;
  }
  showError($('run-error'), '');
  markField('');
  $('start-btn').disabled = true;
  try {
    const res = await app.api.post('/api/runs', body);
    attachRun(res.id, { live: true });
    setView('live');
    refreshStatus();
  } catch (e) {
    const why = e.status === 409 ? ' (wait for the current run to end, or clear the fault)' : '';
    showError($('run-error'), `The run did not start: ${e.message}${why}`);
    markField(e.field);
  }
  updateControls();
});

function updateControls() {
  const op = isOperator();
  const running = !!(app.status && app.status.run);
  const mode = app.status && app.status.robot && app.status.robot.mode;
  const planBusy = app.plan && !isTerminal(app.plan.status);
  const planReady = app.mode === 'p2p' ? !!(app.picks.from && app.picks.to) : !!(app.upload && app.upload.candidates.length);

  const plan = $('plan-btn');
  plan.disabled = !op || !planReady || planBusy;
  plan.title = !op ? VIEWER_TIP : !planReady
    ? (app.mode === 'p2p' ? 'Pick a start and a goal first' : 'Upload a drawing first') : 'Plan the joint trajectory';

  const st = $('start-btn');
  let why = '';
  if (!op) why = VIEWER_TIP;
  else if (running) why = 'A run is in progress: wait for it to end or press Stop';
  else if (mode === 'fault') why = 'The robot reports a fault: clear it first';
  else if (!app.plan || app.plan.status !== 'done') why = 'Plan a path first';
  st.disabled = !!why;
  st.title = why || 'Start the run on the robot';
  $('start-hint').textContent = why && op ? why : (app.plan && app.plan.status === 'done' && !why ? `Ready: plan ${fmt.short(app.plan.id)}` : '');

  for (const el of document.querySelectorAll('#sidebar input, #sidebar select, #sidebar .op')) {
    if (op) continue;
    el.disabled = true;
    el.title = VIEWER_TIP;
  }
  $('file-label').classList.toggle('disabled', !op);
  $('file-label').title = op ? 'Choose an SVG drawing' : VIEWER_TIP;
  $('file-input').disabled = !op;
}

// ---------------------------------------------------------------------------------------------
// Run data: samples by k, plots and the tool trace

const plots = new LivePlots({
  q: $('plot-q'), qd: $('plot-qd'), u: $('plot-u'), e: $('plot-e'), timing: $('plot-timing'),
}, $('plot-note'));

async function attachRun(id, { live }) {
  if (app.run && app.run.id === id) {
    app.run.live = app.run.live || live;
    return;
  }
  const samples = new RunSamples(id);
  const run = { id, samples, live, traced: 0 };
  app.run = run;
  ws.setTrace([]);
  $('plot-run').textContent = `${fmt.short(id)}${live ? ' · live' : ' · last run'}`;
  const dt = (app.scene && app.scene.control && app.scene.control.dt) || 0.02;
  const uMax = app.scene && app.scene.robot && app.scene.robot.u_max;
  plots.setRun(samples, { duration: 0, dt, uMax });
  try {
    const rec = await app.api.get(`/api/runs/${encodeURIComponent(id)}`);
    if (app.run !== run) return;
    run.record = rec;
    run.planId = rec.plan_id;
    const settingsDt = rec.settings && rec.settings.dt;
    if (settingsDt) plots.dt = settingsDt;
    let duration = app.status && app.status.run && app.status.run.id === id ? app.status.run.duration : 0;
    if (rec.plan_id) {
      const p = app.plan && app.plan.id === rec.plan_id && app.plan.detail
        ? app.plan.detail : await app.api.get(`/api/plans/${encodeURIComponent(rec.plan_id)}`);
      if (app.run !== run) return;
      if (p && p.summary) duration = Math.max(duration || 0, p.summary.duration || 0);
      run.toolPath = p && p.tool_path;
      // Show the path this run follows.
      if (p && p.status === 'done' && (!app.plan || app.plan.id !== p.id)) adoptPlan(p);
    }
    if (duration > 0) plots.xRange[1] = Math.max(plots.xRange[1], duration);
    plots.dirty = true;
  } catch (e) {
    if (e.status === 404) return;
  }
  await fillGap(false);
}

function onSamples(d) {
  if (!d.run_id) return;
  if (!app.run || app.run.id !== d.run_id) attachRun(d.run_id, { live: true });
  if (app.run.id !== d.run_id) return;
  ingest(d.from, d.columns, d.rows);
  if (app.run.samples.gap() >= 0) fillGap(false);
}

function ingest(from, columns, rows) {
  const run = app.run;
  if (run.samples.add(from, columns, rows)) {
    plots.consume();
    traceFromSamples(run);
  }
}

/// The actual tool trace from the measured angles of every sample (so a page opened mid-run shows
/// the whole trace, not only what arrived live).
function traceFromSamples(run) {
  const s = run.samples;
  const i1 = s.col('q1'), i2 = s.col('q2');
  if (i1 === undefined || !app.scene) return;
  for (let k = run.traced; k < s.contiguous; k++) {
    const r = s.rows[k];
    ws.addTrace(ws.joints([r[i1], r[i2]]).tool);
  }
  run.traced = s.contiguous;
}

/// Fetches what the stream did not deliver (page opened mid-run, a dropped connection).
async function fillGap(force) {
  const run = app.run;
  if (!run || app.fetchingGap) return;
  const gap = run.samples.gap();
  if (!force && run.samples.contiguous > 0 && gap < 0) return;
  app.fetchingGap = true;
  try {
    const from = gap >= 0 ? gap : run.samples.contiguous;
    await fetchAllSamples(app.api, run.id, run.samples, from);
    if (app.run === run) {
      plots.consume();
      traceFromSamples(run);
    }
  } catch (e) {
    // The next batch or reconnection tries again.
  } finally {
    app.fetchingGap = false;
  }
}

function onRunEvent(d) {
  if (d.event === 'started') {
    attachRun(d.id, { live: true });
    toast(`Run ${fmt.short(d.id)} started`, 'info', 2500);
  } else if (d.event === 'trajectory') {
    toast('Approach done: following the path', 'info', 2500);
  } else if (d.event === 'ended') {
    const m = d.metrics || {};
    const words = d.outcome === 'completed'
      ? `Run ${fmt.short(d.id)} completed: max error ${fmt.mm(m.max_e_ee)} mm, rms ${fmt.mm(m.rms_e_ee)} mm`
      : `Run ${fmt.short(d.id)} ${d.outcome}${d.stop_reason ? `: ${d.stop_reason}` : ''}`;
    toast(words, d.outcome === 'completed' || d.outcome === 'stopped' ? 'info' : 'error', 6000);
    if (app.run && app.run.id === d.id) {
      app.run.live = false;
      $('plot-run').textContent = `${fmt.short(d.id)} · ${d.outcome}`;
      fillGap(true);
    }
    if (app.history) app.history.refresh();
  }
  refreshStatus();
}

// ---------------------------------------------------------------------------------------------
// Views

for (const b of document.querySelectorAll('.main-tabs .tab')) b.addEventListener('click', () => setView(b.dataset.view));

function setView(view) {
  for (const b of document.querySelectorAll('.main-tabs .tab')) b.classList.toggle('active', b.dataset.view === view);
  $('live-view').hidden = view !== 'live';
  $('history-view').hidden = view !== 'history';
  document.body.classList.toggle('history-view', view === 'history');
  if (view === 'history' && app.history) app.history.refresh();
  if (view === 'live') requestAnimationFrame(() => { ws.resize(); plots.resize(); });
}

boot();
