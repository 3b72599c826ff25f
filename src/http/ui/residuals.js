// The residual plots of a version: the scalar residual |B| − |R| before and after calibration
// against time and against magnetic latitude (bin means with min–max bands), and the
// distribution of each as a histogram panel of its own; for a vector version, the residual
// along each body axis against time (`body_axes` of the series).

import { h, num, errorBox } from "./dom.js";
import { linePlot, histogram } from "./plot.js";

const SERIES = [["before", "before calibration", 0], ["after", "after calibration", 1]];
const AXES = [["x", "body x", 0], ["y", "body y", 1], ["z", "body z", 2]];

/**
 * One histogram panel per residual, each over its own range: the service bins each residual
 * over ±4 times its own RMS (before: hundreds of nT, after: a few), so on a shared axis the
 * after-calibration distribution is one narrow bar. Each panel is trimmed to its non-empty
 * bins (one empty bin of margin each side), and says how many samples fell outside.
 */
function histogramPanels(data) {
  const hs = data.histogram;
  return SERIES.map(([key, name, index]) => {
    const hist = hs[key];
    let first = hist.bins.findIndex((b) => b.samples > 0);
    let last = hist.bins.length - 1 - [...hist.bins].reverse().findIndex((b) => b.samples > 0);
    if (first < 0) [first, last] = [0, hist.bins.length - 1];
    const shown = hist.bins.slice(Math.max(0, first - 1), Math.min(hist.bins.length, last + 2));
    const outside = hist.below + hist.above;
    return h("figure", { class: "histogram", "data-series": key },
      histogram({ title: `Distribution ${name}`, xLabel: "|B| − |R| (nT)", yLabel: "samples" },
        [{ name, index, bins: shown.map((b) => ({ x0: b.lower_nt, x1: b.upper_nt, count: b.samples })) }]),
      h("figcaption", { class: "hint" }, outside
        ? `${outside} samples outside the binned range (${hist.below} below, ${hist.above} above).`
        : "Every sample is inside the binned range."));
  });
}

/**
 * The residual series of `section` once `series` resolves, or null when there is nothing to
 * draw: `series` null (shown as an empty note with id `emptyId`), a failed request (shown as
 * an error) or a page left meanwhile. The section's placeholder stays for the caller to replace.
 */
async function settled(section, series, ctx, emptyId) {
  if (series === null) {
    section.lastChild.remove();
    section.append(h("p", { class: "empty", id: emptyId }, "No residual series for this version (it was stored before the service kept them, or they could not be computed)."));
    return null;
  }
  try {
    const data = await series;
    return ctx.alive() ? data : null;
  } catch (e) {
    if (ctx.alive()) {
      section.lastChild.remove();
      section.append(errorBox(e.message));
    }
    return null;
  }
}

/**
 * Draws the residual series into `section` once `series` (the pending `GET …/residuals`, or
 * null when the version has none stored) resolves.
 */
export async function residualPlots(section, series, ctx) {
  const data = await settled(section, series, ctx, "no-residuals");
  if (data === null) return;
  section.lastChild.remove();
  const bins = data.bins;
  if (bins.length === 0) {
    section.append(h("p", { class: "empty" }, "The residual series is empty."));
    return;
  }
  const t = (b) => (Date.parse(b.start) + Date.parse(b.end)) / 2;
  const byTime = SERIES.map(([key, name, index]) => ({
    name, index, points: bins.map((b) => ({ x: t(b), y: b[key].mean, lo: b[key].min, hi: b[key].max })),
  }));
  const byLat = SERIES.map(([key, name, index]) => ({
    name, index, points: data.latitude_bins.map((b) => ({ x: b.magnetic_latitude_deg, y: b[key].mean, lo: b[key].min, hi: b[key].max })),
  }));
  section.append(
    h("p", { class: "hint" }, `${bins.length} bins of ${data.samples} samples; lines are bin means, bands the bin minimum to maximum.`),
    h("div", { class: "plots" },
      linePlot({ title: "Residual against time", xLabel: "time (UTC)", yLabel: "|B| − |R| (nT)", time: true }, byTime),
      linePlot({ title: "Residual against magnetic latitude", xLabel: "magnetic (dipole) latitude (°)", yLabel: "|B| − |R| (nT)" }, byLat),
      ...histogramPanels(data)),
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

/**
 * Draws the per-axis residuals of a vector version into `section` (three series against time:
 * the bin means of body x, y and z) once `series` resolves; `series` as for residualPlots.
 */
export async function axisPlots(section, series, ctx) {
  const empty = (text) => {
    section.lastChild.remove();
    section.append(h("p", { class: "empty", id: "no-axis-residuals" }, text));
  };
  const data = await settled(section, series, ctx, "no-axis-residuals");
  if (data === null) return;
  const axes = data.body_axes;
  if (!axes) {
    empty("No per-axis residual series for this version (it was stored before the service kept them).");
    return;
  }
  if (axes.bins.length === 0) {
    empty("The per-axis residual series is empty.");
    return;
  }
  section.lastChild.remove();
  const t = (b) => (Date.parse(b.start) + Date.parse(b.end)) / 2;
  const lines = AXES.map(([key, name, index]) => ({
    name, index, points: axes.bins.map((b) => ({ x: t(b), y: b[key].mean })),
  }));
  const rms = AXES.map(([key]) => {
    let s = 0;
    let n = 0;
    for (const b of axes.bins) {
      s += b.samples * b[key].rms * b[key].rms;
      n += b.samples;
    }
    return Math.sqrt(s / n);
  });
  section.append(
    h("p", { class: "hint" }, `${axes.bins.length} bins of ${axes.samples} samples (the outliers the fit rejected left out); lines are the bin means of calibrated − reference along each body axis.`),
    h("div", { class: "plots" },
      h("figure", { id: "axis-residual-plot", "data-axes": "x y z" },
        linePlot({ title: "Residual per body axis against time", xLabel: "time (UTC)", yLabel: "calibrated − reference (nT)", time: true }, lines))),
    h("p", { class: "hint", id: "axis-rms", "data-rms": rms.join(" ") },
      `RMS over the samples: x ${num(rms[0], 4)} nT, y ${num(rms[1], 4)} nT, z ${num(rms[2], 4)} nT.`));
}
