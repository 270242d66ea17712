// The run panel: controller, prediction, period, horizon, the feedback choice, and Start.

import { $, showError, fmt } from './dom.js';
import { VIEWER_TIP } from './session.js';
import { markField } from './fields.js';

export class RunPanel {
  /// deps: {session, status (the StatusBar), plan (the PlanPanel), onStarted(runId),
  ///        onChange() (the controls may need updating)}
  constructor({ session, status, plan, onStarted, onChange }) {
    this.session = session;
    this.status = status;
    this.plan = plan;
    this.onStarted = onStarted;
    this.onChange = onChange;
    $('run-controller').addEventListener('change', () => this.updateRunFields());
    $('start-btn').addEventListener('click', () => this.start());
  }

  applyScene(scene) {
    const c = scene.control || {};
    $('run-controller').value = c.controller || 'mpc';
    $('run-prediction').value = c.prediction === 'frozen' ? 'frozen' : 'varying';
    $('run-dt').value = Math.round((c.dt || 0.02) * 1e3);
    $('run-horizon').value = c.horizon || 20;
    this.updateRunFields();
  }

  updateRunFields() {
    const mpc = $('run-controller').value === 'mpc';
    for (const el of document.querySelectorAll('.mpc-only')) el.hidden = !mpc;
  }

  // Camera feedback closes the loop through the synthetic camera rendering a simulated plant (the
  // simulated or the emulated backend: status backend.camera_feedback); elsewhere the server refuses
  // it, so vision and fused are not offered.
  offerFeedback(b) {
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

  async start() {
    const plan = this.plan.current;
    if (!plan || plan.status !== 'done') return;
    const body = { plan_id: plan.id, controller: $('run-controller').value, feedback: $('run-feedback').value };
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
      const res = await this.session.api.post('/api/runs', body);
      this.onStarted(res.id);
    } catch (e) {
      const why = e.status === 409 ? ' (wait for the current run to end, or clear the fault)' : '';
      showError($('run-error'), `The run did not start: ${e.message}${why}`);
      markField(e.field);
    }
    this.onChange();
  }

  /// Start, with the reason it cannot be pressed as its title (and as the hint, for operators).
  updateStart(op) {
    const status = this.status.current;
    const plan = this.plan.current;
    const running = !!(status && status.run);
    const mode = status && status.robot && status.robot.mode;
    const st = $('start-btn');
    let why = '';
    if (!op) why = VIEWER_TIP;
    else if (running) why = 'A run is in progress: wait for it to end or press Stop';
    else if (mode === 'fault') why = 'The robot reports a fault: clear it first';
    else if (!plan || plan.status !== 'done') why = 'Plan a path first';
    st.disabled = !!why;
    st.title = why || 'Start the run on the robot';
    $('start-hint').textContent = why && op ? why : (plan && plan.status === 'done' && !why ? `Ready: plan ${fmt.short(plan.id)}` : '');
  }
}
