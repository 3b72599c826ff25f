//! Operations over HTTP: the authorization matrix (every route × every role and no token),
//! metrics, the uplink export round trip, and MCAP import through the API.

use crate::support;
use crate::support::db::TestDb;

use std::time::Duration;

use magcal::uplink::from_binary;
use serde_json::{Value, json};
use support::{TestServer, client_with, dataset, routes, version_parameters};

const ROLES: [&str; 4] = ["viewer", "operator", "approver", "admin"];

fn rank(role: &str) -> usize {
    ROLES.iter().position(|r| *r == role).unwrap()
}

async fn every_route_times_every_role(db: TestDb) {
    let server = TestServer::start_on(db, 1, 16 * 1024 * 1024).await;
    server.create_sensor("sat", "mag", None).await;
    let mut clients = vec![
        ("none", reqwest::Client::new()),
        ("bad", client_with("mgc_not_a_token")),
    ];
    for role in ROLES {
        let (s, t) = server
            .post_json(
                "/tokens",
                json!({"name": format!("t-{role}"), "role": role}),
            )
            .await;
        assert_eq!(s, 201, "{t}");
        clients.push((role, client_with(t["token"].as_str().unwrap())));
    }
    // A revoked token is refused like an unknown one.
    let (_, t) = server
        .post_json("/tokens", json!({"name": "gone", "role": "admin"}))
        .await;
    let r = server
        .client
        .delete(format!("{}/tokens/gone", server.api))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status().as_u16(), 200);
    clients.push(("revoked", client_with(t["token"].as_str().unwrap())));

    for (method, path, needed) in routes() {
        for (who, client) in &clients {
            let url = format!("{}{path}", server.root);
            let r = client
                .request(method.clone(), &url)
                .header("content-type", "application/json")
                .body("{}")
                .send()
                .await
                .unwrap();
            let status = r.status().as_u16();
            let expected_denial = match (needed, *who) {
                (None, _) => None,
                (Some(_), "none" | "bad" | "revoked") => Some(401),
                (Some(n), role) if rank(role) < rank(n) => Some(403),
                _ => None,
            };
            match expected_denial {
                Some(code) => assert_eq!(status, code, "{method} {path} as {who}"),
                None => assert!(
                    status != 401 && status != 403,
                    "{method} {path} as {who}: {status}"
                ),
            }
            if status == 401 {
                assert_eq!(r.headers()["www-authenticate"], "Bearer");
            }
            if status == 401 || status == 403 {
                let e: Value = r.json().await.unwrap();
                assert_eq!(
                    e["error"]["code"],
                    if status == 401 {
                        "unauthorized"
                    } else {
                        "forbidden"
                    }
                );
            }
        }
    }
    server.stop().await;
}

async fn uplink_export_round_trip_and_metrics(db: TestDb) {
    let server = TestServer::start_on(db, 1, 64 * 1024 * 1024).await;
    let data = dataset(3000, 4.0, 41);
    server
        .create_sensor("sat-x", "mag-1", Some(data.sigma_nt))
        .await;
    let (s, _) = server
        .post_body(
            "/satellites/sat-x/sensors/mag-1/telemetry",
            "text/csv",
            data.telemetry_csv.clone(),
        )
        .await;
    assert_eq!(s, 200);
    let (s, _) = server
        .post_body(
            "/satellites/sat-x/ephemerides",
            "text/plain",
            data.oem.clone(),
        )
        .await;
    assert_eq!(s, 201);
    let (_, job) = server
        .post_json("/jobs", json!({"satellite": "sat-x", "sensor": "mag-1", "start": data.first.to_rfc3339(), "end": data.last.checked_add_ns(1).unwrap().to_rfc3339()}))
        .await;
    let done = server
        .wait_job(job["id"].as_str().unwrap(), Duration::from_secs(60))
        .await;
    assert_eq!(done["status"], "succeeded", "{done}");
    let base = format!(
        "{}/satellites/sat-x/sensors/mag-1/calibrations/1",
        server.api
    );

    // A candidate cannot be exported.
    let r = server
        .client
        .get(format!("{base}/uplink?format=bin"))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status().as_u16(), 409);
    let (s, _) = server
        .post_json(
            "/satellites/sat-x/sensors/mag-1/calibrations/1/approve",
            json!({}),
        )
        .await;
    assert_eq!(s, 200);
    let (_, version) = server
        .get("/satellites/sat-x/sensors/mag-1/calibrations/1")
        .await;

    let r = server
        .client
        .get(format!("{base}/uplink?format=bin"))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status().as_u16(), 200);
    assert_eq!(r.headers()["content-type"], "application/octet-stream");
    assert!(
        r.headers()["content-disposition"]
            .to_str()
            .unwrap()
            .contains(".bin")
    );
    let bytes = r.bytes().await.unwrap();
    let table = from_binary(&bytes).expect("the exported table parses back with a valid CRC");
    let f = table.fields();
    let p = version_parameters(&version);
    assert_eq!(f.bias_nt, [p[0], p[1], p[2]]);
    for i in 0..3 {
        for j in 0..3 {
            assert_eq!(
                f.correction[i][j],
                version["correction"][i][j].as_f64().unwrap()
            );
        }
    }
    assert_eq!(
        (f.sensor.as_str(), f.satellite.as_str(), f.version),
        ("mag-1", "sat-x", 1)
    );
    let crc = u32::from_le_bytes(bytes[bytes.len() - 4..].try_into().unwrap());
    assert_eq!(crc, crc32fast::hash(&bytes[..bytes.len() - 4]));

    for (format, media) in [
        ("json", "application/json"),
        ("csv", "text/csv"),
        ("h", "text/x-c"),
    ] {
        let r = server
            .client
            .get(format!("{base}/uplink?format={format}"))
            .send()
            .await
            .unwrap();
        assert_eq!(r.status().as_u16(), 200, "{format}");
        assert!(
            r.headers()["content-type"]
                .to_str()
                .unwrap()
                .starts_with(media),
            "{format}"
        );
        let text = r.text().await.unwrap();
        assert!(
            text.contains("mag") || text.contains("MAG"),
            "{format}: {text}"
        );
    }
    let r = server
        .client
        .get(format!("{base}/uplink?format=pdf"))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status().as_u16(), 400);

    let r = server
        .client
        .get(format!("{}/metrics", server.root))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status().as_u16(), 200);
    assert!(
        r.headers()["content-type"]
            .to_str()
            .unwrap()
            .starts_with("text/plain; version=0.0.4")
    );
    let text = r.text().await.unwrap();
    assert!(
        text.contains("magcal_samples_ingested_total 3000\n"),
        "{text}"
    );
    assert!(
        text.contains("magcal_jobs{status=\"succeeded\"} 1\n"),
        "{text}"
    );
    assert!(
        text.contains("magcal_job_duration_seconds_count{outcome=\"succeeded\"} 1\n"),
        "{text}"
    );
    assert!(
        text.contains("magcal_http_requests_total{route=\"/api/v1/satellites/{sat}/sensors/{sensor}/calibrations/{version}/uplink\",method=\"GET\",status=\"409\"} 1\n"),
        "{text}"
    );
    server.stop().await;
}

async fn mcap_import_through_the_api(db: TestDb) {
    let server = TestServer::start_on(db, 1, 64 * 1024 * 1024).await;
    server.create_sensor("sat", "mag", None).await;
    let path = "/satellites/sat/sensors/mag/telemetry/mcap";
    let file = std::fs::read(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/mcap/ros2_magneticfield_lz4.mcap"
    ))
    .unwrap();

    // Truncated: an error naming where, and nothing stored.
    let (s, e) = server
        .post_body(
            path,
            "application/octet-stream",
            file[..file.len() - 100].to_vec(),
        )
        .await;
    assert_eq!(s, 400, "{e}");
    assert!(
        e["error"]["message"].as_str().unwrap().starts_with("MCAP:"),
        "{e}"
    );
    let (_, v) = server.get("/satellites/sat/sensors/mag/telemetry").await;
    assert_eq!(v.as_array().unwrap().len(), 0);

    let (s, r) = server
        .post_body(path, "application/octet-stream", file.clone())
        .await;
    assert_eq!(s, 200, "{r}");
    assert_eq!(r["time_source"], "header");
    assert_eq!(r["channels"][0]["topic"], "/mag");
    assert_eq!(r["channels"][0]["imported"], 5);
    let (s, r) = server
        .post_body(
            &format!("{path}?time_source=log"),
            "application/octet-stream",
            file.clone(),
        )
        .await;
    assert_eq!(
        (s, r["channels"][0]["duplicates"].as_u64()),
        (200, Some(5)),
        "same instants: {r}"
    );
    // An instant already stored with other values is a conflict, counted apart; the first
    // value is kept.
    server.create_sensor("sat", "mag2", None).await;
    let (s, r) = server
        .post_body(
            "/satellites/sat/sensors/mag2/telemetry",
            "text/csv",
            "time,bx_nt,by_nt,bz_nt\n2023-11-14T22:13:20Z,1,2,3\n",
        )
        .await;
    assert_eq!(s, 200, "{r}");
    let (s, r) = server
        .post_body(
            "/satellites/sat/sensors/mag2/telemetry/mcap",
            "application/octet-stream",
            file.clone(),
        )
        .await;
    let c = &r["channels"][0];
    assert_eq!(
        (s, &c["imported"], &c["duplicates"], &c["conflicts"]),
        (200, &json!(4), &json!(0), &json!(1)),
        "{r}"
    );
    let (_, v) = server.get("/satellites/sat/sensors/mag2/telemetry").await;
    assert_eq!(v[0]["b_nt"], json!([1.0, 2.0, 3.0]), "{v}");
    let (_, v) = server.get("/satellites/sat/sensors/mag/telemetry").await;
    let samples = v.as_array().unwrap();
    assert_eq!(samples.len(), 5);
    assert_eq!(samples[0]["time"], "2023-11-14T22:13:20Z");
    assert!((samples[2]["b_nt"][0].as_f64().unwrap() - 20002.0).abs() < 1e-6);
    let (s, _) = server.post_body(path, "text/csv", file.clone()).await;
    assert_eq!(s, 415);
    let (s, _) = server
        .post_body(
            &format!("{path}?time_source=later"),
            "application/octet-stream",
            file.clone(),
        )
        .await;
    assert_eq!(s, 400);
    let (s, _) = server
        .post_body(
            "/satellites/sat/sensors/other/telemetry/mcap",
            "application/octet-stream",
            file,
        )
        .await;
    assert_eq!(s, 404);
    server.stop().await;
}

crate::on_both_backends!(
    every_route_times_every_role,
    uplink_export_round_trip_and_metrics,
    mcap_import_through_the_api,
);
