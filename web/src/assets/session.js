// Start-up and the connection: the token, reaching armop serve, the role and the scene, the live
// stream with its pill, and the banner. Only the session writes api, role and scene; the panels
// read them.

import { Api, LiveStream, takeToken, setToken, clearToken } from './api.js';
import { $, showError } from './dom.js';

export const VIEWER_TIP = 'Viewers can watch and stop; uploads, planning, starting and deleting need the operator link printed by armop serve';

export function banner(message, level = 'warn') {
  const b = $('banner');
  b.textContent = message;
  b.dataset.level = level;
  b.hidden = !message;
}

const sleep = (ms) => new Promise((resolve) => setTimeout(resolve, ms));

export class Session {
  constructor() {
    this.api = null;          // set before the server answers, so Stop can try it meanwhile
    this.role = 'viewer';
    this.scene = null;
    this.token = '';
    this.connected = false;
    this.stream = null;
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
  }

  isOperator() {
    return this.role === 'operator';
  }

  /// The token from the address or the tab's storage; '' (and the dialog open) without one.
  takeToken() {
    this.token = takeToken();
    if (!this.token) this.askToken('');
    return this.token;
  }

  askToken(message) {
    $('token-dialog').hidden = false;
    showError($('token-error'), message);
    $('token-input').focus();
  }

  /// GET /api until the server answers (every 3 s while it cannot be reached); false when it refused
  /// the token, which reopens the dialog instead of retrying.
  async reach() {
    for (;;) {
      const api = new Api(this.token);
      this.api = api;
      api.onUnauthorized = () => {
        clearToken();
        this.askToken('The server did not accept this token. Open the address armop serve printed, or paste it here.');
      };
      try {
        const info = await api.get('/api');
        banner('');
        this.role = info.role === 'operator' ? 'operator' : 'viewer';
        return true;
      } catch (e) {
        if (e.status === 401) return false;
        banner(`Cannot reach armop: ${e.message}. Retrying…`, 'error');
        await sleep(3000);
      }
    }
  }

  async loadScene() {
    try {
      this.scene = await this.api.get('/api/scene');
      return this.scene;
    } catch (e) {
      banner(`Could not load the scene: ${e.message}`, 'error');
      return null;
    }
  }

  /// Opens the live stream; `handlers` map event names to functions, `onReconnected` runs on every
  /// (re)connection so the panels can catch up on what they missed.
  connectStream(handlers, onReconnected) {
    this.stream = new LiveStream(this.token, handlers, (state) => this.showConnection(state, onReconnected));
    this.stream.connect();
  }

  showConnection(state, onReconnected) {
    const pill = $('st-conn');
    this.connected = state.state === 'connected';
    $('status').classList.toggle('stale', !this.connected);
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
}
