//! NUL characters (U+0000) in input, on both backends: PostgreSQL's `TEXT` cannot hold them,
//! so the service refuses them the same way on SQLite and PostgreSQL, with a 422 that says
//! where, and stores nothing of the request (never a 500).

use serde_json::{Value, json};

use crate::support::TestServer;
use crate::support::db::TestDb;

fn assert_nul_refused(status: u16, body: &Value) {
    assert_eq!(status, 422, "{body}");
    assert_eq!(body["error"]["code"], "unprocessable", "{body}");
    let message = body["error"]["message"].as_str().unwrap();
    assert!(message.contains("NUL"), "{message}");
}

async fn nul_in_any_text_is_refused_with_422(db: TestDb) {
    let server = TestServer::start_on(db, 1, 16 * 1024 * 1024).await;
    server.create_sensor("sat", "mag", None).await;

    // A JSON string with a NUL: nothing is created.
    let (s, b) = server
        .post_json("/satellites", json!({"id": "s2", "name": "a\u{0}b"}))
        .await;
    assert_nul_refused(s, &b);
    assert_eq!(server.get("/satellites/s2").await.0, 404);
    let (s, b) = server
        .post_json("/tokens", json!({"name": "t\u{0}", "role": "viewer"}))
        .await;
    assert_nul_refused(s, &b);
    // The text `\u0000` (an escaped backslash, then `u0000`) is no NUL: stored as sent.
    let (s, b) = server
        .post_json("/satellites", json!({"id": "s3", "name": "a\\u0000b"}))
        .await;
    assert_eq!(s, 201, "{b}");
    assert_eq!(server.get("/satellites/s3").await.1["name"], "a\\u0000b");

    // In the path or the query.
    let (s, b) = server.get("/satellites/sat%00").await;
    assert_nul_refused(s, &b);
    let (s, b) = server.get("/satellites/sat/sensors/mag%00x").await;
    assert_nul_refused(s, &b);
    let (s, b) = server.get("/jobs?status=%00").await;
    assert_nul_refused(s, &b);

    // In text uploads: the message names the line; nothing is stored.
    let oem = "CCSDS_OEM_VERS = 2.0\nCOMMENT made \0 here\nCREATION_DATE = 2027-01-01T00:00:00\n";
    let (s, b) = server
        .post_body("/satellites/sat/ephemerides", "text/plain", oem)
        .await;
    assert_nul_refused(s, &b);
    assert!(
        b["error"]["message"].as_str().unwrap().contains("line 2"),
        "{b}"
    );
    let (s, b) = server.get("/satellites/sat/ephemerides").await;
    assert_eq!(s, 200, "{b}");
    assert_eq!(b.as_array().map(Vec::len), Some(0), "{b}");
    let r = server
        .client
        .put(format!("{}/earth-orientation", server.api))
        .header("content-type", "text/plain")
        .body("26 1 1 61041.00 I  0.1\0\n")
        .send()
        .await
        .unwrap();
    let status = r.status().as_u16();
    assert_nul_refused(status, &r.json().await.unwrap());
    let (s, b) = server
        .post_body(
            "/indices/kp",
            "text/csv",
            "time,value\n2027-01-01T00:00:00Z,1\0\n",
        )
        .await;
    assert_nul_refused(s, &b);
    // The telemetry parser refuses a NUL in a number or a column name as malformed CSV.
    let csv = "time,bx_nt,by_nt,bz_nt\n2027-01-01T00:00:00Z,1,2,3\0\n";
    let (s, b) = server
        .post_body("/satellites/sat/sensors/mag/telemetry", "text/csv", csv)
        .await;
    assert_eq!(s, 400, "{b}");
    server.stop().await;
}

crate::on_both_backends!(nul_in_any_text_is_refused_with_422);
