//! Telemetry retention: the sweep drops whole blocks older than a sensor's retention (its own,
//! else the service's default) and records what it removed; newer blocks and every version
//! stay; a job over removed telemetry fails with the reason; the SQLite file shrinks
//! (incremental vacuum, also on a file created before it); `PUT …/retention` and `/metrics`.

use std::time::Duration;

use magcal::store::{RetentionConfig, Store};
use magcal::telemetry::TelemetrySample;
use magcal::time::Epoch;
use rand::{RngExt, SeedableRng};
use serde_json::json;

use crate::support::db::{Kind, TestDb};
use crate::support::{self, TestServer};

const SEC: i64 = 1_000_000_000;
const DAY: i64 = 86_400 * SEC;

/// `n` samples every second from `first`, with values that do not compress (so the blocks
/// take real space in the file).
fn noisy(first: i64, n: i64, seed: u64) -> Vec<TelemetrySample> {
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    (0..n)
        .map(|k| TelemetrySample {
            time: Epoch::from_unix_ns(first + k * SEC),
            b_nt: [
                rng.random_range(-5e4..5e4),
                rng.random_range(-5e4..5e4),
                rng.random_range(-5e4..5e4),
            ],
        })
        .collect()
}

fn epoch(ns: i64) -> Epoch {
    Epoch::from_unix_ns(ns)
}

/// The instant now, whole seconds.
fn now_s() -> i64 {
    magcal::store::now().unix_ns() / SEC * SEC
}

/// On PostgreSQL the same, but no file to shrink (autovacuum reuses the space; the sweep
/// frees no pages).
async fn sweep_drops_old_blocks_keeps_the_rest_and_the_file_shrinks(db: TestDb) {
    let sqlite = db.kind == Kind::Sqlite;
    let path = std::path::PathBuf::from(&db.url);
    let store = db.open().await;
    store.insert_satellite("sat", "Sat").await.unwrap();
    let swept = store.insert_sensor("sat", "swept", None).await.unwrap().key;
    let own = store.insert_sensor("sat", "own", None).await.unwrap().key;
    let now = now_s();
    let old_first = now - 10 * DAY;
    let new_first = now - 3600 * SEC;
    let (old_n, new_n) = (150_000, 4_000);
    for (key, seed) in [(swept, 1), (own, 2)] {
        store
            .insert_telemetry(key, &noisy(old_first, old_n, seed))
            .await
            .unwrap();
        store
            .insert_telemetry(key, &noisy(new_first, new_n, seed + 10))
            .await
            .unwrap();
    }
    // `own` keeps 30 days (its own setting beats the default of 5).
    store.set_sensor_retention(own, Some(30)).await.unwrap();
    assert_eq!(store.sensor_retention(own).await.unwrap(), Some(30));
    assert_eq!(store.sensor_retention(swept).await.unwrap(), None);

    // Without a default, a sensor without its own retention keeps everything.
    let report = store.sweep_telemetry(None, epoch(now)).await.unwrap();
    assert_eq!(report.blocks, 0, "{report:?}");
    store.reclaim_space().await.unwrap();
    let size_before = if sqlite {
        std::fs::metadata(&path).unwrap().len()
    } else {
        0
    };

    let report = store.sweep_telemetry(Some(5), epoch(now)).await.unwrap();
    assert_eq!(report.sensors, 1, "{report:?}");
    assert_eq!(report.samples, old_n, "{report:?}");
    assert!(report.blocks >= old_n / 4096, "{report:?}");
    assert!(report.bytes > old_n * 12, "{report:?}");
    assert_eq!(report.pages_freed > 0, sqlite, "{report:?}");

    let old = (epoch(old_first), epoch(old_first + old_n * SEC));
    let new = (epoch(new_first), epoch(new_first + new_n * SEC));
    assert_eq!(store.telemetry_count(swept, old.0, old.1).await.unwrap(), 0);
    assert_eq!(
        store.telemetry_count(swept, new.0, new.1).await.unwrap(),
        new_n
    );
    assert_eq!(
        store.telemetry_count(own, old.0, old.1).await.unwrap(),
        old_n
    );

    if sqlite {
        let size_after = std::fs::metadata(&path).unwrap().len();
        assert!(
            size_after * 10 < size_before * 7,
            "the file did not shrink: {size_before} -> {size_after} bytes"
        );
    }

    // The removed span is on record, for the old window only.
    let removed = store
        .removed_telemetry(swept, old.0, old.1)
        .await
        .unwrap()
        .expect("a removed span over the old window");
    assert_eq!(removed.days, 5);
    assert_eq!(removed.before, epoch(now - 5 * DAY));
    assert_eq!(removed.first, epoch(old_first));
    assert_eq!(removed.last, epoch(old_first + (old_n - 1) * SEC));
    assert_eq!(removed.samples, old_n);
    // A window touching only the last removed sample reaches into it; one just after does not.
    let last = removed.last.unix_ns();
    assert!(
        store
            .removed_telemetry(swept, epoch(last), epoch(last + SEC))
            .await
            .unwrap()
            .is_some()
    );
    assert!(
        store
            .removed_telemetry(swept, epoch(last + 1), epoch(now))
            .await
            .unwrap()
            .is_none()
    );
    assert!(
        store
            .removed_telemetry(own, old.0, old.1)
            .await
            .unwrap()
            .is_none()
    );
    assert_eq!(store.removed_spans(swept).await.unwrap(), vec![removed]);

    // Sweeping again removes nothing more.
    let again = store.sweep_telemetry(Some(5), epoch(now)).await.unwrap();
    assert_eq!(again.blocks, 0, "{again:?}");

    let stored = store.stored_telemetry().await.unwrap();
    let of = |id: &str| stored.iter().find(|s| s.sensor_id == id).unwrap().clone();
    assert_eq!(of("swept").samples, new_n);
    assert_eq!(of("own").samples, old_n + new_n);
    assert!(of("own").bytes > of("swept").bytes * 10);
    store.close().await;
}

#[tokio::test]
async fn a_file_from_before_is_converted_to_incremental_vacuum() {
    use sqlx::Connection as _;
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("old.db");
    let url = format!("sqlite://{}?mode=rwc", path.display());
    {
        let mut conn = sqlx::SqliteConnection::connect(&url).await.unwrap();
        sqlx::query("CREATE TABLE unrelated (x INTEGER)")
            .execute(&mut conn)
            .await
            .unwrap();
        let mode: i64 = sqlx::query_scalar("PRAGMA auto_vacuum")
            .fetch_one(&mut conn)
            .await
            .unwrap();
        assert_eq!(mode, 0, "a plain SQLite file has auto_vacuum NONE");
        conn.close().await.unwrap();
    }
    let store = Store::open(&path).await.unwrap();
    store.close().await;
    let mut conn = sqlx::SqliteConnection::connect(&url).await.unwrap();
    let mode: i64 = sqlx::query_scalar("PRAGMA auto_vacuum")
        .fetch_one(&mut conn)
        .await
        .unwrap();
    assert_eq!(mode, 2, "auto_vacuum INCREMENTAL after Store::open");
    conn.close().await.unwrap();
}

/// The body of `GET /metrics`.
async fn metrics(server: &TestServer) -> String {
    let r = server
        .client
        .get(format!("{}/metrics", server.root))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200);
    r.text().await.unwrap()
}

/// The value of a metric line that starts with `prefix`.
fn metric(text: &str, prefix: &str) -> f64 {
    text.lines()
        .find_map(|l| l.strip_prefix(prefix))
        .unwrap_or_else(|| panic!("no {prefix} in {text}"))
        .trim()
        .parse()
        .unwrap()
}

#[tokio::test]
async fn over_http_versions_stay_and_a_job_over_removed_telemetry_fails() {
    let dir = tempfile::tempdir().unwrap();
    let retention = RetentionConfig {
        default_days: None,
        sweep_interval: Duration::from_millis(100),
    };
    let server = TestServer::start_with_retention(dir, 1, 64 << 20, retention).await;
    server.create_sensor("sat", "mag", Some(300.0)).await;
    let now = now_s();
    // 4096 samples: one full block, which the later ingest cannot extend (a block holds at
    // most 4096 samples; a small ingest right after a block's last sample extends it).
    let old = support::dataset_at(epoch(now - 10 * DAY), 4096, 2.0, 21);
    let new = support::dataset_at(epoch(now - 2 * 3600 * SEC), 600, 4.0, 22);
    server.upload_dataset("sat", "mag", &old).await;
    server.upload_dataset("sat", "mag", &new).await;
    let window = |d: &support::Dataset| {
        json!({
            "satellite": "sat", "sensor": "mag",
            "start": d.first.to_rfc3339(),
            "end": d.last.checked_add_ns(SEC).unwrap().to_rfc3339(),
        })
    };
    let job = server.run_job(window(&old)).await;
    let before = server.job_version(&job).await;
    let text = metrics(&server).await;
    let labels = "{satellite=\"sat\",sensor=\"mag\"}";
    assert_eq!(
        metric(&text, &format!("magcal_telemetry_stored_samples{labels}")),
        (old.samples + new.samples) as f64
    );
    let bytes_before = metric(&text, &format!("magcal_telemetry_stored_bytes{labels}"));

    let base = "/satellites/sat/sensors/mag/retention";
    let (s, r) = server.get(base).await;
    assert_eq!(s, 200, "{r}");
    assert_eq!(r["days"], serde_json::Value::Null);
    assert_eq!(r["effective_days"], serde_json::Value::Null);
    // Refusals: JSON errors, nothing changed.
    let put = |body: &'static str| {
        let request = server
            .client
            .put(format!("{}{base}", server.api))
            .header("content-type", "application/json")
            .body(body);
        async move {
            let r = request.send().await.unwrap();
            let status = r.status().as_u16();
            (status, r.json::<serde_json::Value>().await.unwrap())
        }
    };
    for (body, status) in [
        (r#"{"days": 0}"#, 422),
        (r#"{"days": 36501}"#, 422),
        (r#"{"days": -1}"#, 422),
        (r#"{"days": 1.5}"#, 422),
        (r#"{"days": "5"}"#, 400),
        (r#"{"days": 5, "extra": 1}"#, 400),
        (r#"{"days": "#, 400),
    ] {
        let (s, e) = put(body).await;
        assert_eq!(s, status, "{body}: {e}");
        assert!(e["error"]["message"].is_string(), "{e}");
    }
    let (s, e) = server
        .client
        .put(format!(
            "{}/satellites/sat/sensors/nope/retention",
            server.api
        ))
        .json(&json!({"days": 5}))
        .send()
        .await
        .map(|r| (r.status().as_u16(), r))
        .unwrap();
    assert_eq!(s, 404);
    assert_eq!(
        e.json::<serde_json::Value>().await.unwrap()["error"]["code"],
        "not_found"
    );

    let (s, r) = put(r#"{"days": 5.0}"#).await;
    assert_eq!(s, 200, "{r}");
    assert_eq!(r["days"], 5);
    assert_eq!(r["effective_days"], 5);

    // The sweep (every 100 ms here) removes the old blocks.
    let deadline = std::time::Instant::now() + Duration::from_secs(20);
    let removed = loop {
        let (_, r) = server.get(base).await;
        if let Some(span) = r["removed"].as_array().and_then(|a| a.first()) {
            break span.clone();
        }
        assert!(std::time::Instant::now() < deadline, "no sweep: {r}");
        tokio::time::sleep(Duration::from_millis(50)).await;
    };
    assert_eq!(removed["samples"], old.samples);
    assert_eq!(removed["days"], 5);
    assert_eq!(removed["first"], old.first.to_rfc3339());

    let text = metrics(&server).await;
    assert_eq!(
        metric(&text, &format!("magcal_telemetry_stored_samples{labels}")),
        new.samples as f64
    );
    assert!(metric(&text, &format!("magcal_telemetry_stored_bytes{labels}")) < bytes_before);

    // The version stays whole: window, input SHA-256, parameters, residual series.
    let (s, after) = server
        .get("/satellites/sat/sensors/mag/calibrations/1")
        .await;
    assert_eq!(s, 200, "{after}");
    for key in ["window", "input_sha256", "bias", "d", "sigma3", "samples"] {
        assert_eq!(after[key], before[key], "{key}");
    }
    let (s, residuals) = server
        .get("/satellites/sat/sensors/mag/calibrations/1/residuals")
        .await;
    assert_eq!(s, 200, "{residuals}");

    // A job over the removed window fails with the reason; one over the kept window runs.
    let failed = server.run_job(window(&old)).await;
    assert_eq!(failed["status"], "failed", "{failed}");
    let before_instant = removed["before"].as_str().unwrap();
    assert_eq!(
        failed["error"],
        format!(
            "telemetry before {} was removed by the retention policy (5 days)",
            Epoch::parse_rfc3339(before_instant).unwrap()
        ),
        "{failed}"
    );
    let kept = server.run_job(window(&new)).await;
    assert_ne!(
        kept["error"].as_str().unwrap_or(""),
        failed["error"].as_str().unwrap(),
        "{kept}"
    );
    let (s, r) = put(r#"{"days": null}"#).await;
    assert_eq!(s, 200, "{r}");
    assert_eq!(r["days"], serde_json::Value::Null);
    server.stop().await;
}

crate::on_both_backends!(sweep_drops_old_blocks_keeps_the_rest_and_the_file_shrinks);
