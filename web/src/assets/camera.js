// The camera panel: the camera's newest frame (GET /api/camera/snapshot.jpg, refreshed about
// five times a second while the panel is on screen), the overlay of detected markers and the
// measured skeleton, the measured joint angles, and what one sampling instance costs by part as
// a doughnut (acquisition, image processing, controller, I/O: the paper's Figure 9).

import { $, fmt } from './dom.js';

const REFRESH_MS = 200;
const DEG = 180 / Math.PI;

/// Figure 9's parts, in the order the doughnut draws them.
export const CYCLE_PARTS = [
  { key: 'acquisition', label: 'acquisition', color: '#4e79a7' },
  { key: 'image_processing', label: 'image processing', color: '#f28e2b' },
  { key: 'controller', label: 'controller', color: '#59a14f' },
  { key: 'io', label: 'I/O', color: '#b07aa1' },
];

export class CameraPanel {
  constructor(api) {
    this.api = api;
    this.card = $('camera-card');
    this.img = $('camera-img');
    this.overlay = $('camera-overlay');
    this.note = $('camera-note');
    this.camera = null;     // the status' camera block
    this.url = null;        // the object URL on screen
    this.timer = null;
    this.busy = false;
    this.visible = true;
    this.overlay.addEventListener('change', () => this.fetchNow());
    document.addEventListener('visibilitychange', () => this.schedule());
    if ('IntersectionObserver' in window) {
      new IntersectionObserver((entries) => {
        this.visible = entries.some((e) => e.isIntersecting);
        this.schedule();
      }).observe(this.card);
    }
  }

  /// From GET /api/status (about once a second).
  update(status) {
    const cam = status.camera || null;
    const had = Boolean(this.camera);
    this.camera = cam;
    this.card.dataset.camera = cam ? cam.source : 'none';
    $('camera-source').textContent = cam ? cam.source : 'none';
    $('camera-source').title = cam ? cam.description : '';
    if (!cam) {
      this.note.textContent = 'No camera: start armop serve with --camera synthetic (or give the scene a camera section).';
      this.note.hidden = false;
      this.img.hidden = true;
    }
    this.renderMeasurement(cam);
    this.renderCycle((status.loop && status.loop.cycle) || null, status.loop && status.loop.period);
    if (cam && !had) this.schedule();
  }

  renderMeasurement(cam) {
    const m = cam && cam.measurement;
    const rate = cam && cam.frame_rate ? `${fmt.num(cam.frame_rate, 1)} frames/s` : '–';
    $('camera-rate').textContent = cam ? `${rate} · ${cam.frames} frames, ${cam.lost} without a measurement` : '–';
    const angles = $('camera-angles');
    if (!m) {
      angles.textContent = '–';
      angles.dataset.status = 'none';
      return;
    }
    angles.dataset.status = m.status;
    angles.textContent = m.ok && m.q
      ? `α ${fmt.num(m.q[0] * DEG, 2)}°, β ${fmt.num(m.q[1] * DEG, 2)}°${m.tracked ? ' (tracked)' : ' (full search)'}`
      : `no measurement: ${m.reason || m.status}`;
    const t = cam.times;
    $('camera-stages').textContent = t
      ? `acquire ${fmt.ms(t.acquire, 2)} · convert ${fmt.ms(t.convert, 2)} · threshold ${fmt.ms(t.threshold, 2)} · morphology ${fmt.ms(t.morphology, 2)} · centroids ${fmt.ms(t.centroids, 2)} · pose ${fmt.ms(t.pose, 3)} ms`
      : '';
  }

  /// The doughnut of the cycle's parts and their legend.
  renderCycle(cycle, period) {
    const canvas = $('camera-cycle');
    const legend = $('camera-cycle-legend');
    legend.replaceChildren();
    const ctx = canvas.getContext('2d');
    const dpr = window.devicePixelRatio || 1;
    const size = 120;
    canvas.width = size * dpr;
    canvas.height = size * dpr;
    canvas.style.width = `${size}px`;
    canvas.style.height = `${size}px`;
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    ctx.clearRect(0, 0, size, size);
    const total = cycle ? cycle.total : 0;
    canvas.dataset.total = String(total || 0);
    // Whose camera figures: a camera run's own (rendered and measured in the loop) or the preview's.
    const source = (cycle && cycle.camera_source) || 'none';
    canvas.dataset.source = source;
    legend.dataset.source = source;
    const c = size / 2;
    const r = size / 2 - 4;
    ctx.lineWidth = 22;
    if (!(total > 0)) {
      ctx.strokeStyle = '#24314d';
      ctx.beginPath();
      ctx.arc(c, c, r - 11, 0, 2 * Math.PI);
      ctx.stroke();
      return;
    }
    let a = -Math.PI / 2;
    for (const part of CYCLE_PARTS) {
      const share = cycle.shares[part.key] || 0;
      if (share > 0) {
        ctx.strokeStyle = part.color;
        ctx.beginPath();
        ctx.arc(c, c, r - 11, a, a + share * 2 * Math.PI);
        ctx.stroke();
        a += share * 2 * Math.PI;
      }
      const item = document.createElement('li');
      item.dataset.part = part.key;
      const sw = document.createElement('span');
      sw.className = 'sw';
      sw.style.background = part.color;
      item.append(sw, `${part.label} ${fmt.ms(cycle[part.key], 2)} ms · ${fmt.pct(share)}`);
      legend.append(item);
    }
    ctx.fillStyle = '#e2e8f0';
    ctx.font = '12px sans-serif';
    ctx.textAlign = 'center';
    ctx.textBaseline = 'middle';
    ctx.fillText(`${fmt.ms(total, 1)} ms`, c, c);
    const whose = source === 'run' ? 'the run\'s camera' : source === 'preview' ? 'the preview camera' : 'no camera';
    canvas.title = period
      ? `one sampling instance: ${fmt.ms(total, 2)} ms of work (the loop period is ${fmt.ms(period, 0)} ms); acquisition and image processing of ${whose}`
      : '';
    const note = document.createElement('li');
    note.className = 'muted';
    note.dataset.source = source;
    note.textContent = source === 'run' ? 'camera: this run\'s' : 'camera: preview';
    legend.append(note);
  }

  schedule() {
    clearTimeout(this.timer);
    this.timer = null;
    if (!this.camera || document.visibilityState === 'hidden' || !this.visible) return;
    this.timer = setTimeout(() => this.fetchNow(), REFRESH_MS);
  }

  async fetchNow() {
    if (!this.camera || this.busy) return;
    this.busy = true;
    const overlay = this.overlay.checked;
    try {
      const res = await this.api.raw('GET', `/api/camera/snapshot.jpg${overlay ? '?annotate=1' : ''}`);
      const blob = await res.blob();
      const url = URL.createObjectURL(blob);
      await new Promise((resolve) => {
        this.img.onload = resolve;
        this.img.onerror = resolve;
        this.img.src = url;
      });
      if (this.url) URL.revokeObjectURL(this.url);
      this.url = url;
      this.img.hidden = false;
      this.img.dataset.annotated = overlay ? '1' : '0';
      this.img.dataset.frames = String((Number(this.img.dataset.frames) || 0) + 1);
      this.note.hidden = true;
    } catch (e) {
      // 503 before the first frame: keep trying; anything else in words.
      this.note.textContent = e.status === 503 ? 'Waiting for the first frame…' : `Camera: ${e.message}`;
      this.note.hidden = false;
    } finally {
      this.busy = false;
      this.schedule();
    }
  }
}
