// One calibration version: the parameters against the version in force, the diagnostics and
// warnings, the residual plots, the lifecycle actions, the history and the uplink exports.

import * as api from "./api.js";
import { h, badge, num, when, loading, table, errorBox, rendered } from "./dom.js";
import { NAMES, UNITS, values, compare } from "./params.js";
import { residualPlots, axisPlots } from "./residuals.js";

export const NAV = "fleet";

/** The uplink export formats of `GET …/uplink?format=`. */
const EXPORTS = [
  ["json", "JSON table"],
  ["csv", "CSV table"],
  ["bin", "binary table (292 bytes)"],
  ["h", "C header"],
];

/** The transitions the API allows from each status, with their button ids. */
const ACTIONS = {
  candidate: [["approve", "Approve"], ["reject", "Reject"]],
  approved: [["uplinked", "Mark uplinked"], ["reject", "Reject"]],
  uplinked: [],
  rejected: [],
  superseded: [],
};

function parametersTable(v, force) {
  const cmp = compare(v, force);
  const own = values(v);
  const ref = force && force.version !== v.version ? values(force) : null;
  const estimated = new Set(v.estimated || NAMES);
  const rows = NAMES.map((name, i) => {
    const c = cmp ? cmp[i] : null;
    const big = c && c.units !== null && Math.abs(c.units) > 3;
    return h("tr", { "data-parameter": name, class: estimated.has(name) ? "" : "fixed" },
      h("th", { scope: "row" }, name),
      h("td", { class: "num" }, num(own[i], 6)),
      h("td", { class: "num" }, estimated.has(name) ? `± ${num(v.sigma3[i], 3)}` : "not estimated"),
      h("td", {}, UNITS[i] || "–"),
      h("td", { class: "num" }, ref ? num(ref[i], 6) : "–"),
      h("td", { class: "num" }, c ? num(c.delta, 3) : "–"),
      h("td", { class: `num ${big ? "warn" : ""}` }, c && c.units !== null ? num(c.units, 3) : "–"));
  });
  const head = ["parameter", "value", "3σ", "unit", ref ? `in force (v${force.version})` : "in force", "Δ", "Δ/σ"];
  return table(head, rows, { id: "parameters", class: "parameters" });
}

function extraParameters(v) {
  const extra = v.model && Array.isArray(v.model.parameters) ? v.model.parameters : [];
  if (extra.length === 0) return null;
  return h("div", {},
    h("h3", {}, "Flight-model parameters"),
    table(["parameter", "value", "3σ"], extra.map((p) => [p.name, num(p.value, 6), `± ${num(p.sigma3, 3)}`]),
      { id: "extra-parameters", class: "parameters" }));
}

/** A vector version (method `vector`): the misalignment with its 3σ, the couplings, the
 * residual RMS per body axis, the time shift (when estimated), the scalar check and the
 * attitude histories used. */
function vectorFit(v) {
  const f = v.vector;
  if (!f) return null;
  const m = f.misalignment;
  const axes = ["θ1", "θ2", "θ3"];
  const theta = axes.map((name, i) => [name, num(m.rotation_vector_deg[i], 6), `± ${num(m.sigma3_deg[i], 3)}`, "deg"]);
  theta.push(["|θ|", num(m.angle_deg, 6), "–", "deg"]);
  const couplings = (f.aux || []).flatMap((a) => a.bias_nt_per_unit.map((c, i) =>
    [`c ${a.name} ${i + 1}`, num(c, 6), `± ${num(a.sigma3[i], 3)}`, "nT per unit"]));
  const check = f.scalar_check;
  const disagree = check && check.max_abs_z > 4;
  const checkLine = check
    ? h("span", { id: "scalar-check", class: disagree ? "warn" : "ok", "data-max-abs-z": String(check.max_abs_z) },
      `b and D differ from the consistent scalar fit by at most ${num(check.max_abs_z, 3)} σ (${check.parameter})${disagree ? ": suspect the attitude, the time tags or the frames" : ""}`)
    : "–";
  const rms = f.residual_rms_nt.map((r) => num(r, 4)).join(" / ");
  const sources = (f.attitudes || []).map((a) => `${a.kind} ${a.id} (${a.frames.join(", ")}; ${a.samples} samples; SHA-256 ${a.sha256.slice(0, 12)}…)`);
  return h("div", { id: "vector-fit" },
    h("h3", {}, "Misalignment (sensor to body) and couplings"),
    h("p", { class: "hint" }, "Correction C = Q·(I + D), Q = exp([θ]×); calibrated field in the body frame C·B − Q·b − Σ Q·c (x − reference)."),
    table(["parameter", "value", "3σ", "unit"], theta.concat(couplings), { id: "misalignment", class: "parameters" }),
    h("dl", { class: "facts" },
      h("dt", {}, "scalar check"), h("dd", {}, checkLine),
      h("dt", {}, "residual RMS per body axis"), h("dd", {}, `${rms} nT`),
      f.time_shift_s !== undefined && f.time_shift_s !== null
        ? [h("dt", {}, "time shift δt"), h("dd", { id: "time-shift" }, `${num(f.time_shift_s, 6)} s ± ${num(f.time_shift_sigma3_s, 3)} s (3σ; the sample tagged t was taken at t + δt)`)]
        : null,
      h("dt", {}, "attitude"), h("dd", { id: "attitude-sources" }, sources.join("; ") || "–"),
      h("dt", {}, "left out (attitude gap)"), h("dd", {}, `${f.excluded_attitude_gap} samples (farther than ${num(f.max_attitude_gap_s, 3)} s from a record)`)));
}

/** The split-window check as one line: the largest difference of the two halves in σ. */
function windowCheck(v, id) {
  const halves = v.diagnostics && v.diagnostics.halves;
  if (!halves) return "– (not computed: too few samples, or a half could not be fitted)";
  const unstable = halves.max_abs_z > 4;
  return h("span", { id, class: unstable ? "warn" : "ok", "data-max-abs-z": String(halves.max_abs_z) },
    `halves differ by at most ${num(halves.max_abs_z, 3)} σ (${halves.parameter})${unstable ? ": unstable across the window" : ""}`);
}

/** `fit: auto`: the fits tried and why. */
function fitSelection(v) {
  const sel = v.fit_selection;
  if (!sel) return null;
  return h("div", { id: "fit-selection" },
    h("h3", {}, `Fit selection: ${sel.chosen}`),
    table(["fit", "converged", "physical", "reason"],
      sel.tried.map((t) => [t.fit, t.converged ? "yes" : "no", t.physical ? "yes" : "no", t.reason]),
      { class: "parameters" }));
}

/** The weakest bias direction and the spread of the field direction. */
function observability(v) {
  const o = v.observability;
  if (!o) return "–";
  const vec = (x) => `(${x.map((c) => num(c, 3)).join(", ")})`;
  return `weakest bias direction ${vec(o.weakest_bias_direction)} ± ${num(o.weakest_bias_sigma3, 3)} nT (3σ); field direction spread ${o.field_direction_rms.map((r) => num(r, 3)).join(" / ")} along ${o.field_direction_axes.map(vec).join(", ")}`;
}

function diagnostics(v) {
  const d = v.diagnostics || {};
  const noise = v.noise || {};
  const rows = [
    ["samples used / total (rejected)", v.samples ? `${v.samples.used} / ${v.samples.total} (${v.samples.rejected})` : "–"],
    ["residual RMS before → after", v.residual_rms ? `${num(v.residual_rms.before, 4)} nT → ${num(v.residual_rms.after, 4)} nT` : "–"],
    ["noise σ", noise.sigma !== null && noise.sigma !== undefined ? `${num(noise.sigma, 4)} nT (${noise.estimated ? "estimated from the residuals' first differences" : "given"})${noise.total_rms ? `; residual RMS ${num(noise.total_rms, 4)} nT` : ""}` : "–"],
    ["split-window check", windowCheck(v, "window-check")],
    ["observability", observability(v)],
    ["repeated samples left out", String(d.repeated_samples || 0)],
    ["converged", v.converged === false ? h("span", { class: "warn" }, "no: the iteration cap was reached") : "yes"],
    ["χ²", v.chi_square ? `${num(v.chi_square.value, 5)} for ${v.chi_square.dof} degrees of freedom, expected ${num(v.chi_square.expected_low, 5)} to ${num(v.chi_square.expected_high, 5)} (${v.chi_square.consistent ? "consistent" : "inconsistent"})` : "– (σ estimated from the residuals)"],
    ["condition number", num(v.condition_number, 4)],
    ["direction spread (95 %)", `${num(v.direction_spread_deg, 3)}°`],
    ["iterations", String(v.iterations)],
    ["residual lag-1 autocorrelation", num(d.residual_lag1, 3)],
    ["effective samples", num(d.effective_samples, 5)],
    ["covariance reported", d.covariance_reported === "newey_west" ? `newey_west (${d.newey_west_lags} lags, Andrews' AR(1) rule)` : (d.covariance_reported || "fisher")],
    ["field model", v.field_model],
    ["ephemeris", v.ephemeris ? `${v.ephemeris.kind} ${v.ephemeris.id}` : "–"],
    ["software", v.software_version],
    ["input SHA-256", h("code", {}, v.input_sha256 || "–")],
  ];
  const warnings = v.warnings.length
    ? h("ul", { id: "warnings", class: "warnings" }, v.warnings.map((w) => h("li", {}, h("code", {}, w.code), " ", w.message)))
    : h("p", { id: "warnings", class: "ok" }, "No warnings.");
  return h("section", { class: "card", id: "diagnostics" },
    h("h2", {}, "Diagnostics and warnings"),
    warnings,
    h("dl", { class: "facts" }, rows.flatMap(([k, val]) => [h("dt", {}, k), h("dd", {}, val)])),
    fitSelection(v));
}

function history(v) {
  const rows = (v.history || []).map((e) => [when(e.at), e.from ? `${e.from} → ${e.to}` : e.to, e.actor, e.note || ""]);
  return h("section", { class: "card" }, h("h2", {}, "History"),
    rows.length ? table(["when", "change", "by", "note"], rows, { id: "history" }) : h("p", { id: "history" }, "No changes yet."));
}

function exportsSection(v, base) {
  const section = h("section", { class: "card", id: "exports" }, h("h2", {}, "Uplink export"));
  if (!["approved", "uplinked"].includes(v.status)) {
    section.append(h("p", {}, "Only an approved or uplinked version can be exported for uplink."));
  } else if (!api.can("approver")) {
    section.append(h("p", {}, "Exporting for uplink needs the approver role."));
  } else {
    const msg = h("p", { class: "status-line", role: "status" });
    section.append(h("p", { class: "actions" }, EXPORTS.map(([fmt, label]) =>
      h("button", { type: "button", id: `export-${fmt}`, "data-format": fmt, onclick: async () => {
        msg.textContent = "Downloading…";
        try {
          const name = await api.download(`${base}/calibrations/${v.version}/uplink?format=${fmt}`, `uplink.${fmt}`);
          msg.textContent = `Saved ${name}.`;
        } catch (e) {
          msg.replaceChildren(errorBox(e.message));
        }
      } }, label))), msg);
  }
  return section;
}

/** Renders the version page. */
export async function render(root, { sat, sensor, version }, ctx) {
  document.title = `v${version} ${sat}/${sensor} · magcal`;
  const base = api.sensorPath(sat, sensor);
  root.append(h("p", { class: "crumbs" }, h("a", { href: "/ui/" }, "Fleet"), " / ", sat, " / ",
    h("a", { href: `/ui${base}` }, sensor), " / ", `v${version}`));
  const status = loading();
  root.append(status);
  const v = await api.get(`${base}/calibrations/${version}`);
  if (!ctx.alive()) return;
  // The residual series (only when one is stored: no request that must fail) and the version
  // in force (to compare with) are fetched together.
  const series = v.residuals ? api.get(`${base}/calibrations/${v.version}/residuals?points=300`) : null;
  if (series) series.catch(() => {});
  const force = v.in_force === null ? null
    : v.in_force === v.version ? v : await api.get(`${base}/calibrations/${v.in_force}`);
  if (!ctx.alive()) return;
  status.remove();
  root.append(h("h1", {}, `Version ${v.version}`, " ", h("span", { id: "status", "data-status": v.status }, badge(v.status)),
    h("small", {}, ` ${sensor} on ${sat}, computed ${when(v.created)}`)));
  const msg = h("p", { id: "action-message", role: "alert" });
  const actions = h("div", { class: "card actions", id: "actions" });
  if (api.can("approver")) {
    const note = h("input", { type: "text", id: "note", placeholder: "note for the audit trail (optional)", maxlength: 1000 });
    const buttons = ACTIONS[v.status].map(([id, label]) => h("button", { type: "button", id, onclick: async (e) => {
      e.target.disabled = true;
      msg.textContent = "Working…";
      msg.className = "";
      try {
        await api.post(`${base}/calibrations/${v.version}/${id}`, note.value ? { note: note.value } : undefined);
        ctx.go(location.pathname);
      } catch (err) {
        if (!ctx.alive()) return;
        msg.textContent = err.status === 409 ? `Refused: ${err.message}` : err.message;
        msg.className = "error";
        e.target.disabled = false;
      }
    } }, label));
    if (buttons.length) actions.append(note, ...buttons, msg);
    else actions.append(h("p", {}, `A ${v.status} version has no further transitions.`));
  } else {
    actions.append(h("p", {}, "Approving, rejecting and marking uplinked need the approver role."));
  }
  // What an approver must see before approving: the split-window check.
  actions.prepend(h("p", { class: "hint" }, "Split-window check: ", windowCheck(v, "approve-window-check")));
  root.append(actions);
  const cmpNote = force && force.version !== v.version
    ? `Δ and Δ/σ (σ = √(σ² + σ_in force²)) against v${force.version}, the version in force.`
    : force ? "This is the version in force." : "No version in force to compare with.";
  root.append(h("section", { class: "card" }, h("h2", {}, "Parameters"),
    h("p", { class: "hint" }, `${v.method} / ${v.fit}. Calibrated = (I + D)·B − b. ${cmpNote}`),
    parametersTable(v, force), extraParameters(v), vectorFit(v)));
  const residuals = h("section", { class: "card", id: "residuals" }, h("h2", {}, "Scalar residual |B| − |R|"), loading());
  root.append(residuals);
  // A vector version: the residual along each body axis against time.
  const axes = v.vector
    ? h("section", { class: "card", id: "axis-residuals" }, h("h2", {}, "Residual per body axis"), loading())
    : null;
  if (axes) root.append(axes);
  root.append(diagnostics(v));
  root.append(history(v));
  root.append(exportsSection(v, base));
  await Promise.all([residualPlots(residuals, series, ctx), axes ? axisPlots(axes, series, ctx) : null]);
  if (ctx.alive()) rendered(root, "version");
}
