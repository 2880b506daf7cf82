// The server's API with the key: asked once, kept in localStorage; `/?key=KEY` stores it.
const KEY = "lipro-key";

export class ApiError extends Error {
  constructor(status, message) { super(message); this.status = status; }
}

/** Take `?key=` from the address bar into storage and remove it from the URL. */
export function adoptKeyFromUrl() {
  const url = new URL(location.href);
  const key = url.searchParams.get("key");
  if (key) {
    localStorage.setItem(KEY, key);
    url.searchParams.delete("key");
    history.replaceState(null, "", url.pathname + url.search + url.hash);
  }
}

export const getKey = () => localStorage.getItem(KEY) || "";
export const setKey = (k) => localStorage.setItem(KEY, k);

let askKey = async () => { throw new ApiError(401, "no key"); };
/** `fn()` shows the key dialog and resolves when a new key is stored. */
export function onKeyNeeded(fn) { askKey = fn; }

/** fetch() under /api with the key; a 401 asks for the key and retries once. */
export async function api(path, opts = {}, retried = false) {
  const headers = { ...(opts.headers || {}), "X-Api-Key": getKey() };
  const res = await fetch(path, { ...opts, headers });
  if (res.status === 401 && !retried) {
    await askKey();
    return api(path, opts, true);
  }
  if (!res.ok) {
    let msg = `${res.status} ${res.statusText}`;
    try { msg = (await res.json()).error || msg; } catch { /* not JSON */ }
    throw new ApiError(res.status, msg);
  }
  return res;
}

export const getJSON = async (path, opts) => (await api(path, opts)).json();

export const sendJSON = async (path, method, body) =>
  (await api(path, {
    method, body: JSON.stringify(body ?? {}), headers: { "Content-Type": "application/json" },
  })).json();

/** A file path as URL path segments (each segment encoded, slashes kept). */
export const enc = (path) => path.split("/").map(encodeURIComponent).join("/");

/** The model query: D=name=value per parameter, printer=NAME. */
export function modelQuery(values, printer, extra = {}) {
  const q = new URLSearchParams();
  for (const [k, v] of Object.entries(values || {})) q.append("D", `${k}=${v}`);
  if (printer) q.set("printer", printer);
  for (const [k, v] of Object.entries(extra)) q.set(k, v);
  return q.toString();
}

/** localStorage JSON helpers. */
export const load = (k, dflt) => {
  try { const v = localStorage.getItem(k); return v === null ? dflt : JSON.parse(v); }
  catch { return dflt; }
};
export const save = (k, v) => localStorage.setItem(k, JSON.stringify(v));
