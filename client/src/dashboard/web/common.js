// Shared helpers for the ILC dashboard pages. Plain script (no modules), loaded first.
// Server text is only ever put into the page with textContent / attributes, never as HTML.
'use strict';

window.dashboard = { ready: false, longTasks: [] };
try {
  if (window.PerformanceObserver && (PerformanceObserver.supportedEntryTypes || []).includes('longtask')) {
    new PerformanceObserver(list => {
      for (const e of list.getEntries()) window.dashboard.longTasks.push(e.duration);
    }).observe({ type: 'longtask' });
  }
} catch (_) { /* long-task timing unsupported: leave the list empty */ }

const isNum = v => typeof v === 'number' && isFinite(v);
// E_rms and other small floats: 2.010e-2; missing: an em dash.
const fmt = v => (isNum(v) ? v.toExponential(3) : '\u2014');
const fmtG = v => (isNum(v) ? (Number.isInteger(v) ? String(v) : v.toPrecision(4)) : '\u2014');
const fmtTime = ms => (isNum(ms) ? new Date(ms).toLocaleString([], { hour12: false }) : '\u2014');
const pos = v => (isNum(v) && v > 0 ? v : null); // log scales cannot show <= 0

function el(tag, attrs, text) {
  const e = document.createElement(tag);
  for (const k in attrs || {}) e.setAttribute(k, attrs[k]);
  if (text != null) e.textContent = String(text);
  return e;
}
function setText(e, s) { // touch the DOM only when the text really changed
  s = String(s);
  if (e._t !== s) { e.textContent = s; e._t = s; }
}

// -> {status, ok, body}; body is the parsed JSON or null. Never throws for HTTP errors.
async function fetchJSON(url, init) {
  const r = await fetch(url, Object.assign({ cache: 'no-store', headers: { Accept: 'application/json' } }, init));
  let body = null;
  try { body = await r.json(); } catch (_) { body = null; }
  return { status: r.status, ok: r.ok, body };
}

// One rAF-coalesced call of fn, however often schedule() is called in between.
function frameBatcher(fn) {
  let queued = false;
  return function schedule() {
    if (queued) return;
    queued = true;
    requestAnimationFrame(() => { queued = false; fn(); });
  };
}

// EventSource on /api/events. handlers: {tile, trial, feed, gone}: fn(data).
// onReopen() runs on every 'open' after the first (the page re-fetches its snapshot then).
function connectEvents(handlers, onReopen) {
  const conn = document.getElementById('conn');
  const show = (s, cls) => { if (conn) { setText(conn, s); conn.className = 'conn ' + cls; } };
  let opened = false;
  (function start() {
    const es = new EventSource('/api/events');
    es.addEventListener('open', () => { show('live', 'ok'); if (opened) onReopen(); opened = true; });
    es.addEventListener('error', () => {
      show('reconnecting\u2026', 'bad');
      if (es.readyState === EventSource.CLOSED) setTimeout(start, 3000); // browser gave up: retry ourselves
    });
    for (const name in handlers) {
      es.addEventListener(name, ev => {
        let d;
        try { d = JSON.parse(ev.data); } catch (_) { return; }
        handlers[name](d);
      });
    }
  })();
}

// Apply a TrialPoint to a Tile in place (contract: trials = iteration, last = e_rms, spark += e_rms, max 60).
function applyTrial(t, p) {
  if (p.run !== t.run) { t.run = p.run; t.spark = []; }
  t.trials = p.iteration;
  t.last_e_rms = p.e_rms;
  if ('best_e_rms' in p) t.best_e_rms = p.best_e_rms;
  if (!Array.isArray(t.spark)) t.spark = [];
  if (isNum(p.e_rms)) { t.spark.push(p.e_rms); if (t.spark.length > 60) t.spark.shift(); }
  t._sv = (t._sv || 0) + 1; // spark version: redraw only when it changed
}

function stateText(t) {
  let s = t.state || '-';
  if (t.held != null && !/held/i.test(s)) s = 'held: ' + t.held + '; ' + s;
  if (t.stopped != null && !/stopped/i.test(s)) s += '; stopped: ' + t.stopped;
  return s;
}
function serversText(t) {
  let s = (t.servers || []).join(', ') || 'none';
  if ((t.refused_by || []).length) s += '; refused by ' + t.refused_by.join(', ');
  if (t.duplicate) s += '; duplicate';
  if (t.server_offline) s += '; server offline';
  return s;
}

// Sparkline of E_rms (log10) as an SVG polyline in a 100 x 24 viewBox stretched to the box.
const SVGNS = 'http://www.w3.org/2000/svg';
function sparkView() {
  const svg = document.createElementNS(SVGNS, 'svg'), pl = document.createElementNS(SVGNS, 'polyline');
  svg.setAttribute('class', 'spark');
  svg.setAttribute('data-field', 'spark');
  svg.setAttribute('viewBox', '0 0 100 24');
  svg.setAttribute('preserveAspectRatio', 'none');
  pl.setAttribute('vector-effect', 'non-scaling-stroke');
  svg.append(pl);
  return svg;
}
function drawSpark(svg, vals) {
  const ys = (vals || []).map(v => (pos(v) == null ? null : Math.log10(v)));
  let lo = Infinity, hi = -Infinity;
  for (const v of ys) if (v != null) { lo = Math.min(lo, v); hi = Math.max(hi, v); }
  if (hi - lo < 1e-9) { lo -= 0.5; hi += 0.5; }
  const n = Math.max(ys.length - 1, 1), pts = [];
  ys.forEach((v, i) => { if (v != null) pts.push((i * 100 / n).toFixed(1) + ',' + (1 + 22 * (hi - v) / (hi - lo)).toFixed(1)); });
  svg.firstChild.setAttribute('points', pts.join(' '));
}

// A tile (overview) / header (axis page). Returns {root, f: fields, spark, actions}.
const TILE_FIELDS = [['task', 'task'], ['trials', 'trials'], ['last', 'last E_rms'], ['best', 'best E_rms'], ['plant', 'plant'],
  ['state', 'state'], ['conflicts', 'conflicts'], ['servers', 'servers']];
function tileView(t, link) {
  const root = el('div', { class: 'tile', 'data-axis': t.id });
  const hd = el('div', { class: 'hd' });
  hd.append(link ? el('a', { href: '/axis/' + encodeURIComponent(t.id), class: 'id' }, t.id) : el('span', { class: 'id' }, t.id));
  const f = {};
  for (const k of ['law', 'run']) hd.append(f[k] = el('span', { class: k, 'data-field': k }));
  const spark = sparkView();
  const dl = el('dl');
  for (const [k, label] of TILE_FIELDS) dl.append(el('dt', null, label), f[k] = el('dd', { 'data-field': k }));
  const actions = el('div', { class: 'actions' });
  f.event = el('div', { class: 'ev', 'data-field': 'event' });
  root.append(hd, spark, dl, f.event, actions);
  return { root, f, spark, actions, sv: -1, tile: null };
}
function updateTile(v, t) {
  const f = v.f, u = t.units ? ' ' + t.units : '';
  setText(f.law, t.law || '');
  setText(f.run, 'run ' + fmtG(t.run));
  setText(f.task, t.task || '-');
  setText(f.trials, fmtG(t.trials));
  setText(f.last, fmt(t.last_e_rms) + (isNum(t.last_e_rms) ? u : ''));
  setText(f.best, fmt(t.best_e_rms) + (isNum(t.best_e_rms) ? u : ''));
  setText(f.plant, t.plant_online ? 'online' : 'offline');
  setText(f.state, stateText(t));
  setText(f.conflicts, fmtG(t.conflicts || 0));
  setText(f.servers, serversText(t));
  const c = v.root.classList;
  c.toggle('held', t.held != null);
  c.toggle('offline', !t.plant_online);
  c.toggle('stopped', t.stopped != null);
  c.toggle('bad', !!(t.duplicate || t.server_offline || t.conflicts > 0 || (t.refused_by || []).length));
  if (v.tile !== t || v.sv !== t._sv) { drawSpark(v.spark, t.spark); v.sv = t._sv; }
  v.tile = t;
}

// Hold / Resume buttons. onTile(tile) gets the tile of a 200 reply.
function addActions(v, id, onTile) {
  const msg = el('span', { class: 'msg', 'data-field': 'msg' });
  for (const [act, label] of [['hold', 'Hold'], ['resume', 'Resume']]) {
    const b = el('button', { type: 'button', 'data-action': act }, label);
    b.addEventListener('click', async () => {
      if (!confirm(label + ' axis ' + id + '?')) return;
      b.disabled = true;
      setText(msg, '\u2026');
      try {
        const r = await fetchJSON('/api/axis/' + encodeURIComponent(id) + '/' + act, { method: 'POST' });
        const err = r.body && r.body.error;
        if (r.ok) { setText(msg, act === 'hold' ? 'held' : 'resumed'); if (r.body && r.body.tile) onTile(r.body.tile); }
        else setText(msg, r.status === 403 && err === 'denied' ? 'denied' : (err || 'HTTP ' + r.status));
        msg.title = (r.body && r.body.detail) || '';
      } catch (e) {
        setText(msg, 'request failed: ' + e.message);
      } finally { b.disabled = false; }
    });
    v.actions.append(b);
  }
  v.actions.append(msg);
}
