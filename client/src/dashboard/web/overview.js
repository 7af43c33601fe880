// Overview page: one tile per axis, live from /api/events. DOM work happens once per frame.
'use strict';
(function () {
  const grid = document.getElementById('grid'), msg = document.getElementById('msg');
  const tiles = new Map();   // id -> Tile (model, updated as events arrive)
  const views = new Map();   // id -> tile view (DOM)
  const pending = new Map(); // id -> Tile to render, or null to remove
  const lastFeed = new Map(); // id -> newest FeedEntry
  let admin = false, loaded = false;

  const schedule = frameBatcher(flush);
  function touch(id, t) { pending.set(id, t); schedule(); }

  function flush() {
    let made = 0; // new tiles per frame are capped so a big first snapshot never blocks the page
    for (const [id, t] of pending) {
      let v = views.get(id);
      if (!v && t != null && made++ >= 12) continue;
      pending.delete(id);
      if (t == null) { if (v) { v.root.remove(); views.delete(id); } continue; }
      if (!v) {
        v = tileView(t, true);
        let next = null; // keep the grid sorted by id
        for (const [oid, ov] of views) if (oid > id && (!next || oid < next.id)) next = { id: oid, v: ov };
        grid.insertBefore(v.root, next ? next.v.root : null);
        views.set(id, v);
      }
      if (admin && !v.acts) { v.acts = true; addActions(v, id, nt => { tiles.set(nt.id, nt); touch(nt.id, nt); }); }
      updateTile(v, t);
      const fe = lastFeed.get(id);
      setText(v.f.event, fe ? fe.kind + ': ' + fe.text : '');
    }
    if (pending.size) schedule();
    setText(document.getElementById('count'), views.size + (views.size === 1 ? ' axis' : ' axes'));
    if (loaded && !pending.size) window.dashboard.ready = true;
  }

  async function snapshot() {
    let r;
    try { r = await fetchJSON('/api/overview'); } catch (e) { r = { ok: false, status: 0, body: { error: e.message } }; }
    if (!r.ok || !r.body) {
      msg.hidden = false;
      setText(msg, 'cannot load /api/overview: ' + ((r.body && r.body.error) || 'HTTP ' + r.status));
      return;
    }
    msg.hidden = true;
    admin = !!r.body.admin;
    setText(document.getElementById('ns'), r.body.namespace ? 'namespace ' + r.body.namespace : '');
    const seen = new Set();
    for (const t of r.body.axes || []) { seen.add(t.id); tiles.set(t.id, t); touch(t.id, t); }
    for (const id of [...tiles.keys()]) if (!seen.has(id)) { tiles.delete(id); touch(id, null); }
    loaded = true;
    schedule();
  }

  connectEvents({
    tile: t => { tiles.set(t.id, t); touch(t.id, t); },
    trial: p => { const t = tiles.get(p.axis); if (t) { applyTrial(t, p); touch(p.axis, t); } },
    gone: g => { tiles.delete(g.axis); lastFeed.delete(g.axis); touch(g.axis, null); },
    feed: fe => { lastFeed.set(fe.axis, fe); const t = tiles.get(fe.axis); if (t) touch(fe.axis, t); },
  }, snapshot);
  snapshot();

  window.dashboard.axes = () => Array.from(grid.children, e => e.getAttribute('data-axis'));
})();
