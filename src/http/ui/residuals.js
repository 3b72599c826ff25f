// The residual plots of a version: the scalar residual |B| − |R| before and after calibration
// against time and against magnetic latitude (bin means with min–max bands), and a histogram.

import * as api from "./api.js";
import { h, num, errorBox } from "./dom.js";
import { linePlot, histogram, binValues } from "./plot.js";

const SERIES = [["before", "before calibration", 0], ["after", "after calibration", 1]];

function histogramSeries(data) {
  // The service's histogram when it sends one ({before|after: {edges_nt|edges, counts}}),
  // else one from the bin means weighted by their sample counts.
  const hs = data.histogram;
  if (hs && hs.before && hs.after) {
    return SERIES.map(([key, name, index]) => {
      const hk = hs[key];
      const edges = hk.edges_nt || hk.edges || [];
      const counts = hk.counts || [];
      return { name, index, bins: counts.map((c, k) => ({ x0: edges[k], x1: edges[k + 1], count: c })) };
    });
  }
  const all = data.bins.flatMap((b) => [b.before.mean, b.after.mean]).filter(Number.isFinite);
  const lo = Math.min(...all);
  const hi = Math.max(...all);
  const weights = data.bins.map((b) => b.samples ?? 1);
  return SERIES.map(([key, name, index]) => ({
    name, index, bins: binValues(data.bins.map((b) => b[key].mean), weights, lo, hi, 40),
  }));
}

/** Fetches the residual series from `path` and draws the three plots into `section`. */
export async function residualPlots(section, path, ctx) {
  let data;
  try {
    data = await api.get(path);
  } catch (e) {
    if (!ctx.alive()) return;
    section.lastChild.remove();
    section.append(e.status === 404
      ? h("p", { class: "empty" }, "No residual series is stored for this version (computed before the service kept them).")
      : errorBox(e.message));
    return;
  }
  if (!ctx.alive()) return;
  section.lastChild.remove();
  const bins = data.bins || [];
  if (bins.length === 0) {
    section.append(h("p", { class: "empty" }, "The residual series is empty."));
    return;
  }
  const t = (b) => (Date.parse(b.start) + Date.parse(b.end)) / 2;
  const byTime = SERIES.map(([key, name, index]) => ({
    name, index, points: bins.map((b) => ({ x: t(b), y: b[key].mean, lo: b[key].min, hi: b[key].max })),
  }));
  const byLat = SERIES.map(([key, name, index]) => ({
    name, index, points: bins.map((b) => ({ x: b.magnetic_latitude_deg, y: b[key].mean })),
  }));
  const samples = bins.reduce((n, b) => n + (b.samples || 0), 0);
  section.append(
    h("p", { class: "hint" }, `${bins.length} bins${samples ? ` of ${samples} samples` : ""}; lines are bin means, bands the bin minimum to maximum.`),
    h("div", { class: "plots" },
      linePlot({ title: "Residual against time", xLabel: "time (UTC)", yLabel: "|B| − |R| (nT)", time: true }, byTime),
      linePlot({ title: "Residual against magnetic latitude", xLabel: "magnetic (dipole) latitude (°)", yLabel: "|B| − |R| (nT)", scatter: true }, byLat),
      histogram({ title: "Distribution of the residual", xLabel: "|B| − |R| (nT)", yLabel: "samples" }, histogramSeries(data))),
    h("p", { class: "hint" }, `RMS of the bin means: before ${num(rms(bins, "before"), 4)} nT, after ${num(rms(bins, "after"), 4)} nT.`));
}

function rms(bins, key) {
  let s = 0;
  let n = 0;
  for (const b of bins) {
    const w = b.samples || 1;
    s += w * b[key].mean * b[key].mean;
    n += w;
  }
  return Math.sqrt(s / n);
}
