// The fleet: every satellite and sensor with its version in force, its latest candidate, its
// last job and its next scheduled run. One request per sensor (its versions), none per version.

import * as api from "./api.js";
import { h, badge, when, loading, table } from "./dom.js";
import { inForce } from "./params.js";

export const NAV = "fleet";

/** Renders the fleet page into `root`. */
export async function render(root, _params, ctx) {
  document.title = "Fleet · magcal";
  root.append(h("h1", {}, "Fleet"));
  const status = loading();
  root.append(status);
  const [satellites, jobs, schedules] = await Promise.all([
    api.get("/satellites"),
    api.get("/jobs?limit=500"),
    api.get("/schedules"),
  ]);
  const sensors = await Promise.all(satellites.map(async (sat) => {
    const list = await api.get(`/satellites/${encodeURIComponent(sat.id)}/sensors`);
    return Promise.all(list.map(async (se) => ({
      sat, sensor: se,
      versions: await api.get(`${api.sensorPath(sat.id, se.id)}/calibrations`),
    })));
  }));
  if (!ctx.alive()) return;
  status.remove();
  if (satellites.length === 0) {
    root.append(h("p", { class: "empty" }, "No satellites yet. Create one with ",
      h("code", {}, "POST /api/v1/satellites"), " (see the ", h("a", { href: "/ui/api" }, "API reference"), ")."));
    return;
  }
  satellites.forEach((sat, i) => {
    const rows = sensors[i].map(({ sensor, versions }) => {
      const force = inForce(versions);
      const candidate = versions.find((v) => v.status === "candidate");
      const job = jobs.find((j) => j.satellite === sat.id && j.sensor === sensor.id);
      const next = schedules
        .filter((s) => s.satellite === sat.id && s.sensor === sensor.id && s.next_due)
        .map((s) => s.next_due).sort()[0];
      const base = `/ui${api.sensorPath(sat.id, sensor.id)}`;
      const vlink = (v) => (v ? h("a", { href: `${base}/calibrations/${v.version}` }, `v${v.version} `, badge(v.status)) : "–");
      return h("tr", { "data-sensor": sensor.id },
        h("td", {}, h("a", { href: base, class: "sensor-link" }, sensor.id)),
        h("td", {}, sensor.noise_sigma_nt ? `${sensor.noise_sigma_nt} nT` : "estimated"),
        h("td", {}, String(versions.length)),
        h("td", {}, vlink(force)),
        h("td", {}, vlink(candidate)),
        h("td", {}, job ? h("span", {}, badge(job.status), " ", when(job.created)) : "–"),
        h("td", {}, next ? when(next) : "–"));
    });
    root.append(h("section", { class: "card satellite", "data-satellite": sat.id },
      h("h2", {}, sat.name && sat.name !== sat.id ? `${sat.id} · ${sat.name}` : sat.id),
      rows.length
        ? table(["sensor", "noise σ", "versions", "in force", "latest candidate", "last job", "next scheduled run"], rows, { class: "fleet" })
        : h("p", { class: "empty" }, "No sensors.")));
  });
}
