// OIDC sign-in: authorization code flow with PKCE (S256) for a public client. The tokens live in
// sessionStorage (this tab only); the access token is sent as a bearer token to the API.
//
// Silent renewal: the provider's refresh token (Keycloak issues one with every code grant) buys a new
// access token before the current one expires, on a timer (at 70 % of its lifetime) and on demand when a
// request finds it about to expire, one renewal at a time. A refused renewal (SSO session ended) signs out
// to the sign-in page with the reason; a network failure is retried until the token has expired.

const KEY = 'campustrack.auth';
const PENDING = 'campustrack.pending';

let settings = null;
let discovery = null;
let renewing = null;
let renewTimer = null;
const listeners = new Set();
//: An access token this close to its expiry (ms) is renewed before use.
const MARGIN_MS = 5000;

function b64url(bytes) {
  return btoa(String.fromCharCode(...new Uint8Array(bytes))).replace(/\+/g, '-').replace(/\//g, '_').replace(/=+$/, '');
}

function randomString(n = 32) {
  return b64url(crypto.getRandomValues(new Uint8Array(n)));
}

async function challengeOf(verifier) {
  return b64url(await crypto.subtle.digest('SHA-256', new TextEncoder().encode(verifier)));
}

function decodeJwt(token) {
  try {
    const part = token.split('.')[1].replace(/-/g, '+').replace(/_/g, '/');
    return JSON.parse(decodeURIComponent(escape(atob(part))));
  } catch {
    return {};
  }
}

function redirectUri() {
  return `${location.origin}/`;
}

export async function init(webConfig) {
  settings = webConfig.oidc;
  if (!settings.issuer) throw new Error('the API names no OIDC issuer (CAMPUS_CONFIG_API_OIDC__ISSUER)');
  const r = await fetch(`${settings.issuer.replace(/\/$/, '')}/.well-known/openid-configuration`);
  if (!r.ok) throw new Error(`OIDC discovery failed (${r.status})`);
  discovery = await r.json();
}

export function issuerHost() {
  try { return new URL(settings.issuer).host; } catch { return settings?.issuer || ''; }
}

export async function signIn(returnTo = location.hash || '#/cameras') {
  const verifier = randomString(48);
  const state = randomString(16);
  sessionStorage.setItem(PENDING, JSON.stringify({ verifier, state, returnTo }));
  const params = new URLSearchParams({
    response_type: 'code',
    client_id: settings.client_id,
    redirect_uri: redirectUri(),
    scope: settings.scope || 'openid',
    state,
    code_challenge: await challengeOf(verifier),
    code_challenge_method: 'S256',
  });
  if (settings.resource) params.set('resource', settings.resource);
  location.assign(`${discovery.authorization_endpoint}?${params}`);
}

// Finishes a sign-in when the provider sent the browser back with ?code=...&state=...
export async function handleCallback() {
  const q = new URLSearchParams(location.search);
  if (!q.has('code') && !q.has('error')) return null;
  const pending = JSON.parse(sessionStorage.getItem(PENDING) || 'null');
  sessionStorage.removeItem(PENDING);
  history.replaceState(null, '', `/${pending?.returnTo || '#/cameras'}`);
  if (q.has('error')) throw new Error(`sign-in refused: ${q.get('error_description') || q.get('error')}`);
  if (!pending || pending.state !== q.get('state')) throw new Error('sign-in state mismatch; try again');
  const body = new URLSearchParams({
    grant_type: 'authorization_code',
    code: q.get('code'),
    redirect_uri: redirectUri(),
    client_id: settings.client_id,
    code_verifier: pending.verifier,
  });
  if (settings.resource) body.set('resource', settings.resource);
  const r = await fetch(discovery.token_endpoint, {
    method: 'POST',
    headers: { 'Content-Type': 'application/x-www-form-urlencoded' },
    body,
  });
  const tokens = await r.json().catch(() => ({}));
  if (!r.ok || !tokens.access_token) throw new Error(`token exchange failed: ${tokens.error || r.status}`);
  return store(tokens, null).claims;
}

function store(tokens, previous) {
  const lifetimeMs = 1000 * (tokens.expires_in || 300);
  const held = {
    token: tokens.access_token,
    idToken: tokens.id_token || previous?.idToken,
    refreshToken: tokens.refresh_token || previous?.refreshToken || null,
    expiresAt: Date.now() + lifetimeMs,
    lifetimeMs,
    renewals: (previous?.renewals || 0) + (previous ? 1 : 0),
    claims: decodeJwt(tokens.access_token),
  };
  sessionStorage.setItem(KEY, JSON.stringify(held));
  schedule(held);
  return held;
}

function held() {
  return JSON.parse(sessionStorage.getItem(KEY) || 'null');
}

// The signed-in session: a live access token, or a refresh token to get one.
export function session() {
  const h = held();
  if (!h) return null;
  if (h.expiresAt > Date.now() + MARGIN_MS || h.refreshToken) return h;
  return null;
}

// Called with the reason when the session ends without the user signing out (renewal refused).
export function onSessionEnd(listener) {
  listeners.add(listener);
}

function schedule(h) {
  clearTimeout(renewTimer);
  if (!h?.refreshToken) return;
  const delay = Math.max(1000, Math.min(h.expiresAt - Date.now() - MARGIN_MS, 0.7 * h.lifetimeMs));
  renewTimer = setTimeout(() => { renew().catch(() => {}); }, delay);
}

async function refresh(h) {
  const body = new URLSearchParams({ grant_type: 'refresh_token', refresh_token: h.refreshToken, client_id: settings.client_id });
  if (settings.resource) body.set('resource', settings.resource);
  let r;
  try {
    r = await fetch(discovery.token_endpoint, {
      method: 'POST',
      headers: { 'Content-Type': 'application/x-www-form-urlencoded' },
      body,
    });
  } catch (err) {
    // the provider is unreachable: keep the session while its access token lasts, try again soon
    renewTimer = setTimeout(() => { renew().catch(() => {}); }, 5000);
    throw new Error(`cannot reach the sign-in server to renew the session: ${err.message}`, { cause: err });
  }
  const tokens = await r.json().catch(() => ({}));
  if (!r.ok || !tokens.access_token) {
    sessionStorage.removeItem(KEY);
    clearTimeout(renewTimer);
    const reason = `Your session has ended (${tokens.error_description || tokens.error || r.status}): sign in again.`;
    for (const listener of listeners) listener(reason);
    throw new Error(reason);
  }
  return store(tokens, h);
}

// A new access token now (one renewal at a time, however many requests ask).
export function renew() {
  const h = held();
  if (!h?.refreshToken) return Promise.resolve(h);
  if (!renewing) renewing = refresh(h).finally(() => { renewing = null; });
  return renewing;
}

// An access token valid for a few more seconds at least (renewed first when needed), or null.
export async function token() {
  const h = held();
  if (!h) return null;
  if (h.expiresAt > Date.now() + MARGIN_MS) return h.token;
  if (!h.refreshToken) return null;
  try {
    return (await renew())?.token || null;
  } catch {
    const again = held();
    return again && again.expiresAt > Date.now() ? again.token : null;
  }
}

// After a reload: restart the renewal timer of a stored session.
export function resume() {
  schedule(held());
}

export function roles() {
  const claims = session()?.claims || {};
  let value = claims;
  for (const key of (settings?.roles_claim || 'realm_access.roles').split('.')) value = value?.[key];
  return Array.isArray(value) ? value : [];
}

// May this user change things? (the API decides; the app only hides what would be refused)
export function isAdmin() {
  return roles().includes('admin');
}

export function userName() {
  const c = session()?.claims || {};
  return c.preferred_username || c.name || c.sub || '';
}

export function signOut() {
  const h = held();
  sessionStorage.removeItem(KEY);
  clearTimeout(renewTimer);
  if (discovery?.end_session_endpoint && h?.idToken) {
    const params = new URLSearchParams({ post_logout_redirect_uri: redirectUri(), id_token_hint: h.idToken, client_id: settings.client_id });
    location.assign(`${discovery.end_session_endpoint}?${params}`);
  } else {
    location.assign('/');
  }
}
