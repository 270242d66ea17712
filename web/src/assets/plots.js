// Live run plots (uPlot): q vs q_des, qd vs qd_des, u vs u_ff with the current limits, the
// end-effector error and the per-sample timing stacked like the paper's Figure 9. Samples are kept
// by their index k (batches from the stream and pages fetched over HTTP may overlap); the plots are
// redrawn in requestAnimationFrame at most 30 times a second, and only when new samples arrived.

/* global uPlot */

const DEG = 180 / Math.PI;
const C = {
  j1: '#38bdf8', j1d: '#7dd3fc', j2: '#f59e0b', j2d: '#fcd34d',
  e: '#22c55e', lim: '#ef4444',
  est: '#a78bfa', build: '#38bdf8', solve: '#f59e0b', io: '#22c55e', step: '#94a3b8',
  a: '#38bdf8', b: '#f472b6',
};

/// The samples of one run, by index k. Rows arrive as arrays in `columns` order.
export class RunSamples {
  constructor(runId) {
    this.runId = runId;
    this.columns = null;
    this.index = {};
    this.rows = [];          // rows[k]
    this.contiguous = 0;     // rows[0 .. contiguous) are all present
  }

  /// Adds a batch starting at sample `from`; returns true if new samples became contiguous.
  add(from, columns, rows) {
    if (!this.columns) {
      this.columns = columns;
      columns.forEach((c, i) => { this.index[c] = i; });
    }
    const kCol = this.index.k;
    for (let i = 0; i < rows.length; i++) {
      const k = kCol !== undefined && Number.isFinite(rows[i][kCol]) ? rows[i][kCol] : from + i;
      if (this.rows[k] === undefined) this.rows[k] = rows[i];
    }
    const before = this.contiguous;
    while (this.rows[this.contiguous] !== undefined) this.contiguous++;
    return this.contiguous > before;
  }

  /// The first missing sample when later ones are present (a gap to fetch), else -1.
  gap() { return this.rows.length > this.contiguous ? this.contiguous : -1; }

  col(name) { return this.index[name]; }
}

/// A timing column by name pattern, whatever unit suffix the server uses (_us, _ms or seconds).
/// The per-phase columns are estimate, build, solve, io (run-log CSV: estimate_us, ...); the whole
/// controller step is solve_time.
function timingColumn(samples, stem) {
  const names = samples.columns || [];
  const re = new RegExp(`^${stem}(_us|_ms|_s)?$`);
  const name = names.find((n) => re.test(n));
  if (!name) return null;
  const scale = name.endsWith('_us') ? 1e-3 : name.endsWith('_ms') ? 1 : 1e3;  // to ms
  return { i: samples.col(name), scale };
}

function sizeOf(el) {
  return { width: Math.max(240, el.clientWidth), height: el.classList.contains('wide') ? 190 : 200 };
}

function hLinesPlugin(getLines) {
  return {
    hooks: {
      draw: (u) => {
        const ctx = u.ctx;
        ctx.save();
        ctx.setLineDash([6, 4]);
        ctx.lineWidth = 1.5 * devicePixelRatio;
        ctx.font = `${11 * devicePixelRatio}px system-ui, sans-serif`;
        for (const { value, label, color } of getLines()) {
          const y = u.valToPos(value, 'y', true);
          if (!Number.isFinite(y) || y < u.bbox.top || y > u.bbox.top + u.bbox.height) continue;
          ctx.strokeStyle = color;
          ctx.beginPath();
          ctx.moveTo(u.bbox.left, y);
          ctx.lineTo(u.bbox.left + u.bbox.width, y);
          ctx.stroke();
          ctx.fillStyle = color;
          ctx.fillText(label, u.bbox.left + 4 * devicePixelRatio, y - 3 * devicePixelRatio);
        }
        ctx.restore();
      },
    },
  };
}

function baseOpts(title, yLabel, series, extra) {
  return Object.assign({
    title,
    ...{ width: 400, height: 200 },
    cursor: { drag: { x: true, y: false } },
    scales: { x: { time: false } },
    axes: [
      { stroke: '#94a3b8', grid: { stroke: 'rgba(148,163,184,0.12)' }, label: 't [s]', labelSize: 18, size: 36 },
      { stroke: '#94a3b8', grid: { stroke: 'rgba(148,163,184,0.12)' }, label: yLabel, labelSize: 18, size: 56 },
    ],
    series: [{ label: 't', value: (u, v) => (v == null ? '–' : v.toFixed(2)) }].concat(series),
    legend: { live: true },
  }, extra || {});
}

const line = (label, stroke, dash) => ({ label, stroke, width: 1.6, dash, spanGaps: true,
  value: (u, v) => (v == null ? '–' : v.toFixed(2)) });

/// The five live plots of the running (or last) run.
export class LivePlots {
  constructor(containers, noteEl) {
    this.el = containers;     // {q, qd, u, e, timing}
    this.noteEl = noteEl;
    this.samples = null;
    this.uMax = [Infinity, Infinity];
    this.dt = 0.02;
    this.xRange = [0, 1];
    this.plots = {};
    this.data = null;
    this.consumed = 0;
    this.dirty = false;
    this.lastDraw = 0;
    this.timing = null;
    this.build();
    new ResizeObserver(() => this.resize()).observe(containers.q.parentElement);
    const frame = (now) => {
      if (this.dirty && now - this.lastDraw >= 1000 / 30 - 1) {
        this.lastDraw = now;
        this.redraw();
      }
      requestAnimationFrame(frame);
    };
    requestAnimationFrame(frame);
  }

  build() {
    const xr = { x: { time: false, range: () => this.xRange } };
    const mk = (key, opts) => {
      this.el[key].textContent = '';
      opts.scales = Object.assign({}, opts.scales, xr);
      Object.assign(opts, sizeOf(this.el[key]));
      this.plots[key] = new uPlot(opts, [[]].concat(opts.series.slice(1).map(() => [])), this.el[key]);
    };
    mk('q', baseOpts('Joint angles', 'q [deg]', [
      line('q1', C.j1), line('q1 des', C.j1d, [5, 4]), line('q2', C.j2), line('q2 des', C.j2d, [5, 4])]));
    mk('qd', baseOpts('Joint velocities', 'q̇ [deg/s]', [
      line('q̇1', C.j1), line('q̇1 des', C.j1d, [5, 4]), line('q̇2', C.j2), line('q̇2 des', C.j2d, [5, 4])]));
    const uOpts = baseOpts('Motor currents', 'u [A]', [
      line('u1', C.j1), line('u1 ff', C.j1d, [5, 4]), line('u2', C.j2), line('u2 ff', C.j2d, [5, 4])], {
      plugins: [hLinesPlugin(() => this.limitLines())],
    });
    uOpts.scales = { y: { range: (u, min, max) => this.uRange(min, max) } };
    mk('u', uOpts);
    const eOpts = baseOpts('End-effector error (eq. 33)', 'e [mm]', [
      Object.assign(line('e_ee', C.e), { fill: 'rgba(34,197,94,0.15)' })]);
    eOpts.scales = { y: { range: (u, min, max) => [0, Math.max(1, max * 1.1)] } };
    mk('e', eOpts);
    const tval = (part) => (u, v, si, i) => {
      const d = this.data && this.data.timingRaw[part][i];
      return d == null ? '–' : `${d.toFixed(3)} ms`;
    };
    const area = (label, color, part) => ({ label, stroke: color, fill: `${color}55`, width: 1,
      value: tval(part), points: { show: false } });
    const tOpts = baseOpts('Per-sample timing, stacked (Figure 9)', 'time [ms]', [
      area('estimate', C.est, 0), area('QP build', C.build, 1), area('QP solve', C.solve, 2),
      area('I/O', C.io, 3)], {
      bands: [{ series: [2, 1], fill: `${C.build}55` }, { series: [3, 2], fill: `${C.solve}55` },
        { series: [4, 3], fill: `${C.io}55` }],
      plugins: [hLinesPlugin(() => [{ value: this.dt * 1e3, label: `period ${(this.dt * 1e3).toFixed(0)} ms`, color: C.lim }])],
    });
    // Bands fill between the cumulative sums; only the first series fills down to zero.
    for (let i = 2; i <= 4; i++) tOpts.series[i].fill = undefined;
    tOpts.scales = { y: { range: (u, min, max) => [0, Math.max(max * 1.15, 0.05)] } };
    mk('timing', tOpts);
  }

  limitLines() {
    const out = [];
    const [a, b] = this.uMax;
    if (Number.isFinite(a)) out.push({ value: a, label: `u1 limit ±${a}`, color: C.lim }, { value: -a, label: '', color: C.lim });
    if (Number.isFinite(b) && b !== a) out.push({ value: b, label: `u2 limit ±${b}`, color: '#fb923c' }, { value: -b, label: '', color: '#fb923c' });
    return out;
  }

  uRange(min, max) {
    const lim = Math.max(...this.uMax.filter(Number.isFinite), 0);
    const lo = Math.min(min ?? 0, -lim * 1.1);
    const hi = Math.max(max ?? 0, lim * 1.1);
    return lo === hi ? [lo - 1, hi + 1] : [lo, hi];
  }

  resize() {
    for (const [key, p] of Object.entries(this.plots)) p.setSize(sizeOf(this.el[key]));
  }

  /// Starts showing a run: its sample store, its expected duration [s] (x range), the period.
  setRun(samples, { duration, dt, uMax }) {
    this.samples = samples;
    this.duration = duration || 0;
    if (dt) this.dt = dt;
    if (uMax) this.uMax = uMax;
    this.data = {
      t: [], q1: [], q1d: [], q2: [], q2d: [], qd1: [], qd1d: [], qd2: [], qd2d: [],
      u1: [], u1ff: [], u2: [], u2ff: [], e: [], cum: [[], [], [], []], timingRaw: [[], [], [], []], ioSum: 0, ioCount: 0,
    };
    this.consumed = 0;
    this.timing = null;
    this.xRange = [0, Math.max(1, this.duration)];
    this.dirty = true;
  }

  /// Takes the samples that became contiguous since the last call.
  consume() {
    const s = this.samples;
    if (!s || !s.columns || this.consumed >= s.contiguous) return;
    const ix = (n) => s.col(n);
    const i = {
      t: ix('t'), q1: ix('q1'), q1d: ix('q1_des'), q2: ix('q2'), q2d: ix('q2_des'),
      qd1: ix('qd1'), qd1d: ix('qd1_des'), qd2: ix('qd2'), qd2d: ix('qd2_des'),
      u1: ix('u1'), u1ff: ix('u1_ff'), u2: ix('u2'), u2ff: ix('u2_ff'), e: ix('e_ee'),
    };
    if (!this.timing) {
      const parts = ['estimate', 'build', 'solve', 'io'].map((p) => timingColumn(s, `(t_)?${p}`));
      if (parts.some(Boolean)) {
        this.timing = parts;
        const missing = ['estimate', 'build', 'solve', 'I/O'].filter((p, j) => !parts[j]);
        this.baseNote = missing.length ? `timing: no ${missing.join(', ')} column in this run` : '';
        this.noteEl.textContent = this.baseNote;
      } else {
        // Without per-phase columns the controller's whole step time is the one band to show.
        this.timing = [null, null, timingColumn(s, 'solve_time'), null];
        this.baseNote = 'timing: this run records only the whole controller step (shown as "QP solve")';
        this.noteEl.textContent = this.baseNote;
      }
    }
    const d = this.data;
    for (let k = this.consumed; k < s.contiguous; k++) {
      const r = s.rows[k];
      const t = r[i.t];
      d.t.push(t);
      d.q1.push(r[i.q1] * DEG); d.q1d.push(r[i.q1d] * DEG); d.q2.push(r[i.q2] * DEG); d.q2d.push(r[i.q2d] * DEG);
      d.qd1.push(r[i.qd1] * DEG); d.qd1d.push(r[i.qd1d] * DEG); d.qd2.push(r[i.qd2] * DEG); d.qd2d.push(r[i.qd2d] * DEG);
      d.u1.push(r[i.u1]); d.u1ff.push(r[i.u1ff]); d.u2.push(r[i.u2]); d.u2ff.push(r[i.u2ff]);
      d.e.push(r[i.e] * 1e3);
      let acc = 0;
      for (let j = 0; j < 4; j++) {
        const tc = this.timing[j];
        const v = tc ? r[tc.i] * tc.scale : 0;
        d.timingRaw[j].push(tc ? v : null);
        acc += Number.isFinite(v) ? v : 0;
        d.cum[j].push(acc);
      }
      const io = d.timingRaw[3][d.timingRaw[3].length - 1];
      if (Number.isFinite(io)) { d.ioSum += io; d.ioCount += 1; }
      if (t < this.xRange[0]) this.xRange[0] = t;
      if (t > this.xRange[1]) this.xRange[1] = t;
    }
    this.consumed = s.contiguous;
    this.dirty = true;
    // The I/O share of the cycle (CAN backends; the simulated plant has none).
    if (d.ioCount && d.ioSum > 0 && this.dt) {
      const mean = d.ioSum / d.ioCount;
      const share = `I/O mean ${mean.toFixed(2)} ms per cycle, ${Math.round((100 * mean) / (this.dt * 1e3))} % of the ${(this.dt * 1e3).toFixed(0)} ms period`;
      this.noteEl.textContent = this.baseNote ? `${this.baseNote}; ${share}` : share;
      this.el.timing.dataset.ioShare = (mean / (this.dt * 1e3)).toFixed(4);
    }
  }

  redraw() {
    this.dirty = false;
    const d = this.data;
    if (!d) return;
    const set = (key, arrays) => {
      const p = this.plots[key];
      p.setData(arrays, true);
      // With the cursor away the legend reads the newest sample (a live readout).
      if (arrays[0].length && !(p.cursor.left >= 0)) p.setLegend({ idx: arrays[0].length - 1 });
      this.el[key].dataset.points = String(arrays[0].length);
    };
    set('q', [d.t, d.q1, d.q1d, d.q2, d.q2d]);
    set('qd', [d.t, d.qd1, d.qd1d, d.qd2, d.qd2d]);
    set('u', [d.t, d.u1, d.u1ff, d.u2, d.u2ff]);
    set('e', [d.t, d.e]);
    set('timing', [d.t, d.cum[0], d.cum[1], d.cum[2], d.cum[3]]);
  }

  pointCount() { return this.data ? this.data.t.length : 0; }
}

/// Two runs overlaid: e_ee and both joint angles (measured solid, desired of run A dashed).
export function comparePlots(containers, a, b) {
  const series = (s) => {
    const t = [], e = [], q1 = [], q2 = [], q1d = [], q2d = [];
    const [it, ie, i1, i2, i1d, i2d] = ['t', 'e_ee', 'q1', 'q2', 'q1_des', 'q2_des'].map((n) => s.col(n));
    for (let k = 0; k < s.contiguous; k++) {
      const r = s.rows[k];
      t.push(r[it]); e.push(r[ie] * 1e3); q1.push(r[i1] * DEG); q2.push(r[i2] * DEG);
      q1d.push(r[i1d] * DEG); q2d.push(r[i2d] * DEG);
    }
    return { t, e, q1, q2, q1d, q2d };
  };
  // uPlot.join needs strictly increasing x per table: approach samples restart t, so keep the
  // trajectory phase (t >= 0) and drop repeated times.
  const mono = (s) => {
    const o = { t: [], e: [], q1: [], q2: [], q1d: [], q2d: [] };
    let last = -Infinity;
    s.t.forEach((t, i) => {
      if (!(t > last) || t < 0) return;
      last = t;
      for (const k of Object.keys(o)) o[k].push(k === 't' ? t : s[k][i]);
    });
    return o;
  };
  const A = mono(series(a)), B = mono(series(b));
  const mk = (el, title, yLabel, tables, names) => {
    el.textContent = '';
    const joined = uPlot.join(tables);
    const opts = baseOpts(title, yLabel, names.map(([label, color, dash]) => line(label, color, dash)));
    Object.assign(opts, sizeOf(el));
    const p = new uPlot(opts, joined, el);
    el.dataset.points = String(joined[0].length);
    return p;
  };
  const short = (id) => id.replace(/^run_/, '').slice(0, 8);
  const la = `A ${short(a.runId)}`, lb = `B ${short(b.runId)}`;
  return [
    mk(containers.e, 'End-effector error', 'e [mm]', [[A.t, A.e], [B.t, B.e]], [[la, C.a], [lb, C.b]]),
    mk(containers.q1, 'Joint 1', 'q1 [deg]', [[A.t, A.q1, A.q1d], [B.t, B.q1]],
      [[la, C.a], ['desired (A)', '#94a3b8', [5, 4]], [lb, C.b]]),
    mk(containers.q2, 'Joint 2', 'q2 [deg]', [[A.t, A.q2, A.q2d], [B.t, B.q2]],
      [[la, C.a], ['desired (A)', '#94a3b8', [5, 4]], [lb, C.b]]),
  ];
}
