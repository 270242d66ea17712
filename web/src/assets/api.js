// Talking to armop serve: the token, JSON requests with their errors in words, downloads, and the
// live stream with reconnection. See server/API.md for the contract.

const TOKEN_KEY = 'armop.token';

/// Takes ?token= from the address (then removes it from the address bar) or sessionStorage.
export function takeToken() {
  const url = new URL(window.location.href);
  const fromUrl = url.searchParams.get('token');
  if (fromUrl) {
    sessionStorage.setItem(TOKEN_KEY, fromUrl);
    url.searchParams.delete('token');
    history.replaceState(null, '', url.pathname + url.search + url.hash);
  }
  return sessionStorage.getItem(TOKEN_KEY) || '';
}

export function setToken(token) {
  sessionStorage.setItem(TOKEN_KEY, token);
}

export function clearToken() {
  sessionStorage.removeItem(TOKEN_KEY);
}

/// An error answer of the server ({"error", "kind", "field"}) or a failed connection (status 0).
export class ApiError extends Error {
  constructor(status, body, fallback) {
    super((body && body.error) || fallback || `request failed (HTTP ${status})`);
    this.status = status;
    this.kind = (body && body.kind) || '';
    this.field = (body && body.field) || '';
  }
}

export class Api {
  constructor(token) {
    this.token = token;
    this.onUnauthorized = () => {};
  }

  headers(extra) {
    return Object.assign({ Authorization: `Bearer ${this.token}` }, extra || {});
  }

  /// fetch with the token; resolves to the Response or throws ApiError with the server's words.
  async raw(method, path, { json, body, contentType } = {}) {
    const init = { method, headers: this.headers(), cache: 'no-store' };
    if (json !== undefined) {
      init.body = JSON.stringify(json);
      init.headers['Content-Type'] = 'application/json';
    } else if (body !== undefined) {
      init.body = body;
      if (contentType) init.headers['Content-Type'] = contentType;
    }
    let res;
    try {
      res = await fetch(path, init);
    } catch (e) {
      throw new ApiError(0, null, 'the server cannot be reached (is armop serve running?)');
    }
    if (!res.ok) {
      let parsed = null;
      try {
        parsed = await res.json();
      } catch (e) {
        parsed = null;
      }
      const err = new ApiError(res.status, parsed, statusWords(res.status));
      if (res.status === 401) this.onUnauthorized(err);
      throw err;
    }
    return res;
  }

  async json(method, path, opts) {
    const res = await this.raw(method, path, opts);
    const text = await res.text();
    return text ? JSON.parse(text) : null;
  }

  get(path) { return this.json('GET', path); }
  post(path, json) { return this.json('POST', path, { json: json === undefined ? {} : json }); }
  del(path) { return this.json('DELETE', path); }

  /// Fetches a file with the token and saves it through a blob URL (links cannot send headers).
  async download(path, filename) {
    const res = await this.raw('GET', path);
    const blob = await res.blob();
    const url = URL.createObjectURL(blob);
    const a = document.createElement('a');
    a.href = url;
    a.download = filename;
    document.body.appendChild(a);
    a.click();
    a.remove();
    setTimeout(() => URL.revokeObjectURL(url), 10000);
  }
}

function statusWords(status) {
  switch (status) {
    case 401: return 'the access token was not accepted: open the address armop serve printed';
    case 403: return 'this needs the operator link (you are connected as a viewer)';
    case 404: return 'not found (it may have been deleted)';
    case 409: return 'not possible in the current state';
    case 413: return 'too large for the server (see armop serve --max-upload-mb)';
    case 503: return 'the server is busy (too many clients); retrying';
    default: return `request failed (HTTP ${status})`;
  }
}

/// The live stream (GET /api/events?token=) with its own reconnection: EventSource gives up on an
/// HTTP error (401, 503), and a half-open connection never reports one, so a watchdog reconnects
/// when nothing arrived for `silenceMs` (state events come at >= 20 Hz).
export class LiveStream {
  constructor(token, handlers, onConnection) {
    this.token = token;
    this.handlers = handlers;             // event name -> function(data)
    this.onConnection = onConnection;     // function({state, attempt, retryIn, error})
    this.attempt = 0;
    this.source = null;
    this.retryTimer = null;
    this.lastEvent = 0;
    this.silenceMs = 10000;
    this.watchdog = setInterval(() => this.check(), 1000);
  }

  connect() {
    clearTimeout(this.retryTimer);
    if (this.source) this.source.close();
    this.onConnection({ state: this.attempt ? 'reconnecting' : 'connecting', attempt: this.attempt });
    const src = new EventSource(`/api/events?token=${encodeURIComponent(this.token)}`);
    this.source = src;
    this.lastEvent = Date.now();
    for (const [name, fn] of Object.entries(this.handlers)) {
      src.addEventListener(name, (ev) => {
        this.lastEvent = Date.now();
        if (name === 'hello') {
          this.attempt = 0;
          this.onConnection({ state: 'connected' });
        }
        let data;
        try {
          data = JSON.parse(ev.data);
        } catch (e) {
          console.warn('armop: unreadable event', name, ev.data);
          return;
        }
        fn(data);
      });
    }
    src.onerror = () => {
      if (this.source !== src) return;
      this.scheduleRetry('the connection to the server dropped');
    };
  }

  scheduleRetry(reason) {
    if (this.source) this.source.close();
    this.source = null;
    this.attempt += 1;
    // 1 s, 2 s, 4 s, ... up to 15 s.
    const delay = Math.min(15000, 1000 * 2 ** Math.min(this.attempt - 1, 4));
    this.onConnection({ state: 'down', attempt: this.attempt, retryIn: delay, error: reason });
    this.retryTimer = setTimeout(() => this.connect(), delay);
  }

  check() {
    if (this.source && Date.now() - this.lastEvent > this.silenceMs)
      this.scheduleRetry('no data from the server for 10 s');
  }
}
