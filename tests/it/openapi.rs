//! The OpenAPI contract `openapi/openapi.json`: it is byte for byte what the code generates
//! (drift), it is structurally sound OpenAPI 3.1, it documents exactly the routes of the
//! authorization matrix with the roles they need, and a running server serves it.

use crate::support;

use std::collections::{BTreeMap, BTreeSet};

use serde_json::Value;
use support::{TestServer, routes};

const REGENERATE: &str = "cargo run --release -- openapi > openapi/openapi.json";
const METHODS: [&str; 8] = [
    "get", "put", "post", "delete", "patch", "head", "options", "trace",
];
const ROLES: [&str; 4] = ["viewer", "operator", "approver", "admin"];

fn committed_text() -> String {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/openapi/openapi.json");
    std::fs::read_to_string(path)
        .unwrap_or_else(|e| panic!("{path}: {e}; generate it with `{REGENERATE}`"))
}

fn committed() -> Value {
    serde_json::from_str(&committed_text()).expect("openapi/openapi.json is JSON")
}

/// Every operation of the document: (path template, method, operation).
fn operations(doc: &Value) -> Vec<(String, String, Value)> {
    let paths = doc["paths"].as_object().expect("paths is an object");
    let mut out = Vec::new();
    for (path, item) in paths {
        let item = item.as_object().expect("a path item is an object");
        for (key, op) in item {
            assert!(
                METHODS.contains(&key.as_str()),
                "{path}: unexpected path item member {key:?}"
            );
            out.push((path.clone(), key.clone(), op.clone()));
        }
    }
    out
}

/// Resolves a local `$ref` (`#/components/<kind>/<name>`), or fails naming it.
fn resolve<'a>(doc: &'a Value, reference: &str) -> &'a Value {
    let parts: Vec<&str> = reference.split('/').collect();
    match parts.as_slice() {
        ["#", "components", kind @ ("schemas" | "responses"), name] => {
            let target = &doc["components"][*kind][*name];
            assert!(!target.is_null(), "$ref {reference} does not resolve");
            target
        }
        _ => panic!("$ref {reference} is not a local components/schemas or responses reference"),
    }
}

/// Every `$ref` string anywhere in `v`.
fn refs(v: &Value, out: &mut Vec<String>) {
    match v {
        Value::Object(map) => {
            for (k, child) in map {
                if k == "$ref" {
                    out.push(child.as_str().expect("$ref is a string").to_string());
                } else {
                    refs(child, out);
                }
            }
        }
        Value::Array(items) => items.iter().for_each(|i| refs(i, out)),
        _ => {}
    }
}

/// The response object, following a `$ref` to `components/responses`.
fn response<'a>(doc: &'a Value, r: &'a Value) -> &'a Value {
    match r["$ref"].as_str() {
        Some(reference) => resolve(doc, reference),
        None => r,
    }
}

/// The `{name}` segments of a path template.
fn template_params(path: &str) -> BTreeSet<String> {
    path.split('/')
        .filter_map(|s| s.strip_prefix('{').and_then(|s| s.strip_suffix('}')))
        .map(str::to_string)
        .collect()
}

/// The template of `templates` that a concrete path matches, preferring literal segments.
fn matching_template<'a>(templates: &'a [String], concrete: &str) -> Option<&'a String> {
    let concrete: Vec<&str> = concrete
        .split('?')
        .next()
        .unwrap_or("")
        .split('/')
        .collect();
    templates
        .iter()
        .filter(|t| {
            let t: Vec<&str> = t.split('/').collect();
            t.len() == concrete.len()
                && t.iter().zip(&concrete).all(|(a, b)| {
                    a == b || (a.starts_with('{') && a.ends_with('}') && !b.is_empty())
                })
        })
        .max_by_key(|t| t.split('/').filter(|s| !s.starts_with('{')).count())
}

#[test]
fn committed_document_is_what_the_code_generates() {
    let generated = magcal::http::openapi::to_json(&magcal::http::openapi());
    let committed = committed_text();
    if generated != committed {
        let line = generated
            .lines()
            .zip(committed.lines())
            .position(|(a, b)| a != b)
            .map_or_else(
                || "(one is a prefix of the other)".to_string(),
                |i| format!("first difference at line {}", i + 1),
            );
        panic!(
            "openapi/openapi.json is out of date ({line}; generated {} bytes, committed {}).\n\
             Regenerate it with `{REGENERATE}` and commit it.",
            generated.len(),
            committed.len()
        );
    }
}

#[test]
fn document_is_structurally_valid_openapi_3_1() {
    let doc = committed();
    assert!(
        doc["openapi"]
            .as_str()
            .is_some_and(|v| v.starts_with("3.1")),
        "openapi: {}",
        doc["openapi"]
    );
    assert_eq!(doc["info"]["title"], "magcal");
    assert_eq!(doc["info"]["version"], env!("CARGO_PKG_VERSION"));
    let bearer = &doc["components"]["securitySchemes"]["bearer"];
    assert_eq!(
        (&bearer["type"], &bearer["scheme"]),
        (&Value::from("http"), &Value::from("bearer")),
        "{bearer}"
    );
    let declared_tags: BTreeSet<&str> = doc["tags"]
        .as_array()
        .expect("tags")
        .iter()
        .map(|t| t["name"].as_str().expect("tag name"))
        .collect();

    let mut ids = BTreeSet::new();
    let ops = operations(&doc);
    assert!(ops.len() >= 30, "only {} operations", ops.len());
    for (path, method, op) in &ops {
        let at = format!("{} {path}", method.to_uppercase());
        let id = op["operationId"]
            .as_str()
            .unwrap_or_else(|| panic!("{at}: no operationId"));
        assert!(
            ids.insert(id.to_string()),
            "{at}: operationId {id} is not unique"
        );
        let tags = op["tags"]
            .as_array()
            .unwrap_or_else(|| panic!("{at}: no tags"));
        assert!(!tags.is_empty(), "{at}: empty tags");
        for t in tags {
            let t = t.as_str().unwrap_or_default();
            assert!(declared_tags.contains(t), "{at}: tag {t:?} is not declared");
        }
        assert!(
            op["summary"]
                .as_str()
                .is_some_and(|s| !s.is_empty() && !s.contains('\n')),
            "{at}: summary must be one non-empty line"
        );

        let responses = op["responses"]
            .as_object()
            .unwrap_or_else(|| panic!("{at}: no responses"));
        assert!(
            responses.keys().any(|s| s.starts_with('2')),
            "{at}: no 2xx response"
        );
        for status in ["408", "500", "503"] {
            assert!(responses.contains_key(status), "{at}: no {status} response");
        }
        for (status, r) in responses {
            let r = response(&doc, r);
            assert!(
                r["description"].as_str().is_some_and(|d| !d.is_empty()),
                "{at} {status}: no description"
            );
            if status.starts_with('4') || status.starts_with('5') {
                assert_eq!(
                    r["content"]["application/json"]["schema"]["$ref"],
                    "#/components/schemas/ErrorBody",
                    "{at} {status}: an error response must be an ErrorBody"
                );
            }
        }
        if let Some(body) = op.get("requestBody") {
            let content = body["content"].as_object().expect("requestBody.content");
            assert!(!content.is_empty(), "{at}: empty requestBody content");
            for (media, m) in content {
                assert!(m.get("schema").is_some(), "{at} {media}: no schema");
            }
        }

        let declared: Vec<&Value> = op["parameters"]
            .as_array()
            .map(|p| p.iter().collect())
            .unwrap_or_default();
        let in_path: BTreeSet<String> = declared
            .iter()
            .filter(|p| p["in"] == "path")
            .map(|p| {
                assert_eq!(p["required"], true, "{at}: path parameter {p} not required");
                p["name"].as_str().expect("parameter name").to_string()
            })
            .collect();
        assert_eq!(in_path, template_params(path), "{at}: path parameters");
        for p in &declared {
            assert!(
                p["description"].as_str().is_some_and(|d| !d.is_empty()),
                "{at}: parameter {} has no description",
                p["name"]
            );
        }

        let public = path == "/healthz" || path == "/api/v1/healthz";
        let security = op.get("security");
        if public {
            assert!(
                security.is_none_or(|s| s.as_array().is_some_and(|a| a.is_empty())),
                "{at}: public, yet security {security:?}"
            );
        } else {
            assert_eq!(
                security,
                Some(&serde_json::json!([{ "bearer": [] }])),
                "{at}: security"
            );
        }
    }

    let mut all = Vec::new();
    refs(&doc, &mut all);
    for r in &all {
        resolve(&doc, r);
    }
    let used: BTreeSet<&str> = all
        .iter()
        .filter_map(|r| r.strip_prefix("#/components/schemas/"))
        .collect();
    for name in doc["components"]["schemas"]
        .as_object()
        .expect("schemas")
        .keys()
    {
        assert!(
            used.contains(name.as_str()),
            "schema {name} is never referenced"
        );
    }
}

#[test]
fn document_covers_exactly_the_routes_of_the_authorization_matrix() {
    let doc = committed();
    let ops = operations(&doc);
    let templates: Vec<String> = doc["paths"]
        .as_object()
        .expect("paths")
        .keys()
        .cloned()
        .collect();
    let by_route: BTreeMap<(String, String), &Value> = ops
        .iter()
        .map(|(p, m, op)| ((p.clone(), m.clone()), op))
        .collect();
    let mut exercised = BTreeSet::new();
    for (method, path, role) in routes() {
        let method = method.as_str().to_lowercase();
        let template = matching_template(&templates, path)
            .unwrap_or_else(|| panic!("{method} {path}: no path of the document matches"));
        let op = by_route
            .get(&(template.clone(), method.clone()))
            .unwrap_or_else(|| panic!("{method} {path}: {template} has no {method} operation"));
        let at = format!("{} {template}", method.to_uppercase());
        let responses = &op["responses"];
        let description = op["description"].as_str().unwrap_or_default();
        match role {
            None => {
                assert!(
                    op.get("security").is_none(),
                    "{at}: public route with security"
                );
                assert!(
                    responses.get("401").is_none(),
                    "{at}: public route with 401"
                );
                assert!(
                    description.contains("Public: no token needed."),
                    "{at}: {description}"
                );
            }
            Some(role) => {
                assert!(responses.get("401").is_some(), "{at}: no 401");
                assert_eq!(
                    responses.get("403").is_some(),
                    role != "viewer",
                    "{at}: 403 is documented exactly when the role is above viewer ({role})"
                );
                assert!(
                    description
                        .contains(&format!("Requires a token with role `{role}` or higher.")),
                    "{at}: the description does not state role {role}: {description}"
                );
                for other in ROLES.iter().filter(|r| **r != role) {
                    assert!(
                        !description.contains(&format!("role `{other}`")),
                        "{at}: states role {other}, the matrix says {role}"
                    );
                }
            }
        }
        exercised.insert((template.clone(), method));
    }
    for (path, method, _) in &ops {
        assert!(
            exercised.contains(&(path.clone(), method.clone())),
            "{} {path} is in the document but not in the authorization matrix (tests/it/support)",
            method.to_uppercase()
        );
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn running_server_serves_the_committed_document() {
    let server = TestServer::start(1, 1024 * 1024).await;
    let committed_text = committed_text();
    for url in [
        format!("{}/openapi.json", server.root),
        format!("{}/openapi.json", server.api),
    ] {
        let r = server.client.get(&url).send().await.unwrap();
        assert_eq!(r.status().as_u16(), 200, "{url}");
        assert!(
            r.headers()["content-type"]
                .to_str()
                .unwrap()
                .starts_with("application/json"),
            "{url}"
        );
        let text = r.text().await.unwrap();
        assert!(
            text == committed_text,
            "{url}: the served document differs from openapi/openapi.json"
        );
        let served: Value = serde_json::from_str(&text).unwrap();
        assert_eq!(served, committed(), "{url}");
    }
    let r = reqwest::get(format!("{}/openapi.json", server.root))
        .await
        .unwrap();
    assert_eq!(r.status().as_u16(), 401, "the document needs a token");
    server.stop().await;
}
