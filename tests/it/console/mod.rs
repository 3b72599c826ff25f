//! The operator console (issue 16): its routes over plain HTTP (`routes`), and the console in
//! headless Chromium (`browser`: chromedriver + fantoccini): the README's quick start through
//! the console (`quick_start`), what a role is offered and what a revoked token gets (`roles`).
//! The browser tests write the screenshots of `docs/screenshots/`. On a loaded database (1000
//! versions, [`seed`]): the list's summary form and paging, and every page rendered (`loaded`).
//! Without a browser, [`node`] renders a page's own modules in Node on a minimal DOM (the
//! vector version page, `http_vector_residuals`).

mod browser;
mod loaded;
pub mod node;
mod quick_start;
mod roles;
mod routes;
pub mod seed;

use crate::support::TestServer;

/// The example pass of the README (`data/examples/pass/`).
fn example(name: &str) -> String {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("data/examples/pass")
        .join(name);
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// The README's quick start up to the job: satellite `sim-1`, sensor `mag-1` (σ 300 nT), the
/// example telemetry and OEM.
async fn quick_start_data(server: &TestServer) {
    let (s, b) = server
        .post_json(
            "/satellites",
            serde_json::json!({"id": "sim-1", "name": "Simulated pass"}),
        )
        .await;
    assert_eq!(s, 201, "{b}");
    let (s, b) = server
        .post_json(
            "/satellites/sim-1/sensors",
            serde_json::json!({"id": "mag-1", "noise_sigma_nt": 300}),
        )
        .await;
    assert_eq!(s, 201, "{b}");
    let (s, b) = server
        .post_body(
            "/satellites/sim-1/sensors/mag-1/telemetry",
            "text/csv",
            example("telemetry.csv"),
        )
        .await;
    assert_eq!(s, 200, "{b}");
    let (s, b) = server
        .post_body(
            "/satellites/sim-1/ephemerides",
            "text/plain",
            example("orbit.oem"),
        )
        .await;
    assert_eq!(s, 201, "{b}");
}

/// The quick start's job, through the API: the version it produced.
async fn quick_start_version(server: &TestServer) -> i64 {
    quick_start_data(server).await;
    let job = server
        .run_job(serde_json::json!({"satellite": "sim-1", "sensor": "mag-1",
            "start": "2026-06-01T00:00:00Z", "end": "2026-06-01T02:00:01Z"}))
        .await;
    server.job_version(&job).await["version"].as_i64().unwrap()
}

/// A new token of `role` named `name` (created with the admin token).
async fn token(server: &TestServer, name: &str, role: &str) -> String {
    let (s, b) = server
        .post_json("/tokens", serde_json::json!({"name": name, "role": role}))
        .await;
    assert_eq!(s, 201, "{b}");
    b["token"].as_str().unwrap().to_string()
}
