// The plan panel: timing, elbow, tolerance and obstacle avoidance, POST /api/plans, its progress,
// the summary with the limits used, and the trajectory CSV. It owns the current plan; the path
// panel, the run panel and the live view read it through `current`.

import { $, h, showError, fmt } from './dom.js';
import { VIEWER_TIP } from './session.js';
import { markField } from './fields.js';

export const isTerminal = (st) => st === 'done' || st === 'failed' || st === 'cancelled';

export class PlanPanel {
  #plan = null;               // {id, status, progress, detail}
  #poll = null;

  /// deps: {session, ws, path (the PathPanel), onChange() (the controls may need updating)}
  constructor({ session, ws, path, onChange }) {
    this.session = session;
    this.ws = ws;
    this.path = path;
    this.onChange = onChange;
    $('plan-timing').addEventListener('change', () => this.updateTimingField());
    $('plan-elbow').addEventListener('change', (e) => {
      ws.setElbow(e.target.value);
      $('ws-elbow').textContent = e.target.value;
    });
    $('plan-btn').addEventListener('click', () => this.submit());
    $('plan-cancel').addEventListener('click', async () => {
      if (!this.#plan) return;
      try {
        await this.session.api.post(`/api/plans/${encodeURIComponent(this.#plan.id)}/cancel`);
      } catch (e) {
        showError($('plan-error'), `Could not cancel: ${e.message}`);
      }
    });
    $('plan-csv').addEventListener('click', () => {
      const plan = this.#plan;
      if (!plan) return;
      this.session.api.download(`/api/plans/${encodeURIComponent(plan.id)}/trajectory.csv`, `${plan.id}-trajectory.csv`)
        .catch((e) => showError($('plan-error'), `Download failed: ${e.message}`));
    });
  }

  get current() { return this.#plan; }

  applyScene(scene) {
    const r = scene.robot;
    $('plan-elbow').value = r.elbow || 'up';
    $('ws-elbow').textContent = r.elbow || 'up';
    $('plan-tol').value = ((scene.planning && scene.planning.tolerance) || 0.001) * 1e3;
    $('plan-auto').checked = (scene.obstacles || []).length > 0;
  }

  /// The time scale is offered for drawings only (its option hides in point to point), so it must
  /// not stay chosen out of sight.
  followMode(mode) {
    if (mode === 'p2p' && $('plan-timing').value === 'time_scale') $('plan-timing').value = 'fastest';
    this.updateTimingField();
  }

  updateTimingField() {
    const v = $('plan-timing').value;
    $('plan-timing-field').hidden = v === 'fastest';
    $('plan-timing-label').textContent = v === 'duration' ? 'Duration [s]' : 'Time scale ×';
    if (v === 'time_scale' && !$('plan-timing-value').value) $('plan-timing-value').value = '1.5';
    if (v === 'duration' && !$('plan-timing-value').value) $('plan-timing-value').value = '10';
  }

  /// The path source changed under the plan, so the plan no longer describes it.
  clear() {
    this.#plan = null;
    this.render();
  }

  /// Makes a finished plan the current one (restored on load, or the plan of the run on screen);
  /// the path panel follows its kind unless the operator is busy with a new upload.
  adopt(d) {
    this.#plan = { id: d.id, status: d.status, progress: 1, detail: d };
    this.path.follow(d.request || {});
    this.render();
  }

  async submit() {
    const path = this.path;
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
    if (path.mode === 'p2p') {
      const picks = path.picks;
      if (!picks.from || !picks.to) {
        showError($('plan-error'), 'Pick a start and a goal: click the workspace twice or type both points.');
        return;
      }
      body.from = picks.from;
      body.to = picks.to;
      if ($('plan-auto').checked) {
        body.auto = true;
        body.planner = $('plan-planner').value;
      }
    } else {
      if (!path.upload) {
        showError($('plan-error'), 'Upload a drawing first (or switch to point to point).');
        return;
      }
      body.path_id = path.upload.id;
      const c = path.selected;
      if (c) body.candidate = c.id;
      body.elbow = $('plan-elbow').value;
      const tol = parseFloat($('plan-tol').value);
      if (Number.isFinite(tol)) body.tolerance_mm = tol;
    }
    showError($('plan-error'), '');
    markField('');
    try {
      const res = await this.session.api.post('/api/plans', body);
      this.#plan = { id: res.id, status: 'queued', progress: 0, detail: null };
      this.render();
      this.poll();
    } catch (e) {
      showError($('plan-error'), `Planning was refused: ${e.message}`);
      markField(e.field);
    }
  }

  /// A plan event of the stream: progress of the current plan, or its end.
  onEvent(d) {
    const plan = this.#plan;
    if (!plan || d.id !== plan.id) return;
    plan.status = d.status;
    if (Number.isFinite(d.progress)) plan.progress = d.progress;
    if (isTerminal(d.status)) this.poll();
    else this.render();
  }

  /// After a reconnection: the events of an unfinished plan may have been missed.
  resume() {
    if (this.#plan && !isTerminal(this.#plan.status)) this.poll();
  }

  /// Reads the plan until it is finished (the events carry progress; this is the safety net).
  async poll() {
    clearTimeout(this.#poll);
    const plan = this.#plan;
    if (!plan) return;
    try {
      const d = await this.session.api.get(`/api/plans/${encodeURIComponent(plan.id)}`);
      if (this.#plan !== plan) return;
      plan.status = d.status;
      if (Number.isFinite(d.progress)) plan.progress = d.progress;
      if (isTerminal(d.status)) plan.detail = d;
      this.render();
    } catch (e) {
      if (this.#plan === plan) showError($('plan-error'), `Could not read the plan: ${e.message}`);
    }
    if (this.#plan === plan && !isTerminal(plan.status)) this.#poll = setTimeout(() => this.poll(), 700);
  }

  async restoreLatest() {
    const api = this.session.api;
    try {
      const plans = await api.get('/api/plans');
      const done = plans.filter((p) => p.status === 'done').sort((a, b) => (b.created_ms || 0) - (a.created_ms || 0));
      if (!done.length || this.#plan) return;
      const d = await api.get(`/api/plans/${encodeURIComponent(done[0].id)}`);
      if (!this.#plan) this.adopt(d);
    } catch (e) {
      // No plan to restore: the panel stays empty.
    }
  }

  /// The Plan button: there must be a source, and one plan at a time.
  updateButton(op) {
    const path = this.path;
    const planBusy = this.#plan && !isTerminal(this.#plan.status);
    const planReady = path.ready;
    const plan = $('plan-btn');
    plan.disabled = !op || !planReady || planBusy;
    plan.title = !op ? VIEWER_TIP : !planReady
      ? (path.mode === 'p2p' ? 'Pick a start and a goal first' : 'Upload a drawing first') : 'Plan the joint trajectory';
  }

  render() {
    const p = this.#plan;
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
    this.path.showPaths();
    this.onChange();
  }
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
