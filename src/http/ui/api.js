// The API client of the console: the token lives in sessionStorage["magcal.token"] and travels
// only in the Authorization header. A 401 anywhere ends the session and shows the login.

const KEY = "magcal.token";
const ROLES = ["viewer", "operator", "approver", "admin"];
let me = null;
let onUnauthorized = () => {};

/** An API error: the HTTP status and the service's `{error: {code, message}}`. */
export class ApiError extends Error {
  constructor(status, code, message) {
    super(message);
    this.status = status;
    this.code = code;
  }
}

/** Sets what happens on a 401 (the app shows the login). */
export function setUnauthorizedHandler(f) {
  onUnauthorized = f;
}

/** The stored token, or null. */
export function token() {
  return sessionStorage.getItem(KEY);
}

/** Forgets the token and the caller. */
export function logout() {
  sessionStorage.removeItem(KEY);
  me = null;
}

/** The caller `{name, role}` of the current token (after `login` or `whoami`). */
export function caller() {
  return me;
}

/** Whether the caller's role includes `role`. */
export function can(role) {
  return me !== null && ROLES.indexOf(me.role) >= ROLES.indexOf(role);
}

async function request(path, { method = "GET", body, token: t = token(), raw = false } = {}) {
  const headers = { Accept: raw ? "*/*" : "application/json" };
  if (t) headers.Authorization = `Bearer ${t}`;
  if (body !== undefined) headers["Content-Type"] = "application/json";
  const r = await fetch(path, {
    method,
    headers,
    body: body === undefined ? undefined : JSON.stringify(body),
    credentials: "omit",
    cache: "no-store",
  });
  if (!r.ok) {
    let code = "http_" + r.status;
    let message = `${method} ${path}: HTTP ${r.status}`;
    try {
      const e = await r.json();
      if (e && e.error) ({ code, message } = e.error);
    } catch (_) { /* not JSON */ }
    if (r.status === 401) {
      logout();
      onUnauthorized(message);
    }
    throw new ApiError(r.status, code, message);
  }
  if (raw) return r;
  if (r.status === 204) return null;
  return r.json();
}

/** GET `/api/v1{path}` as JSON. */
export function get(path) {
  return request("/api/v1" + path);
}

/** POST JSON to `/api/v1{path}`. */
export function post(path, body) {
  return request("/api/v1" + path, { method: "POST", body });
}

/** DELETE `/api/v1{path}`. */
export function del(path) {
  return request("/api/v1" + path, { method: "DELETE" });
}

/** Checks `secret` with GET /tokens/me and keeps it when valid. */
export async function login(secret) {
  const who = await request("/api/v1/tokens/me", { token: secret });
  sessionStorage.setItem(KEY, secret);
  me = who;
  return who;
}

/** Who the stored token belongs to (null without a token). */
export async function whoami() {
  if (!token()) return null;
  me = await get("/tokens/me");
  return me;
}

/** Downloads `/api/v1{path}` with the bearer header and saves it as `fallback` (or the name
 * the server's Content-Disposition gives). */
export async function download(path, fallback) {
  const r = await request("/api/v1" + path, { raw: true });
  const blob = await r.blob();
  const cd = r.headers.get("Content-Disposition") || "";
  const m = /filename="([^"]+)"/.exec(cd);
  const a = document.createElement("a");
  a.href = URL.createObjectURL(blob);
  a.download = m ? m[1] : fallback;
  document.body.append(a);
  a.click();
  a.remove();
  setTimeout(() => URL.revokeObjectURL(a.href), 10000);
  return a.download;
}

/** The path of a sensor under /api/v1 or /ui. */
export function sensorPath(sat, sensor) {
  return `/satellites/${encodeURIComponent(sat)}/sensors/${encodeURIComponent(sensor)}`;
}
