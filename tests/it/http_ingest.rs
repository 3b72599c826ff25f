//! Telemetry ingest over HTTP: formats, duplicates, all-or-nothing on a late malformed line,
//! and the error statuses (404, 413, 415) with JSON bodies; plus read-back by window.

use crate::support;
use crate::support::db::TestDb;

use serde_json::json;
use support::TestServer;

fn csv_lines(n: usize, offset_s: usize) -> String {
    let mut s = String::from("time,bx_nt,by_nt,bz_nt\n");
    for k in 0..n {
        let t = magcal::time::Epoch::from_unix_ns(
            1_780_000_000_000_000_000 + (k + offset_s) as i64 * 1_000_000_000,
        );
        s.push_str(&format!(
            "{t},{},{},{}\n",
            20000.0 + k as f64,
            -5000.5,
            41000.25
        ));
    }
    s
}

async fn count(server: &TestServer, sat: &str, sensor: &str) -> usize {
    let (s, v) = server
        .get(&format!("/satellites/{sat}/sensors/{sensor}/telemetry"))
        .await;
    assert_eq!(s, 200, "{v}");
    v.as_array().unwrap().len()
}

async fn formats_duplicates_and_read_back(db: TestDb) {
    let server = TestServer::start_on(db, 1, 64 * 1024 * 1024).await;
    server.create_sensor("sat", "mag", None).await;
    let path = "/satellites/sat/sensors/mag/telemetry";

    let (s, r) = server.post_body(path, "text/csv", csv_lines(100, 0)).await;
    assert_eq!(
        (s, r["stored"].as_u64(), r["duplicates"].as_u64()),
        (200, Some(100), Some(0)),
        "{r}"
    );
    // The same 100 again plus 50 new: the repeats are counted, not stored.
    let (s, r) = server
        .post_body(path, "text/csv; charset=utf-8", csv_lines(150, 0))
        .await;
    assert_eq!(
        (s, r["stored"].as_u64(), r["duplicates"].as_u64()),
        (200, Some(50), Some(100)),
        "{r}"
    );
    assert_eq!(count(&server, "sat", "mag").await, 150);

    let json_body = json!([{"time": "2030-01-01T00:00:00Z", "b_nt": [1.0, 2.0, 3.0]}, {"time": "2030-01-01T00:00:01Z", "b_nt": [4, 5, 6]}]);
    let (s, r) = server
        .post_body(path, "application/json", json_body.to_string())
        .await;
    assert_eq!((s, r["stored"].as_u64()), (200, Some(2)), "{r}");
    let nd = "{\"time\":\"2030-01-01T00:00:02Z\",\"b_nt\":[7,8,9]}\n\n{\"time\":\"2030-01-01T00:00:01Z\",\"b_nt\":[4,5,6]}\n";
    let (s, r) = server.post_body(path, "application/x-ndjson", nd).await;
    assert_eq!(
        (s, r["stored"].as_u64(), r["duplicates"].as_u64()),
        (200, Some(1), Some(1)),
        "{r}"
    );

    // Read-back by window, JSON and CSV.
    let (s, v) = server
        .get(&format!(
            "{path}?start=2030-01-01T00:00:01Z&end=2030-01-01T00:00:02Z"
        ))
        .await;
    assert_eq!(s, 200);
    assert_eq!(
        v,
        json!([{"time": "2030-01-01T00:00:01Z", "b_nt": [4.0, 5.0, 6.0]}])
    );
    let csv = server
        .client
        .get(format!(
            "{}{path}?format=csv&start=2030-01-01T00:00:00Z",
            server.api
        ))
        .send()
        .await
        .unwrap();
    assert_eq!(csv.headers()["content-type"], "text/csv; charset=utf-8");
    let text = csv.text().await.unwrap();
    assert_eq!(
        text,
        "time,bx_nt,by_nt,bz_nt\n2030-01-01T00:00:00Z,1,2,3\n2030-01-01T00:00:01Z,4,5,6\n2030-01-01T00:00:02Z,7,8,9\n"
    );
    let (s, e) = server.get(&format!("{path}?start=tomorrow")).await;
    assert_eq!((s, e["error"]["code"].as_str()), (400, Some("bad_request")));
    server.stop().await;
}

async fn a_malformed_line_stores_nothing_and_is_named(db: TestDb) {
    let server = TestServer::start_on(db, 1, 64 * 1024 * 1024).await;
    server.create_sensor("sat", "mag", None).await;
    let path = "/satellites/sat/sensors/mag/telemetry";
    let mut lines: Vec<String> = csv_lines(60_000, 0).lines().map(str::to_string).collect();
    lines[49_999] = "2026-13-40T00:00:00Z,1,2,3".into(); // line 50,000 of the body (the header is line 1)
    let (s, e) = server.post_body(path, "text/csv", lines.join("\n")).await;
    assert_eq!(s, 400, "{e}");
    let message = e["error"]["message"].as_str().unwrap();
    assert!(
        message.starts_with("line 50000, column \"time\""),
        "{message}"
    );
    assert_eq!(count(&server, "sat", "mag").await, 0);

    lines[49_999] = "2026-06-01T00:00:00Z,1,abc,3".into();
    let (s, e) = server.post_body(path, "text/csv", lines.join("\n")).await;
    assert_eq!(s, 400);
    assert!(
        e["error"]["message"]
            .as_str()
            .unwrap()
            .starts_with("line 50000, column \"by_nt\""),
        "{e}"
    );
    let nd = "{\"time\":\"2030-01-01T00:00:02Z\",\"b_nt\":[7,8,9]}\n{\"time\":\"2030-01-01T00:00:03Z\",\"b_nt\":[7,8]}\n";
    let (s, e) = server.post_body(path, "application/x-ndjson", nd).await;
    assert_eq!(s, 400);
    assert!(
        e["error"]["message"]
            .as_str()
            .unwrap()
            .starts_with("line 2:"),
        "{e}"
    );
    let (s, e) = server
        .post_body(path, "application/json", "[{\"time\": 5}]")
        .await;
    assert_eq!(s, 400, "{e}");
    let (s, e) = server
        .post_body(path, "text/csv", "time,bx_nt,by_nt,bz_nt\n")
        .await;
    assert_eq!(
        (s, e["error"]["code"].as_str()),
        (422, Some("unprocessable")),
        "{e}"
    );
    let (s, _) = server.post_body(path, "text/csv", "").await;
    assert_eq!(s, 400);
    assert_eq!(count(&server, "sat", "mag").await, 0);
    server.stop().await;
}

async fn error_statuses_are_json(db: TestDb) {
    let server = TestServer::start_on(db, 1, 1024 * 1024).await;
    server.create_sensor("sat", "mag", None).await;
    let path = "/satellites/sat/sensors/mag/telemetry";

    let (s, e) = server.post_body(path, "text/plain", "x").await;
    assert_eq!(
        (s, e["error"]["code"].as_str()),
        (415, Some("unsupported_media_type")),
        "{e}"
    );
    // Over the limit: answered before the body is read, and the connection is closed (a fresh
    // client, so that no later request reuses it).
    let fresh = support::client_with(&server.admin_token);
    let r = fresh
        .post(format!("{}{path}", server.api))
        .header("content-type", "text/csv")
        .body(csv_lines(30_000, 0))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status().as_u16(), 413);
    let e: serde_json::Value = r.json().await.unwrap();
    assert_eq!(e["error"]["code"], "payload_too_large", "{e}");
    let (s, e) = server
        .post_body(
            "/satellites/nope/sensors/mag/telemetry",
            "text/csv",
            csv_lines(3, 0),
        )
        .await;
    assert_eq!(
        (s, e["error"]["code"].as_str()),
        (404, Some("not_found")),
        "{e}"
    );
    assert!(
        e["error"]["message"]
            .as_str()
            .unwrap()
            .contains("satellite \"nope\""),
        "{e}"
    );
    let (s, e) = server
        .post_body(
            "/satellites/sat/sensors/nope/telemetry",
            "text/csv",
            csv_lines(3, 0),
        )
        .await;
    assert_eq!(s, 404, "{e}");
    assert_eq!(count(&server, "sat", "mag").await, 0);

    let (s, e) = server.get("/no/such/route").await;
    assert_eq!((s, e["error"]["code"].as_str()), (404, Some("not_found")));
    let r = server
        .client
        .delete(format!("{}/satellites", server.api))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status().as_u16(), 405);
    let e: serde_json::Value = r.json().await.unwrap();
    assert_eq!(e["error"]["code"], "method_not_allowed");
    let (s, e) = server
        .post_body("/satellites", "application/json", "{not json")
        .await;
    assert_eq!(
        (s, e["error"]["code"].as_str()),
        (400, Some("bad_request")),
        "{e}"
    );
    let (s, _) = server.post_body("/satellites", "text/plain", "{}").await;
    assert_eq!(s, 415);
    let (s, e) = server.post_json("/satellites", json!({"id": "sat"})).await;
    assert_eq!(
        (s, e["error"]["code"].as_str()),
        (409, Some("conflict")),
        "{e}"
    );
    let (s, _) = server
        .post_json("/satellites", json!({"id": "bad id!"}))
        .await;
    assert_eq!(s, 422);
    let (s, _) = server
        .post_json(
            "/satellites/sat/sensors",
            json!({"id": "m2", "noise_sigma_nt": -1.0}),
        )
        .await;
    assert_eq!(s, 422);
    let (s, e) = server
        .get("/field?time=2026-06-15T00:00:00Z&lat=91&lon=0&alt_km=0")
        .await;
    assert_eq!(s, 422, "{e}");
    let (s, _) = server
        .get("/field?time=2026-06-15T00:00:00Z&lat=x&lon=0&alt_km=0")
        .await;
    assert_eq!(s, 400);
    let (s, f) = server
        .get("/field?time=2026-06-15T00:00:00Z&lat=90&lon=0&alt_km=0")
        .await;
    assert_eq!(s, 200);
    assert!(
        (f["down_nt"].as_f64().unwrap() - 56884.296147).abs() < 1e-3,
        "{f}"
    );
    let r = server
        .client
        .get(format!("{}/healthz", server.root))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status().as_u16(), 200);
    assert!(r.headers().contains_key("x-request-id"));
    server.stop().await;
}

async fn ephemeris_uploads_of_every_kind(db: TestDb) {
    let server = TestServer::start_on(db, 1, 8 * 1024 * 1024).await;
    server.create_sensor("sat", "mag", None).await;
    let path = "/satellites/sat/ephemerides";
    let tle = "ISS (ZARYA)\n1 25544U 98067A   08264.51782528 -.00002182  00000-0 -11606-4 0  2927\n2 25544  51.6416 247.4627 0006703 130.5360 325.0288 15.72125391563537\n";
    let (s, e) = server.post_body(path, "text/plain", tle).await;
    assert_eq!(s, 201, "{e}");
    assert_eq!(
        (e["kind"].as_str(), e["start"].is_null(), e["end"].is_null()),
        (Some("tle"), true, true),
        "{e}"
    );
    let sample = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/ephemeris/sample_oem.txt"
    ))
    .unwrap();
    let (s, e) = server.post_body(path, "text/plain", sample.clone()).await;
    assert_eq!(s, 201, "{e}");
    assert_eq!(
        (e["kind"].as_str(), e["start"].as_str()),
        (Some("oem"), Some("2026-01-01T00:00:00Z"))
    );
    assert!(
        !e["notes"].as_array().unwrap().is_empty(),
        "degree 7 with 3 states is noted: {e}"
    );
    let csv = "time,x_km,y_km,z_km\n2026-01-01T00:00:00Z,6778,0,0\n2026-01-01T00:01:00Z,6770,300,350\n2026-01-01T00:02:00Z,6740,600,690\n";
    let (s, e) = server.post_body(path, "text/csv", csv).await;
    assert_eq!(s, 400, "a CSV needs its frame: {e}");
    let (s, e) = server
        .post_body(&format!("{path}?frame=GCRF"), "text/csv", csv)
        .await;
    assert_eq!((s, e["frame"].as_str()), (201, Some("GCRF")), "{e}");
    let (s, e) = server
        .post_body(&format!("{path}?frame=B1950"), "text/csv", csv)
        .await;
    assert_eq!(s, 400, "{e}");
    let broken = sample.replace("REF_FRAME = EME2000", "REF_FRAME = MARS_FIXED");
    let (s, e) = server.post_body(path, "text/plain", broken).await;
    assert_eq!(s, 400);
    let message = e["error"]["message"].as_str().unwrap();
    assert!(
        message.contains("line 9") && message.contains("REF_FRAME"),
        "{message}"
    );
    let (s, _) = server.post_body(path, "text/plain", "hello").await;
    assert_eq!(s, 400);
    // XML is an OEM form: a bare <oem/> is a 400 naming what is missing; other types are 415.
    let (s, e) = server.post_body(path, "application/xml", "<oem/>").await;
    assert_eq!(s, 400, "{e}");
    assert!(
        e["error"]["message"].as_str().unwrap().contains("version"),
        "{e}"
    );
    let (s, _) = server
        .post_body(path, "application/octet-stream", "<oem/>")
        .await;
    assert_eq!(s, 415);
    let (s, list) = server.get(path).await;
    assert_eq!((s, list.as_array().unwrap().len()), (200, 3));
    let (s, _) = server.get("/satellites/nope/ephemerides").await;
    assert_eq!(s, 404);
    server.stop().await;
}

async fn an_early_error_reaches_a_client_still_sending_the_body(db: TestDb) {
    // The second line is malformed and 25 MB follow: the server answers at line 2, and reads
    // (and drops) the rest so that the answer is not lost to a connection reset.
    let server = TestServer::start_on(db, 1, 64 * 1024 * 1024).await;
    server.create_sensor("sat", "mag", None).await;
    let path = "/satellites/sat/sensors/mag/telemetry";
    let mut body = String::from("time,bx_nt,by_nt,bz_nt\nnot-a-time,1,2,3\n");
    body.push_str(csv_lines(400_000, 0).split_once('\n').unwrap().1);
    for _ in 0..3 {
        let (s, e) = server.post_body(path, "text/csv", body.clone()).await;
        assert_eq!(s, 400, "{e}");
        assert!(
            e["error"]["message"]
                .as_str()
                .unwrap()
                .starts_with("line 2,"),
            "{e}"
        );
    }
    assert_eq!(count(&server, "sat", "mag").await, 0);
    server.stop().await;
}

crate::on_both_backends!(
    formats_duplicates_and_read_back,
    a_malformed_line_stores_nothing_and_is_named,
    error_statuses_are_json,
    ephemeris_uploads_of_every_kind,
    an_early_error_reaches_a_client_still_sending_the_body,
);
