// Hand-written SVG plots: x/y axes with ticks, axis labels with units, a legend, and series
// drawn as lines with min–max bands, points with error bars, or histogram bars.

import { s, num } from "./dom.js";

const W = 640;
const H = 300;
const M = { left: 70, right: 16, top: 34, bottom: 46 };

/** About `n` round tick values covering [lo, hi]. */
export function ticks(lo, hi, n = 6) {
  if (!(hi > lo)) return [lo];
  const raw = (hi - lo) / n;
  const mag = 10 ** Math.floor(Math.log10(raw));
  const step = [1, 2, 2.5, 5, 10].map((k) => k * mag).find((st) => st >= raw) || 10 * mag;
  const out = [];
  for (let v = Math.ceil(lo / step) * step; v <= hi + step * 1e-9; v += step) out.push(Math.abs(v) < step * 1e-9 ? 0 : v);
  return out;
}

function timeTicks(lo, hi) {
  const spans = [1, 5, 15, 30, 60, 300, 600, 900, 1800, 3600, 7200, 10800, 21600, 43200, 86400, 172800, 604800].map((x) => x * 1000);
  const step = spans.find((st) => (hi - lo) / st <= 7) || (hi - lo) / 6;
  const out = [];
  for (let v = Math.ceil(lo / step) * step; v <= hi; v += step) out.push(v);
  return out;
}

function timeLabel(ms, spanMs) {
  const iso = new Date(ms).toISOString();
  if (spanMs > 3 * 86400000) return iso.slice(5, 10);
  if (spanMs > 86400000) return iso.slice(5, 16).replace("T", " ");
  return iso.slice(11, 16);
}

function extent(values) {
  let lo = Infinity;
  let hi = -Infinity;
  for (const v of values) {
    if (Number.isFinite(v)) {
      if (v < lo) lo = v;
      if (v > hi) hi = v;
    }
  }
  if (lo === Infinity) return [0, 1];
  if (lo === hi) {
    const d = Math.abs(lo) * 0.05 || 1;
    return [lo - d, hi + d];
  }
  const pad = (hi - lo) * 0.05;
  return [lo - pad, hi + pad];
}

function frame(opts, xs, ys) {
  const [x0, x1] = opts.xRange || extent(xs);
  const [y0, y1] = opts.yRange || extent(ys);
  const pw = W - M.left - M.right;
  const ph = H - M.top - M.bottom;
  const X = (v) => M.left + ((v - x0) / (x1 - x0 || 1)) * pw;
  const Y = (v) => M.top + ph - ((v - y0) / (y1 - y0 || 1)) * ph;
  const g = [];
  g.push(s("rect", { class: "plot-area", x: M.left, y: M.top, width: pw, height: ph }));
  const xt = opts.time ? timeTicks(x0, x1) : ticks(x0, x1, opts.xTicks || 6);
  for (const v of xt) {
    const x = X(v);
    g.push(s("line", { class: "grid", x1: x, x2: x, y1: M.top, y2: M.top + ph }));
    g.push(s("text", { class: "tick", x, y: M.top + ph + 16, "text-anchor": "middle" },
      opts.time ? timeLabel(v, x1 - x0) : (opts.xFormat || num)(v, 3)));
  }
  for (const v of ticks(y0, y1, 5)) {
    const y = Y(v);
    g.push(s("line", { class: "grid", x1: M.left, x2: M.left + pw, y1: y, y2: y }));
    g.push(s("text", { class: "tick", x: M.left - 6, y: y + 4, "text-anchor": "end" }, num(v, 3)));
  }
  g.push(s("line", { class: "axis", x1: M.left, x2: M.left + pw, y1: M.top + ph, y2: M.top + ph }));
  g.push(s("line", { class: "axis", x1: M.left, x2: M.left, y1: M.top, y2: M.top + ph }));
  g.push(s("text", { class: "axis-label", x: M.left + pw / 2, y: H - 8, "text-anchor": "middle" }, opts.xLabel));
  g.push(s("text", { class: "axis-label", x: 14, y: M.top + ph / 2, "text-anchor": "middle",
    transform: `rotate(-90 14 ${M.top + ph / 2})` }, opts.yLabel));
  if (opts.title) g.push(s("text", { class: "plot-title", x: M.left, y: 18 }, opts.title));
  return { X, Y, g };
}

function legend(series) {
  const items = [];
  let x = W - M.right;
  for (let i = series.length - 1; i >= 0; i--) {
    const label = series[i].name;
    x -= label.length * 6.5 + 26;
    items.push(s("g", { class: `legend series-${series[i].index ?? i}` },
      s("rect", { x, y: 10, width: 14, height: 10, class: "swatch" }),
      s("text", { x: x + 18, y: 19 }, label)));
  }
  return s("g", { class: "legend-box" }, items);
}

function svg(label, children) {
  return s("svg", { class: "plot", viewBox: `0 0 ${W} ${H}`, role: "img", "aria-label": label,
    preserveAspectRatio: "xMidYMid meet" }, s("title", {}, label), children);
}

/**
 * A line plot: each series `{name, points: [{x, y, lo?, hi?}]}` is drawn as a line with a
 * shaded min–max band when `lo`/`hi` are given. `opts`: title, xLabel, yLabel, time (x in ms).
 */
export function linePlot(opts, series) {
  const xs = series.flatMap((se) => se.points.map((p) => p.x));
  const ys = series.flatMap((se) => se.points.flatMap((p) => [p.y, p.lo ?? p.y, p.hi ?? p.y]));
  const { X, Y, g } = frame(opts, xs, ys);
  series.forEach((se, i) => {
    const cls = `series-${se.index ?? i}`;
    const pts = se.points.filter((p) => Number.isFinite(p.x) && Number.isFinite(p.y));
    if (pts.length === 0) return;
    if (pts.some((p) => Number.isFinite(p.lo))) {
      const top = pts.map((p) => `${X(p.x).toFixed(1)},${Y(p.hi ?? p.y).toFixed(1)}`);
      const bottom = pts.slice().reverse().map((p) => `${X(p.x).toFixed(1)},${Y(p.lo ?? p.y).toFixed(1)}`);
      g.push(s("polygon", { class: `band ${cls}`, points: top.concat(bottom).join(" ") }));
    }
    if (opts.scatter) {
      for (const p of pts) g.push(s("circle", { class: `dot ${cls}`, cx: X(p.x).toFixed(1), cy: Y(p.y).toFixed(1), r: 2 }));
    } else {
      g.push(s("polyline", { class: `line ${cls}`, points: pts.map((p) => `${X(p.x).toFixed(1)},${Y(p.y).toFixed(1)}`).join(" ") }));
    }
  });
  g.push(legend(series));
  return svg(opts.title || opts.yLabel, g);
}

/**
 * Points with error bars: each series `{name, points: [{x, y, err}]}` (err: half-length of the
 * bar, e.g. 3σ), joined by a thin line. x is categorical-numeric (version numbers).
 */
export function errorBarPlot(opts, series) {
  const xs = series.flatMap((se) => se.points.map((p) => p.x));
  const ys = series.flatMap((se) => se.points.flatMap((p) => [p.y - (p.err || 0), p.y + (p.err || 0)]));
  const [a, b] = xs.length ? [Math.min(...xs), Math.max(...xs)] : [0, 1];
  const { X, Y, g } = frame({ ...opts, xRange: [a - 0.5, b + 0.5], xFormat: (v) => (Number.isInteger(v) ? String(v) : "") }, xs, ys);
  series.forEach((se, i) => {
    const cls = `series-${se.index ?? i}`;
    const pts = se.points.filter((p) => Number.isFinite(p.y));
    if (pts.length > 1) g.push(s("polyline", { class: `line thin ${cls}`, points: pts.map((p) => `${X(p.x).toFixed(1)},${Y(p.y).toFixed(1)}`).join(" ") }));
    // All bars of a series are one path (a vertical segment each): a thousand versions are
    // one element per series, not a thousand.
    const bars = pts.filter((p) => p.err > 0);
    if (bars.length) {
      const d = bars.map((p) => `M${X(p.x).toFixed(1)} ${Y(p.y - p.err).toFixed(1)}V${Y(p.y + p.err).toFixed(1)}`).join("");
      g.push(s("path", { class: `errbar ${cls}`, d, "data-bars": bars.length }));
    }
    if (pts.length <= 200) {
      for (const p of pts) g.push(s("circle", { class: `dot ${cls}`, cx: X(p.x).toFixed(1), cy: Y(p.y).toFixed(1), r: 2.5 }));
    }
  });
  g.push(legend(series));
  return svg(opts.title || opts.yLabel, g);
}

/** A histogram: each series `{name, bins: [{x0, x1, count}]}`, drawn as outlined bars. */
export function histogram(opts, series) {
  const xs = series.flatMap((se) => se.bins.flatMap((b) => [b.x0, b.x1]));
  const ys = [0, ...series.flatMap((se) => se.bins.map((b) => b.count))];
  const [y0, y1] = extent(ys);
  const { X, Y, g } = frame({ ...opts, yRange: [0, y1] }, xs, ys.concat([y0]));
  series.forEach((se, i) => {
    const cls = `series-${se.index ?? i}`;
    for (const b of se.bins) {
      if (!(b.count > 0)) continue;
      const x = X(b.x0);
      g.push(s("rect", { class: `bar ${cls}`, x: x.toFixed(1), y: Y(b.count).toFixed(1),
        width: Math.max(0.5, X(b.x1) - x).toFixed(1), height: (Y(0) - Y(b.count)).toFixed(1) }));
    }
  });
  g.push(legend(series));
  return svg(opts.title || opts.xLabel, g);
}
