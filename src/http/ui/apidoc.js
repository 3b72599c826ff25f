// The API reference: the service's OpenAPI document rendered for people (operations grouped
// by tag, with their role, parameters, request body and responses, and schemas resolved).

import * as api from "./api.js";
import { h, loading, table } from "./dom.js";

export const NAV = "api";
const METHODS = ["get", "put", "post", "delete", "patch", "head", "options"];

function refName(ref) {
  return ref.split("/").pop();
}

/** A one-line type of a schema, with `$ref`s named. */
function typeOf(schema, doc, depth = 0) {
  if (!schema) return "any";
  if (schema.$ref) return refName(schema.$ref);
  for (const k of ["oneOf", "anyOf"]) {
    if (schema[k]) return schema[k].map((x) => typeOf(x, doc, depth + 1)).join(" | ");
  }
  if (schema.allOf) return schema.allOf.map((x) => typeOf(x, doc, depth + 1)).join(" & ");
  if (schema.enum) return schema.enum.map((e) => JSON.stringify(e)).join(" | ");
  let t = Array.isArray(schema.type) ? schema.type.join(" | ") : schema.type || "object";
  if (schema.type === "array" || (Array.isArray(schema.type) && schema.type.includes("array"))) {
    t = t.replace("array", `array of ${typeOf(schema.items, doc, depth + 1)}`);
  }
  if (schema.format) t += ` (${schema.format})`;
  return t;
}

function constraints(schema) {
  const c = [];
  for (const [k, label] of [["minimum", "≥"], ["maximum", "≤"], ["exclusiveMinimum", ">"], ["exclusiveMaximum", "<"], ["minLength", "length ≥"], ["maxLength", "length ≤"], ["minItems", "items ≥"], ["maxItems", "items ≤"]]) {
    if (schema && schema[k] !== undefined) c.push(`${label} ${schema[k]}`);
  }
  if (schema && schema.pattern) c.push(`pattern ${schema.pattern}`);
  return c.join(", ");
}

function resolve(schema, doc) {
  let s = schema;
  for (let i = 0; s && s.$ref && i < 10; i++) s = doc.components.schemas[refName(s.$ref)];
  return s;
}

/** A schema as a table of its properties (one level; nested `$ref`s link to their section). */
function schemaView(schema, doc) {
  const s = resolve(schema, doc);
  const wrap = h("div", { class: "schema" });
  if (schema && schema.$ref) wrap.append(h("p", {}, h("a", { href: `#schema-${refName(schema.$ref)}` }, refName(schema.$ref))));
  if (!s) return wrap;
  if (s.properties) {
    const req = new Set(s.required || []);
    wrap.append(table(["member", "type", "", "description"], Object.entries(s.properties).map(([name, p]) => [
      h("code", {}, name), typeOf(p, doc), req.has(name) ? "required" : "optional",
      [p.description || resolve(p, doc)?.description || "", constraints(p) ? h("small", {}, ` (${constraints(p)})`) : ""],
    ]), { class: "members" }));
  } else if (!(schema && schema.$ref)) {
    wrap.append(h("p", {}, h("code", {}, typeOf(s, doc)), s.description ? ` ${s.description}` : ""));
  }
  return wrap;
}

function operation(method, path, op, doc) {
  const role = /role `(\w+)`/.exec(op.description || "");
  const access = role ? role[1] : /Public/.test(op.description || "") ? "public" : "";
  const params = (op.parameters || []).map((p) => [h("code", {}, p.name), p.in, typeOf(p.schema, doc),
    p.required ? "required" : "optional", [p.description || "", constraints(p.schema) ? h("small", {}, ` (${constraints(p.schema)})`) : ""]]);
  const body = op.requestBody ? Object.entries(op.requestBody.content || {}).map(([type, c]) =>
    h("div", {}, h("p", {}, "Body ", h("code", {}, type), op.requestBody.description ? ` — ${op.requestBody.description}` : ""), schemaView(c.schema, doc))) : [];
  const responses = Object.entries(op.responses || {}).map(([status, r]) => {
    const res = r.$ref ? doc.components.responses[refName(r.$ref)] : r;
    const types = Object.entries(res.content || {}).map(([type, c]) => h("span", {}, h("code", {}, type), " ", typeOf(c.schema, doc), " "));
    return h("tr", { class: `http-${status[0]}xx` }, h("td", {}, status), h("td", {}, res.description || ""), h("td", {}, types));
  });
  const desc = (op.description || "").split("\n\n").filter((p) => !/^(Requires a token|Public: no token)/.test(p));
  return h("details", { class: "operation", id: op.operationId },
    h("summary", {}, h("span", { class: `method method-${method}` }, method.toUpperCase()), " ", h("code", {}, path), " ",
      op.summary || "", access ? h("span", { class: `badge role-${access}` }, access) : ""),
    desc.map((p) => h("p", {}, p)),
    params.length ? table(["parameter", "in", "type", "", "description"], params, { class: "params" }) : "",
    body,
    h("table", { class: "responses" }, h("thead", {}, h("tr", {}, h("th", {}, "status"), h("th", {}, "meaning"), h("th", {}, "body"))), h("tbody", {}, responses)));
}

/** Renders the API reference page. */
export async function render(root, _params, ctx) {
  document.title = "API · magcal";
  root.append(h("h1", {}, "API reference"));
  const status = loading();
  root.append(status);
  const doc = await api.get("/openapi.json");
  if (!ctx.alive()) return;
  status.remove();
  const byTag = new Map();
  for (const [path, item] of Object.entries(doc.paths)) {
    for (const m of METHODS) {
      if (!item[m]) continue;
      const tag = (item[m].tags || ["other"])[0];
      if (!byTag.has(tag)) byTag.set(tag, []);
      byTag.get(tag).push([m, path, item[m]]);
    }
  }
  const tagInfo = new Map((doc.tags || []).map((t) => [t.name, t.description]));
  const tags = [...byTag.keys()].sort();
  root.append(h("p", { class: "hint" }, `${doc.info.title} ${doc.info.version}, OpenAPI ${doc.openapi}. `,
    "Every request but the public ones sends ", h("code", {}, "Authorization: Bearer <token>"), ". The whole document: ",
    h("code", {}, "GET /api/v1/openapi.json"), "."));
  root.append(h("nav", { class: "toc" }, tags.map((t) => h("a", { href: `#tag-${t}` }, t)), h("a", { href: "#schemas" }, "schemas")));
  for (const t of tags) {
    root.append(h("section", { class: "card", id: `tag-${t}` }, h("h2", {}, t), tagInfo.get(t) ? h("p", {}, tagInfo.get(t)) : "",
      byTag.get(t).map(([m, p, op]) => operation(m, p, op, doc))));
  }
  const schemas = Object.entries((doc.components && doc.components.schemas) || {}).sort(([a], [b]) => a.localeCompare(b));
  root.append(h("section", { class: "card", id: "schemas" }, h("h2", {}, `Schemas (${schemas.length})`),
    schemas.map(([name, sc]) => h("details", { id: `schema-${name}` }, h("summary", {}, h("code", {}, name), sc.description ? ` — ${sc.description.split("\n")[0]}` : ""), schemaView(sc, doc)))));
  if (location.hash) document.getElementById(location.hash.slice(1))?.scrollIntoView();
}
