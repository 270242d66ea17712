// The live view: the run on screen (live or the last one), its samples by k from the stream and
// from GET .../samples for what the stream missed, the plots and the tool trace; and the switch
// between the live and the history view.

import { $, fmt, toast } from './dom.js';
import { LivePlots, RunSamples } from './plots.js';
import { fetchAllSamples } from './history.js';

export class LiveView {
  #run = null;                // {id, samples, live, traced, record, planId, toolPath}
  #fetchingGap = false;

  /// deps: {session, ws, status (the StatusBar), plan (the PlanPanel), onRunEnded(),
  ///        onHistoryShown()}
  constructor({ session, ws, status, plan, onRunEnded, onHistoryShown }) {
    this.session = session;
    this.ws = ws;
    this.status = status;
    this.plan = plan;
    this.onRunEnded = onRunEnded;
    this.onHistoryShown = onHistoryShown;
    this.plots = new LivePlots({
      q: $('plot-q'), qd: $('plot-qd'), u: $('plot-u'), e: $('plot-e'), timing: $('plot-timing'),
    }, $('plot-note'));
    for (const b of document.querySelectorAll('.main-tabs .tab')) b.addEventListener('click', () => this.setView(b.dataset.view));
  }

  /// On load: the active run, else the latest one, else a word on how to get one.
  showInitial(activeId, latestId) {
    if (activeId) this.attach(activeId, { live: true });
    else if (latestId) this.attach(latestId, { live: false });
    else $('plot-note').textContent = 'No run yet: upload a drawing or pick two points, plan, then Start run.';
  }

  /// A run the server reports as active: shown live unless it is on screen already.
  follow(id) {
    if (!this.#run || this.#run.id !== id) this.attach(id, { live: true });
  }

  async attach(id, { live }) {
    if (this.#run && this.#run.id === id) {
      this.#run.live = this.#run.live || live;
      return;
    }
    const { api, scene } = this.session;
    const plots = this.plots;
    const samples = new RunSamples(id);
    const run = { id, samples, live, traced: 0 };
    this.#run = run;
    this.ws.setTrace([]);
    $('plot-run').textContent = `${fmt.short(id)}${live ? ' · live' : ' · last run'}`;
    const dt = (scene && scene.control && scene.control.dt) || 0.02;
    const uMax = scene && scene.robot && scene.robot.u_max;
    plots.setRun(samples, { duration: 0, dt, uMax });
    try {
      const rec = await api.get(`/api/runs/${encodeURIComponent(id)}`);
      if (this.#run !== run) return;
      run.record = rec;
      run.planId = rec.plan_id;
      const settingsDt = rec.settings && rec.settings.dt;
      if (settingsDt) plots.dt = settingsDt;
      const status = this.status.current;
      let duration = status && status.run && status.run.id === id ? status.run.duration : 0;
      if (rec.plan_id) {
        const current = this.plan.current;
        const p = current && current.id === rec.plan_id && current.detail
          ? current.detail : await api.get(`/api/plans/${encodeURIComponent(rec.plan_id)}`);
        if (this.#run !== run) return;
        if (p && p.summary) duration = Math.max(duration || 0, p.summary.duration || 0);
        run.toolPath = p && p.tool_path;
        // Show the path this run follows.
        const now = this.plan.current;
        if (p && p.status === 'done' && (!now || now.id !== p.id)) this.plan.adopt(p);
      }
      if (duration > 0) plots.xRange[1] = Math.max(plots.xRange[1], duration);
      plots.dirty = true;
    } catch (e) {
      if (e.status === 404) return;
    }
    await this.fillGap(false);
  }

  onSamples(d) {
    if (!d.run_id) return;
    this.follow(d.run_id);
    if (this.#run.id !== d.run_id) return;
    this.ingest(d.from, d.columns, d.rows);
    if (this.#run.samples.gap() >= 0) this.fillGap(false);
  }

  ingest(from, columns, rows) {
    const run = this.#run;
    if (run.samples.add(from, columns, rows)) {
      this.plots.consume();
      this.traceFromSamples(run);
    }
  }

  /// The actual tool trace from the measured angles of every sample (so a page opened mid-run shows
  /// the whole trace, not only what arrived live).
  traceFromSamples(run) {
    const ws = this.ws;
    const s = run.samples;
    const i1 = s.col('q1'), i2 = s.col('q2');
    if (i1 === undefined || !this.session.scene) return;
    for (let k = run.traced; k < s.contiguous; k++) {
      const r = s.rows[k];
      ws.addTrace(ws.joints([r[i1], r[i2]]).tool);
    }
    run.traced = s.contiguous;
  }

  /// After a reconnection: whatever the stream carried meanwhile is fetched.
  catchUp() {
    if (this.#run) this.fillGap(true);
  }

  /// Fetches what the stream did not deliver (page opened mid-run, a dropped connection).
  async fillGap(force) {
    const run = this.#run;
    if (!run || this.#fetchingGap) return;
    const gap = run.samples.gap();
    if (!force && run.samples.contiguous > 0 && gap < 0) return;
    this.#fetchingGap = true;
    try {
      const from = gap >= 0 ? gap : run.samples.contiguous;
      await fetchAllSamples(this.session.api, run.id, run.samples, from);
      if (this.#run === run) {
        this.plots.consume();
        this.traceFromSamples(run);
      }
    } catch (e) {
      // The next batch or reconnection tries again.
    } finally {
      this.#fetchingGap = false;
    }
  }

  /// A run event of the stream: started, on the path after the approach, or ended.
  onRunEvent(d) {
    if (d.event === 'started') {
      this.attach(d.id, { live: true });
      toast(`Run ${fmt.short(d.id)} started`, 'info', 2500);
    } else if (d.event === 'trajectory') {
      toast('Approach done: following the path', 'info', 2500);
    } else if (d.event === 'ended') {
      const m = d.metrics || {};
      const words = d.outcome === 'completed'
        ? `Run ${fmt.short(d.id)} completed: max error ${fmt.mm(m.max_e_ee)} mm, rms ${fmt.mm(m.rms_e_ee)} mm`
        : `Run ${fmt.short(d.id)} ${d.outcome}${d.stop_reason ? `: ${d.stop_reason}` : ''}`;
      toast(words, d.outcome === 'completed' || d.outcome === 'stopped' ? 'info' : 'error', 6000);
      const run = this.#run;
      if (run && run.id === d.id) {
        run.live = false;
        $('plot-run').textContent = `${fmt.short(d.id)} · ${d.outcome}`;
        this.fillGap(true);
      }
      this.onRunEnded();
    }
  }

  setView(view) {
    for (const b of document.querySelectorAll('.main-tabs .tab')) b.classList.toggle('active', b.dataset.view === view);
    $('live-view').hidden = view !== 'live';
    $('history-view').hidden = view !== 'history';
    document.body.classList.toggle('history-view', view === 'history');
    if (view === 'history') this.onHistoryShown();
    if (view === 'live') requestAnimationFrame(() => { this.ws.resize(); this.plots.resize(); });
  }
}
