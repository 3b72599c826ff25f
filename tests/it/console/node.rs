//! Console pages rendered in Node, without a browser: the page's own modules, downloaded from
//! the running service (`/ui/assets/`), run on a minimal DOM (`node/dom.mjs`) against the
//! service's API with a token, and the rendered tree comes back as JSON
//! (`node/render.mjs`). Needs `node` on PATH (`apt-get install -y nodejs`); fails without.

use std::process::Command;

use serde_json::Value;

use crate::support::TestServer;

/// The modules a page may import, downloaded next to the harness.
const MODULES: [&str; 6] = [
    "api.js",
    "dom.js",
    "params.js",
    "plot.js",
    "residuals.js",
    "version.js",
];

/// Renders the console page module `page` (e.g. `version.js`) with `params` as `token`:
/// `{title, errors, page}` with the rendered tree of the page's root element.
pub async fn render(server: &TestServer, token: &str, page: &str, params: Value) -> Value {
    let dir = tempfile::tempdir().unwrap();
    for name in MODULES {
        let r = reqwest::get(format!("{}/ui/assets/{name}", server.root))
            .await
            .unwrap();
        assert_eq!(r.status(), 200, "{name}");
        std::fs::write(dir.path().join(name), r.bytes().await.unwrap()).unwrap();
    }
    std::fs::write(dir.path().join("package.json"), r#"{"type": "module"}"#).unwrap();
    std::fs::write(dir.path().join("dom.mjs"), include_str!("node/dom.mjs")).unwrap();
    std::fs::write(
        dir.path().join("render.mjs"),
        include_str!("node/render.mjs"),
    )
    .unwrap();
    let args = [
        dir.path().join("render.mjs").display().to_string(),
        server.root.clone(),
        token.to_string(),
        page.to_string(),
        params.to_string(),
    ];
    let out = tokio::task::spawn_blocking(move || Command::new("node").args(args).output())
        .await
        .unwrap()
        .expect("no node on PATH: the console rendering tests need it (apt-get install -y nodejs)");
    assert!(
        out.status.success(),
        "node failed: {}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!(
            "node printed no JSON ({e}): {}",
            String::from_utf8_lossy(&out.stdout)
        )
    })
}

/// The first element under `tree` (depth first) with attribute `id`.
pub fn by_id<'a>(tree: &'a Value, id: &str) -> Option<&'a Value> {
    if tree["attrs"]["id"] == id {
        return Some(tree);
    }
    tree["children"]
        .as_array()?
        .iter()
        .find_map(|c| by_id(c, id))
}

/// Every element under `tree` (itself included) with tag `tag`, depth first.
pub fn by_tag<'a>(tree: &'a Value, tag: &str) -> Vec<&'a Value> {
    let mut out = Vec::new();
    if tree["tag"] == tag {
        out.push(tree);
    }
    if let Some(children) = tree["children"].as_array() {
        for c in children {
            out.extend(by_tag(c, tag));
        }
    }
    out
}

/// The text of `tree`.
pub fn text(tree: &Value) -> String {
    match tree {
        Value::String(s) => s.clone(),
        _ => tree["children"]
            .as_array()
            .map(|c| c.iter().map(text).collect())
            .unwrap_or_default(),
    }
}
