// Small DOM helpers: every text goes in through textContent (never HTML strings), so nothing the
// server or a drawing says can become markup.

export const $ = (id) => document.getElementById(id);

/// h('td', {class: 'num', title: '…'}, 'text', childNode, ...)
export function h(tag, attrs, ...children) {
  const el = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs || {})) {
    if (v === undefined || v === null || v === false) continue;
    if (k === 'class') el.className = v;
    else if (k.startsWith('on')) el.addEventListener(k.slice(2), v);
    else if (k === 'dataset') Object.assign(el.dataset, v);
    else el.setAttribute(k, v === true ? '' : v);
  }
  for (const c of children.flat()) {
    if (c === undefined || c === null || c === false) continue;
    el.append(c instanceof Node ? c : String(c));
  }
  return el;
}

/// Shows `message` in the error slot `el` (hidden when message is empty).
export function showError(el, message) {
  el.textContent = message || '';
  el.hidden = !message;
}

export const fmt = {
  mm: (m, digits = 2) => (Number.isFinite(m) ? (m * 1e3).toFixed(digits) : '–'),
  ms: (s, digits = 2) => (Number.isFinite(s) ? (s * 1e3).toFixed(digits) : '–'),
  num: (v, digits = 2) => (Number.isFinite(v) ? v.toFixed(digits) : '–'),
  pct: (r) => (Number.isFinite(r) ? `${(r * 100).toFixed(0)} %` : '–'),
  secs: (s) => {
    if (!Number.isFinite(s)) return '–';
    if (s < 60) return `${s.toFixed(1)} s`;
    return `${Math.floor(s / 60)} min ${Math.round(s % 60)} s`;
  },
  time: (ms) => {
    if (!ms) return '–';
    const d = new Date(ms);
    const today = new Date().toDateString() === d.toDateString();
    return today ? d.toLocaleTimeString() : d.toLocaleString();
  },
  short: (id) => (id ? id.replace(/^(run|plan|path)_/, '').slice(0, 8) : '–'),
};

// Toasts go to the dock at the top of the sidebar (#toasts), newest first; beyond four the oldest
// leave, so the dock stays short.
const MAX_TOASTS = 4;
export function toast(message, level = 'error', ms = 6000) {
  const el = h('div', { class: `toast ${level}`, role: 'status' }, message);
  const dock = document.getElementById('toasts');
  dock.prepend(el);
  while (dock.children.length > MAX_TOASTS) dock.lastElementChild.remove();
  setTimeout(() => el.remove(), ms);
}
