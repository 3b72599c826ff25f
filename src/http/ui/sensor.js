// One sensor: the trend of b and of D's diagonal over all its versions (3σ bars) and the
// table of versions (the newest first, TABLE_PAGE at a time) with the largest |Δ/σ| to the
// version in force, computed by the service. One request for all versions, in the list's
// summary form (`?view=summary`: about 0.5 kB a version instead of 8 kB, as `cargo bench --bench console` prints).

import * as api from "./api.js";
import { h, badge, num, when, duration, loading, table, rendered } from "./dom.js";
import { errorBarPlot } from "./plot.js";

export const NAV = "fleet";

/** Rows of the version table shown at first, and added by each "more". */
export const TABLE_PAGE = 50;

/** Renders the sensor page. */
export async function render(root, { sat, sensor }, ctx) {
  document.title = `${sat}/${sensor} · magcal`;
  const base = api.sensorPath(sat, sensor);
  root.append(h("p", { class: "crumbs" }, h("a", { href: "/ui/" }, "Fleet"), " / ", sat, " / ", sensor));
  root.append(h("h1", {}, `Sensor ${sensor}`, h("small", {}, ` on ${sat}`)));
  const status = loading();
  root.append(status);
  const [info, versions] = await Promise.all([api.get(base), api.get(`${base}/calibrations?view=summary`)]);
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
    rendered(root, "sensor");
    return;
  }
  // The service's rule: the version in force is the newest approved or uplinked one.
  const force = versions.find((v) => v.status === "approved" || v.status === "uplinked") || null;
  const asc = versions.slice().reverse();
  const series = (key, label) => [0, 1, 2].map((i) => ({
    name: `${label}${i + 1}${label === "D" ? i + 1 : ""}`,
    index: i,
    points: asc.map((v) => ({ x: v.version, y: v[key][i], err: v[`${key}_sigma3`][i] })),
  }));
  root.append(h("section", { class: "card", id: "trend" },
    h("h2", {}, `Trend over ${versions.length} versions (bars: 3σ)`),
    h("div", { class: "plots" },
      errorBarPlot({ title: "Bias b", xLabel: "version", yLabel: "b (nT)" }, series("bias", "b")),
      errorBarPlot({ title: "Scale factors diag(D)", xLabel: "version", yLabel: "D (dimensionless)" }, series("d_diagonal", "D")))));
  const row = (v) => {
    const m = v.max_abs_sigma_units_to_in_force;
    const link = `/ui${base}/calibrations/${v.version}`;
    const w = v.window;
    const span = (Date.parse(w.end) - Date.parse(w.start)) / 1000;
    return h("tr", { "data-version": v.version },
      h("td", {}, h("a", { href: link }, `v${v.version}`)),
      h("td", {}, badge(v.status), v === force ? h("span", { class: "tag" }, " in force") : ""),
      h("td", {}, `${v.method} / ${v.fit}${v.flight_model ? " + flight model" : ""}`),
      h("td", {}, `${when(w.start)} → ${when(w.end)} (${duration(span)})`),
      h("td", { class: "num" }, `${v.samples.used} / ${v.samples.total}`),
      h("td", { class: "num" }, v.warnings.length ? h("span", { class: "warn", title: v.warnings.join(", ") }, String(v.warnings.length)) : "0"),
      h("td", { class: "num" }, m === null ? "–" : h("span", { class: m > 3 ? "warn" : "" }, num(m, 3))),
      h("td", {}, when(v.created)));
  };
  const versionTable = table(["version", "status", "method / fit", "window", "samples used / total", "warnings", `largest |Δ/σ| to ${force ? "v" + force.version : "in force"}`, "computed"],
    versions.slice(0, TABLE_PAGE).map(row), { id: "versions", class: "versions" });
  const body = versionTable.querySelector("tbody");
  const shown = h("span", { id: "versions-shown" });
  const more = h("button", { type: "button", id: "more-versions" });
  const update = () => {
    const n = body.children.length;
    shown.textContent = `Showing the newest ${n} of ${versions.length}. `;
    more.textContent = `Show ${Math.min(TABLE_PAGE, versions.length - n)} more`;
    more.hidden = n >= versions.length;
  };
  more.addEventListener("click", () => {
    const n = body.children.length;
    body.append(...versions.slice(n, n + TABLE_PAGE).map(row));
    update();
  });
  update();
  root.append(h("section", { class: "card" },
    h("h2", {}, `Versions (${versions.length})`),
    versionTable, h("p", { class: "actions" }, shown, more)));
  rendered(root, "sensor");
}
