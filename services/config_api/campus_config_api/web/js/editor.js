// Drawing editor over the camera's privacy-blurred snapshot: zones, lines (with their two direction
// names), remove areas and map calibration point pairs, point by point. Points are normalised (x, y) in
// [0, 1] of the frame (x right, y down), as in CameraConfig. Keyboard: Tab to a point, arrows move it
// (Shift: faster), Delete removes it; Enter finishes a shape, Escape cancels the tool.
import { get, put, request, ApiProblem } from './api.js';
import { h, s, clear, toast } from './dom.js';
import { isAdmin } from './auth.js';

const STEP = 0.005;
const FAST_STEP = 0.025;
const MIN_POINTS = { zones: 3, remove_areas: 3, lines: 2 };
const KIND_LABEL = { zones: 'Zone', lines: 'Line', remove_areas: 'Remove area', pairs: 'Map point' };

const clamp = (v) => Math.min(1, Math.max(0, Math.round(v * 10000) / 10000));

function uniqueName(items, stem) {
  const names = new Set(items.map((x) => x.name));
  for (let i = 1; ; i += 1) if (!names.has(`${stem}${i}`)) return `${stem}${i}`;
}

// A new zone's or line's immutable id (CameraConfig: [a-z0-9_-], unique within the camera): the stem and
// 6 random hex digits. The id stays when the item is renamed (only `name` is edited), so its events,
// counts and Home Assistant entities stay too.
function newId(items, stem) {
  const ids = new Set(items.map((x) => x.id));
  for (;;) {
    const bytes = crypto.getRandomValues(new Uint8Array(3));
    const id = `${stem}-${Array.from(bytes, (b) => b.toString(16).padStart(2, '0')).join('')}`;
    if (!ids.has(id)) return id;
  }
}

export async function editorPage(main, cameraId) {
  let config = await get(`/cameras/${cameraId}/config`);
  // a viewer sees the drawing: no tools, no Save, points cannot be moved, properties disabled
  const admin = isAdmin();
  const st = {
    zones: structuredClone(config.zones),
    lines: structuredClone(config.lines),
    remove_areas: structuredClone(config.remove_areas),
    pairs: config.map_calibration?.method === 'homography' ? structuredClone(config.map_calibration.pairs) : [],
    tool: null, draft: [], selected: null, fit: null, dirty: false,
  };
  const [W, H] = config.frame_size_px;
  const img = h('img', { id: 'snapshot', alt: `Privacy-blurred snapshot of ${config.name}`, width: W, height: H });
  const svg = s('svg', { id: 'overlay', viewBox: `0 0 ${W} ${H}`, preserveAspectRatio: 'none', role: 'group', 'aria-label': 'Drawing area' });
  const stage = h('div', { class: 'stage' }, img, svg);
  stage.style.aspectRatio = `${W} / ${H}`;
  stage.style.width = `min(100%, calc(78vh * ${W / H}))`;
  const FONT = Math.max(W, H) / 40;
  const snapNote = h('p', { class: 'muted', id: 'snapshot-note' });
  const toolNote = h('p', { class: 'tool-note', id: 'tool-note', 'aria-live': 'polite' });
  const list = h('div', { id: 'items' });
  const props = h('fieldset', { id: 'props', class: 'plain', disabled: !admin });
  const fitBox = h('div', { id: 'fit', 'aria-live': 'polite' });
  const summary = h('div', { id: 'editor-errors', role: 'alert' });

  const toolButton = (tool, text) => h('button', { type: 'button', dataset: { tool }, onclick: () => setTool(tool) }, text);
  clear(main).append(h('section', {},
    h('div', { class: 'bar' }, h('h1', {}, `Zones & lines: ${config.name}`),
      h('button', { type: 'button', id: 'new-snapshot', onclick: loadSnapshot }, 'New snapshot')),
    snapNote,
    h('div', { class: 'editor' },
      h('div', { class: 'stage-wrap' }, stage, toolNote),
      h('aside', { class: 'panel' },
        admin
          ? h('div', { class: 'tools', role: 'toolbar', 'aria-label': 'Drawing tools' },
            toolButton('zones', 'New zone'), toolButton('lines', 'New line'), toolButton('remove_areas', 'New remove area'),
            toolButton('pairs', 'Map point pair'),
            h('button', { type: 'button', id: 'finish', onclick: finishShape }, 'Finish shape'),
            h('button', { type: 'button', id: 'cancel-tool', onclick: () => setTool(null) }, 'Cancel'))
          : h('p', { class: 'note', id: 'read-only' }, 'Read-only: your role (viewer) may look at the drawing but not change it.'),
        summary, list, props, fitBox,
        h('div', { class: 'bar' },
          admin ? h('button', { type: 'button', class: 'primary', id: 'save-drawing', onclick: save }, 'Save (new revision)') : null,
          h('span', { class: 'muted', id: 'revision' }, `revision ${config.revision}`)),
      ),
    ),
  ));

  async function loadSnapshot() {
    snapNote.textContent = 'Asking the camera for a privacy-blurred snapshot…';
    try {
      const r = await request('POST', `/cameras/${cameraId}/snapshot`, undefined, { raw: true });
      const blob = await r.blob();
      if (img.src.startsWith('blob:')) URL.revokeObjectURL(img.src);
      img.src = URL.createObjectURL(blob);
      snapNote.textContent = `Snapshot ${new Date().toLocaleTimeString()}: ${r.headers.get('X-People-Blurred') ?? '?'} people blurred; it is not stored.`;
    } catch (err) {
      img.removeAttribute('src');
      snapNote.textContent = `No snapshot (${err.message}); drawing on a blank frame of ${W}×${H}.`;
    }
  }

  function setTool(tool) {
    st.tool = tool; st.draft = [];
    for (const b of main.querySelectorAll('[data-tool]')) b.setAttribute('aria-pressed', String(b.dataset.tool === tool));
    const notes = {
      zones: 'Click the snapshot to add the zone\'s corners, then Finish shape (or Enter).',
      remove_areas: 'Click the snapshot to add the remove area\'s corners, then Finish shape (or Enter).',
      lines: 'Click the line\'s start, then its end.',
      pairs: 'Click a point on the ground, then type where it is on the campus map (metres).',
      append: 'Click to add points to the selected shape; Escape when done.',
    };
    toolNote.textContent = tool ? notes[tool] : '';
    draw();
  }

  function pointFrom(ev) {
    const r = svg.getBoundingClientRect();
    return [clamp((ev.clientX - r.left) / r.width), clamp((ev.clientY - r.top) / r.height)];
  }

  svg.addEventListener('click', (ev) => {
    if (!st.tool || ev.target.classList?.contains('handle')) return;
    const p = pointFrom(ev);
    if (st.tool === 'pairs') {
      st.pairs.push({ image: p, map_m: [0, 0] });
      select('pairs', st.pairs.length - 1);
      st.dirty = true; setTool(null); refit();
      props.querySelector('input')?.focus();
      return;
    }
    if (st.tool === 'append' && st.selected && st.selected.kind !== 'lines' && st.selected.kind !== 'pairs') {
      st[st.selected.kind][st.selected.index].polygon.push(p);
      st.dirty = true; draw(); return;
    }
    st.draft.push(p);
    if (st.tool === 'lines' && st.draft.length === 2) finishShape();
    else draw();
  });

  function finishShape() {
    const kind = st.tool;
    if (!kind || kind === 'pairs' || kind === 'append') { setTool(null); return; }
    if (st.draft.length < MIN_POINTS[kind]) { toast(`${KIND_LABEL[kind]} needs at least ${MIN_POINTS[kind]} points`, 'error'); return; }
    if (kind === 'zones') st.zones.push({ id: newId(st.zones, 'zone'), name: uniqueName(st.zones, 'zone'), polygon: st.draft });
    if (kind === 'remove_areas') st.remove_areas.push({ name: uniqueName(st.remove_areas, 'remove'), polygon: st.draft });
    if (kind === 'lines') st.lines.push({ id: newId(st.lines, 'line'), name: uniqueName(st.lines, 'line'), start: st.draft[0], end: st.draft[1], directions: { left_to_right: 'in', right_to_left: 'out' } });
    const items = st[kind];
    st.dirty = true;
    setTool(null);
    select(kind, items.length - 1);
    props.querySelector('input')?.focus();
  }

  main.addEventListener('keydown', (ev) => {
    if (ev.target.tagName === 'INPUT' || ev.target.tagName === 'TEXTAREA') return;
    if (ev.key === 'Enter' && st.tool && st.tool !== 'append') { ev.preventDefault(); finishShape(); }
    if (ev.key === 'Escape') setTool(null);
  });

  function pointsOf(kind, item) {
    if (kind === 'lines') return [item.start, item.end];
    if (kind === 'pairs') return [item.image];
    return item.polygon;
  }

  function setPoint(kind, index, k, p) {
    const item = st[kind][index];
    if (kind === 'lines') item[k === 0 ? 'start' : 'end'] = p;
    else if (kind === 'pairs') item.image = p;
    else item.polygon[k] = p;
    st.dirty = true;
  }

  function removePoint(kind, index, k) {
    const item = st[kind][index];
    if (kind === 'lines' || kind === 'pairs' || item.polygon.length <= MIN_POINTS[kind]) {
      toast(`A ${KIND_LABEL[kind].toLowerCase()} keeps at least ${MIN_POINTS[kind] || 1} points; delete the whole item instead`, 'error');
      return;
    }
    item.polygon.splice(k, 1);
    st.dirty = true;
    draw();
  }

  function handle(kind, index, k, p, name) {
    const r = Math.max(W, H) / 110;
    const c = s('circle', { class: 'handle', cx: p[0] * W, cy: p[1] * H, r, tabindex: 0, role: 'button',
      'aria-label': `${KIND_LABEL[kind]} ${name}, point ${k + 1} at ${p[0].toFixed(3)}, ${p[1].toFixed(3)}`,
      dataset: { kind, index, k } });
    if (!admin) return c;
    c.addEventListener('pointerdown', (ev) => {
      ev.preventDefault(); c.setPointerCapture(ev.pointerId); select(kind, index, false);
      const move = (e) => { setPoint(kind, index, k, pointFrom(e)); c.setAttribute('cx', pointFrom(e)[0] * W); c.setAttribute('cy', pointFrom(e)[1] * H); drawShapes(); };
      const up = () => { c.removeEventListener('pointermove', move); c.removeEventListener('pointerup', up); draw(); if (kind === 'pairs') refit(); };
      c.addEventListener('pointermove', move); c.addEventListener('pointerup', up);
    });
    c.addEventListener('keydown', (ev) => {
      const d = ev.shiftKey ? FAST_STEP : STEP;
      const moves = { ArrowLeft: [-d, 0], ArrowRight: [d, 0], ArrowUp: [0, -d], ArrowDown: [0, d] };
      if (moves[ev.key]) {
        ev.preventDefault();
        const cur = pointsOf(kind, st[kind][index])[k];
        setPoint(kind, index, k, [clamp(cur[0] + moves[ev.key][0]), clamp(cur[1] + moves[ev.key][1])]);
        draw(); if (kind === 'pairs') refit();
        svg.querySelector(`.handle[data-kind="${kind}"][data-index="${index}"][data-k="${k}"]`)?.focus();
      } else if (ev.key === 'Delete' || ev.key === 'Backspace') {
        ev.preventDefault(); removePoint(kind, index, k);
      }
    });
    return c;
  }

  const shapes = s('g', { class: 'shapes' });
  const handles = s('g', { class: 'handles' });
  svg.append(shapes, handles);

  function drawShapes() {
    clear(shapes);
    const sel = (kind, i) => (st.selected && st.selected.kind === kind && st.selected.index === i ? ' selected' : '');
    const pts = (poly) => poly.map((p) => `${p[0] * W},${p[1] * H}`).join(' ');
    st.remove_areas.forEach((a, i) => shapes.append(s('polygon', { class: `remove${sel('remove_areas', i)}`, points: pts(a.polygon) })));
    st.zones.forEach((z, i) => {
      shapes.append(s('polygon', { class: `zone${sel('zones', i)}`, points: pts(z.polygon) }));
      const cx = z.polygon.reduce((a, p) => a + p[0], 0) / z.polygon.length;
      const cy = z.polygon.reduce((a, p) => a + p[1], 0) / z.polygon.length;
      shapes.append(s('text', { class: 'label', x: cx * W, y: cy * H, 'font-size': FONT }, z.name));
    });
    st.lines.forEach((ln, i) => {
      const [x1, y1, x2, y2] = [ln.start[0] * W, ln.start[1] * H, ln.end[0] * W, ln.end[1] * H];
      shapes.append(s('line', { class: `cline${sel('lines', i)}`, x1, y1, x2, y2 }));
      // The left_to_right direction: from the left side of start->end to its right side (image y down).
      const [mx, my] = [(x1 + x2) / 2, (y1 + y2) / 2];
      const len = Math.hypot(x2 - x1, y2 - y1) || 1;
      const [nx, ny] = [-(y2 - y1) / len, (x2 - x1) / len];
      const a = Math.max(W, H) / 25;
      shapes.append(
        s('line', { class: 'arrow', x1: mx - nx * a, y1: my - ny * a, x2: mx + nx * a, y2: my + ny * a, 'marker-end': 'url(#arrowhead)' }),
        // each direction's name on the side people arrive at when they cross that way
        s('text', { class: 'label small', x: mx + nx * a * 1.2, y: my + ny * a * 1.2 + FONT / 3, 'font-size': FONT * 0.8, 'text-anchor': nx >= 0 ? 'start' : 'end' }, ln.directions?.left_to_right ?? 'in'),
        s('text', { class: 'label small', x: mx - nx * a * 1.2, y: my - ny * a * 1.2 + FONT / 3, 'font-size': FONT * 0.8, 'text-anchor': nx >= 0 ? 'end' : 'start' }, ln.directions?.right_to_left ?? 'out'),
        s('text', { class: 'label', x: x1 + FONT / 3, y: y1 + FONT * 1.2, 'font-size': FONT }, ln.name),
      );
    });
    st.pairs.forEach((p, i) => {
      const [x, y] = [p.image[0] * W, p.image[1] * H];
      shapes.append(s('text', { class: 'label pair', x: x + FONT / 3, y: y - FONT / 3, 'font-size': FONT * 0.8 }, `P${i + 1}`));
    });
    if (st.draft.length) {
      shapes.append(s('polyline', { class: 'draft', points: pts(st.draft) }));
      st.draft.forEach((p) => shapes.append(s('circle', { class: 'draft-pt', cx: p[0] * W, cy: p[1] * H, r: Math.max(W, H) / 160 })));
    }
  }

  function draw() {
    drawShapes();
    clear(handles);
    for (const kind of ['zones', 'lines', 'remove_areas', 'pairs']) {
      st[kind].forEach((item, i) => pointsOf(kind, item).forEach((p, k) => handles.append(handle(kind, i, k, p, item.name ?? `P${i + 1}`))));
    }
    renderList();
  }

  function select(kind, index, redraw = true) {
    st.selected = { kind, index };
    renderProps();
    if (redraw) draw();
  }

  function renderList() {
    clear(list);
    for (const kind of ['zones', 'lines', 'remove_areas', 'pairs']) {
      const items = st[kind];
      list.append(h('h2', { class: 'small-h' }, `${KIND_LABEL[kind]}s (${items.length})`));
      const ul = h('ul', { class: 'items' });
      items.forEach((item, i) => {
        const isSel = st.selected?.kind === kind && st.selected.index === i;
        const err = kind === 'pairs' && st.fit?.ok ? ` · error ${st.fit.errors_m[i]?.toFixed(2)} m` : '';
        ul.append(h('li', { dataset: { field: `${kind === 'pairs' ? 'map_calibration.pairs' : kind}.${i}` }, class: isSel ? 'selected' : '' },
          h('button', { type: 'button', class: 'link', 'aria-pressed': String(isSel), onclick: () => select(kind, i) }, item.name ?? `P${i + 1}`),
          h('span', { class: 'muted small' }, ` ${pointsOf(kind, item).length} pt${err}`),
          admin ? h('button', { type: 'button', class: 'danger small', 'aria-label': `Delete ${KIND_LABEL[kind]} ${item.name ?? i + 1}`, onclick: () => {
            items.splice(i, 1); st.selected = null; st.dirty = true; renderProps(); draw(); if (kind === 'pairs') refit();
          } }, 'Delete') : null,
          h('div', { class: 'field-error' })));
      });
      list.append(ul);
    }
  }

  function textField(labelText, value, onInput, attrs = {}) {
    const id = `p-${labelText.replace(/\W+/g, '-')}`;
    return h('div', { class: 'field' }, h('label', { for: id }, labelText),
      h('input', { id, value: value ?? '', ...attrs, oninput: (e) => { onInput(e.target.value); st.dirty = true; drawShapes(); } }));
  }

  function renderProps() {
    clear(props);
    const sel = st.selected;
    if (!sel || !st[sel.kind][sel.index]) return;
    const item = st[sel.kind][sel.index];
    props.append(h('h2', { class: 'small-h' }, `${KIND_LABEL[sel.kind]} properties`));
    if (sel.kind !== 'pairs') props.append(textField('Name', item.name, (v) => { item.name = v; renderList(); }, { id: 'prop-name' }));
    if (item.id) props.append(h('p', { class: 'muted', id: 'prop-id' }, 'Id (kept on rename): ', h('code', {}, item.id)));
    if (sel.kind === 'zones') {
      props.append(
        textField('Inside name', item.inside_name ?? 'inside', (v) => { item.inside_name = v; }),
        textField('Outside name', item.outside_name ?? 'outside', (v) => { item.outside_name = v; }),
        textField('Capacity (people, empty: none)', item.capacity ?? '', (v) => { item.capacity = v === '' ? null : Number(v); }, { type: 'number', min: 1 }),
        textField('Seconds inside / outside before it counts', item.min_inside_s ?? 0.25, (v) => { if (v === '') delete item.min_inside_s; else item.min_inside_s = Number(v); }, { type: 'number', min: 0, step: 0.05 }),
      );
    }
    if (sel.kind === 'lines') {
      item.directions = item.directions || { left_to_right: 'in', right_to_left: 'out' };
      props.append(
        textField('Direction left → right name', item.directions.left_to_right, (v) => { item.directions.left_to_right = v; }, { id: 'prop-ltr' }),
        textField('Direction right → left name', item.directions.right_to_left, (v) => { item.directions.right_to_left = v; }, { id: 'prop-rtl' }),
        h('div', { class: 'field' }, h('label', {},
          h('input', { type: 'checkbox', checked: !!item.handoff, onchange: (e) => { item.handoff = e.target.checked; st.dirty = true; } }),
          ' handoff line (people leaving/entering here are re-identified)')),
      );
    }
    if (sel.kind === 'pairs') {
      props.append(
        h('p', { class: 'muted small' }, `Image point ${item.image[0].toFixed(4)}, ${item.image[1].toFixed(4)}`),
        textField('Map x (m)', item.map_m[0], (v) => { item.map_m[0] = Number(v); refit(); }, { type: 'number', step: 'any', id: 'pair-x' }),
        textField('Map y (m)', item.map_m[1], (v) => { item.map_m[1] = Number(v); refit(); }, { type: 'number', step: 'any', id: 'pair-y' }),
      );
    }
    if (sel.kind === 'zones' || sel.kind === 'remove_areas') {
      props.append(h('button', { type: 'button', onclick: () => setTool('append') }, 'Add points to this shape'));
    }
  }

  let fitTimer = null;
  function refit() {
    clearTimeout(fitTimer);
    fitTimer = setTimeout(async () => {
      clear(fitBox);
      if (!st.pairs.length) { st.fit = null; renderList(); return; }
      if (st.pairs.length < 4) { fitBox.append(h('p', { class: 'muted' }, `Map calibration: ${st.pairs.length} of at least 4 point pairs.`)); return; }
      try {
        st.fit = await request('POST', '/web/calibration-fit', { pairs: st.pairs }, { base: '' });
      } catch (err) { fitBox.append(h('p', { class: 'error' }, err.message)); return; }
      fitBox.append(st.fit.ok
        ? h('p', { id: 'reprojection' }, `Reprojection error: RMS ${st.fit.rms_m.toFixed(3)} m, median ${st.fit.median_m.toFixed(3)} m, max ${st.fit.max_m.toFixed(3)} m (${st.fit.inliers.filter(Boolean).length}/${st.pairs.length} inliers)`)
        : h('p', { class: 'error', id: 'reprojection' }, `No homography: ${st.fit.problem}`));
      renderList();
    }, 250);
  }

  async function save() {
    clear(summary);
    for (const el of list.querySelectorAll('.field-error')) el.textContent = '';
    if (st.draft.length) {
      // an unfinished shape is never saved nor dropped silently: the user finishes or cancels it
      const kind = st.tool;
      summary.append(h('p', { class: 'error', id: 'draft-blocks-save', tabindex: -1 },
        `Not saved: the ${KIND_LABEL[kind].toLowerCase()} you are drawing has ${st.draft.length} of at least ${MIN_POINTS[kind]} points. `
        + 'Add points and press Finish shape, or Cancel it, then save.'));
      summary.querySelector('p').focus();
      return;
    }
    const before = config.revision;
    const doc = { ...config, zones: st.zones, lines: st.lines, remove_areas: st.remove_areas };
    if (st.pairs.length) doc.map_calibration = { method: 'homography', pairs: st.pairs };
    else if (config.map_calibration?.method === 'homography') doc.map_calibration = null;
    try {
      config = await put(`/cameras/${cameraId}/config?base_revision=${config.revision}`, doc);
      st.dirty = false;
      main.querySelector('#revision').textContent = `revision ${config.revision}`;
      // the API writes no revision for a document equal to the head (it answers with the head)
      toast(config.revision === before ? `Nothing changed: still revision ${before}` : `Saved: revision ${config.revision}`);
    } catch (err) {
      if (!(err instanceof ApiProblem)) throw err;
      summary.append(h('p', { class: 'error' }, `${err.title}: ${err.message}`),
        h('ul', {}, err.errors.map((x) => h('li', {}, h('code', {}, x.path), ' ', x.detail))));
      for (const x of err.errors) {
        const parts = x.path.split('.');
        const key = parts[0] === 'map_calibration' ? `map_calibration.pairs.${parts[2]}` : `${parts[0]}.${parts[1]}`;
        const li = list.querySelector(`[data-field="${CSS.escape(key)}"] .field-error`);
        if (li) li.textContent = x.detail;
      }
      summary.focus?.();
    }
  }

  svg.append(s('defs', {}, s('marker', { id: 'arrowhead', viewBox: '0 0 10 10', refX: 8, refY: 5, markerWidth: 5, markerHeight: 5, orient: 'auto-start-reverse' },
    s('path', { d: 'M 0 0 L 10 5 L 0 10 z', class: 'arrowhead' }))));
  draw();
  refit();
  await loadSnapshot();
  const beforeUnload = (e) => { if (st.dirty) e.preventDefault(); };
  window.addEventListener('beforeunload', beforeUnload);
  return () => { window.removeEventListener('beforeunload', beforeUnload); if (img.src.startsWith('blob:')) URL.revokeObjectURL(img.src); };
}
