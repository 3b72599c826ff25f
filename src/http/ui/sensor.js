// One sensor: the trend of b and of D's diagonal over its versions (3σ bars) and the table of
// versions with the largest |Δ/σ| to the version in force. One request for all versions.

import * as api from "./api.js";
import { h, badge, num, when, duration, loading, table } from "./dom.js";
import { errorBarPlot } from "./plot.js";
import { values, inForce, compare, largest } from "./params.js";

export const NAV = "fleet";

/** Renders the sensor page. */
export async function render(root, { sat, sensor }, ctx) {
  document.title = `${sat}/${sensor} · magcal`;
  const base = api.sensorPath(sat, sensor);
  root.append(h("p", { class: "crumbs" }, h("a", { href: "/ui/" }, "Fleet"), " / ", sat, " / ", sensor));
  root.append(h("h1", {}, `Sensor ${sensor}`, h("small", {}, ` on ${sat}`)));
  const status = loading();
  root.append(status);
  const [info, versions] = await Promise.all([api.get(base), api.get(`${base}/calibrations`)]);
  if (!ctx.alive()) return;
  status.remove();
  const actions = h("p", { class: "actions" },
    `Noise σ: ${info.noise_sigma_nt ? info.noise_sigma_nt + " nT" : "estimated from the residuals"}. `);
  if (api.can("operator")) {
    actions.append(h("a", { class: "button", id: "calibrate", href: `/ui/jobs?satellite=${encodeURIComponent(sat)}&sensor=${encodeURIComponent(sensor)}` }, "Calibrate…"));
  }
  root.append(actions);
  if (versions.length === 0) {
    root.append(h("p", { class: "empty", id: "versions" }, "No calibration versions yet."));
    return;
  }
  const force = inForce(versions);
  const asc = versions.slice().reverse();
  const series = (k0, label) => [0, 1, 2].map((i) => ({
    name: `${label}${i + 1}${label === "D" ? i + 1 : ""}`,
    index: i,
    points: asc.map((v) => ({ x: v.version, y: values(v)[k0 + i], err: v.sigma3[k0 + i] })),
  }));
  root.append(h("section", { class: "card", id: "trend" },
    h("h2", {}, "Trend over versions (bars: 3σ)"),
    h("div", { class: "plots" },
      errorBarPlot({ title: "Bias b", xLabel: "version", yLabel: "b (nT)" }, series(0, "b")),
      errorBarPlot({ title: "Scale factors diag(D)", xLabel: "version", yLabel: "D (dimensionless)" }, series(3, "D")))));
  const rows = versions.map((v) => {
    const m = largest(compare(v, force));
    const link = `/ui${base}/calibrations/${v.version}`;
    const w = v.window || {};
    const span = w.start && w.end ? (Date.parse(w.end) - Date.parse(w.start)) / 1000 : NaN;
    return h("tr", { "data-version": v.version },
      h("td", {}, h("a", { href: link }, `v${v.version}`)),
      h("td", {}, badge(v.status), v === force ? h("span", { class: "tag" }, " in force") : ""),
      h("td", {}, `${v.method} / ${v.fit}${v.model ? " + flight model" : ""}`),
      h("td", {}, `${when(w.start)} → ${when(w.end)} (${duration(span)})`),
      h("td", { class: "num" }, v.samples ? `${v.samples.used} / ${v.samples.total}` : "–"),
      h("td", { class: "num" }, v.warnings.length ? h("span", { class: "warn", title: v.warnings.map((x) => x.code).join(", ") }, String(v.warnings.length)) : "0"),
      h("td", { class: "num" }, m === null ? "–" : h("span", { class: m > 3 ? "warn" : "" }, num(m, 3))),
      h("td", {}, when(v.created)));
  });
  root.append(h("section", { class: "card" },
    h("h2", {}, `Versions (${versions.length})`),
    table(["version", "status", "method / fit", "window", "samples used / total", "warnings", `largest |Δ/σ| to ${force ? "v" + force.version : "in force"}`, "computed"],
      rows, { id: "versions", class: "versions" })));
}
