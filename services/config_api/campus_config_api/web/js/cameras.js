// Cameras with live status (online, fps, applied revision, last heartbeat) and "refresh all". Whether a
// camera is online is the API's `state` (campus_shared.camera_status: its detector's and tracker's
// heartbeats); this page shows it and never decides it.
import { get, post } from './api.js';
import { h, clear, toast, ago } from './dom.js';
import { isAdmin } from './auth.js';

const POLL_MS = 3000;

const STATE_PILL = { online: 'ok', degraded: 'warn', offline: 'bad' };

function cameraStatus(cameraId, services) {
  const mine = services.filter((s) => s.cameras.includes(cameraId));
  const fps = mine.map((s) => s.stats?.[`${cameraId}.fps`] ?? s.fps).filter((v) => typeof v === 'number');
  const applied = Object.fromEntries(mine.map((s) => [s.service, s.config_revisions?.[cameraId]]));
  const last = mine.map((s) => s.last_heartbeat).sort().at(-1);
  const errors = mine.map((s) => s.config_errors?.[cameraId]).filter(Boolean);
  return { mine, fps, applied, last, errors };
}

export async function camerasPage(main) {
  let refreshId = null;
  const table = h('tbody');
  const servicesBody = h('tbody');
  const note = h('p', { class: 'muted', id: 'refresh-note' });
  clear(main).append(
    h('section', {},
      h('div', { class: 'bar' },
        h('h1', {}, 'Cameras'),
        isAdmin() ? h('button', { id: 'refresh-all', onclick: refreshAll }, 'Refresh all') : null,
      ),
      note,
      h('div', { class: 'scroll' },
        h('table', { id: 'cameras' },
          h('caption', { class: 'sr-only' }, 'Cameras and their live status'),
          h('thead', {}, h('tr', {},
            ['Camera', 'Area', 'Status', 'FPS', 'Stored rev.', 'Applied rev. (detector / tracker)', 'Last heartbeat', ''].map((t) => h('th', { scope: 'col' }, t)))),
          table)),
      h('h2', {}, 'Services'),
      h('div', { class: 'scroll' },
        h('table', { id: 'services' },
          h('thead', {}, h('tr', {}, ['Service', 'Instance', 'State', 'Cameras', 'FPS', 'Heartbeat', 'Refresh'].map((t) => h('th', { scope: 'col' }, t)))),
          servicesBody)),
    ),
  );

  async function load() {
    const [cameras, services] = await Promise.all([get('/cameras'), get('/services')]);
    clear(table);
    if (!cameras.length) table.append(h('tr', {}, h('td', { colspan: 8, class: 'muted' }, 'No cameras yet.')));
    for (const c of cameras) {
      const st = cameraStatus(c.camera_id, services);
      const state = c.state ?? 'unknown';
      const applied = ['detector', 'tracker'].map((svc) => st.applied[svc] ?? '–').join(' / ');
      const inSync = Object.values(st.applied).filter((r) => r !== undefined).every((r) => r === c.revision);
      table.append(h('tr', { dataset: { camera: c.camera_id } },
        h('th', { scope: 'row' }, h('span', { class: 'cam-name' }, c.name), h('br'), h('code', {}, c.camera_id)),
        h('td', { dataset: { label: 'Area' } }, c.area),
        h('td', { dataset: { label: 'Status' } }, h('span', { class: `pill ${STATE_PILL[state] ?? 'bad'}`, dataset: { status: state }, title: c.state_reason }, state),
          st.errors.length ? h('div', { class: 'error small' }, st.errors.join('; ')) : null),
        h('td', { dataset: { label: 'FPS' } }, st.fps.length ? st.fps.map((f) => f.toFixed(1)).join(' / ') : '–'),
        h('td', { class: 'rev-stored', dataset: { label: 'Stored revision' } }, String(c.revision)),
        h('td', { class: `rev-applied ${inSync ? '' : 'warn'}`, dataset: { applied, label: 'Applied (detector / tracker)' } }, applied),
        h('td', { dataset: { label: 'Last heartbeat' } }, ago(st.last)),
        h('td', { class: 'actions' },
          h('a', { href: `#/cameras/${c.camera_id}/settings` }, 'Settings'), ' ',
          h('a', { href: `#/cameras/${c.camera_id}/draw` }, 'Zones & lines')),
      ));
    }
    clear(servicesBody);
    for (const s of services) {
      servicesBody.append(h('tr', {},
        h('td', {}, s.service), h('td', {}, s.instance),
        h('td', {}, h('span', { class: `pill ${s.online ? 'ok' : 'bad'}` }, s.online ? s.state : 'offline')),
        h('td', {}, s.cameras.join(', ') || '–'),
        h('td', {}, s.fps == null ? '–' : s.fps.toFixed(1)),
        h('td', {}, ago(s.last_heartbeat)),
        h('td', {}, s.answered_refresh == null ? '–' : s.answered_refresh ? 'answered' : 'waiting'),
      ));
    }
  }

  async function refreshAll() {
    try {
      const r = await post('/services/refresh');
      refreshId = r.request_id;
      note.textContent = `Pinged ${r.pinged.join(', ') || 'no services'}; services that answer are marked below.`;
      setTimeout(load, 1000);
    } catch (err) {
      toast(err.message, 'error');
    }
  }

  await load();
  const timer = setInterval(() => load().catch((e) => toast(e.message, 'error')), POLL_MS);
  return () => { clearInterval(timer); void refreshId; };
}
