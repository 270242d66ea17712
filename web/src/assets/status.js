// The status bar: mode, role, the run's progress, the loop, faults, the backend with its modules,
// and Stop. The bar owns the last GET /api/status answer; the other panels read it through
// `current` and hear of a new one through onStatus.

import { $, fmt, toast } from './dom.js';
import { VIEWER_TIP } from './session.js';

const MODE_LEVEL = { idle: 'ok', holding: 'ok', running: 'run', stopping: 'warn', braked: 'warn', fault: 'error' };

export class StatusBar {
  /// deps: {session, ws, onStatus(status)} (onStatus runs after the bar has drawn the answer).
  constructor({ session, ws, onStatus }) {
    this.session = session;
    this.ws = ws;
    this.onStatus = onStatus;
    this.current = null;
    // The stream's state events are newer than a status answer: once one arrived, the answer's
    // joint angles no longer move the arm on screen.
    this.stateSeen = false;
    this.installStop();
    $('clear-fault').addEventListener('click', async () => {
      try {
        await this.session.api.post('/api/robot/clear-fault');
        this.refresh();
      } catch (e) {
        toast(`The fault could not be cleared: ${e.message}`);
      }
    });
  }

  // Stop: always visible, no confirmation, Esc or S.
  installStop() {
    $('stop').addEventListener('click', () => this.stopNow());
    window.addEventListener('keydown', (e) => {
      if (e.key === 'Escape') {
        e.preventDefault();
        this.stopNow();
        return;
      }
      if ((e.key === 's' || e.key === 'S') && !e.ctrlKey && !e.metaKey && !e.altKey) {
        const t = e.target;
        const typing = t && (t.isContentEditable || /^(INPUT|TEXTAREA|SELECT)$/.test(t.tagName));
        if (typing) return;
        e.preventDefault();
        this.stopNow();
      }
    });
    // A file dropped outside the workspace must not navigate away from the page (and its Stop).
    window.addEventListener('dragover', (e) => e.preventDefault());
    window.addEventListener('drop', (e) => e.preventDefault());
  }

  async stopNow() {
    const btn = $('stop');
    btn.classList.add('pressed');
    setTimeout(() => btn.classList.remove('pressed'), 400);
    const api = this.session.api;
    if (!api) {
      toast('Not connected to armop: the stop request could not be sent. Use the hardware emergency stop.');
      return;
    }
    try {
      const res = await api.post('/api/stop');
      toast(res && res.stopping ? 'Stopping the arm…' : 'Nothing is moving.', 'info', 2500);
      this.refresh();
    } catch (e) {
      toast(`STOP FAILED: ${e.message}. Use the hardware emergency stop.`, 'error', 10000);
    }
  }

  showRole() {
    const op = this.session.isOperator();
    const pill = $('st-role');
    pill.hidden = false;
    pill.textContent = op ? 'operator' : 'viewer · read only';
    pill.dataset.level = op ? 'ok' : 'warn';
    pill.title = op ? 'You may upload, plan, start and delete' : VIEWER_TIP;
    document.body.classList.toggle('viewer', !op);
    $('viewer-note').hidden = op;
  }

  async refresh() {
    if (!this.session.api) return;
    try {
      this.apply(await this.session.api.get('/api/status'));
    } catch (e) {
      // The connection state is reported by the stream; nothing to add here.
    }
  }

  apply(s) {
    this.current = s;
    const robot = s.robot || {};
    this.setMode(robot.mode);
    if (robot.q && !this.stateSeen) this.ws.setState(robot.q, robot.tool);
    const run = s.run;
    const wrap = $('st-progress-wrap');
    if (run) {
      $('st-run').textContent = `${fmt.short(run.id)} · ${run.phase === 'approach' ? 'approach' : 'path'} · ${Math.round((run.progress || 0) * 100)} %`;
      $('st-run').title = `${run.id}: ${fmt.secs(run.elapsed)} of ${fmt.secs(run.duration)}`;
      wrap.hidden = false;
      $('st-progress').style.width = `${Math.max(0, Math.min(1, run.progress || 0)) * 100}%`;
      $('st-eee').textContent = `${fmt.mm(run.e_ee)} mm`;
      $('st-eee').title = `tracking error now ${fmt.mm(run.e_ee, 3)} mm, max so far ${fmt.mm(run.max_e_ee, 3)} mm`;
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
    $('clear-fault').hidden = !(faults.length && this.session.isOperator());
    this.renderBackend(s.backend, l);
    this.onStatus(s);
  }

  /// A state event of the stream: the arm and the mode, between two status answers.
  onState(d) {
    this.stateSeen = true;
    this.ws.setState(d.q, d.tool);
    this.setMode(d.mode);
    if (this.current && this.current.robot) this.current.robot.mode = d.mode;
  }

  setMode(mode) {
    const el = $('st-mode');
    el.textContent = mode || '–';
    el.dataset.level = MODE_LEVEL[mode] || '';
  }

  // The backend in words, the cycle's CAN I/O share, and each PowerCube module's state bits with
  // reset and home for operators (between runs).
  renderBackend(b, l) {
    const el = $('st-backend');
    if (!b) { el.textContent = '–'; return; }
    const io = Number.isFinite(l.io_time) && l.io_time > 0 && l.period
      ? ` · I/O ${fmt.ms(l.io_time, 2)} ms, ${Math.round((100 * l.io_time) / l.period)} % of the cycle` : '';
    el.textContent = `${b.kind}${io}`;
    el.title = b.description || '';
    const box = $('st-modules');
    const mods = b.modules || [];
    box.hidden = mods.length === 0;
    const op = this.session.isOperator();
    const running = Boolean(this.current && this.current.run);
    // Rebuilt only when something shown changed, so a button is not replaced under the pointer.
    const key = JSON.stringify([mods, op, running]);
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
      if (op) {
        for (const [action, label] of [['reset', 'Reset'], ['home', 'Home']]) {
          const btn = document.createElement('button');
          btn.className = `small secondary module-${action}`;
          btn.textContent = label;
          btn.disabled = running;
          btn.title = btn.disabled ? 'Modules are reset or homed between runs' : `${label} module ${m.id} (it ends halted, on its brakes)`;
          btn.addEventListener('click', () => this.moduleCommand(m.id, action, btn));
          item.append(btn);
        }
      }
      box.append(item);
    }
  }

  async moduleCommand(id, action, btn) {
    btn.disabled = true;
    try {
      await this.session.api.post(`/api/modules/${id}/${action}`);
      toast(`Module ${id}: ${action === 'reset' ? 'reset' : 'homed'} (halted, brakes on)`, 'info');
    } catch (e) {
      toast(`Module ${id} could not be ${action === 'reset' ? 'reset' : 'homed'}: ${e.message}`);
    } finally {
      btn.disabled = false;
      this.refresh();
    }
  }
}
