// The config API client: bearer token, JSON, RFC 9457 problem details turned into ApiProblem.
import { renew, token } from './auth.js';

export let API = '/api/v1';

export function setBase(base) { API = base; }

export class ApiProblem extends Error {
  constructor(status, body) {
    super(body?.detail || body?.title || `HTTP ${status}`);
    this.status = status;
    this.title = body?.title || `HTTP ${status}`;
    this.errors = Array.isArray(body?.errors) ? body.errors : [];
  }
}

export async function request(method, path, body, { raw = false, base = API, retry = true } = {}) {
  const headers = { Accept: raw ? '*/*' : 'application/json' };
  const t = await token();
  if (t) headers.Authorization = `Bearer ${t}`;
  if (body !== undefined) headers['Content-Type'] = 'application/json';
  const r = await fetch(`${base}${path}`, { method, headers, body: body === undefined ? undefined : JSON.stringify(body) });
  if (!r.ok) {
    const problem = await r.json().catch(() => ({}));
    if (r.status === 401 && retry) {
      // the token ran out in flight (or the clock is off): renew once and try again
      await renew().catch(() => {});
      return request(method, path, body, { raw, base, retry: false });
    }
    throw new ApiProblem(r.status, problem);
  }
  if (raw) return r;
  if (r.status === 204) return null;
  return r.json();
}

export const get = (path) => request('GET', path);
export const put = (path, body) => request('PUT', path, body);
export const post = (path, body) => request('POST', path, body);
export const del = (path) => request('DELETE', path);

// PUT raw bytes (a file) with the bearer token; the JSON answer, or an ApiProblem.
export async function upload(path, blob) {
  const t = await token();
  const headers = { Accept: 'application/json', 'Content-Type': blob.type || 'application/octet-stream' };
  if (t) headers.Authorization = `Bearer ${t}`;
  const r = await fetch(`${API}${path}`, { method: 'PUT', headers, body: blob });
  if (!r.ok) throw new ApiProblem(r.status, await r.json().catch(() => ({})));
  return r.json();
}
