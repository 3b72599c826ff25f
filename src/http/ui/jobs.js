// Jobs: queued, running and recent jobs with their progress (polled every second while the
// page is open), a form to submit one (operator) and cancel (operator).

import * as api from "./api.js";
import { h, badge, when, loading, table, errorBox } from "./dom.js";

export const NAV = "jobs";
const POLL_MS = 1000;

function jobRow(j, onCancel) {
  const sensor = `/ui${api.sensorPath(j.satellite, j.sensor)}`;
  const active = j.status === "queued" || j.status === "running";
  const result = j.calibration_version
    ? h("a", { href: `${sensor}/calibrations/${j.calibration_version}`, class: "version-link" }, `v${j.calibration_version}`)
    : j.error ? h("span", { class: "error-text" }, j.error) : "";
  return h("tr", { "data-job": j.id, "data-status": j.status },
    h("td", {}, h("code", { title: j.id }, j.id.slice(0, 8))),
    h("td", {}, h("a", { href: sensor }, `${j.satellite}/${j.sensor}`)),
    h("td", {}, `${when(j.start)} → ${when(j.end)}`),
    h("td", {}, `${j.method} / ${j.fit}`),
    h("td", {}, badge(j.status)),
    h("td", {}, h("progress", { max: 1, value: j.progress ?? 0 }), ` ${Math.round((j.progress ?? 0) * 100)} %`, j.stage ? h("small", {}, ` ${j.stage}`) : ""),
    h("td", {}, result),
    h("td", {}, when(j.created)),
    h("td", {}, active && api.can("operator")
      ? h("button", { type: "button", class: "cancel", onclick: () => onCancel(j) }, "Cancel") : ""));
}

const HEAD = ["job", "sensor", "window", "method / fit", "status", "progress", "result", "submitted", ""];

async function submitForm(root, refresh) {
  const params = new URLSearchParams(location.search);
  const satellites = await api.get("/satellites");
  const sensorsOf = {};
  await Promise.all(satellites.map(async (s) => {
    sensorsOf[s.id] = (await api.get(`/satellites/${encodeURIComponent(s.id)}/sensors`)).map((x) => x.id);
  }));
  const sat = h("select", { name: "satellite", required: true }, satellites.map((s) => h("option", { value: s.id }, s.id)));
  const sensor = h("select", { name: "sensor", required: true });
  const fillSensors = () => sensor.replaceChildren(...(sensorsOf[sat.value] || []).map((id) => h("option", { value: id }, id)));
  if (params.get("satellite")) sat.value = params.get("satellite");
  fillSensors();
  if (params.get("sensor")) sensor.value = params.get("sensor");
  sat.addEventListener("change", fillSensors);
  const now = new Date();
  now.setUTCMinutes(0, 0, 0);
  const start = h("input", { name: "start", type: "text", required: true, value: new Date(now - 86400000).toISOString().replace(".000", ""), pattern: "\\d{4}-\\d\\d-\\d\\dT\\d\\d:\\d\\d:\\d\\d(\\.\\d+)?Z", title: "RFC 3339 UTC, e.g. 2026-06-01T00:00:00Z" });
  const end = h("input", { name: "end", type: "text", required: true, value: now.toISOString().replace(".000", ""), title: "RFC 3339 UTC (exclusive)" });
  const method = h("select", { name: "method" }, ["consistent", "twostep", "centered"].map((m) => h("option", { value: m }, m)));
  const fit = h("select", { name: "fit" }, ["symmetric", "diagonal", "bias"].map((m) => h("option", { value: m }, m)));
  const msg = h("p", { id: "submit-message", role: "status" });
  const form = h("form", { id: "submit-job", class: "card form-grid" },
    h("h2", {}, "Submit a calibration job"),
    h("label", {}, "satellite", sat), h("label", {}, "sensor", sensor),
    h("label", {}, "start (UTC)", start), h("label", {}, "end (UTC, exclusive)", end),
    h("label", {}, "method", method), h("label", {}, "fit", fit),
    h("button", { type: "submit" }, "Submit"), msg);
  form.addEventListener("submit", async (e) => {
    e.preventDefault();
    msg.textContent = "Submitting…";
    msg.className = "";
    try {
      const job = await api.post("/jobs", { satellite: sat.value, sensor: sensor.value, start: start.value, end: end.value, method: method.value, fit: fit.value });
      msg.textContent = `Queued job ${job.id.slice(0, 8)}.`;
      refresh();
    } catch (err) {
      msg.textContent = err.message;
      msg.className = "error";
    }
  });
  if (satellites.length === 0) form.append(h("p", { class: "hint" }, "No satellites yet."));
  root.append(form);
}

/** Renders the jobs page; returns the function that stops its polling. */
export async function render(root, _params, ctx) {
  document.title = "Jobs · magcal";
  root.append(h("h1", {}, "Jobs"));
  const lists = h("div", { id: "job-lists" }, loading());
  const error = h("div", {});
  let timer = null;
  let stopped = false;
  const cancel = async (j) => {
    try {
      await api.post(`/jobs/${encodeURIComponent(j.id)}/cancel`);
    } catch (e) {
      error.replaceChildren(errorBox(e.message));
    }
    refresh();
  };
  async function refresh() {
    clearTimeout(timer);
    try {
      const [queued, running, recent] = await Promise.all([
        api.get("/jobs?status=queued&limit=100"),
        api.get("/jobs?status=running&limit=100"),
        api.get("/jobs?limit=30"),
      ]);
      if (stopped || !ctx.alive()) return;
      const done = recent.filter((j) => j.status !== "queued" && j.status !== "running");
      const section = (id, title, jobs, empty) => h("section", { class: "card", id },
        h("h2", {}, `${title} (${jobs.length})`),
        jobs.length ? table(HEAD, jobs.map((j) => jobRow(j, cancel)), { class: "jobs" }) : h("p", { class: "empty" }, empty));
      lists.replaceChildren(
        section("running", "Running", running, "No job is running."),
        section("queued", "Queued", queued, "No job is waiting."),
        section("recent", "Recent", done, "No finished job yet."));
      error.replaceChildren();
    } catch (e) {
      if (e.status === 401 || stopped) return;
      error.replaceChildren(errorBox(`Refreshing failed: ${e.message}`));
    }
    if (!stopped) timer = setTimeout(refresh, POLL_MS);
  }
  root.append(error, lists);
  if (api.can("operator")) await submitForm(root, refresh);
  if (!ctx.alive()) return;
  await refresh();
  return () => {
    stopped = true;
    clearTimeout(timer);
  };
}
