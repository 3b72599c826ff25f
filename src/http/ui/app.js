// The console's entry point: the login, the navigation (history API, deep links under /ui/)
// and the page dispatch. Errors of the page are kept in `window.magcalErrors` as well as
// logged, so a test (or an operator) can read them.

import * as api from "./api.js";
import { h, errorBox } from "./dom.js";
import * as fleet from "./fleet.js";
import * as sensor from "./sensor.js";
import * as version from "./version.js";
import * as jobs from "./jobs.js";
import * as schedules from "./schedules.js";
import * as apidoc from "./apidoc.js";

window.magcalErrors = [];
const origError = console.error.bind(console);
console.error = (...args) => {
  window.magcalErrors.push(args.map(String).join(" "));
  origError(...args);
};
window.addEventListener("error", (e) => window.magcalErrors.push(`error: ${e.message}`));
window.addEventListener("unhandledrejection", (e) => window.magcalErrors.push(`unhandled rejection: ${e.reason}`));
document.addEventListener("securitypolicyviolation", (e) => window.magcalErrors.push(`CSP: ${e.violatedDirective} ${e.blockedURI}`));

const routes = [
  [/^\/ui\/?$/, fleet, () => ({})],
  [/^\/ui\/satellites\/([^/]+)\/sensors\/([^/]+)\/?$/, sensor, (m) => ({ sat: m[1], sensor: m[2] })],
  [/^\/ui\/satellites\/([^/]+)\/sensors\/([^/]+)\/calibrations\/(\d+)\/?$/, version, (m) => ({ sat: m[1], sensor: m[2], version: Number(m[3]) })],
  [/^\/ui\/jobs\/?$/, jobs, () => ({})],
  [/^\/ui\/schedules\/?$/, schedules, () => ({})],
  [/^\/ui\/api\/?$/, apidoc, () => ({})],
];

const loginSection = document.getElementById("login");
const page = document.getElementById("page");
const nav = document.getElementById("nav");
const logoutButton = document.getElementById("logout");
const whoami = document.getElementById("whoami");
let cleanup = null;
let generation = 0;

function stopPage() {
  if (cleanup) cleanup();
  cleanup = null;
  generation += 1;
}

function showLogin(message) {
  stopPage();
  page.hidden = true;
  page.replaceChildren();
  nav.hidden = true;
  logoutButton.hidden = true;
  whoami.textContent = "";
  loginSection.hidden = false;
  document.getElementById("login-error").textContent = message || "";
  document.getElementById("token-input").focus();
}

async function render() {
  stopPage();
  const gen = generation;
  const path = decodeURI(location.pathname);
  loginSection.hidden = true;
  delete page.dataset.rendered;
  page.hidden = false;
  nav.hidden = false;
  logoutButton.hidden = false;
  const me = api.caller();
  whoami.replaceChildren(h("span", {}, me.name), " ", h("span", { class: `badge role-${me.role}` }, me.role));
  for (const a of nav.querySelectorAll("a")) a.classList.remove("active");
  for (const [re, mod, params] of routes) {
    const m = re.exec(path);
    if (!m) continue;
    const active = nav.querySelector(`[data-nav="${mod.NAV || "fleet"}"]`);
    if (active) active.classList.add("active");
    page.replaceChildren();
    const ctx = { alive: () => gen === generation, go };
    try {
      cleanup = (await mod.render(page, params(m), ctx)) || null;
      if (gen !== generation && cleanup) cleanup();
    } catch (e) {
      if (e instanceof api.ApiError && e.status === 401) return;
      if (gen === generation) page.append(errorBox(e.message));
    }
    return;
  }
  document.title = "Not found · magcal";
  page.replaceChildren(h("h1", {}, "Not found"), h("p", {}, "No console page at ", h("code", {}, path), ". ",
    h("a", { href: "/ui/" }, "Back to the fleet.")));
}

/** Navigates to a console path without reloading. */
export function go(path) {
  history.pushState(null, "", path);
  render();
}

document.addEventListener("click", (e) => {
  const a = e.target.closest("a");
  if (!a || a.target || a.hasAttribute("download") || e.ctrlKey || e.metaKey || e.shiftKey || e.button !== 0) return;
  const url = new URL(a.href, location.href);
  if (url.origin !== location.origin || !url.pathname.startsWith("/ui")) return;
  const samePage = url.pathname === location.pathname && url.search === location.search;
  if (samePage && url.hash) return;
  e.preventDefault();
  if (!samePage) go(url.pathname + url.search + url.hash);
});
window.addEventListener("popstate", render);

api.setUnauthorizedHandler((message) => showLogin(`Logged out: ${message}`));

document.getElementById("login-form").addEventListener("submit", async (e) => {
  e.preventDefault();
  const input = document.getElementById("token-input");
  const error = document.getElementById("login-error");
  error.textContent = "Checking…";
  try {
    await api.login(input.value.trim());
    input.value = "";
    error.textContent = "";
    render();
  } catch (err) {
    showLogin(err.status === 401 ? `Refused: ${err.message}` : err.message);
  }
});

logoutButton.addEventListener("click", () => {
  api.logout();
  showLogin("Logged out.");
});

async function start() {
  if (!api.token()) return showLogin("");
  try {
    await api.whoami();
    render();
  } catch (e) {
    if (e.status !== 401) showLogin(e.message);
  }
}

start();
