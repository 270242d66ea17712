// Run history (GET /api/runs): outcome and metrics, downloads, delete, and two runs compared.

import { $, h, showError, fmt, toast } from './dom.js';
import { RunSamples, comparePlots } from './plots.js';

const OUTCOME_WORDS = {
  running: 'running', completed: 'completed', stopped: 'stopped', faulted: 'faulted', aborted: 'aborted',
};

/// Fetches every sample of a run, page by page.
export async function fetchAllSamples(api, runId, store, from = 0) {
  const s = store || new RunSamples(runId);
  let k = from;
  for (;;) {
    const page = await api.get(`/api/runs/${encodeURIComponent(runId)}/samples?from=${k}&limit=5000`);
    if (!page.rows || page.rows.length === 0) break;
    s.add(page.from, page.columns, page.rows);
    k = page.from + page.rows.length;
    if (page.rows.length < 5000) break;
  }
  return s;
}

const DEG = 180 / Math.PI;

/// A run's feedback in a few words: "encoders", or "vision: 501 frames, 0 lost".
function feedbackWords(feedback, cam) {
  const f = feedback || 'encoder';
  if (f === 'encoder') return 'encoders';
  if (!cam) return f;
  return `${f}: ${cam.frames} frames, ${cam.lost} lost${cam.held ? `, ${cam.held} held` : ''}`;
}

/// The camera's figures of a run (metrics.camera) for a tooltip.
function cameraTitle(cam) {
  if (!cam) return '';
  const dev = cam.max_abs_deviation || [];
  const err = cam.max_abs_camera_error || [];
  return [`oldest frame read ${fmt.ms(cam.max_frame_age, 1)} ms after its exposure`,
    dev.length ? `vision vs encoders (eq. 35): max ${(dev[0] * DEG).toFixed(3)}° / ${(dev[1] * DEG).toFixed(3)}°` : '',
    err.length ? `camera vs truth: max ${(err[0] * DEG).toFixed(3)}° / ${(err[1] * DEG).toFixed(3)}°` : '',
    cam.last_lost_reason ? `last lost: ${cam.last_lost_reason}` : ''].filter(Boolean).join('\n');
}

export class History {
  constructor(api, ctx) {
    this.api = api;
    this.ctx = ctx;           // {isOperator(), onShowRun(run)}
    this.runs = [];
    this.selected = [];       // up to two run ids, in the order ticked
    this.plots = [];
    $('history-refresh').addEventListener('click', () => this.refresh());
  }

  async refresh() {
    try {
      this.runs = await this.api.get('/api/runs');
      showError($('history-error'), '');
    } catch (e) {
      showError($('history-error'), `Could not load the run history: ${e.message}`);
      return;
    }
    this.runs.sort((a, b) => (b.started_ms || 0) - (a.started_ms || 0));
    this.selected = this.selected.filter((id) => this.runs.some((r) => r.id === id));
    this.render();
  }

  render() {
    const body = $('history-table').querySelector('tbody');
    body.textContent = '';
    $('history-empty').hidden = this.runs.length > 0;
    $('history-count').textContent = this.runs.length ? String(this.runs.length) : '';
    const op = this.ctx.isOperator();
    for (const r of this.runs) {
      const m = r.metrics || {};
      const s = r.settings || {};
      const dur = r.ended_ms && r.started_ms ? (r.ended_ms - r.started_ms) / 1000 : NaN;
      const checked = this.selected.includes(r.id);
      const id = encodeURIComponent(r.id);
      const dl = (label, path, name) => h('button', {
        class: 'small link', title: `Download ${name}`,
        onclick: () => this.api.download(path, name).catch((e) => toast(`Download of ${name} failed: ${e.message}`)),
      }, label);
      const tr = h('tr', { dataset: { run: r.id }, class: checked ? 'selected' : '' },
        h('td', {}, h('input', {
          type: 'checkbox', checked, 'aria-label': `compare ${r.id}`,
          onchange: (e) => this.toggle(r.id, e.target.checked),
        })),
        h('td', { class: 'mono', title: `${r.id}\nplan ${r.plan_id || '–'}` }, fmt.short(r.id)),
        h('td', {}, fmt.time(r.started_ms)),
        h('td', { class: 'wrap' }, [s.controller || '–', s.prediction && s.controller === 'mpc' ? ` (${s.prediction})` : ''].join(''),
          h('span', { class: 'muted feedback', dataset: { feedback: s.feedback || 'encoder' }, title: cameraTitle(m.camera) },
            ` · ${feedbackWords(s.feedback, m.camera)}`)),
        h('td', { class: 'num' }, s.dt ? `${(s.dt * 1e3).toFixed(0)} ms` : '–'),
        h('td', {}, h('span', { class: `badge ${r.outcome}`, title: r.stop_reason || '' },
          OUTCOME_WORDS[r.outcome] || r.outcome || '–'),
        r.stop_reason ? h('span', { class: 'muted reason' }, r.stop_reason) : null),
        h('td', { class: 'num' }, fmt.secs(dur)),
        h('td', { class: 'num' }, fmt.mm(m.max_e_ee)),
        h('td', { class: 'num' }, fmt.mm(m.rms_e_ee)),
        h('td', { class: 'num' }, fmt.num(m.max_abs_u, 3)),
        h('td', { class: 'num' }, fmt.ms(m.solve_time_p99, 3)),
        h('td', { class: 'num' }, r.samples ?? m.steps ?? '–'),
        h('td', { class: 'downloads' },
          dl('CSV', `/api/runs/${id}/log.csv`, `${r.id}.csv`),
          dl('MCAP', `/api/runs/${id}/log.mcap`, `${r.id}.mcap`),
          r.plan_id ? dl('trajectory', `/api/plans/${encodeURIComponent(r.plan_id)}/trajectory.csv`, `${r.plan_id}-trajectory.csv`) : null),
        h('td', {}, h('button', {
          class: 'small danger-outline op', disabled: !op || r.outcome === 'running',
          title: !op ? 'Viewers cannot delete runs: open the operator link'
            : r.outcome === 'running' ? 'A running run cannot be deleted' : 'Delete this run and its samples',
          onclick: () => this.remove(r),
        }, 'Delete')));
      body.append(tr);
    }
    this.renderCompare();
  }

  toggle(id, on) {
    this.selected = this.selected.filter((x) => x !== id);
    if (on) this.selected.push(id);
    if (this.selected.length > 2) this.selected = this.selected.slice(-2);
    this.render();
  }

  async remove(run) {
    try {
      await this.api.del(`/api/runs/${encodeURIComponent(run.id)}`);
      toast(`Run ${fmt.short(run.id)} deleted`, 'info', 3000);
    } catch (e) {
      showError($('history-error'), `Could not delete run ${fmt.short(run.id)}: ${e.message}`);
    }
    this.refresh();
  }

  async renderCompare() {
    const card = $('compare-card');
    if (this.selected.length !== 2) {
      card.hidden = true;
      this.compareKey = '';
      return;
    }
    const key = this.selected.join('|');
    if (key === this.compareKey) return;
    this.compareKey = key;
    card.hidden = false;
    const [ra, rb] = this.selected.map((id) => this.runs.find((r) => r.id === id));
    $('compare-title').textContent = `A = ${fmt.short(ra.id)}, B = ${fmt.short(rb.id)}`;
    this.metricTable(ra, rb);
    showError($('compare-error'), '');
    try {
      const [sa, sb] = await Promise.all([fetchAllSamples(this.api, ra.id), fetchAllSamples(this.api, rb.id)]);
      if (key !== this.compareKey) return;
      for (const p of this.plots) p.destroy();
      this.plots = comparePlots({ e: $('cmp-e'), q1: $('cmp-q1'), q2: $('cmp-q2') }, sa, sb);
    } catch (e) {
      showError($('compare-error'), `Could not load the samples to compare: ${e.message}`);
    }
  }

  metricTable(a, b) {
    const rows = [
      ['outcome', (r) => r.outcome, null],
      ['controller', (r) => (r.settings || {}).controller, null],
      ['period dt [ms]', (r) => ((r.settings || {}).dt ? (r.settings.dt * 1e3).toFixed(0) : '–'), null],
      ['feedback', (r) => (r.settings || {}).feedback || 'encoder', null],
      ['camera frames / lost', (r) => { const c = (r.metrics || {}).camera;
        return c ? `${c.frames} / ${c.lost}` : '–'; }, null],
      ['oldest frame [ms]', (r) => { const c = (r.metrics || {}).camera;
        return c ? c.max_frame_age * 1e3 : NaN; }, 'low'],
      ['eq. 35 max dα / dβ [°]', (r) => { const d = ((r.metrics || {}).camera || {}).max_abs_deviation;
        return d ? `${(d[0] * DEG).toFixed(3)} / ${(d[1] * DEG).toFixed(3)}` : '–'; }, null],
      ['max e_ee [mm]', (r) => (r.metrics || {}).max_e_ee * 1e3, 'low'],
      ['rms e_ee [mm]', (r) => (r.metrics || {}).rms_e_ee * 1e3, 'low'],
      ['max e_ee true [mm]', (r) => (r.metrics || {}).max_e_ee_true * 1e3, 'low'],
      ['rms e_ee true [mm]', (r) => (r.metrics || {}).rms_e_ee_true * 1e3, 'low'],
      ['max |u| [A]', (r) => (r.metrics || {}).max_abs_u, 'low'],
      ['constrained steps', (r) => (r.metrics || {}).constrained_steps, 'low'],
      ['fallback steps', (r) => (r.metrics || {}).fallback_steps, 'low'],
      ['solve median [ms]', (r) => (r.metrics || {}).solve_time_median * 1e3, 'low'],
      ['solve p99 [ms]', (r) => (r.metrics || {}).solve_time_p99 * 1e3, 'low'],
      ['solve max [ms]', (r) => (r.metrics || {}).solve_time_max * 1e3, 'low'],
      ['iterations mean', (r) => (r.metrics || {}).iterations_mean, 'low'],
      ['disturbance d1 final [A]', (r) => (((r.metrics || {}).disturbance || {}).final || [])[0], null],
      ['disturbance d2 final [A]', (r) => (((r.metrics || {}).disturbance || {}).final || [])[1], null],
      ['max |d| d1 / d2 [A]', (r) => { const d = ((r.metrics || {}).disturbance || {}).max_abs;
        return d ? `${d[0].toFixed(3)} / ${d[1].toFixed(3)}` : '–'; }, null],
      ['steps', (r) => (r.metrics || {}).steps, null],
    ];
    const t = $('compare-table');
    t.textContent = '';
    t.append(h('thead', {}, h('tr', {}, h('th', {}, ''), h('th', { class: 'num a' }, `A ${fmt.short(a.id)}`),
      h('th', { class: 'num b' }, `B ${fmt.short(b.id)}`))));
    const body = h('tbody');
    for (const [label, get, better] of rows) {
      const va = get(a), vb = get(b);
      const show = (v) => (typeof v === 'number' ? (Number.isFinite(v) ? (Number.isInteger(v) ? String(v) : v.toFixed(3)) : '–') : (v ?? '–'));
      let ca = '', cb = '';
      if (better === 'low' && Number.isFinite(va) && Number.isFinite(vb) && va !== vb) {
        ca = va < vb ? 'better' : 'worse';
        cb = vb < va ? 'better' : 'worse';
      }
      body.append(h('tr', {}, h('th', {}, label), h('td', { class: `num ${ca}` }, show(va)),
        h('td', { class: `num ${cb}` }, show(vb))));
    }
    t.append(body);
  }
}
