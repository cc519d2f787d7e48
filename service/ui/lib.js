// Shared helpers of the dashboard: the token, the authenticated API client, DOM building
// (text nodes only — nothing from the API is ever parsed as HTML) and number formatting.

const TOKEN_KEY = "graspgrid.token";

export const token = {
  get: () => sessionStorage.getItem(TOKEN_KEY),
  set: (t) => sessionStorage.setItem(TOKEN_KEY, t),
  clear: () => sessionStorage.removeItem(TOKEN_KEY),
};

export class ApiError extends Error {
  constructor(status, detail) {
    super(`${status}: ${detail}`);
    this.status = status;
    this.detail = detail;
  }
}

// Where a rejected token sends the user (set by app.js).
let onUnauthorized = () => {};
export function setUnauthorizedHandler(fn) { onUnauthorized = fn; }

// fetch() against the controller with the bearer token; JSON unless `raw` (then the Response).
export async function api(path, { method = "GET", body, headers = {}, raw = false, tokenOverride } = {}) {
  const t = tokenOverride ?? token.get();
  const h = { ...headers };
  if (t) h.Authorization = `Bearer ${t}`;
  let payload = body;
  if (body !== undefined && !(body instanceof Blob) && !(body instanceof ArrayBuffer) && typeof body !== "string") {
    payload = JSON.stringify(body);
    h["Content-Type"] = "application/json";
  }
  const r = await fetch(path, { method, headers: h, body: payload, cache: "no-store", credentials: "omit" });
  if (!r.ok) {
    let detail = r.statusText;
    try {
      const j = await r.json();
      detail = typeof j.detail === "string" ? j.detail : validationText(j.detail);
    } catch { /* not JSON */ }
    if (r.status === 401 && tokenOverride === undefined) onUnauthorized();
    throw new ApiError(r.status, detail);
  }
  return raw ? r : r.json();
}

// A 422's list of validation errors as "where: why; ..." (the field named, pydantic's "Value error, " prefix dropped).
function validationText(detail) {
  if (!Array.isArray(detail)) return JSON.stringify(detail);
  return detail.map((e) => {
    const where = (e.loc || []).filter((x) => x !== "body").join(".");
    const msg = String(e.msg || "").replace(/^Value error, /, "");
    return where ? `${where}: ${msg}` : msg;
  }).join("; ");
}

// Downloads an authenticated route as a file (a plain link could not carry the token); the
// server's Content-Disposition filename wins over `filename`.
export async function download(path, filename) {
  const r = await api(path, { raw: true });
  const named = /filename="?([^";]+)"?/.exec(r.headers.get("Content-Disposition") || "");
  const url = URL.createObjectURL(await r.blob());
  const a = h("a", { href: url, download: named ? named[1] : filename });
  document.body.append(a);
  a.click();
  a.remove();
  setTimeout(() => URL.revokeObjectURL(url), 30000);
}

// h("td", {class: "num"}, "12") -> <td class="num">12</td>. Attributes starting with "on" are listeners.
export function h(tag, attrs = {}, ...children) {
  const el = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs || {})) {
    if (v === undefined || v === null || v === false) continue;
    if (k.startsWith("on") && typeof v === "function") el.addEventListener(k.slice(2), v);
    else if (k === "class") el.className = v;
    else if (k === "dataset") Object.assign(el.dataset, v);
    else if (v === true) el.setAttribute(k, "");
    else el.setAttribute(k, String(v));
  }
  for (const c of children.flat(Infinity)) {
    if (c === undefined || c === null || c === false) continue;
    el.append(c instanceof Node ? c : document.createTextNode(String(c)));
  }
  return el;
}

export const fmt = {
  int: (n) => (n === null || n === undefined ? "–" : Math.round(n).toLocaleString("en")),
  pct: (a, b) => (b > 0 ? `${Math.floor((100 * a) / b)} %` : "0 %"),
  rate: (n) => (n === null || n === undefined ? "–" : `${Number(n).toLocaleString("en", { maximumFractionDigits: 1 })}/s`),
  secs(s) {
    if (s === null || s === undefined) return "–";
    if (s < 60) return `${s.toFixed(1)} s`;
    if (s < 3600) return `${Math.floor(s / 60)} min ${Math.round(s % 60)} s`;
    return `${Math.floor(s / 3600)} h ${Math.round((s % 3600) / 60)} min`;
  },
  time: (t) => (t ? new Date(t * 1000).toLocaleString("en-GB") : "–"),
  short: (id) => id.slice(0, 8),
};

// A labelled progress bar with its percentage as text.
export function bar(done, total, label, testid) {
  const max = Math.max(total, 1);
  return h("div", { class: "bar" },
    h("progress", { value: Math.min(done, max), max, "aria-label": label }),
    h("span", { class: "pct", dataset: testid ? { testid } : undefined }, fmt.pct(done, total)),
    h("span", { class: "muted" }, `${fmt.int(done)} / ${fmt.int(total)}`));
}

export function stateBadge(state) {
  return h("span", { class: `state state-${state}`, dataset: { testid: "state" } }, state);
}

// Calls fn now and every `ms` until the returned stop() (the router stops it on navigation).
export function poll(fn, ms = 1500) {
  let timer = null;
  let stopped = false;
  const tick = async () => {
    try { await fn(); } catch (e) { console.warn("poll", e); }
    if (!stopped) timer = setTimeout(tick, ms);
  };
  tick();
  return () => { stopped = true; clearTimeout(timer); };
}

export function errorBox(e) {
  return h("div", { class: "alert", role: "alert" }, e instanceof ApiError ? `Error ${e.message}` : String(e));
}

// Object names by id (names are immutable: an id is the content hash of the geometry). One page of
// GET /v1/objects fills the cache; an id not on it is asked for alone (GET /v1/objects/{id}).
const objectNameCache = new Map();
let objectPage = null;
export async function objectNames(ids) {
  const want = [...new Set(ids)].filter((id) => id && !objectNameCache.has(id));
  if (!want.length) return objectNameCache;
  if (!objectPage) {
    objectPage = api("/v1/objects?limit=500")
      .then((r) => r.objects.forEach((o) => objectNameCache.set(o.object_id, o.name)))
      .catch(() => {})
      .finally(() => { objectPage = null; });
  }
  await objectPage;
  await Promise.all(want.filter((id) => !objectNameCache.has(id)).slice(0, 20).map((id) =>
    api(`/v1/objects/${id}`).then((o) => objectNameCache.set(id, o.name)).catch(() => objectNameCache.set(id, null))));
  return objectNameCache;
}

// "box 3f2a9c1e": an object's name beside its (short or full) id.
export function objectLabel(id, { full = false } = {}) {
  const name = objectNameCache.get(id);
  return h("span", { class: "named", dataset: { objectId: id } },
    name ? [h("span", { class: "name", dataset: { testid: "object-name" } }, name), " "] : null,
    h("span", { class: name ? "mono muted" : "mono" }, full ? id : fmt.short(id)));
}

// Sampler parameters as the user wrote them (the stored spec's param_labels: 'pi/6' shown as π/6), the rest
// as numbers; e.g. "α = π/6, s_min = 0".
const PARAM_SYMBOLS = { alpha: "α", beta: "β" };
export function paramText(params = {}, labels = {}) {
  const shown = Object.entries(params).filter(([k, v]) => !(k === "qmc" && v === "none"));
  if (!shown.length) return "no parameters";
  return shown.map(([k, v]) => {
    const text = labels[k] !== undefined ? String(labels[k]) : (typeof v === "number" ? String(Number(v.toPrecision(6))) : String(v));
    return `${PARAM_SYMBOLS[k] || k} = ${text.replace(/\bpi\b/g, "π").replace(/\s*\*\s*/g, "·")}`;
  }).join(", ");
}
