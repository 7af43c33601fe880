// Axis page: E_rms history (log y), last trial's signals, gain, event feed, runs. Live via /api/events.
'use strict';
(function () {
  const $ = x => document.getElementById(x);
  const segs = location.pathname.split('/').filter(Boolean);
  const id = decodeURIComponent(segs[segs.length - 1] || ''), enc = encodeURIComponent(id);
  setText($('axis-id'), id);
  document.title = 'ILC axis ' + id;

  let view = null, head = null, admin = false, gone = false;
  const H = { x: [], e: [], c: [], f: [] }; // E_rms chart columns: iteration, e_rms, e_rms_clean, floor
  let hasClean = false, laidOut = false, runRow = null, erms = null, ermsKey = '', sigData = null, gainIter = null;
  const sig = {}, sigTodo = []; // signals charts by key ry/e/u; charts still to draw for sigData
  const dirty = { head: false, erms: false, gain: false }, feedQ = [];
  const schedule = frameBatcher(flush);
  const width = box => Math.max(300, box.clientWidth || 600);
  const floorOf = () => pos(view.floor);

  function message(s) { $('msg').hidden = !s; setText($('msg'), s || ''); }
  function sigNote(s) { $('sig-msg').hidden = !s; setText($('sig-msg'), s || ''); $('sig').hidden = !!s; }

  // --- snapshot ------------------------------------------------------------------------------
  let loading = false, again = false;
  async function load() {
    if (loading) { again = true; return; }
    loading = true;
    try {
      const r = await fetchJSON('/api/axis/' + enc);
      if (r.status === 404) {
        view = null;
        $('content').hidden = true;
        message('axis not found: ' + id);
      } else if (!r.ok || !r.body) {
        message('cannot load axis: ' + ((r.body && r.body.error) || 'HTTP ' + r.status));
      } else render(r.body);
    } catch (e) {
      message('cannot load axis: ' + e.message);
    } finally {
      loading = false;
      if (!view) window.dashboard.ready = true; // (else set once the E_rms chart is drawn)
      if (again) { again = false; load(); }
    }
  }

  function render(v) {
    view = v;
    gone = false;
    message('');
    $('content').hidden = false;
    if (!head) { head = tileView(v.tile, false); head.root.classList.add('head'); $('head').append(head.root); }
    addAdmin();
    const h = v.history || {};
    H.x = (h.iteration || []).slice();
    H.e = (h.e_rms || []).map(pos);
    H.c = (h.e_rms_clean || []).map(pos);
    H.f = H.x.map(() => floorOf());
    hasClean = H.c.some(c => c != null);
    gainIter = v.tile.trials;
    renderRuns(v.runs || []);
    renderLimits(v.limits || {});
    const ul = $('feed');
    ul.textContent = '';
    for (const fe of (v.events || []).slice().reverse()) ul.append(feedRow(fe));
    feedQ.length = 0;
    dirty.head = dirty.erms = dirty.gain = true;
    schedule(); // header and feed in the next frame, the E_rms chart in the one after, then signals
    if (v.tile.trials > 0) wantSignals(); else sigNote('no signals recorded yet');
  }

  function addAdmin() {
    if (!admin || !head || head.acts) return;
    head.acts = true;
    addActions(head, id, t => { if (view && t.id === id) { view.tile = t; dirty.head = true; schedule(); } });
  }

  // --- rendering (once per frame) --------------------------------------------------------------
  // At most one chart is (re)drawn per frame: E_rms first, then the signals charts one by one, spaced out.
  function flush() {
    if (!view) return;
    if (dirty.head) { updateTile(head, view.tile); updateRunRow(view.tile); dirty.head = false; }
    if (dirty.gain) { renderGain(); dirty.gain = false; }
    if (feedQ.length) {
      const ul = $('feed');
      for (const fe of feedQ) ul.prepend(feedRow(fe));
      feedQ.length = 0;
      while (ul.children.length > 200) ul.lastChild.remove();
    }
    if (dirty.erms && !erms && !laidOut) laidOut = true; // first lay the page out, make the chart next frame
    else if (dirty.erms) { drawErms(); dirty.erms = false; window.dashboard.ready = true; }
    else if (sigTodo.length && sigData) drawSig(sigTodo.shift(), sigData);
    if (dirty.erms) schedule();
    else if (sigTodo.length) setTimeout(schedule, 150); // let the compositor catch up between big redraws
  }

  function ermsData() {
    const d = [H.x, H.e];
    if (hasClean) d.push(H.c);
    if (floorOf() != null) d.push(H.f);
    return d;
  }
  function drawErms() {
    $('erms-msg').hidden = H.x.length > 0;
    const key = hasClean + '|' + floorOf() + '|' + view.tile.units;
    if (erms && key === ermsKey) { erms.setData(ermsData()); return; }
    if (erms) erms.destroy();
    ermsKey = key;
    const u = view.tile.units ? ' [' + view.tile.units + ']' : '';
    const series = [{ label: 'trial' }, { label: 'E_rms', stroke: '#1f6fd1', width: 1.5 }];
    if (hasClean) series.push({ label: 'E_rms clean', stroke: '#2a9d4b', width: 1.5 });
    if (floorOf() != null) series.push({ label: 'floor', stroke: '#666', dash: [6, 4], width: 1, points: { show: false } });
    erms = new uPlot({
      width: width($('erms')), height: 280, series,
      scales: { x: { time: false }, y: { distr: 3 } },
      axes: [{ label: 'trial' }, { label: 'E_rms' + u, size: 64, values: (_, vs) => vs.map(v => (v == null ? '' : v.toExponential(0))) }],
    }, ermsData(), $('erms'));
  }

  function drawSig(k, s) {
    const L = s.limits || {}, lo = isNum(L.u_min), hi = isNum(L.u_max), t = view.tile;
    const yu = t.units ? ' [' + t.units + ']' : '', uu = t.input_units ? ' [' + t.input_units + ']' : '';
    const line = (label, stroke) => ({ label, stroke, width: 1.5 });
    const lim = label => ({ label, stroke: '#c0392b', dash: [6, 4], width: 1, points: { show: false } });
    const flat = v => new Array(s.t.length).fill(v);
    let d, series, label;
    if (k === 'ry') { d = [s.t, s.r, s.y]; series = [line('r', '#888'), line('y', '#1f6fd1')]; label = 'r, y' + yu; }
    else if (k === 'e') { d = [s.t, s.e]; series = [line('e', '#c0392b')]; label = 'e' + yu; }
    else {
      d = [s.t, s.u].concat(lo ? [flat(L.u_min)] : [], hi ? [flat(L.u_max)] : []);
      series = [line('u', '#2a9d4b')].concat(lo ? [lim('u_min')] : [], hi ? [lim('u_max')] : []);
      label = 'u' + uu;
    }
    if (k === 'ry') {
      setText($('sig-title'), 'trial ' + s.iteration + ' of run ' + s.run +
        (isNum(s.sample_period) ? ', sample period ' + fmt(s.sample_period) + ' s' : ''));
      renderLimits(L);
      sigNote('');
    }
    const key = label + '|' + series.map(x => x.label).join(',');
    const c = sig[k];
    if (c && c._key === key) { c.setData(d); return; }
    if (c) c.destroy();
    sig[k] = new uPlot({
      width: width($('sig-' + k)), height: 200, series: [{ label: 't [s]' }].concat(series),
      scales: { x: { time: false } }, cursor: { sync: { key: 'sig' } },
      axes: [{ label: 't [s]' }, { label, size: 64 }],
    }, d, $('sig-' + k));
    sig[k]._key = key;
  }

  function renderGain() {
    const tb = $('gain'), g = view.gain;
    tb.textContent = '';
    if (!g) { tb.append(row(['no gain summary'])); return; }
    tb.append(row(['from trial', fmtG(gainIter)]));
    for (const k of ['iteration_gain', 'min', 'mean', 'max', 'bins_updated']) tb.append(row([k, fmtG(g[k])]));
  }
  function renderRuns(runs) {
    const tb = $('runs').tBodies[0];
    tb.textContent = '';
    runRow = null;
    for (const r of runs) {
      const tr = row([r.run, r.law, r.trials, fmt(r.best_e_rms), fmt(r.last_e_rms),
        r.archived_unix_ms == null ? 'in progress' : fmtTime(r.archived_unix_ms)]);
      if (r.run === view.tile.run && r.archived_unix_ms == null) runRow = tr;
      tb.append(tr);
    }
  }
  function updateRunRow(t) { // the run in progress follows the live tile
    if (!runRow) return;
    const c = runRow.cells;
    setText(c[2], fmtG(t.trials)); setText(c[3], fmt(t.best_e_rms)); setText(c[4], fmt(t.last_e_rms));
  }
  function renderLimits(L) {
    const parts = [];
    for (const k of ['u_min', 'u_max', 'max_slew', 'max_change_rms', 'u_rest']) if (isNum(L[k])) parts.push(k + ' = ' + fmtG(L[k]));
    if (L.boundary) parts.push('boundary = ' + L.boundary);
    setText($('limits'), 'limits: ' + (parts.join(', ') || 'none'));
  }
  function row(cells) {
    const tr = el('tr');
    for (const c of cells) tr.append(el('td', null, c == null ? '\u2014' : c));
    return tr;
  }
  function feedRow(fe) {
    const li = el('li', { class: 'k-' + fe.kind });
    li.append(el('time', null, fmtTime(fe.unix_ms)), el('span', { class: 'kind' }, fe.kind), el('span', { class: 'text' }, fe.text));
    return li;
  }

  // --- signals: at most one request per second (trailing), only while the tab is visible --------
  let sigAt = 0, sigGap = 1000, sigTimer = 0, sigWant = false, sigBusy = false;
  function wantSignals() { sigWant = true; pumpSignals(); }
  function pumpSignals() {
    if (!sigWant || sigBusy || sigTimer || document.hidden || !view) return;
    const wait = sigAt + sigGap - Date.now();
    if (wait > 0) { sigTimer = setTimeout(() => { sigTimer = 0; pumpSignals(); }, wait); return; }
    sigWant = false; sigBusy = true; sigAt = Date.now();
    fetchJSON('/api/axis/' + enc + '/signals').then(r => {
      if (r.status === 404) { sigGap = Math.min(sigGap * 2, 10000); sigData = null; sigNote('no signals recorded yet'); }
      else if (r.ok && r.body && Array.isArray(r.body.t)) { sigGap = 1000; sigData = r.body; sigTodo.splice(0, 3, 'ry', 'e', 'u'); schedule(); }
      else sigNote('cannot load signals: ' + ((r.body && r.body.error) || 'HTTP ' + r.status));
    }, e => sigNote('cannot load signals: ' + e.message)).finally(() => { sigBusy = false; pumpSignals(); });
  }
  document.addEventListener('visibilitychange', pumpSignals);

  // --- live events ------------------------------------------------------------------------------
  connectEvents({
    tile: t => {
      if (t.id !== id) return;
      if (!view || gone || t.run !== view.tile.run) { load(); return; } // (re)appeared / new run: history restarts
      view.tile = t; dirty.head = dirty.erms = true; schedule();
    },
    trial: p => {
      if (p.axis !== id || !view) return;
      if (p.run !== view.tile.run) { load(); return; }
      applyTrial(view.tile, p);
      const n = H.x.length, last = n ? H.x[n - 1] : -Infinity, c = pos(p.e_rms_clean);
      if (p.iteration > last) { H.x.push(p.iteration); H.e.push(pos(p.e_rms)); H.c.push(c); H.f.push(floorOf()); }
      else if (p.iteration === last) { H.e[n - 1] = pos(p.e_rms); H.c[n - 1] = c; }
      if (c != null) hasClean = true;
      if (p.gain) { view.gain = p.gain; gainIter = p.iteration; dirty.gain = true; }
      dirty.head = dirty.erms = true; schedule();
      wantSignals();
    },
    feed: fe => { if (fe.axis === id && view) { feedQ.push(fe); schedule(); } },
    gone: g => { if (g.axis === id) { gone = true; message('axis ' + id + ' is no longer on the namespace'); } },
  }, load);
  load();
  fetchJSON('/api/overview').then(r => { admin = !!(r.body && r.body.admin); addAdmin(); }, () => {});

  const resize = frameBatcher(() => {
    for (const c of [erms].concat(Object.values(sig))) if (c) c.setSize({ width: width(c.root.parentNode), height: c.height });
  });
  window.addEventListener('resize', resize);

  window.dashboard.ermsPoints = () => (erms ? erms.data[1].length : 0);
})();
