//! A database written before the typed calibration version (`tests/data/store-v0`, by the
//! release at a92aa62) upgrades on open: every version reads back through the typed document
//! with the same values, warnings become `{code, message}` objects with the same sentences,
//! the uplink exports are byte-identical, and a new job compares itself with the migrated
//! version in force.

use crate::support;

use std::path::Path;
use std::time::Duration;

use support::TestServer;

const FIXTURE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/store-v0");
const VERSIONS: &str = "/satellites/sim-1/sensors/mag-1/calibrations";

fn fixture_json(name: &str) -> serde_json::Value {
    let text = std::fs::read_to_string(Path::new(FIXTURE).join(name)).unwrap();
    serde_json::from_str(&text).unwrap()
}

async fn migrated_server() -> TestServer {
    let dir = tempfile::tempdir().unwrap();
    std::fs::copy(
        Path::new(FIXTURE).join("magcal.db"),
        dir.path().join("magcal.db"),
    )
    .unwrap();
    TestServer::start_in(dir, 1, 64 << 20).await
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn versions_written_before_the_typed_schema_read_back_unchanged() {
    let server = migrated_server().await;
    for version in 1..=4 {
        let old = fixture_json(&format!("v{version}.json"));
        let (status, new) = server.get(&format!("{VERSIONS}/{version}")).await;
        assert_eq!(status, 200, "version {version}: {new}");
        let (old, new) = (old.as_object().unwrap(), new.as_object().unwrap());
        let mut old_keys: Vec<_> = old.keys().map(String::as_str).collect();
        let mut new_keys: Vec<_> = new.keys().map(String::as_str).collect();
        // And what the API says beside the document: no residual series (stored before
        // they existed) and the version in force.
        old_keys.extend(["diagnostics", "residuals", "in_force"]);
        assert_eq!(new["residuals"], false, "version {version}");
        old_keys.sort();
        new_keys.sort();
        assert_eq!(
            old_keys, new_keys,
            "version {version}: the same members, plus diagnostics"
        );
        assert!(
            new["diagnostics"].is_null(),
            "version {version}: no diagnostics were computed then"
        );
        for (member, value) in old {
            if member == "warnings" {
                let sentences: Vec<&str> = value
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|w| w.as_str().unwrap())
                    .collect();
                let messages: Vec<&str> = new[member]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|w| w["message"].as_str().unwrap())
                    .collect();
                assert_eq!(
                    sentences, messages,
                    "version {version}: warning sentences kept"
                );
            } else {
                assert_eq!(&new[member], value, "version {version}, member {member}");
            }
        }
    }
    // Version 4 had two warnings; their codes were recovered from the sentences.
    let (_, v4) = server.get(&format!("{VERSIONS}/4")).await;
    let codes: Vec<&str> = v4["warnings"]
        .as_array()
        .unwrap()
        .iter()
        .map(|w| w["code"].as_str().unwrap())
        .collect();
    assert_eq!(codes, ["not_significant", "few_samples"]);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn uplink_exports_of_a_migrated_version_are_byte_identical() {
    let server = migrated_server().await;
    for format in ["json", "csv", "bin", "h"] {
        let expected =
            std::fs::read(Path::new(FIXTURE).join(format!("v1-uplink.{format}"))).unwrap();
        let response = server
            .client
            .get(format!("{}{VERSIONS}/1/uplink?format={format}", server.api))
            .send()
            .await
            .unwrap();
        assert_eq!(response.status(), 200, "{format}");
        let bytes = response.bytes().await.unwrap();
        assert_eq!(
            bytes.as_ref(),
            expected.as_slice(),
            "{format} export differs"
        );
    }
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_new_version_compares_with_the_migrated_one_in_force() {
    let server = migrated_server().await;
    let (status, job) = server
        .post_json(
            "/jobs",
            serde_json::json!({"satellite": "sim-1", "sensor": "mag-1",
                "start": "2026-06-01T00:00:00Z", "end": "2026-06-01T02:00:01Z"}),
        )
        .await;
    assert_eq!(status, 202, "{job}");
    let done = server
        .wait_job(job["id"].as_str().unwrap(), Duration::from_secs(60))
        .await;
    assert_eq!(done["status"], "succeeded", "{done}");
    assert_eq!(done["calibration_version"], 5);
    let (_, v5) = server.get(&format!("{VERSIONS}/5")).await;
    let difference = &v5["difference_to_approved"];
    assert_eq!(difference["version"], 1, "{v5}");
    // The same samples and estimator as version 1: the same numbers up to rounding (the frame
    // rotations may differ in the last bits between releases), so |Δ/σ| is tiny.
    let max_units = difference["max_abs_sigma_units"].as_f64().unwrap();
    assert!(max_units < 1e-3, "{difference}");
    assert!(
        v5["diagnostics"]["residual_lag1"].is_f64(),
        "a new version has diagnostics: {v5}"
    );
    assert_eq!(v5["input_sha256"], fixture_json("v1.json")["input_sha256"]);
    server.stop().await;
}
