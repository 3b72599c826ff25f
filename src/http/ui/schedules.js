// Schedules: the list with each schedule's next due time and latest runs, a form to create one
// (operator) that previews the expression's next due times before saving, and delete.

import * as api from "./api.js";
import { h, when, duration, loading, table, errorBox, badge } from "./dom.js";

export const NAV = "schedules";

function runs(s) {
  if (!s.runs || s.runs.length === 0) return "none yet";
  return h("ul", { class: "runs" }, s.runs.map((r) => h("li", {}, when(r.due), " ",
    r.status === "enqueued" ? badge(r.job_status || "enqueued") : h("span", { title: r.reason || "" }, badge("skipped"), ` ${r.reason || ""}`))));
}

async function list(container, error) {
  const schedules = await api.get("/schedules");
  const rows = schedules.map((s) => h("tr", { "data-schedule": s.id },
    h("td", {}, h("a", { href: `/ui${api.sensorPath(s.satellite, s.sensor)}` }, `${s.satellite}/${s.sensor}`)),
    h("td", {}, h("code", {}, s.cron)),
    h("td", {}, duration(s.window_s)),
    h("td", {}, `${s.method} / ${s.fit}`),
    h("td", {}, when(s.next_due)),
    h("td", {}, runs(s)),
    h("td", {}, api.can("operator") ? h("button", { type: "button", class: "delete", onclick: async () => {
      if (!confirm(`Delete the schedule of ${s.satellite}/${s.sensor} (${s.cron})? Its runs and jobs stay.`)) return;
      try {
        await api.del(`/schedules/${encodeURIComponent(s.id)}`);
        await list(container, error);
      } catch (e) {
        error.replaceChildren(errorBox(e.message));
      }
    } }, "Delete") : "")));
  container.replaceChildren(schedules.length
    ? table(["sensor", "cron (UTC)", "window", "method / fit", "next due", "latest runs", ""], rows, { id: "schedule-list" })
    : h("p", { class: "empty", id: "schedule-list" }, "No schedules."));
}

async function createForm(root, refresh) {
  const satellites = await api.get("/satellites");
  const pairs = [];
  await Promise.all(satellites.map(async (s) => {
    for (const x of await api.get(`/satellites/${encodeURIComponent(s.id)}/sensors`)) pairs.push(`${s.id}/${x.id}`);
  }));
  pairs.sort();
  const sensor = h("select", { name: "sensor", required: true }, pairs.map((p) => h("option", { value: p }, p)));
  const cron = h("input", { name: "cron", type: "text", required: true, value: "0 3 * * *", maxlength: 256, autocomplete: "off" });
  const windowH = h("input", { name: "window_h", type: "number", min: 0.01, max: 8784, step: "any", value: 24, required: true });
  const minSamples = h("input", { name: "min_samples", type: "number", min: 1, step: 1, value: 1 });
  const preview = h("div", { id: "cron-preview", role: "status" });
  const msg = h("p", { id: "schedule-message", role: "status" });
  let seq = 0;
  let valid = false;
  const save = h("button", { type: "submit" }, "Create");
  async function showPreview() {
    const mine = ++seq;
    const text = cron.value.trim();
    if (text.split(/\s+/).length !== 5) {
      valid = false;
      preview.replaceChildren(h("p", { class: "hint" }, "Five fields: minute hour day-of-month month day-of-week (UTC)."));
      return;
    }
    try {
      const p = await api.get(`/schedules/preview?count=5&cron=${encodeURIComponent(text)}`);
      if (mine !== seq) return;
      valid = true;
      preview.replaceChildren(h("p", {}, "Next due times (UTC):"), h("ol", { class: "due" }, p.due.map((d) => h("li", {}, when(d)))));
    } catch (e) {
      if (mine !== seq) return;
      valid = false;
      preview.replaceChildren(errorBox(e.message));
    }
  }
  let debounce = null;
  cron.addEventListener("input", () => {
    clearTimeout(debounce);
    debounce = setTimeout(showPreview, 250);
  });
  const form = h("form", { id: "create-schedule", class: "card form-grid" },
    h("h2", {}, "New schedule"),
    h("label", {}, "sensor", sensor), h("label", {}, "cron (UTC)", cron),
    h("label", {}, "window (hours, ending at the due time)", windowH), h("label", {}, "minimum samples", minSamples),
    preview, save, msg);
  form.addEventListener("submit", async (e) => {
    e.preventDefault();
    if (!valid) return;
    const [satellite, sensorId] = sensor.value.split("/");
    try {
      await api.post("/schedules", { satellite, sensor: sensorId, cron: cron.value.trim(),
        window_s: Math.round(Number(windowH.value) * 3600), min_samples: Number(minSamples.value) || 1 });
      msg.textContent = "Created.";
      msg.className = "";
      await refresh();
    } catch (err) {
      msg.textContent = err.message;
      msg.className = "error";
    }
  });
  if (pairs.length === 0) {
    save.disabled = true;
    form.append(h("p", { class: "hint" }, "No sensors to schedule yet."));
  }
  root.append(form);
  await showPreview();
}

/** Renders the schedules page. */
export async function render(root, _params, ctx) {
  document.title = "Schedules · magcal";
  root.append(h("h1", {}, "Schedules"));
  const error = h("div", {});
  const container = h("section", { class: "card" }, loading());
  const refresh = () => list(container, error);
  if (api.can("operator")) await createForm(root, refresh);
  if (!ctx.alive()) return;
  root.append(error, container);
  await refresh();
}
