//! Hardening of the HTTP service, through the real binary: hostile time strings, honest
//! answers under a request timeout, a full disk, shutdown with a stalled upload, and the small
//! contract rules (last admin token, conflicts, start > end, long names, read-back paging).

use crate::support;

use std::io::{Read as _, Write as _};
use std::net::TcpStream;
use std::time::Duration;

use serde_json::{Value, json};
use support::binary::{Binary, magcal};
use support::service_process::{setup_sensor, submit_job, wait_job};

/// A JSON error answer with a 4xx status: `{"error": {"code", "message"}}`.
fn assert_json_4xx(what: &str, status: u16, body: &Value) {
    assert!(
        (400..500).contains(&status),
        "{what}: status {status}, body {body}"
    );
    assert!(
        body["error"]["code"].is_string() && body["error"]["message"].is_string(),
        "{what}: not a JSON error: {body}"
    );
}

/// `n` CSV samples one second apart from `t0_s` seconds after 2026-06-01T00:00:00Z.
fn csv(n: usize, t0_s: u64, value: f64) -> String {
    use std::fmt::Write as _;
    let mut s = String::with_capacity(n * 48 + 32);
    s.push_str("time,bx_nt,by_nt,bz_nt\n");
    let base = magcal::time::Epoch::parse_rfc3339("2026-06-01T00:00:00Z").unwrap();
    for k in 0..n as u64 {
        let t = base
            .checked_add_ns(i64::try_from(t0_s + k).unwrap() * 1_000_000_000)
            .unwrap();
        let _ = writeln!(s, "{t},{value},{},{}", value + 1.0, value + 2.0);
    }
    s
}

/// Samples in the telemetry table of `database`, counted by a connection of the test (not
/// through the server: under a 1 s request timeout a read-back of a million samples can time
/// out itself).
async fn stored_rows(database: &std::path::Path) -> usize {
    use sqlx::Connection as _;
    let url = format!("sqlite://{}?mode=ro", database.display());
    let mut conn = sqlx::SqliteConnection::connect(&url).await.unwrap();
    let (count,): (i64,) = sqlx::query_as("SELECT COALESCE(SUM(samples), 0) FROM telemetry_blocks")
        .fetch_one(&mut conn)
        .await
        .unwrap();
    conn.close().await.unwrap();
    usize::try_from(count).unwrap()
}

/// Samples stored in `[start, end)`, counted by reading back page by page.
async fn stored(server: &Binary, path: &str, start: &str, end: &str) -> usize {
    let mut total = 0;
    let mut start = start.to_string();
    loop {
        let (s, headers, v) = server
            .send(
                server
                    .client
                    .get(format!("{}{path}?start={start}&end={end}", server.api)),
            )
            .await;
        assert_eq!(s, 200, "read-back: {v}");
        total += v.as_array().expect("an array").len();
        match headers.get("x-next-start") {
            Some(next) => start = next.to_str().unwrap().to_string(),
            None => return total,
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn panic_prone_time_strings_get_a_json_4xx_on_every_route_that_takes_a_time() {
    let dir = tempfile::tempdir().unwrap();
    let server = Binary::start(&dir.path().join("magcal.db"), &[]);
    server.create_sensor("sat", "mag").await;
    let telemetry = "/satellites/sat/sensors/mag/telemetry";
    // Percent-encoded for queries, decoded for bodies: a multi-byte character where the
    // parser looks for a `±HH:MM` offset.
    for (encoded, text) in [
        ("%C3%A912345", "é12345"),
        ("2026-06-01T00:00:%C3%B100000", "2026-06-01T00:00:ñ00000"),
    ] {
        for query in [
            format!("/field?time={encoded}&lat=0&lon=0&alt_km=0"),
            format!("{telemetry}?start={encoded}"),
            format!("{telemetry}?end={encoded}"),
            format!("{telemetry}?start=2026-06-01T00:00:00Z&end={encoded}&format=csv"),
        ] {
            let (s, v) = server.get(&query).await;
            assert_json_4xx(&query, s, &v);
        }
        for body in [
            json!({"satellite": "sat", "sensor": "mag", "start": text, "end": "2026-06-02T00:00:00Z"}),
            json!({"satellite": "sat", "sensor": "mag", "start": "2026-06-01T00:00:00Z", "end": text}),
        ] {
            let (s, v) = server.post_json("/jobs", &body).await;
            assert_json_4xx("POST /jobs", s, &v);
        }
        let bodies = [
            (
                "text/csv",
                format!("time,bx_nt,by_nt,bz_nt\n{text},1,2,3\n"),
            ),
            (
                "application/x-ndjson",
                format!("{{\"time\":\"{text}\",\"b_nt\":[1,2,3]}}\n"),
            ),
            (
                "application/json",
                format!("[{{\"time\":\"{text}\",\"b_nt\":[1,2,3]}}]"),
            ),
        ];
        for (media, body) in bodies {
            let (s, v) = server.post_body(telemetry, media, body).await;
            assert_json_4xx(media, s, &v);
        }
        // State-vector CSV ephemerides carry times too.
        let (s, v) = server
            .post_body(
                "/satellites/sat/ephemerides?frame=GCRF",
                "text/csv",
                format!("time,x_km,y_km,z_km\n{text},7000,0,0\n"),
            )
            .await;
        assert_json_4xx("ephemeris CSV", s, &v);
    }
    // Schedules take no instant; their cron expression is the time-like input.
    let (s, v) = server
        .post_json(
            "/schedules",
            &json!({"satellite": "sat", "sensor": "mag", "cron": "é12345 * * * *", "window_s": 60}),
        )
        .await;
    assert_json_4xx("POST /schedules", s, &v);
    // The process is still there and answering.
    let (s, _) = server.get("/healthz").await;
    assert_eq!(s, 200);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn under_a_one_second_timeout_a_408_never_leaves_data_and_a_200_stores_everything() {
    let dir = tempfile::tempdir().unwrap();
    let database = dir.path().join("magcal.db");
    let server = Binary::start(&database, &["--request-timeout-s", "1"]);
    server.create_sensor("sat", "mag").await;
    let url = format!("{}/satellites/sat/sensors/mag/telemetry", server.api);
    let (mut ok, mut timed_out, mut reset) = (0, 0, 0);
    let (mut t0, mut expected) = (0u64, 0usize);
    // Batches that grow until several straddle the deadline, two at a time so that they
    // compete for the database, each in its own time range.
    let mut n = 20_000usize;
    // (Ingest runs at about 2 M samples/s, so the deadline is reached by a few million.)
    while timed_out < 3 && n <= 5_120_000 {
        let batches: Vec<(u64, usize)> = vec![(t0, n), (t0 + n as u64, n + n / 3)];
        t0 += (n + n / 3 + n) as u64 + 10;
        let sends = batches.iter().map(|&(start, count)| {
            let body = csv(count, start, 100.0);
            let request = server.client.post(&url).header("content-type", "text/csv");
            async move {
                let r = request.body(body).send().await?;
                let status = r.status().as_u16();
                let text = r.text().await?;
                Ok::<_, reqwest::Error>((status, serde_json::from_str(&text).unwrap_or_default()))
            }
        });
        let answers = futures_util::future::join_all(sends).await;
        let (mut statuses, mut unknown) = (Vec::new(), Vec::new());
        for ((_, count), answer) in batches.iter().zip(answers) {
            let (status, v): (u16, serde_json::Value) = match answer {
                Ok(answer) => answer,
                // A 408 sent while the body is still uploading closes the connection with
                // unread data, and the kernel may reset it before the client reads the answer
                // (HTTP/1.1 has no way round this). The outcome is then unknown to the client:
                // all or nothing is what can be checked.
                Err(e) => {
                    reset += 1;
                    unknown.push(*count);
                    statuses.push((*count, 0));
                    eprintln!("batch of {count}: no answer ({e})");
                    continue;
                }
            };
            match status {
                200 => {
                    ok += 1;
                    assert_eq!(v["stored"], *count, "{v}");
                    expected += count;
                }
                408 => {
                    timed_out += 1;
                    assert_eq!(v["error"]["code"], "request_timeout", "{v}");
                }
                other => panic!("batch of {count}: unexpected {other} {v}"),
            }
            statuses.push((*count, status));
        }
        // Every 200 stored all of its batch and every 408 nothing (the batches do not overlap);
        // a batch without an answer stored all of itself or nothing.
        let found = stored_rows(&database).await;
        let extra = found.checked_sub(expected).unwrap_or_else(|| {
            panic!("stored rows {found} < {expected} after batches {statuses:?}")
        });
        let subsets = [0, 1, 2, 3].map(|mask: usize| {
            (0..unknown.len())
                .filter(|k| mask & (1 << k) != 0)
                .map(|k| unknown[k])
                .sum::<usize>()
        });
        assert!(
            subsets.contains(&extra),
            "stored rows {found}, expected {expected} plus whole unanswered batches {unknown:?}, \
             after batches {statuses:?}"
        );
        expected = found;
        n *= 2;
    }
    eprintln!("{ok} batches answered 200, {timed_out} answered 408, {reset} got no answer");
    assert!(ok > 0, "no batch completed within 1 s");
    assert!(
        timed_out > 0,
        "no batch of up to 6.8 million samples timed out"
    );
}

/// The instant `t_s` seconds after 2026-06-01T00:00:00Z, RFC 3339.
fn epoch(t_s: u64) -> String {
    magcal::time::Epoch::parse_rfc3339("2026-06-01T00:00:00Z")
        .unwrap()
        .checked_add_ns(i64::try_from(t_s).unwrap() * 1_000_000_000)
        .unwrap()
        .to_rfc3339()
}

/// `PRAGMA wal_checkpoint(TRUNCATE)` on `database` from a connection of the test; returns the
/// pragma's busy flag (0: the log was emptied and truncated).
async fn truncate_wal(database: &std::path::Path) -> i64 {
    use sqlx::Connection as _;
    let url = format!("sqlite://{}", database.display());
    let mut conn = sqlx::SqliteConnection::connect(&url).await.unwrap();
    let (busy, _, _): (i64, i64, i64) = sqlx::query_as("PRAGMA wal_checkpoint(TRUNCATE)")
        .fetch_one(&mut conn)
        .await
        .unwrap();
    conn.close().await.unwrap();
    busy
}

/// A tmpfs mounted for the test (root only), unmounted on drop.
struct Tmpfs(std::path::PathBuf);

impl Tmpfs {
    fn mount(dir: &std::path::Path, size: &str) -> Option<Self> {
        let status = std::process::Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
            .arg(dir)
            .stderr(std::process::Stdio::null())
            .status()
            .ok()?;
        status.success().then(|| Self(dir.to_path_buf()))
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let _ = std::process::Command::new("umount")
            .args(["-l"])
            .arg(&self.0)
            .status();
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_full_disk_answers_507_stores_nothing_and_health_says_so_until_space_is_freed() {
    let dir = tempfile::tempdir().unwrap();
    let mount = dir.path().join("small");
    std::fs::create_dir(&mount).unwrap();
    let Some(_tmpfs) = Tmpfs::mount(&mount, "64m") else {
        eprintln!(
            "SKIPPED: cannot mount a tmpfs here (needs root); the full-disk test did not run"
        );
        return;
    };
    // Each blocking stage of a job sleeps 1.5 s, so that a job is running when the disk fills.
    let server = Binary::start_with_env(
        &mount.join("magcal.db"),
        &[],
        &[("MAGCAL_TEST_STAGE_DELAY_MS", "1500")],
    );
    server.create_sensor("sat", "mag").await;
    let data = support::dataset(200, 10.0, 21);
    setup_sensor(&server.client, &server.api, "sat-j", "mag-j", &data).await;
    let job = submit_job(&server.client, &server.api, "sat-j", "mag-j", &data).await;
    let deadline = std::time::Instant::now() + Duration::from_secs(20);
    while server.get(&format!("/jobs/{job}")).await.1["status"] != "running" {
        assert!(
            std::time::Instant::now() < deadline,
            "the job did not start"
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let path = "/satellites/sat/sensors/mag/telemetry";
    let (s, v) = server.post_body(path, "text/csv", csv(1000, 0, 1.0)).await;
    assert_eq!(s, 200, "{v}");
    let (s, _) = server.get("/healthz").await;
    assert_eq!(s, 200);

    // Empty the write-ahead log, so that every later write needs new space (else a small
    // write can land in pages the log already holds), then fill the file system.
    let busy = truncate_wal(&mount.join("magcal.db")).await;
    eprintln!("WAL truncated (busy = {busy})");
    let filler = mount.join("filler");
    {
        let mut f = std::fs::File::create(&filler).unwrap();
        let block = vec![0u8; 64 * 1024];
        while f.write_all(&block).is_ok() {}
        let _ = f.sync_all();
    }
    let (_, j) = server.get(&format!("/jobs/{job}")).await;
    assert_eq!(
        j["status"], "running",
        "the job was to be running when the disk filled: {j}"
    );
    let (s, v) = server
        .post_body(path, "text/csv", csv(100_000, 10_000, 2.0))
        .await;
    assert_eq!(s, 507, "{v}");
    assert_eq!(v["error"]["code"], "storage_full", "{v}");
    let (s, v) = server.get("/healthz").await;
    assert_eq!(s, 503, "{v}");
    let reason = v["error"]["message"].as_str().unwrap_or("");
    assert!(reason.contains("cannot be written"), "{v}");
    // Other writes fail the same way; reads still work and show nothing of the failed ingest.
    let (s, v) = server
        .post_json("/satellites", &json!({"id": "sat-2"}))
        .await;
    assert!(s == 507 || s == 201, "{s} {v}");

    // The job's stages end while the disk is still full: its outcome is either written (into
    // pages the database already holds) or retried, never dropped or turned into a failure.
    tokio::time::sleep(Duration::from_secs(4)).await;
    let (_, j) = server.get(&format!("/jobs/{job}")).await;
    assert!(
        ["running", "queued", "succeeded"].contains(&j["status"].as_str().unwrap_or("")),
        "job on a full disk: {j}"
    );
    std::fs::remove_file(&filler).unwrap();
    let j = wait_job(&server.client, &server.api, &job, Duration::from_secs(60)).await;
    assert_eq!(
        j["status"], "succeeded",
        "the job outcome was recorded: {j}"
    );
    let (s, v) = server
        .get(&format!(
            "/satellites/sat-j/sensors/mag-j/calibrations/{}",
            j["calibration_version"]
        ))
        .await;
    assert_eq!(s, 200, "the version of the job is stored: {v}");
    let log = server.log();
    let met: Vec<&str> = [
        "cannot store the version yet",
        "cannot record the job outcome yet",
        "job requeued after a database error",
    ]
    .iter()
    .copied()
    .filter(|m| log.contains(*m))
    .collect();
    eprintln!("the job met the full disk: {met:?}");
    let retried = !met.is_empty();
    assert!(
        retried || busy != 0,
        "the job's writes did not meet the full disk:\n{log}"
    );
    assert_eq!(
        stored(&server, path, &epoch(10_000), &epoch(110_000)).await,
        0,
        "the failed ingest left samples"
    );
    let (s, v) = server.get("/healthz").await;
    assert_eq!(s, 200, "{v}");
    let (s, v) = server
        .post_body(path, "text/csv", csv(100_000, 10_000, 2.0))
        .await;
    assert_eq!((s, v["stored"].as_u64()), (200, Some(100_000)), "{v}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sigterm_cuts_a_stalled_upload_and_exits_within_the_shutdown_deadline() {
    let dir = tempfile::tempdir().unwrap();
    let mut server = Binary::start(
        &dir.path().join("magcal.db"),
        &["--shutdown-timeout-s", "3"],
    );
    server.create_sensor("sat", "mag").await;
    // A client that declares a 10 MB body, sends a few lines and stalls.
    let mut stream = TcpStream::connect(&server.address).unwrap();
    let head = format!(
        "POST /api/v1/satellites/sat/sensors/mag/telemetry HTTP/1.1\r\nHost: {}\r\n\
         Authorization: Bearer {}\r\nContent-Type: text/csv\r\nContent-Length: 10000000\r\n\r\n",
        server.address, server.token
    );
    stream.write_all(head.as_bytes()).unwrap();
    stream.write_all(csv(10, 0, 1.0).as_bytes()).unwrap();
    stream.flush().unwrap();
    std::thread::sleep(Duration::from_millis(300));
    server.sigterm();
    let took = server.wait_exit(Duration::from_secs(15));
    let took =
        took.unwrap_or_else(|| panic!("still running 15 s after SIGTERM:\n{}", server.log()));
    eprintln!("exited {took:?} after SIGTERM");
    assert!(
        took <= Duration::from_secs(3),
        "exited {took:?} after SIGTERM, past the 3 s deadline:\n{}",
        server.log()
    );
    assert!(server.child.try_wait().unwrap().unwrap().success());
    // The stalled connection was closed, not left hanging.
    stream
        .set_read_timeout(Some(Duration::from_secs(5)))
        .unwrap();
    let mut rest = Vec::new();
    let closed = match stream.read_to_end(&mut rest) {
        Ok(_) => true,
        Err(e) => !matches!(
            e.kind(),
            std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
        ),
    };
    assert!(closed, "the stalled connection is still open");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn last_admin_conflicts_start_after_end_long_names_and_read_back_paging() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("magcal.db");
    let server = Binary::start(&db, &["--max-readback-samples", "10"]);

    // The only live admin token cannot be revoked (API and CLI); with a second one it can.
    let client = &server.client;
    let (s, _, v) = server
        .send(client.delete(format!("{}/tokens/tests-admin", server.api)))
        .await;
    assert_eq!(s, 409, "{v}");
    assert!(
        v["error"]["message"]
            .as_str()
            .unwrap()
            .contains("last live admin"),
        "{v}"
    );
    let (code, _, err) = magcal(&[
        "token",
        "revoke",
        "--name",
        "tests-admin",
        "--database",
        db.to_str().unwrap(),
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("last live admin"), "{err}");
    let (s, v) = server
        .post_json("/tokens", &json!({"name": "viewer-1", "role": "viewer"}))
        .await;
    assert_eq!(s, 201, "{v}");
    let (s, _, v) = server
        .send(client.delete(format!("{}/tokens/viewer-1", server.api)))
        .await;
    assert_eq!(s, 200, "a viewer token is revoked: {v}");
    let (s, v) = server
        .post_json("/tokens", &json!({"name": "admin-2", "role": "admin"}))
        .await;
    assert_eq!(s, 201, "{v}");
    let (s, _, v) = server
        .send(client.delete(format!("{}/tokens/admin-2", server.api)))
        .await;
    assert_eq!(s, 200, "one of two admins is revoked: {v}");

    // Names: 256 characters are accepted, 257 are not.
    let (s, v) = server
        .post_json(
            "/satellites",
            &json!({"id": "long-ok", "name": "é".repeat(256)}),
        )
        .await;
    assert_eq!(s, 201, "{v}");
    let (s, v) = server
        .post_json(
            "/satellites",
            &json!({"id": "long-no", "name": "n".repeat(257)}),
        )
        .await;
    assert_eq!(
        (s, v["error"]["code"].as_str()),
        (422, Some("unprocessable")),
        "{v}"
    );
    let (s, _) = server.get("/satellites/long-no").await;
    assert_eq!(s, 404, "the refused satellite was stored");

    // Conflicts: a repeated instant with other values is counted apart, the first value kept.
    server.create_sensor("sat", "mag").await;
    let path = "/satellites/sat/sensors/mag/telemetry";
    let (s, v) = server.post_body(path, "text/csv", csv(25, 0, 1.0)).await;
    assert_eq!((s, v["stored"].as_u64()), (200, Some(25)), "{v}");
    let mut body = csv(5, 0, 1.0); // 5 identical repeats
    body.push_str(&csv(3, 5, 9.0).replacen("time,bx_nt,by_nt,bz_nt\n", "", 1)); // 3 conflicts
    body.push_str(&csv(2, 100, 1.0).replacen("time,bx_nt,by_nt,bz_nt\n", "", 1)); // 2 new
    body.push_str(&csv(1, 100, 7.0).replacen("time,bx_nt,by_nt,bz_nt\n", "", 1)); // in-request conflict
    let (s, v) = server.post_body(path, "text/csv", body).await;
    assert_eq!(s, 200, "{v}");
    assert_eq!(
        (
            &v["received"],
            &v["stored"],
            &v["duplicates"],
            &v["conflicts"]
        ),
        (&json!(11), &json!(2), &json!(5), &json!(4)),
        "{v}"
    );
    let (s, v) = server
        .get(&format!("{path}?start={}&end={}", epoch(5), epoch(6)))
        .await;
    assert_eq!(s, 200);
    assert_eq!(
        v[0]["b_nt"],
        json!([1.0, 2.0, 3.0]),
        "the first value is kept: {v}"
    );
    let (s, v) = server
        .get(&format!("{path}?start={}&end={}", epoch(100), epoch(101)))
        .await;
    assert_eq!((s, &v[0]["b_nt"]), (200, &json!([1.0, 2.0, 3.0])), "{v}");

    // start > end is 422 on the read-back (as on jobs); start == end is an empty window.
    let (s, v) = server
        .get(&format!("{path}?start={}&end={}", epoch(10), epoch(5)))
        .await;
    assert_eq!(
        (s, v["error"]["code"].as_str()),
        (422, Some("unprocessable")),
        "{v}"
    );
    let (s, v) = server
        .get(&format!("{path}?start={}&end={}", epoch(5), epoch(5)))
        .await;
    assert_eq!((s, v), (200, json!([])));
    let (s, v) = server
        .post_json(
            "/jobs",
            &json!({"satellite": "sat", "sensor": "mag", "start": epoch(10), "end": epoch(5)}),
        )
        .await;
    assert_eq!(s, 422, "{v}");

    // Paging: at most 10 per answer; X-Next-Start leads through all 27 samples in order.
    let mut times = Vec::new();
    let mut start = epoch(0);
    let mut pages = 0;
    loop {
        let (s, headers, v) = server
            .send(client.get(format!("{}{path}?start={start}", server.api)))
            .await;
        assert_eq!(s, 200, "{v}");
        let page = v.as_array().unwrap();
        assert!(page.len() <= 10, "a page of {}", page.len());
        times.extend(page.iter().map(|x| x["time"].as_str().unwrap().to_string()));
        pages += 1;
        match headers.get("x-next-start") {
            Some(next) => start = next.to_str().unwrap().to_string(),
            None => break,
        }
    }
    assert_eq!((times.len(), pages), (27, 3), "{times:?}");
    let mut sorted = times.clone();
    sorted.sort();
    sorted.dedup();
    assert_eq!(sorted, times, "pages overlap or are out of order");
    let (s, headers, v) = server
        .send(client.get(format!("{}{path}?limit=4&format=csv", server.api)))
        .await;
    assert_eq!(s, 200, "{v}");
    assert!(headers.contains_key("x-next-start"));
    for (limit, status) in [("11", 422), ("0", 400), ("x", 400)] {
        let (s, v) = server.get(&format!("{path}?limit={limit}")).await;
        assert_eq!(s, status, "limit={limit}: {v}");
    }
}
