// A camera's settings form, generated from CameraConfig's JSON Schema (so it covers every field). Errors
// from the API (RFC 9457 problem details with field paths) are shown at the field they name.
import { get, put, ApiProblem } from './api.js';
import { h, clear, toast } from './dom.js';
import { isAdmin } from './auth.js';

const READ_ONLY = new Set(['camera_id', 'revision', 'updated_at']);
const AS_JSON = new Set(['zones', 'lines', 'remove_areas', 'map_calibration']);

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
  const name = path.split('.').pop();
  return h('label', { for: idOf(path) }, name.replace(/_/g, ' '), ' ', h('code', { class: 'muted small' }, path),
    (schema.description || base.description) ? h('span', { class: 'help' }, schema.description || base.description) : null);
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
  if (AS_JSON.has(path)) {
    const ta = h('textarea', { id: idOf(path), dataset: { path }, rows: 4, spellcheck: 'false', 'aria-describedby': `${idOf(path)}-err` },
      JSON.stringify(value ?? null, null, 1));
    return wrap(ta, () => {
      try { return JSON.parse(ta.value || 'null'); } catch { throw new FieldError(path, 'not valid JSON'); }
    });
  }
  if (base.type === 'object' && base.properties) {
    const parts = Object.entries(base.properties).map(([k, sub]) => [k, fieldFor(`${path}.${k}`, sub, value?.[k], root)]);
    const box = h('fieldset', { dataset: { field: path } }, h('legend', {}, path), parts.map(([, p]) => p.el),
      h('div', { class: 'field-error', id: `${idOf(path)}-err`, role: 'alert' }));
    return { el: box, read: () => Object.fromEntries(parts.map(([k, p]) => [k, p.read()])) };
  }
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
    ro.textContent = `Camera ${config.camera_id} · revision ${config.revision} · last change ${config.updated_at || '–'}`;
    const fields = Object.entries(schema.properties)
      .filter(([k]) => !READ_ONLY.has(k))
      .map(([k, sub]) => [k, fieldFor(k, sub, config[k], schema)]);
    // a viewer reads the settings: every control disabled, no Save button (the API would refuse it: 403)
    const body = h('fieldset', { class: 'plain', id: 'settings-fields', disabled: !admin }, fields.map(([, f]) => f.el));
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
        doc = { camera_id: config.camera_id, revision: config.revision, ...Object.fromEntries(fields.map(([k, f]) => [k, f.read()])) };
      } catch (err) {
        if (err instanceof FieldError) { showFieldError(form, err.path, err.message)?.querySelector('textarea')?.focus(); return; }
        throw err;
      }
      try {
        config = await put(`/cameras/${cameraId}/config?base_revision=${config.revision}`, doc);
        toast(`Saved: revision ${config.revision}`);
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
