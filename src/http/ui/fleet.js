// The fleet: every satellite and sensor with its version in force, its latest candidate, its
// last job and its next scheduled run, all from the one summary request `GET /fleet`.

import * as api from "./api.js";
import { h, badge, when, loading, table, rendered } from "./dom.js";

export const NAV = "fleet";

/** Renders the fleet page into `root`. */
export async function render(root, _params, ctx) {
  document.title = "Fleet · magcal";
  root.append(h("h1", {}, "Fleet"));
  const status = loading();
  root.append(status);
  const fleet = await api.get("/fleet");
  if (!ctx.alive()) return;
  status.remove();
  if (fleet.satellites.length === 0) {
    root.append(h("p", { class: "empty" }, "No satellites yet. Create one with ",
      h("code", {}, "POST /api/v1/satellites"), " (see the ", h("a", { href: "/ui/api" }, "API reference"), ")."));
    return;
  }
  for (const sat of fleet.satellites) {
    const rows = sat.sensors.map((sensor) => {
      const base = `/ui${api.sensorPath(sat.id, sensor.id)}`;
      const vlink = (v) => (v ? h("a", { href: `${base}/calibrations/${v.version}` }, `v${v.version} `, badge(v.status)) : "–");
      const job = sensor.last_job;
      return h("tr", { "data-sensor": sensor.id },
        h("td", {}, h("a", { href: base, class: "sensor-link" }, sensor.id)),
        h("td", {}, sensor.noise_sigma_nt ? `${sensor.noise_sigma_nt} nT` : "estimated"),
        h("td", { class: "num" }, String(sensor.versions)),
        h("td", {}, vlink(sensor.in_force)),
        h("td", {}, vlink(sensor.latest_candidate)),
        h("td", {}, job ? h("span", {}, badge(job.status), " ", when(job.created)) : "–"),
        h("td", {}, sensor.next_run ? when(sensor.next_run.due) : "–"));
    });
    root.append(h("section", { class: "card satellite", "data-satellite": sat.id },
      h("h2", {}, sat.name && sat.name !== sat.id ? `${sat.id} · ${sat.name}` : sat.id),
      rows.length
        ? table(["sensor", "noise σ", "versions", "in force", "latest candidate", "last job", "next scheduled run"], rows, { class: "fleet" })
        : h("p", { class: "empty" }, "No sensors.")));
  }
  rendered(root, "fleet");
}
