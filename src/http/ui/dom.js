// Small DOM helpers: elements are built with createElement and text nodes only (never from
// markup strings), so nothing the API returns can inject script.

const SVG_NS = "http://www.w3.org/2000/svg";

function fill(el, attrs, children) {
  for (const [k, v] of Object.entries(attrs || {})) {
    if (v === undefined || v === null || v === false) continue;
    if (k.startsWith("on") && typeof v === "function") el.addEventListener(k.slice(2), v);
    else if (k === "class") el.setAttribute("class", v);
    else if (v === true) el.setAttribute(k, "");
    else el.setAttribute(k, String(v));
  }
  for (const c of children.flat(Infinity)) {
    if (c === undefined || c === null || c === false) continue;
    el.append(c instanceof Node ? c : document.createTextNode(String(c)));
  }
  return el;
}

/** An HTML element `tag` with attributes and children (strings become text). */
export function h(tag, attrs, ...children) {
  return fill(document.createElement(tag), attrs, children);
}

/** An SVG element. */
export function s(tag, attrs, ...children) {
  return fill(document.createElementNS(SVG_NS, tag), attrs, children);
}

/** A number with `digits` significant digits (or "–"). */
export function num(x, digits = 4) {
  if (x === undefined || x === null || !Number.isFinite(x)) return "–";
  if (x === 0) return "0";
  const a = Math.abs(x);
  if (a >= 1e-3 && a < 1e6) return Number(x.toPrecision(digits)).toString();
  return x.toExponential(digits - 1);
}

/** An RFC 3339 instant shortened for tables (UTC, seconds). */
export function when(t) {
  if (!t) return "–";
  return t.replace("T", " ").replace(/\.\d+Z$/, "Z");
}

/** A span of seconds as "2 h 5 min" and the like. */
export function duration(seconds) {
  if (!Number.isFinite(seconds)) return "–";
  if (seconds < 120) return `${Math.round(seconds)} s`;
  if (seconds < 7200) return `${Math.round(seconds / 60)} min`;
  if (seconds < 172800) return `${(seconds / 3600).toFixed(1)} h`;
  return `${(seconds / 86400).toFixed(1)} d`;
}

/** A status badge. */
export function badge(status) {
  return h("span", { class: `badge status-${status}` }, status);
}

/** A table with a header row and body rows (arrays of cells). */
export function table(head, rows, attrs = {}) {
  return h("table", attrs,
    h("thead", {}, h("tr", {}, head.map((c) => h("th", { scope: "col" }, c)))),
    h("tbody", {}, rows.map((r) => (r instanceof Node ? r : h("tr", {}, r.map((c) => h("td", {}, c)))))));
}

/** A "loading" placeholder. */
export function loading(what = "Loading…") {
  return h("p", { class: "loading", role: "status" }, what);
}

/** An error box with the message. */
export function errorBox(message) {
  return h("p", { class: "error", role: "alert" }, message);
}

/** Marks the page `name` as rendered: `data-rendered` on `root` and the Performance API mark
 * `magcal-rendered-{name}` (its `startTime` is the time since the navigation began, ms). */
export function rendered(root, name) {
  root.dataset.rendered = name;
  performance.mark(`magcal-rendered-${name}`);
}
