// The path panel: where the tool goes, either an uploaded drawing (file input or dropped on the
// workspace, its candidates, the template) or a move between two points (typed or picked on the
// workspace). It owns the path source and what the workspace shows of it; planning reads the
// source through the getters.

import { $, h, showError, fmt, toast } from './dom.js';
import { COLORS } from './workspace.js';

export class PathPanel {
  #mode = 'drawing';          // 'drawing' | 'p2p'
  #upload = null;             // POST /api/paths answer
  #candidate = 0;
  #picks = { from: null, to: null };
  #pickNext = 'from';
  #dragDepth = 0;

  /// deps: {session, ws, status, planDetail() (the current plan's GET answer or null),
  ///        onMode(mode), onSourceChanged() (a new drawing or candidate: the plan no longer fits),
  ///        onChange() (the controls may need updating)}
  constructor({ session, ws, status, planDetail, onMode, onSourceChanged, onChange }) {
    this.session = session;
    this.ws = ws;
    this.status = status;
    this.planDetail = planDetail;
    this.onMode = onMode;
    this.onSourceChanged = onSourceChanged;
    this.onChange = onChange;
    for (const b of document.querySelectorAll('#path-card .tab')) {
      b.addEventListener('click', () => this.setMode(b.dataset.mode));
    }
    this.installDrop();
    $('file-input').addEventListener('change', (e) => {
      const f = e.target.files && e.target.files[0];
      if (f) this.uploadFile(f);
      e.target.value = '';
    });
    $('candidate-select').addEventListener('change', (e) => {
      this.#candidate = Number(e.target.value);
      this.onSourceChanged();
      this.updateCandidateWarn();
      this.showPaths();
      this.onChange();
    });
    $('template-btn').addEventListener('click', async () => {
      const scene = this.session.scene;
      try {
        await this.session.api.download('/api/scene/template.svg', `armop-template-${(scene && scene.name) || 'scene'}.svg`);
      } catch (e) {
        showError($('upload-error'), `The template could not be downloaded: ${e.message}`);
      }
    });
    this.installPointInputs();
  }

  get mode() { return this.#mode; }
  get upload() { return this.#upload; }
  get picks() { return this.#picks; }
  /// The chosen candidate of the upload, or undefined.
  get selected() { return this.#upload ? this.#upload.candidates[this.#candidate] : undefined; }
  /// Whether there is something to plan.
  get ready() {
    return this.#mode === 'p2p' ? !!(this.#picks.from && this.#picks.to) : !!(this.#upload && this.#upload.candidates.length);
  }

  setMode(mode) {
    this.#mode = mode;
    for (const b of document.querySelectorAll('#path-card .tab')) b.classList.toggle('active', b.dataset.mode === mode);
    $('drawing-pane').hidden = mode !== 'drawing';
    $('p2p-pane').hidden = mode !== 'p2p';
    for (const el of document.querySelectorAll('.drawing-only')) el.hidden = mode !== 'drawing';
    this.onMode(mode);
    this.showPaths();
    this.onChange();
  }

  /// Shows the source of a plan made elsewhere (restored on load, or the plan of the run on
  /// screen), unless the operator is busy with a new upload.
  follow(req) {
    if (Array.isArray(req.from) && Array.isArray(req.to)) {
      if (!this.#upload) {
        this.setMode('p2p');
        this.#picks = { from: req.from, to: req.to };
        ['from', 'to'].forEach((k) => {
          $(`${k}-x`).value = req[k][0];
          $(`${k}-y`).value = req[k][1];
        });
      }
    } else if (req.path_id && !this.#upload) {
      this.setMode('drawing');
    }
  }

  /// A click on the workspace: the start, then the goal, then the start again.
  pick(p) {
    if (this.#mode !== 'p2p') {
      if (!this.#upload) toast('Switch to "Point to point" to pick start and goal here, or drop an SVG drawing.', 'info', 3500);
      return;
    }
    const key = this.#pickNext;
    this.#picks[key] = p;
    $(`${key}-x`).value = p[0].toFixed(3);
    $(`${key}-y`).value = p[1].toFixed(3);
    this.#pickNext = key === 'from' ? 'to' : 'from';
    this.showPaths();
    this.onChange();
  }

  showPaths() {
    const ws = this.ws;
    const paths = [];
    const detail = this.planDetail();
    const req = (detail && detail.request) || {};
    const upload = this.#upload;
    // A fresh upload is previewed until it is planned; otherwise the plan's tool path is shown.
    const previewUpload = this.#mode === 'drawing' && upload && req.path_id !== upload.id;
    if (previewUpload) {
      upload.candidates.forEach((c, i) => {
        if (i === this.#candidate) return;
        paths.push({ points: c.points, color: 'rgba(148,163,184,0.6)', width: 1.5, dashed: true });
      });
      const c = upload.candidates[this.#candidate];
      if (c) paths.push({ points: c.points, color: c.in_reach ? COLORS.path : COLORS.pathOut, width: 3 });
    } else if (detail && Array.isArray(detail.tool_path)) {
      paths.push({ points: detail.tool_path, color: COLORS.path, width: 3 });
    }
    ws.setPaths(paths);
    ws.setClearance(previewUpload ? null : clearanceMarker(detail));
    ws.fit();
    ws.setPicks(this.#mode === 'p2p' ? this.#picks : { from: null, to: null });
  }

  installDrop() {
    const wrap = $('workspace-wrap');
    // dragenter and dragleave fire for every child crossed; the overlay goes when the count is 0.
    wrap.addEventListener('dragenter', (e) => {
      e.preventDefault();
      this.#dragDepth++;
      $('drop-overlay').hidden = false;
      $('drop-overlay').textContent = this.session.isOperator() ? 'Drop the SVG drawing to upload it' : 'Viewers cannot upload drawings';
    });
    wrap.addEventListener('dragleave', () => {
      this.#dragDepth = Math.max(0, this.#dragDepth - 1);
      if (!this.#dragDepth) $('drop-overlay').hidden = true;
    });
    wrap.addEventListener('drop', (e) => {
      e.preventDefault();
      this.#dragDepth = 0;
      $('drop-overlay').hidden = true;
      const f = e.dataTransfer && e.dataTransfer.files && e.dataTransfer.files[0];
      if (f) this.uploadFile(f);
    });
  }

  async uploadFile(file) {
    const errEl = $('upload-error');
    if (!this.session.isOperator()) {
      showError(errEl, 'Viewers cannot upload drawings: open the operator link printed by armop serve.');
      return;
    }
    if (!/\.svg$/i.test(file.name) && file.type !== 'image/svg+xml') {
      showError(errEl, `"${file.name}" is not an SVG drawing. Save the path from Inkscape as Plain or Inkscape SVG (the template is a good start).`);
      return;
    }
    this.setMode('drawing');
    showError(errEl, '');
    $('file-label').classList.add('busy');
    try {
      const res = await this.session.api.json('POST', `/api/paths?name=${encodeURIComponent(file.name)}`, {
        body: file, contentType: 'image/svg+xml',
      });
      this.#upload = res;
      res.name = res.name || file.name;
      const inReach = res.candidates.findIndex((c) => c.in_reach);
      this.#candidate = inReach >= 0 ? inReach : 0;
      this.onSourceChanged();
      this.renderUpload();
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

  renderUpload() {
    const u = this.#upload;
    $('upload-info').hidden = !u;
    if (!u) return;
    $('upload-name').textContent = u.name;
    const sel = $('candidate-select');
    sel.textContent = '';
    u.candidates.forEach((c, i) => {
      const label = `${c.label || c.id} · ${(c.length * 1e3).toFixed(0)} mm${c.in_reach ? '' : ' · out of reach'}`;
      sel.append(h('option', { value: String(i), selected: i === this.#candidate }, label));
    });
    sel.disabled = !this.session.isOperator() || u.candidates.length < 2;
    this.updateCandidateWarn();
    this.showPaths();
    this.onChange();
  }

  updateCandidateWarn() {
    const u = this.#upload;
    const c = this.selected;
    const w = $('candidate-warn');
    if (!u) { w.hidden = true; return; }
    if (!u.candidates.length) {
      w.textContent = 'The drawing holds no path to follow. Draw one path on the "draw here" layer of the template.';
      w.hidden = false;
    } else if (c && !c.in_reach) {
      w.textContent = 'This path leaves the reachable workspace (red): planning will fail. Pick another candidate or move the path inside the blue region.';
      w.hidden = false;
    } else {
      w.hidden = true;
    }
  }

  installPointInputs() {
    const read = (k) => {
      const x = parseFloat($(`${k}-x`).value), y = parseFloat($(`${k}-y`).value);
      return Number.isFinite(x) && Number.isFinite(y) ? [x, y] : null;
    };
    for (const id of ['from-x', 'from-y', 'to-x', 'to-y']) {
      $(id).addEventListener('input', () => {
        this.#picks = { from: read('from'), to: read('to') };
        this.showPaths();
        this.onChange();
      });
    }
    $('swap-p2p').addEventListener('click', () => {
      this.#picks = { from: this.#picks.to, to: this.#picks.from };
      for (const k of ['from', 'to']) {
        const p = this.#picks[k];
        $(`${k}-x`).value = p ? p[0].toFixed(3) : '';
        $(`${k}-y`).value = p ? p[1].toFixed(3) : '';
      }
      this.showPaths();
      this.onChange();
    });
    $('from-arm').addEventListener('click', () => {
      const status = this.status.current;
      const tool = (status && status.robot && status.robot.tool) || this.ws.tool;
      if (!tool) return;
      this.#picks.from = tool.slice();
      $('from-x').value = tool[0].toFixed(3);
      $('from-y').value = tool[1].toFixed(3);
      this.#pickNext = 'to';
      this.showPaths();
      this.onChange();
    });
  }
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
