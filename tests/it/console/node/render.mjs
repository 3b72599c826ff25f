// Renders one console page in Node against a running service, with the console's own modules
// (downloaded from the service next to this file) on the minimal DOM of `dom.mjs`, and prints
// the rendered tree as JSON. Arguments: the service's root URL, the bearer token, the page
// module (`version.js`) and its parameters as JSON.
import { install, summary } from "./dom.mjs";

const [root, token, page, params] = process.argv.slice(2);
install();
const store = new Map([["magcal.token", token]]);
globalThis.sessionStorage = {
  getItem: (k) => store.get(k) ?? null,
  setItem: (k, v) => store.set(k, String(v)),
  removeItem: (k) => store.delete(k),
};
const realFetch = globalThis.fetch;
globalThis.fetch = (path, options) => {
  const { credentials, cache, ...rest } = options || {};
  return realFetch(new URL(path, root), rest);
};
const errors = [];
const origError = console.error;
console.error = (...args) => errors.push(args.map(String).join(" "));
const api = await import("./api.js");
await api.whoami();
const module = await import(`./${page}`);
const el = document.createElement("main");
await module.render(el, JSON.parse(params), { alive: () => true, go: () => {} });
console.error = origError;
process.stdout.write(JSON.stringify({ title: document.title, errors, page: summary(el) }));
