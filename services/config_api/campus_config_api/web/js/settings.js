// A camera's settings form, generated from CameraConfig's JSON Schema (so it covers every field), with the
// plain labels and basic / advanced groups of fields.js. Zones, lines, remove areas and the map calibration
// are edited in the drawing editor, not here (the form sends them back unchanged). Errors from the API
// (RFC 9457 problem details with field paths) are shown at the field they name.
import { get, put, ApiProblem } from './api.js';
import { h, clear, toast, localTime } from './dom.js';
import { isAdmin } from './auth.js';
import { SECTIONS, labelOf, isBasic, helpOf } from './fields.js';

const READ_ONLY = new Set(['camera_id', 'revision', 'updated_at']);
// edited in the drawing editor (#/cameras/<id>/draw)
const DRAWN = ['zones', 'lines', 'remove_areas', 'map_calibration'];

function resolve(schema, root) {
  if (schema && schema.$ref) return resolve(root.$defs[schema.$ref.split('/').pop()], root);
  return schema || {};
}

// {nullable, base} of a property schema (pydantic writes Optional[X] as anyOf [X, null]).
function unwrap(schema, root) {
  const s = resolve(schema, root);
  if (Array.isArray(s.anyOf)) {
    const rest = s.anyOf.filter((x) => x.type !== 'null');
    const nullable = rest.length < s.anyOf.length;
    if (rest.length === 1) return { nullable, base: { ...resolve(rest[0], root), description: s.description ?? rest[0].description, title: s.title } };
    return { nullable, base: s };
  }
  return { nullable: false, base: s };
}

const idOf = (path) => `f-${path.replace(/[^a-zA-Z0-9]+/g, '-')}`;

function label(path, base, schema) {
  const help = helpOf(path, schema.description || base.description);
  return h('label', { for: idOf(path), title: path }, labelOf(path), help ? h('span', { class: 'help' }, help) : null);
}

function scalarInput(path, base, value, nullable) {
  const id = idOf(path);
  const common = { id, name: path, dataset: { path }, 'aria-describedby': `${id}-err` };
  const type = base.type;
  if (Array.isArray(base.enum) || base.const !== undefined) {
    const options = base.enum || [base.const];
    const sel = h('select', common, nullable ? h('option', { value: '' }, '(default)') : null,
      options.map((o) => h('option', { value: String(o), selected: value === o }, String(o))));
    return { el: sel, read: () => (sel.value === '' ? null : sel.value) };
  }
  if (type === 'boolean') {
    if (nullable) {
      const sel = h('select', common, h('option', { value: '' }, '(default)'),
        h('option', { value: 'true', selected: value === true }, 'true'), h('option', { value: 'false', selected: value === false }, 'false'));
      return { el: sel, read: () => (sel.value === '' ? null : sel.value === 'true') };
    }
    const box = h('input', { ...common, type: 'checkbox', checked: !!value });
    return { el: box, read: () => box.checked };
  }
  if (type === 'number' || type === 'integer') {
    const attrs = { ...common, type: 'number', step: type === 'integer' ? '1' : 'any', value: value ?? '', placeholder: nullable ? 'default' : '' };
    if (base.minimum !== undefined) attrs.min = base.minimum;
    if (base.maximum !== undefined) attrs.max = base.maximum;
    const inp = h('input', attrs);
    return { el: inp, read: () => (inp.value.trim() === '' ? (nullable ? null : inp.value) : Number(inp.value)) };
  }
  const inp = h('input', { ...common, type: 'text', value: value ?? '', placeholder: nullable ? '(none)' : '' });
  return { el: inp, read: () => (inp.value === '' && nullable ? null : inp.value) };
}

function fieldFor(path, schema, value, root) {
  const { nullable, base } = unwrap(schema, root);
  const wrap = (control, read) => {
    const row = h('div', { class: 'field', dataset: { field: path } }, label(path, base, schema), control,
      h('div', { class: 'field-error', id: `${idOf(path)}-err`, role: 'alert' }));
    return { el: row, read };
  };
  if (base.type === 'array' && Array.isArray(base.prefixItems)) {
    const parts = base.prefixItems.map((sub, i) => scalarInput(`${path}.${i}`, unwrap(sub, root).base, value?.[i], false));
    const group = h('div', { class: 'tuple' }, parts.map((p) => p.el));
    const row = wrap(group, () => (nullable && parts.every((p) => p.el.value === '') ? null : parts.map((p) => p.read())));
    row.el.querySelector('label').setAttribute('for', idOf(`${path}.0`));
    return row;
  }
  if (base.type === 'array') {
    const inp = h('input', { id: idOf(path), type: 'text', dataset: { path }, value: (value || []).join(', '), 'aria-describedby': `${idOf(path)}-err` });
    const numeric = ['integer', 'number'].includes(resolve(base.items, root).type);
    return wrap(inp, () => inp.value.split(',').map((x) => x.trim()).filter(Boolean).map((x) => (numeric ? Number(x) : x)));
  }
  const sc = scalarInput(path, base, value, nullable);
  return wrap(sc.el, sc.read);
}

class FieldError extends Error {
  constructor(path, message) { super(message); this.path = path; }
}

// The form's leaf fields, section by section: [{section, path, field}] (objects such as detector are
// flattened into their settings; their values are put back together by read()).
function leaves(schema, config) {
  const out = [];
  for (const [key, sub] of Object.entries(schema.properties)) {
    if (READ_ONLY.has(key) || DRAWN.includes(key)) continue;
    const { base } = unwrap(sub, schema);
    if (base.type === 'object' && base.properties) {
      for (const [k, leaf] of Object.entries(base.properties)) {
        out.push({ section: key, path: `${key}.${k}`, field: fieldFor(`${key}.${k}`, leaf, config[key]?.[k], schema) });
      }
    } else {
      out.push({ section: '', path: key, field: fieldFor(key, sub, config[key], schema) });
    }
  }
  return out;
}

function drawnSummary(config, cameraId, admin) {
  const n = (k, one, many) => { const c = (config[k] || []).length; return `${c} ${c === 1 ? one : many}`; };
  const calib = config.map_calibration ? `map calibration: ${config.map_calibration.method}` : 'no map calibration';
  return h('div', { class: 'note', id: 'drawn-summary' },
    `${n('zones', 'zone', 'zones')}, ${n('lines', 'line', 'lines')}, ${n('remove_areas', 'remove area', 'remove areas')}, ${calib}. `,
    h('a', { href: `#/cameras/${cameraId}/draw` }, admin ? 'Edit them in the drawing editor' : 'See them in the drawing editor'), '.');
}

function clearErrors(form) {
  for (const el of form.querySelectorAll('.field-error')) el.textContent = '';
  for (const el of form.querySelectorAll('[aria-invalid]')) el.removeAttribute('aria-invalid');
  for (const el of form.querySelectorAll('.has-error')) el.classList.remove('has-error');
}

// Shows an error at the field its path names (or the closest enclosing field).
export function showFieldError(form, path, message) {
  let p = path;
  while (p) {
    const row = form.querySelector(`[data-field="${CSS.escape(p)}"]`);
    if (row) {
      row.closest('details')?.setAttribute('open', '');
      row.classList.add('has-error');
      const box = row.querySelector(':scope > .field-error');
      box.textContent = box.textContent ? `${box.textContent}; ${message}` : message;
      const control = row.querySelector('input, select, textarea');
      if (control) control.setAttribute('aria-invalid', 'true');
      return row;
    }
    p = p.includes('.') ? p.slice(0, p.lastIndexOf('.')) : '';
  }
  return null;
}

export async function settingsPage(main, cameraId, schema) {
  let config = await get(`/cameras/${cameraId}/config`);
  const summary = h('div', { id: 'form-summary', role: 'alert' });
  const form = h('form', { id: 'settings', novalidate: true });
  const ro = h('p', { class: 'muted' });

  const admin = isAdmin();
  function render() {
    clear(form);
    ro.textContent = `Camera ${config.camera_id} · revision ${config.revision} · last change ${config.updated_at ? localTime(config.updated_at) : '–'}`;
    const fields = leaves(schema, config);
    const group = (basic) => Object.entries(SECTIONS).map(([section, title]) => {
      const mine = fields.filter((f) => f.section === section && isBasic(f.path) === basic);
      return mine.length ? h('fieldset', { dataset: { field: section || 'camera' } }, h('legend', {}, title), mine.map((f) => f.field.el)) : null;
    });
    const advanced = h('details', { id: 'advanced' },
      h('summary', {}, 'Advanced settings (detection, tracking and matching parameters; empty fields use the defaults)'),
      group(false));
    // a viewer reads the settings: every control disabled, no Save button (the API would refuse it: 403)
    const body = h('fieldset', { class: 'plain', id: 'settings-fields', disabled: !admin },
      h('h2', { class: 'group' }, 'Basic settings'), group(true), drawnSummary(config, cameraId, admin), advanced);
    form.append(
      admin ? null : h('p', { class: 'note', id: 'read-only' }, 'Read-only: your role (viewer) may look at the settings but not change them.'),
      body,
      h('div', { class: 'bar sticky' },
        admin ? h('button', { type: 'submit', class: 'primary', id: 'save' }, 'Save (new revision)') : null,
        h('a', { href: `#/cameras/${cameraId}/draw` }, admin ? 'Draw zones, lines, remove areas' : 'See zones, lines, remove areas')));
    form.onsubmit = async (e) => {
      e.preventDefault();
      if (!admin) return;
      clearErrors(form);
      clear(summary);
      let doc;
      try {
        doc = { ...structuredClone(config) };
        for (const { section, path, field } of fields) {
          if (section) doc[section] = { ...doc[section], [path.slice(section.length + 1)]: field.read() };
          else doc[path] = field.read();
        }
      } catch (err) {
        if (err instanceof FieldError) { showFieldError(form, err.path, err.message)?.querySelector('input, select')?.focus(); return; }
        throw err;
      }
      try {
        const before = config.revision;
        config = await put(`/cameras/${cameraId}/config?base_revision=${config.revision}`, doc);
        // the API writes no revision for a document equal to the head (it answers with the head)
        toast(config.revision === before ? `Nothing changed: still revision ${before}` : `Saved: revision ${config.revision}`);
        render();
      } catch (err) {
        if (!(err instanceof ApiProblem)) throw err;
        summary.append(h('p', { class: 'error' }, `${err.title}: ${err.message}`),
          err.errors.length ? h('ul', {}, err.errors.map((x) => h('li', {}, h('code', {}, x.path), ' ', x.detail))) : null);
        let first = null;
        for (const x of err.errors) {
          const row = showFieldError(form, x.path, x.detail);
          first = first || row;
        }
        (first?.querySelector('input, select, textarea') || summary).focus?.();
      }
    };
  }
  clear(main).append(h('section', {}, h('h1', {}, `Settings: ${config.name}`), ro, summary, form));
  render();
}
