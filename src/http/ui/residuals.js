// The residual plots of a version: the scalar residual |B| − |R| before and after calibration
// against time and against magnetic latitude (bin means with min–max bands), and a histogram.

import * as api from "./api.js";
import { h, num, errorBox } from "./dom.js";
import { linePlot, histogram, binValues } from "./plot.js";

const SERIES = [["before", "before calibration", 0], ["after", "after calibration", 1]];

function histogramSeries(data) {
  // The service's histograms ({before, after}: {bins: [{lower_nt, upper_nt, samples}]}) when
  // it sends them, else one from the time bins' means weighted by their sample counts.
  const hs = data.histogram;
  if (hs && hs.before && hs.after) {
    return SERIES.map(([key, name, index]) => ({
      name, index, bins: hs[key].bins.map((b) => ({ x0: b.lower_nt, x1: b.upper_nt, count: b.samples })),
    }));
  }
  const all = data.bins.flatMap((b) => [b.before.mean, b.after.mean]).filter(Number.isFinite);
  const weights = data.bins.map((b) => b.samples ?? 1);
  return SERIES.map(([key, name, index]) => ({
    name, index, bins: binValues(data.bins.map((b) => b[key].mean), weights, Math.min(...all), Math.max(...all), 40),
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
  // Against latitude: the service's latitude bins when it sends them (mean with min–max),
  // else the time bins' means as points.
  const lat = data.latitude_bins && data.latitude_bins.length ? data.latitude_bins : null;
  const byLat = SERIES.map(([key, name, index]) => ({
    name, index, points: lat
      ? lat.map((b) => ({ x: b.magnetic_latitude_deg, y: b[key].mean, lo: b[key].min, hi: b[key].max }))
      : bins.map((b) => ({ x: b.magnetic_latitude_deg, y: b[key].mean })),
  }));
  const samples = data.samples ?? bins.reduce((n, b) => n + (b.samples || 0), 0);
  section.append(
    h("p", { class: "hint" }, `${bins.length} bins${samples ? ` of ${samples} samples` : ""}; lines are bin means, bands the bin minimum to maximum.`),
    h("div", { class: "plots" },
      linePlot({ title: "Residual against time", xLabel: "time (UTC)", yLabel: "|B| − |R| (nT)", time: true }, byTime),
      linePlot({ title: "Residual against magnetic latitude", xLabel: "magnetic (dipole) latitude (°)", yLabel: "|B| − |R| (nT)", scatter: !lat }, byLat),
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
