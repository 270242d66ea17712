// The workspace view: the arm's plane in world metres (y up), drawn on a canvas from GET /api/scene
// and the live state. Redraws at most once per animation frame, and only when something changed.

const COLORS = {
  grid: 'rgba(148,163,184,0.10)',
  gridMajor: 'rgba(148,163,184,0.22)',
  axis: 'rgba(148,163,184,0.45)',
  reachFill: 'rgba(56,189,248,0.10)',
  reachEdge: 'rgba(56,189,248,0.70)',
  other: 'rgba(148,163,184,0.55)',
  annulus: 'rgba(148,163,184,0.35)',
  path: '#f59e0b',
  pathOut: '#ef4444',
  trace: '#22c55e',
  link: '#e2e8f0',
  joint: '#0f172a',
  tool: '#f472b6',
  from: '#38bdf8',
  to: '#a78bfa',
  obstacleFill: 'rgba(239,68,68,0.30)',
  obstacleEdge: 'rgba(248,113,113,0.85)',
  obstacleLabel: '#fca5a5',
  clearance: '#facc15',
};

export class Workspace {
  constructor(canvas, { onPick, onCursor }) {
    this.canvas = canvas;
    this.ctx = canvas.getContext('2d');
    this.scene = null;
    this.elbow = 'up';
    this.q = null;            // measured joint angles [rad]
    this.tool = null;         // measured tool position [m]
    this.paths = [];          // [{points, color, dashed, label}] desired paths (preview / plan)
    this.trace = [];          // actual tool trace of the run [[x, y], ...]
    this.picks = { from: null, to: null };
    this.clearance = null;    // {arm: [x, y], obstacle: [x, y], label} the plan's closest approach
    this.onPick = onPick;
    this.onCursor = onCursor;
    this.dirty = true;
    this.view = { scale: 1, ox: 0, oy: 0 };
    new ResizeObserver(() => this.resize()).observe(canvas.parentElement);
    canvas.addEventListener('click', (e) => {
      if (!this.scene) return;
      const p = this.toWorld(e.offsetX, e.offsetY);
      this.onPick(p);
    });
    canvas.addEventListener('mousemove', (e) => {
      if (!this.scene) return;
      this.onCursor(this.toWorld(e.offsetX, e.offsetY));
    });
    canvas.addEventListener('mouseleave', () => this.onCursor(null));
    const frame = () => {
      if (this.dirty) this.draw();
      requestAnimationFrame(frame);
    };
    requestAnimationFrame(frame);
  }

  setScene(scene) {
    this.scene = scene;
    this.elbow = scene.robot.elbow || 'up';
    if (!this.q && scene.robot.rest_pose) this.q = scene.robot.rest_pose;
    this.resize();
  }

  setElbow(elbow) { this.elbow = elbow; this.dirty = true; }
  setState(q, tool) { this.q = q; this.tool = tool; this.dirty = true; }
  setPaths(paths) { this.paths = paths; this.dirty = true; }
  setTrace(trace) { this.trace = trace; this.dirty = true; }
  addTrace(p) {
    const last = this.trace[this.trace.length - 1];
    if (last && Math.hypot(p[0] - last[0], p[1] - last[1]) < 5e-4) return;
    this.trace.push(p);
    this.dirty = true;
  }
  setPicks(picks) { this.picks = picks; this.dirty = true; }
  setClearance(marker) { this.clearance = marker; this.dirty = true; }

  /// Where the elbow and the tool are for joint angles q (alpha, beta from the vertical). Used to
  /// draw the links; mirrors armop::model's forward kinematics (control/model/src/kinematics.cpp).
  joints(q) {
    const r = this.scene.robot;
    const s = this.scene.workspace.shoulder;
    const elbow = [s[0] - r.l1 * Math.sin(q[0]), s[1] + r.l1 * Math.cos(q[0])];
    const tool = [elbow[0] - r.l2 * Math.sin(q[0] + q[1]), elbow[1] + r.l2 * Math.cos(q[0] + q[1])];
    return { shoulder: s, elbow, tool };
  }

  resize() {
    const wrap = this.canvas.parentElement;
    const dpr = window.devicePixelRatio || 1;
    const w = Math.max(200, wrap.clientWidth);
    const h = Math.max(200, wrap.clientHeight);
    this.canvas.width = Math.round(w * dpr);
    this.canvas.height = Math.round(h * dpr);
    this.canvas.style.width = `${w}px`;
    this.canvas.style.height = `${h}px`;
    this.cssW = w;
    this.cssH = h;
    this.dpr = dpr;
    this.fit();
    this.dirty = true;
  }

  /// Auto-fit: the scene's workspace bounds plus every path, with a margin, same scale on x and y.
  fit() {
    if (!this.scene) return;
    let [x0, y0, x1, y1] = this.scene.workspace.bounds;
    y0 = Math.min(y0, 0);
    for (const p of this.paths)
      for (const [x, y] of p.points) {
        x0 = Math.min(x0, x); x1 = Math.max(x1, x);
        y0 = Math.min(y0, y); y1 = Math.max(y1, y);
      }
    const pad = 28;
    const scale = Math.min((this.cssW - 2 * pad) / (x1 - x0), (this.cssH - 2 * pad) / (y1 - y0));
    this.view = {
      scale,
      ox: (this.cssW - scale * (x1 - x0)) / 2 - scale * x0,
      oy: (this.cssH + scale * (y1 - y0)) / 2 + scale * y0,
    };
    // World metres to CSS pixels of the canvas (x' = ox + scale x, y' = oy - scale y): lets a
    // test or a tool click a world point.
    this.canvas.dataset.view = JSON.stringify(this.view);
  }

  toScreen([x, y]) { return [this.view.ox + this.view.scale * x, this.view.oy - this.view.scale * y]; }
  toWorld(px, py) { return [(px - this.view.ox) / this.view.scale, (this.view.oy - py) / this.view.scale]; }

  polyline(points, close) {
    const c = this.ctx;
    c.beginPath();
    points.forEach((p, i) => {
      const [sx, sy] = this.toScreen(p);
      if (i === 0) c.moveTo(sx, sy); else c.lineTo(sx, sy);
    });
    if (close) c.closePath();
  }

  draw() {
    this.dirty = false;
    const c = this.ctx;
    c.setTransform(this.dpr, 0, 0, this.dpr, 0, 0);
    c.clearRect(0, 0, this.cssW, this.cssH);
    if (!this.scene) return;
    this.drawGrid();
    const ws = this.scene.workspace;
    const sc = this.view.scale;
    // Reach annulus around the shoulder.
    const [shx, shy] = this.toScreen(ws.shoulder);
    c.strokeStyle = COLORS.annulus;
    c.setLineDash([2, 4]);
    c.lineWidth = 1;
    for (const r of [ws.reach_min, ws.reach_max]) {
      if (!(r > 0)) continue;
      c.beginPath();
      c.arc(shx, shy, r * sc, 0, 2 * Math.PI);
      c.stroke();
    }
    c.setLineDash([]);
    // Reachable region on each elbow branch: the active one filled, the other dashed.
    const other = this.elbow === 'up' ? 'down' : 'up';
    const reach = ws.reachable || {};
    if (reach[other] && reach[other].length > 2) {
      this.polyline(reach[other], true);
      c.strokeStyle = COLORS.other;
      c.setLineDash([6, 5]);
      c.stroke();
      c.setLineDash([]);
    }
    if (reach[this.elbow] && reach[this.elbow].length > 2) {
      this.polyline(reach[this.elbow], true);
      c.fillStyle = COLORS.reachFill;
      c.fill();
      c.strokeStyle = COLORS.reachEdge;
      c.lineWidth = 1.5;
      c.stroke();
    }
    this.drawObstacles();
    // Desired paths.
    let drawnPoints = 0;
    for (const p of this.paths) {
      if (p.points.length < 2) continue;
      this.polyline(p.points, false);
      c.strokeStyle = p.color || COLORS.path;
      c.lineWidth = p.width || 3;
      c.setLineDash(p.dashed ? [8, 6] : []);
      c.stroke();
      c.setLineDash([]);
      const [sx, sy] = this.toScreen(p.points[0]);
      c.fillStyle = p.color || COLORS.path;
      c.beginPath();
      c.arc(sx, sy, 4.5, 0, 2 * Math.PI);
      c.fill();
      this.arrowHead(p.points, p.color || COLORS.path);
      drawnPoints += p.points.length;
    }
    this.canvas.dataset.pathPoints = String(drawnPoints);  // for tests and tools
    this.drawClearance();
    // Actual trace.
    if (this.trace.length > 1) {
      this.polyline(this.trace, false);
      c.strokeStyle = COLORS.trace;
      c.lineWidth = 2;
      c.stroke();
    }
    this.drawPicks();
    this.drawArm();
  }

  // The scene's obstacles as their cross-sections with the slab the arm sweeps (GET /api/scene
  // obstacles[].polygons, as the drawing template draws them), each labelled by name.
  drawObstacles() {
    const c = this.ctx;
    const drawn = [];
    for (const o of this.scene.obstacles || []) {
      let lx = -Infinity, ly = Infinity;
      for (const poly of o.polygons) {
        if (poly.length < 3) continue;
        this.polyline(poly, true);
        c.fillStyle = COLORS.obstacleFill;
        c.fill();
        c.strokeStyle = COLORS.obstacleEdge;
        c.lineWidth = 1;
        c.stroke();
        for (const v of poly) {
          const [sx, sy] = this.toScreen(v);
          if (sy < ly) { ly = sy; lx = sx; }
        }
      }
      if (Number.isFinite(ly)) {
        c.fillStyle = COLORS.obstacleLabel;
        c.font = '12px system-ui, sans-serif';
        c.textAlign = 'center';
        c.fillText(o.name, lx, ly - 4);
        c.textAlign = 'start';
        drawn.push(o.name);
      }
    }
    this.canvas.dataset.obstacles = drawn.join(',');  // what was drawn, for tests and tools
  }

  // Where the planned path comes closest to an obstacle: a ring on the arm's nearest point, a
  // line to the obstacle's and the clearance as a label.
  drawClearance() {
    const m = this.clearance;
    this.canvas.dataset.clearance = m ? m.label : '';
    if (!m) return;
    const c = this.ctx;
    const a = this.toScreen(m.arm);
    const o = this.toScreen(m.obstacle);
    c.strokeStyle = COLORS.clearance;
    c.fillStyle = COLORS.clearance;
    c.lineWidth = 2;
    c.beginPath(); c.moveTo(a[0], a[1]); c.lineTo(o[0], o[1]); c.stroke();
    c.beginPath(); c.arc(a[0], a[1], 6, 0, 2 * Math.PI); c.stroke();
    c.beginPath(); c.arc(o[0], o[1], 2.5, 0, 2 * Math.PI); c.fill();
    c.font = '12px system-ui, sans-serif';
    const left = a[0] > this.cssW - 160;
    c.textAlign = left ? 'end' : 'start';
    c.fillText(m.label, a[0] + (left ? -10 : 10), a[1] + 16);
    c.textAlign = 'start';
  }

  arrowHead(points, color) {
    const n = points.length;
    const a = this.toScreen(points[Math.max(0, n - 4)]);
    const b = this.toScreen(points[n - 1]);
    const ang = Math.atan2(b[1] - a[1], b[0] - a[0]);
    if (!Number.isFinite(ang) || (a[0] === b[0] && a[1] === b[1])) return;
    const c = this.ctx;
    c.fillStyle = color;
    c.beginPath();
    c.moveTo(b[0], b[1]);
    c.lineTo(b[0] - 12 * Math.cos(ang - 0.4), b[1] - 12 * Math.sin(ang - 0.4));
    c.lineTo(b[0] - 12 * Math.cos(ang + 0.4), b[1] - 12 * Math.sin(ang + 0.4));
    c.closePath();
    c.fill();
  }

  drawGrid() {
    const c = this.ctx;
    const [wx0, wy1] = this.toWorld(0, 0);
    const [wx1, wy0] = this.toWorld(this.cssW, this.cssH);
    const step = 0.1;
    c.lineWidth = 1;
    for (let x = Math.ceil(wx0 / step) * step; x <= wx1; x += step) {
      const major = Math.abs(Math.round(x / step) % 5) === 0;
      c.strokeStyle = major ? COLORS.gridMajor : COLORS.grid;
      const [sx] = this.toScreen([x, 0]);
      c.beginPath(); c.moveTo(Math.round(sx) + 0.5, 0); c.lineTo(Math.round(sx) + 0.5, this.cssH); c.stroke();
    }
    for (let y = Math.ceil(wy0 / step) * step; y <= wy1; y += step) {
      const major = Math.abs(Math.round(y / step) % 5) === 0;
      c.strokeStyle = major ? COLORS.gridMajor : COLORS.grid;
      const [, sy] = this.toScreen([0, y]);
      c.beginPath(); c.moveTo(0, Math.round(sy) + 0.5); c.lineTo(this.cssW, Math.round(sy) + 0.5); c.stroke();
    }
    // Floor line (y = 0) and scale bar.
    const [, fy] = this.toScreen([0, 0]);
    c.strokeStyle = COLORS.axis;
    c.beginPath(); c.moveTo(0, fy); c.lineTo(this.cssW, fy); c.stroke();
    const bar = 0.5 * this.view.scale;
    c.fillStyle = COLORS.axis;
    c.fillRect(12, this.cssH - 16, bar, 3);
    c.font = '11px system-ui, sans-serif';
    c.fillText('500 mm', 12, this.cssH - 22);
  }

  drawPicks() {
    const c = this.ctx;
    for (const [key, label] of [['from', 'start'], ['to', 'goal']]) {
      const p = this.picks[key];
      if (!p) continue;
      const [sx, sy] = this.toScreen(p);
      c.strokeStyle = COLORS[key];
      c.lineWidth = 2;
      c.beginPath(); c.arc(sx, sy, 8, 0, 2 * Math.PI); c.stroke();
      c.beginPath(); c.moveTo(sx - 12, sy); c.lineTo(sx + 12, sy); c.moveTo(sx, sy - 12); c.lineTo(sx, sy + 12); c.stroke();
      c.fillStyle = COLORS[key];
      c.font = '12px system-ui, sans-serif';
      c.fillText(label, sx + 10, sy - 10);
    }
  }

  drawArm() {
    const c = this.ctx;
    const ws = this.scene.workspace;
    const [bx, by] = this.toScreen([0, 0]);
    const sc = this.view.scale;
    // Base plate and the column to the shoulder (link 0).
    c.fillStyle = '#475569';
    c.fillRect(bx - 0.09 * sc, by - 4, 0.18 * sc, 8);
    const [shx, shy] = this.toScreen(ws.shoulder);
    c.strokeStyle = '#64748b';
    c.lineCap = 'round';
    c.lineWidth = Math.max(6, 0.05 * sc);
    c.beginPath(); c.moveTo(bx, by); c.lineTo(shx, shy); c.stroke();
    if (!this.q) return;
    const j = this.joints(this.q);
    const e = this.toScreen(j.elbow);
    const t = this.toScreen(this.tool || j.tool);
    c.strokeStyle = COLORS.link;
    c.lineWidth = Math.max(5, 0.04 * sc);
    c.beginPath(); c.moveTo(shx, shy); c.lineTo(e[0], e[1]); c.lineTo(t[0], t[1]); c.stroke();
    c.lineCap = 'butt';
    for (const [x, y] of [[shx, shy], e]) {
      c.fillStyle = COLORS.joint;
      c.strokeStyle = COLORS.link;
      c.lineWidth = 2;
      c.beginPath(); c.arc(x, y, 6, 0, 2 * Math.PI); c.fill(); c.stroke();
    }
    c.fillStyle = COLORS.tool;
    c.beginPath(); c.arc(t[0], t[1], 5, 0, 2 * Math.PI); c.fill();
  }
}

export { COLORS };
