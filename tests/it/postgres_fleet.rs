//! Several `magcal serve` instances on one PostgreSQL database (`MAGCAL_TEST_POSTGRES`; see
//! `support::db`): 200 queued jobs drained by three instances while one is killed with
//! SIGKILL (every job ends once, with one version; the killed instance's jobs are taken over
//! after their lease, the others run once), and concurrent ingests of one sensor through three
//! instances (exactly the union is stored, duplicates and conflicts counted as on SQLite).
//! The schedules' exactly-once across instances is `scheduler::postgres::three_schedulers_…`.

use std::collections::HashSet;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use magcal::store::{JobStatus, Store};
use magcal::time::Epoch;
use sqlx::Connection as _;

use crate::support::db::TestDb;
use crate::support::service_process::{Service, setup_sensor, submit_job};
use crate::support::{client_with, dataset};

fn unix_ns_now() -> i64 {
    let d = SystemTime::now().duration_since(UNIX_EPOCH).unwrap();
    i64::try_from(d.as_nanos()).unwrap()
}

fn held_by(claimed_by: Option<&str>, pid: u32) -> bool {
    claimed_by.is_some_and(|c| c.starts_with(&format!("{pid}-")))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn three_instances_drain_200_jobs_once_each_through_a_kill() {
    let Some(tdb) = TestDb::postgres().await else {
        return;
    };
    let db = std::path::PathBuf::from(&tdb.url);
    let args = ["--workers", "1", "--lease-s", "2"];
    // A short pause in each blocking stage, so that the killed instance holds a job.
    let env = [("MAGCAL_TEST_STAGE_DELAY_MS", "20")];
    let a = Service::spawn(&db, &args, &env);
    let client = client_with(a.token.as_deref().expect("first start prints a token"));
    let b = Service::spawn(&db, &args, &env);
    let c = Service::spawn(&db, &args, &env);
    let data = dataset(200, 10.0, 11);
    setup_sensor(&client, &a.api, "sat", "mag", &data).await;
    let mut ids = Vec::new();
    for i in 0..200 {
        let api = [&a.api, &b.api, &c.api][i % 3];
        ids.push(submit_job(&client, api, "sat", "mag", &data).await);
    }
    let store = Store::connect(&tdb.url).await.unwrap();
    let a_pid = a.pid();
    let deadline = Instant::now() + Duration::from_secs(240);
    // Halfway, and while A holds a job: SIGKILL.
    loop {
        let jobs = store.jobs(None, 1000).await.unwrap();
        let done = jobs
            .iter()
            .filter(|j| j.status == JobStatus::Succeeded)
            .count();
        let a_holds = jobs
            .iter()
            .any(|j| j.status == JobStatus::Running && held_by(j.claimed_by.as_deref(), a_pid));
        if done >= 100 && a_holds {
            break;
        }
        assert!(
            Instant::now() < deadline,
            "never halfway with A holding a job"
        );
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    a.kill();
    let killed_ns = unix_ns_now();
    let held: HashSet<String> = store
        .jobs(None, 1000)
        .await
        .unwrap()
        .into_iter()
        .filter(|j| j.status == JobStatus::Running && held_by(j.claimed_by.as_deref(), a_pid))
        .map(|j| j.id)
        .collect();
    assert!(!held.is_empty(), "A held a job when killed");
    loop {
        let jobs = store.jobs(None, 1000).await.unwrap();
        if jobs
            .iter()
            .all(|j| !matches!(j.status, JobStatus::Queued | JobStatus::Running))
        {
            break;
        }
        assert!(Instant::now() < deadline, "the queue never drained");
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    let jobs = store.jobs(None, 1000).await.unwrap();
    assert_eq!(jobs.len(), 200);
    for job in &jobs {
        assert_eq!(job.status, JobStatus::Succeeded, "{job:?}");
        if held.contains(&job.id) {
            assert_eq!(job.attempts, 2, "taken over once: {job:?}");
            assert!(!held_by(job.claimed_by.as_deref(), a_pid), "{job:?}");
            let restarted = job.started.unwrap().unix_ns();
            assert!(
                restarted - killed_ns > 1_000_000_000,
                "taken over {} ms after the kill, before the 2 s lease expired",
                (restarted - killed_ns) / 1_000_000
            );
        } else {
            assert_eq!(
                job.attempts, 1,
                "never held by the killed instance: {job:?}"
            );
        }
    }
    let mut conn = sqlx::PgConnection::connect(&tdb.url).await.unwrap();
    let (versions, distinct_jobs, distinct_versions): (i64, i64, i64) = sqlx::query_as(
        "SELECT COUNT(*), COUNT(DISTINCT job_id), COUNT(DISTINCT version) FROM calibrations",
    )
    .fetch_one(&mut conn)
    .await
    .unwrap();
    assert_eq!(
        (versions, distinct_jobs, distinct_versions),
        (200, 200, 200),
        "one version per job, numbered once each"
    );
    let ids: HashSet<String> = ids.into_iter().collect();
    assert_eq!(ids.len(), 200);
    drop((b, c));
}

/// CSV rows `time,bx_nt,by_nt,bz_nt` at whole seconds `from..to` after `t0`; `shift` is added
/// to the x component (another value at the same instant is a conflict).
fn csv(t0: Epoch, from: i64, to: i64, shift: f64) -> String {
    let mut out = String::from("time,bx_nt,by_nt,bz_nt\n");
    for s in from..to {
        let t = t0.checked_add_ns(s * 1_000_000_000).unwrap();
        out.push_str(&format!(
            "{t},{},{},{}\n",
            1000.0 + s as f64 + shift,
            -2.0,
            3.0
        ));
    }
    out
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn concurrent_ingests_of_one_sensor_through_three_instances_store_exactly_the_union() {
    let Some(tdb) = TestDb::postgres().await else {
        return;
    };
    let db = std::path::PathBuf::from(&tdb.url);
    let a = Service::spawn(&db, &["--workers", "1"], &[]);
    let client = client_with(a.token.as_deref().expect("first start prints a token"));
    let b = Service::spawn(&db, &["--workers", "1"], &[]);
    let c = Service::spawn(&db, &["--workers", "1"], &[]);
    let data = dataset(50, 10.0, 3);
    setup_sensor(&client, &a.api, "sat", "mag", &data).await;
    let t0 = Epoch::parse_rfc3339("2027-01-01T00:00:00Z").unwrap();
    // A: 0..1500, B: 1000..2500 (the same values: 500 duplicates), C: 2000..3000 with other
    // values (500 conflicts with B). Each in pieces of 100 samples, all sent at once.
    let mut pieces = Vec::new();
    for (api, from, to, shift) in [
        (&a.api, 0, 1500, 0.0),
        (&b.api, 1000, 2500, 0.0),
        (&c.api, 2000, 3000, 0.5),
    ] {
        for start in (from..to).step_by(100) {
            let url = format!("{api}/satellites/sat/sensors/mag/telemetry");
            pieces.push((url, csv(t0, start, start + 100, shift)));
        }
    }
    let sends = pieces.into_iter().map(|(url, body)| {
        let client = client.clone();
        tokio::spawn(async move {
            let r = client
                .post(url)
                .header("content-type", "text/csv")
                .body(body)
                .send()
                .await
                .unwrap();
            assert_eq!(r.status().as_u16(), 200);
            r.json::<serde_json::Value>().await.unwrap()
        })
    });
    let answers = futures_util::future::join_all(sends).await;
    let (mut received, mut stored, mut duplicates, mut conflicts) = (0, 0, 0, 0);
    for answer in answers {
        let answer = answer.unwrap();
        received += answer["received"].as_i64().unwrap();
        stored += answer["stored"].as_i64().unwrap();
        duplicates += answer["duplicates"].as_i64().unwrap();
        conflicts += answer["conflicts"].as_i64().unwrap();
    }
    assert_eq!(
        (received, stored, duplicates, conflicts),
        (4000, 3000, 500, 500)
    );
    let mut conn = sqlx::PgConnection::connect(&tdb.url).await.unwrap();
    let key: i64 = sqlx::query_scalar("SELECT key FROM sensors WHERE id = 'mag'")
        .fetch_one(&mut conn)
        .await
        .unwrap();
    let (samples,): (i64,) = sqlx::query_as(
        "SELECT CAST(COALESCE(SUM(samples), 0) AS BIGINT) FROM telemetry_blocks \
         WHERE sensor_key = $1",
    )
    .bind(key)
    .fetch_one(&mut conn)
    .await
    .unwrap();
    assert_eq!(
        samples,
        3000 + 50,
        "exactly the union, with the 50 of the set-up"
    );
    let overlaps: i64 = sqlx::query_scalar(
        "SELECT COUNT(*) FROM telemetry_blocks x JOIN telemetry_blocks y \
         ON x.sensor_key = y.sensor_key AND x.first_ns < y.first_ns AND y.first_ns <= x.last_ns",
    )
    .fetch_one(&mut conn)
    .await
    .unwrap();
    assert_eq!(overlaps, 0, "the blocks of a sensor never overlap");
    drop((a, b, c));
}
