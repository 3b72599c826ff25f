//! Job leases and attempts with the real binary: two services on one database file run every
//! job once and take over the jobs of a service killed with SIGKILL once its lease expires; a
//! job that aborts the process (injected, and for real: a 10^6-sample window under an
//! address-space limit) fails after its attempts while the job behind it succeeds; a
//! panicking job fails with a reason and the worker goes on; a window over the sample cap
//! fails naming the count and the limit; SIGTERM releases a job in a long stage at once.
//!
//! Long jobs come from `MAGCAL_TEST_STAGE_DELAY_MS`, faults from `MAGCAL_TEST_ABORT_SENSOR` and
//! `MAGCAL_TEST_PANIC_SENSOR` (read by the job pipeline only).

use crate::support;
use crate::support::db::TestDb;

use std::collections::HashMap;
use std::path::Path;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use magcal::store::{Job, JobStatus, Store};
use support::dataset;
use support::service_process::{Service, get, setup_sensor, submit_job, wait_job};

/// The jobs as stored (with `claimed_by` and `claims`, which the API does not show).
async fn stored_jobs(db: &Path) -> HashMap<String, Job> {
    let store = Store::connect(&db.to_string_lossy()).await.unwrap();
    let jobs = store.jobs(None, 1000).await.unwrap();
    store.close().await;
    jobs.into_iter().map(|j| (j.id.clone(), j)).collect()
}

fn unix_ns_now() -> i64 {
    let d = SystemTime::now().duration_since(UNIX_EPOCH).unwrap();
    i64::try_from(d.as_nanos()).unwrap()
}

/// The instance whose `claimed_by` belongs to process `pid`.
fn held_by(job: &Job, pid: u32) -> bool {
    job.claimed_by
        .as_deref()
        .is_some_and(|c| c.starts_with(&format!("{pid}-")))
}

async fn two_services_on_one_file_run_each_job_once_and_take_over_a_killed_ones_jobs(tdb: TestDb) {
    let db = std::path::PathBuf::from(&tdb.url);
    let args = ["--workers", "1", "--lease-s", "3"];
    // Each job spends 2 × 2.5 s in blocking stages: almost twice the lease.
    let env = [("MAGCAL_TEST_STAGE_DELAY_MS", "2500")];
    let a = Service::spawn(&db, &args, &env);
    let client = support::client_with(a.token.as_deref().expect("first start prints a token"));
    let b = Service::spawn(&db, &args, &env);
    let data = dataset(300, 10.0, 7);
    setup_sensor(&client, &a.api, "sat", "mag", &data).await;

    // Phase 1: four long jobs, both services claiming.
    let mut first = Vec::new();
    for _ in 0..4 {
        first.push(submit_job(&client, &a.api, "sat", "mag", &data).await);
    }
    for id in &first {
        let j = wait_job(&client, &b.api, id, Duration::from_secs(120)).await;
        assert_eq!(j["status"], "succeeded", "{j}");
        assert_eq!(j["attempts"], 1, "each job runs once: {j}");
    }
    let jobs = stored_jobs(&db).await;
    for id in &first {
        assert_eq!(jobs[id].claims, 1, "claimed once: {:?}", jobs[id]);
    }
    let by_a = first
        .iter()
        .filter(|id| held_by(&jobs[*id], a.pid()))
        .count();
    let by_b = first
        .iter()
        .filter(|id| held_by(&jobs[*id], b.pid()))
        .count();
    assert_eq!(by_a + by_b, 4, "{jobs:?}");
    assert!(
        by_a > 0 && by_b > 0,
        "both services ran jobs: {by_a} and {by_b}"
    );

    // Phase 2: four more; kill A with SIGKILL while both run one.
    let mut second = Vec::new();
    for _ in 0..4 {
        second.push(submit_job(&client, &b.api, "sat", "mag", &data).await);
    }
    let deadline = Instant::now() + Duration::from_secs(60);
    let (a_running, killed_ns) = loop {
        let jobs = stored_jobs(&db).await;
        let running = |pid| {
            second
                .iter()
                .filter(|id| jobs[*id].status == JobStatus::Running && held_by(&jobs[*id], pid))
                .cloned()
                .collect::<Vec<_>>()
        };
        let (on_a, on_b) = (running(a.pid()), running(b.pid()));
        if !on_a.is_empty() && !on_b.is_empty() {
            break (on_a, unix_ns_now());
        }
        assert!(
            Instant::now() < deadline,
            "both never ran at once: {jobs:?}"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    };
    // The API shows who holds a running job and until when.
    let view = get(&client, &format!("{}/jobs/{}", b.api, a_running[0])).await;
    assert!(
        view["claimed_by"]
            .as_str()
            .is_some_and(|c| c.starts_with(&format!("{}-", a.pid()))),
        "{view}"
    );
    let lease = magcal::time::Epoch::parse_rfc3339(view["lease_until"].as_str().unwrap()).unwrap();
    assert!(lease.unix_ns() > killed_ns - 1_000_000_000, "{view}");
    let a_pid = a.pid();
    a.kill();

    for id in &second {
        let j = wait_job(&client, &b.api, id, Duration::from_secs(120)).await;
        assert_eq!(j["status"], "succeeded", "{j}");
    }
    let jobs = stored_jobs(&db).await;
    for id in &second {
        let job = &jobs[id];
        if a_running.contains(id) {
            assert_eq!(job.attempts, 2, "taken over once: {job:?}");
            assert!(held_by(job, b.pid()), "{job:?}");
            // Taken only once the lease (3 s from a renewal at most 0.75 s before the kill)
            // had expired.
            let restarted = job.started.unwrap().unix_ns();
            assert!(
                restarted - killed_ns > 2_000_000_000,
                "taken over {} ms after the kill, before the lease expired",
                (restarted - killed_ns) / 1_000_000
            );
        } else {
            assert_eq!(job.attempts, 1, "{job:?}");
            assert!(!held_by(job, a_pid) || job.claims == 1, "{job:?}");
        }
    }
    let versions = get(
        &client,
        &format!("{}/satellites/sat/sensors/mag/calibrations", b.api),
    )
    .await;
    assert_eq!(versions.as_array().unwrap().len(), 8, "one version per job");
    b.kill();
}

/// Queues one job over the whole of each `(satellite, sensor, data)` directly in the store (no
/// service claims it yet), in that order; returns the first two ids in creation order.
async fn queue_in_order(
    db: &Path,
    jobs: &[(&str, &str, &support::Dataset); 2],
) -> (String, String) {
    let store = Store::connect(&db.to_string_lossy()).await.unwrap();
    for (sat, sensor, data) in jobs {
        let key = store.sensor(sat, sensor).await.unwrap().key;
        store
            .insert_job(&magcal::store::NewJob {
                sensor_key: key,
                start: data.first,
                end: data.last.checked_add_ns(1).unwrap(),
                method: "consistent".into(),
                fit: "symmetric".into(),
                model: None,
                tle_max_age_days: None,
                time_shift: false,
            })
            .await
            .unwrap();
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    store.close().await;
    let mut queued: Vec<Job> = stored_jobs(db).await.into_values().collect();
    queued.sort_by_key(|j| j.created);
    let mut ids = queued.into_iter().map(|j| j.id);
    (ids.next().unwrap(), ids.next().unwrap())
}

/// A supervisor, as systemd or a container runtime is: starts the service with `spawn`, and
/// restarts it whenever it dies, until jobs `bad` and `good` are both finished. Returns the
/// live service, the two jobs as the API shows them, and how many times the process died.
/// The name, state and wait channel of each thread of process `pid` (Linux `/proc`), one
/// line each, for a report of a service that stopped answering.
fn thread_states(pid: u32) -> String {
    let Ok(tasks) = std::fs::read_dir(format!("/proc/{pid}/task")) else {
        return format!("(no /proc/{pid}/task)");
    };
    let mut lines = Vec::new();
    for task in tasks.flatten() {
        let read = |name: &str| std::fs::read_to_string(task.path().join(name)).unwrap_or_default();
        let stat = read("stat");
        let state = stat.rsplit(") ").next().and_then(|s| s.split(' ').next());
        lines.push(format!(
            "{:?} {} state {} wchan {}",
            task.file_name(),
            read("comm").trim(),
            state.unwrap_or("?"),
            read("wchan").trim()
        ));
    }
    lines.sort();
    lines.join("\n")
}

async fn supervise(
    spawn: impl Fn() -> Service,
    client: &reqwest::Client,
    bad: &str,
    good: &str,
) -> (Service, serde_json::Value, serde_json::Value, usize) {
    let mut aborts = 0;
    let deadline = Instant::now() + Duration::from_secs(300);
    // A job view with a final status; an error answer (a read that ran out of memory beside
    // the big job answers 500) is asked again.
    let finished = |j: &serde_json::Value| {
        j["status"].is_string() && j["status"] != "queued" && j["status"] != "running"
    };
    loop {
        assert!(Instant::now() < deadline, "jobs not done; {aborts} aborts");
        let mut service = spawn();
        let (mut last_answer, mut dumped) = (Instant::now(), false);
        // The bad job's attempt, stage and progress, and when they last changed: an attempt
        // that makes no progress for 60 s while the service answers gets its threads dumped
        // too (a thread stuck after a failed allocation shows there).
        let (mut last_state, mut last_change) = (String::new(), Instant::now());
        loop {
            if let Some(status) = service.child.try_wait().unwrap() {
                assert!(!status.success(), "the process died: {status:?}");
                aborts += 1;
                break;
            }
            // The process may die between the check and the request: a failed request is
            // answered by the next turn of the loop.
            // Each request has a timeout, so a service that stops answering ends the test at
            // its deadline, with the state of its threads, instead of holding it forever.
            let jobs = async {
                let jb = client
                    .get(format!("{}/jobs/{bad}", service.api))
                    .timeout(Duration::from_secs(20))
                    .send()
                    .await
                    .ok()?;
                let jb: serde_json::Value = jb.json().await.ok()?;
                let jg = client
                    .get(format!("{}/jobs/{good}", service.api))
                    .timeout(Duration::from_secs(20))
                    .send()
                    .await
                    .ok()?;
                let jg: serde_json::Value = jg.json().await.ok()?;
                Some((jb, jg))
            }
            .await;
            if jobs.is_some() {
                last_answer = Instant::now();
            } else if last_answer.elapsed() > Duration::from_secs(60) && !dumped {
                eprintln!(
                    "the service has not answered for 60 s; its threads:\n{}",
                    thread_states(service.pid())
                );
                dumped = true;
            }
            if let Some((jb, _)) = &jobs {
                let state = format!("{} {} {}", jb["attempts"], jb["stage"], jb["progress"]);
                if state != last_state {
                    (last_state, last_change) = (state, Instant::now());
                } else if !finished(jb)
                    && last_change.elapsed() > Duration::from_secs(60)
                    && !dumped
                {
                    eprintln!(
                        "the bad job has made no progress for 60 s ({last_state}); the service's threads:\n{}",
                        thread_states(service.pid())
                    );
                    dumped = true;
                }
            }
            if let Some((jb, jg)) = jobs {
                if finished(&jb) && finished(&jg) {
                    if service.child.try_wait().unwrap().is_none() {
                        return (service, jb, jg, aborts);
                    }
                    break;
                }
                assert!(Instant::now() < deadline, "jobs not done: {jb} {jg}");
            }
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
        assert!(aborts <= 5, "the service keeps dying: {aborts} aborts");
    }
}

async fn a_job_that_aborts_the_process_fails_after_three_attempts_and_the_next_job_runs(
    tdb: TestDb,
) {
    let db = std::path::PathBuf::from(&tdb.url);
    let args = ["--workers", "1", "--lease-s", "1"];
    let env = [("MAGCAL_TEST_ABORT_SENSOR", "bad")];
    let data = dataset(200, 10.0, 11);

    // Set up with a service that runs no jobs yet: the jobs are queued by the first start of
    // the supervised loop below.
    let setup = Service::spawn(&db, &["--workers", "1"], &[]);
    let client = support::client_with(setup.token.as_deref().unwrap());
    setup_sensor(&client, &setup.api, "sat", "bad", &data).await;
    setup_sensor(&client, &setup.api, "sat", "good", &data).await;
    setup.terminate(Duration::from_secs(30)).expect("exits");
    // Queue the jobs directly, so that no service claims them before the loop starts.
    let (bad, good) = &queue_in_order(&db, &[("sat", "bad", &data), ("sat", "good", &data)]).await;

    let (service, done_bad, done_good, aborts) =
        supervise(|| Service::spawn(&db, &args, &env), &client, bad, good).await;
    assert_eq!(aborts, 3, "the job aborted the process once per attempt");
    assert_eq!(done_bad["status"], "failed", "{done_bad}");
    assert_eq!(done_bad["attempts"], 3, "{done_bad}");
    let reason = done_bad["error"].as_str().unwrap();
    assert!(
        reason.starts_with(
            "the job stopped its worker 3 times (last: the lease of service instance "
        ) && reason.contains("during stage \"computing the reference field\")"),
        "{reason}"
    );
    assert_eq!(done_good["status"], "succeeded", "{done_good}");
    assert_eq!(done_good["attempts"], 1, "{done_good}");
    service.kill();
}

async fn a_panicking_job_fails_with_a_reason_and_the_worker_goes_on(tdb: TestDb) {
    let db = std::path::PathBuf::from(&tdb.url);
    let mut service = Service::spawn(
        &db,
        &["--workers", "1"],
        &[("MAGCAL_TEST_PANIC_SENSOR", "bad")],
    );
    let client = support::client_with(service.token.as_deref().unwrap());
    let data = dataset(200, 10.0, 13);
    setup_sensor(&client, &service.api, "sat", "bad", &data).await;
    setup_sensor(&client, &service.api, "sat", "good", &data).await;
    let bad = submit_job(&client, &service.api, "sat", "bad", &data).await;
    let good = submit_job(&client, &service.api, "sat", "good", &data).await;
    let jb = wait_job(&client, &service.api, &bad, Duration::from_secs(60)).await;
    let jg = wait_job(&client, &service.api, &good, Duration::from_secs(60)).await;
    assert_eq!(jb["status"], "failed", "{jb}");
    let reason = jb["error"].as_str().unwrap();
    assert!(
        reason.starts_with("internal error: the job panicked: ")
            && reason.contains("MAGCAL_TEST_PANIC_SENSOR"),
        "{reason}"
    );
    assert_eq!(jb["attempts"], 1, "{jb}");
    assert_eq!(jg["status"], "succeeded", "{jg}");
    assert!(service.child.try_wait().unwrap().is_none(), "still serving");
    service.kill();
}

async fn a_window_over_the_sample_cap_fails_naming_the_count_and_the_limit(tdb: TestDb) {
    let db = std::path::PathBuf::from(&tdb.url);
    let service = Service::spawn(&db, &["--workers", "1", "--max-job-samples", "100"], &[]);
    let client = support::client_with(service.token.as_deref().unwrap());
    let data = dataset(150, 10.0, 17);
    setup_sensor(&client, &service.api, "sat", "mag", &data).await;
    let over = submit_job(&client, &service.api, "sat", "mag", &data).await;
    let j = wait_job(&client, &service.api, &over, Duration::from_secs(60)).await;
    assert_eq!(j["status"], "failed", "{j}");
    let reason = j["error"].as_str().unwrap();
    assert!(
        reason.starts_with("too many samples: 150 in the window ")
            && reason.contains("more than the limit of 100 per job (serve --max-job-samples)"),
        "{reason}"
    );
    // A window of exactly the limit (the first 100 samples, 10 s apart) runs.
    let end = data.first.checked_add_ns(100 * 10_000_000_000).unwrap();
    let (s, at_limit) = support::service_process::post(
        &client,
        &format!("{}/jobs", service.api),
        &serde_json::json!({"satellite": "sat", "sensor": "mag", "start": data.first.to_rfc3339(), "end": end.to_rfc3339()}),
    )
    .await;
    assert_eq!(s, 202, "{at_limit}");
    let id = at_limit["id"].as_str().unwrap();
    let j = wait_job(&client, &service.api, id, Duration::from_secs(60)).await;
    assert_eq!(j["status"], "succeeded", "{j}");
    service.kill();
}

async fn sigterm_releases_a_job_in_a_long_stage_at_once_without_counting_an_attempt(tdb: TestDb) {
    let db = std::path::PathBuf::from(&tdb.url);
    let service = Service::spawn(
        &db,
        &["--workers", "1"],
        &[("MAGCAL_TEST_STAGE_DELAY_MS", "60000")],
    );
    let client = support::client_with(service.token.as_deref().unwrap());
    let data = dataset(200, 10.0, 19);
    setup_sensor(&client, &service.api, "sat", "mag", &data).await;
    let id = submit_job(&client, &service.api, "sat", "mag", &data).await;
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        let j = get(&client, &format!("{}/jobs/{id}", service.api)).await;
        if j["stage"] == "computing the reference field" {
            break;
        }
        assert!(
            Instant::now() < deadline,
            "job never reached the long stage: {j}"
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    // The stage sleeps 60 s; the service must not wait for it.
    let took = service.terminate(Duration::from_secs(30));
    assert!(
        took.is_some(),
        "the service did not exit within 30 s of SIGTERM"
    );
    let job = &stored_jobs(&db).await[&id];
    assert_eq!(job.status, JobStatus::Queued, "{job:?}");
    assert_eq!(job.attempts, 0, "a release is not an attempt: {job:?}");
    assert_eq!(job.stage.as_deref(), Some("released at shutdown"));

    let service = Service::spawn(&db, &["--workers", "1"], &[]);
    let j = wait_job(&client, &service.api, &id, Duration::from_secs(60)).await;
    assert_eq!(j["status"], "succeeded", "{j}");
    assert_eq!(j["attempts"], 1, "{j}");
    service.kill();
}

/// The address space (`VmSize`) of process `pid`, KiB.
fn vm_size_kib(pid: u32) -> u64 {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap();
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmSize:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
        .expect("VmSize in /proc/PID/status")
}

/// `magcal` under `ulimit -v limit_kib` (an address-space limit, as a container memory limit
/// is to a process that allocates), with glibc's malloc kept to two arenas so that the idle
/// address space does not depend on how many threads happened to allocate, and the binary's
/// own allocator (mimalloc) reserving its address space 8 MiB at a time instead of 1 GiB up
/// front (so that the address space follows what is allocated).
fn limited_magcal(limit_kib: u64) -> std::process::Command {
    let mut command = std::process::Command::new("sh");
    command
        .arg("-c")
        .arg(format!("ulimit -v {limit_kib} && exec \"$0\" \"$@\""))
        .arg(env!("CARGO_BIN_EXE_magcal"))
        .env("MALLOC_ARENA_MAX", "2")
        .env("MIMALLOC_ARENA_RESERVE", "8MiB");
    command
}

async fn a_job_that_runs_out_of_memory_fails_after_three_attempts_and_the_next_job_runs(
    tdb: TestDb,
) {
    // No fault injection: a 10^6-sample window under an address-space limit that the service
    // and a small job fit in, and the big job does not. The allocation failure aborts the
    // process, as it did in the report of the defect.
    let db = std::path::PathBuf::from(&tdb.url);
    let big = dataset(1_000_000, 0.1, 12);
    let small = dataset(200, 10.0, 13);

    let setup = Service::spawn(&db, &["--workers", "1"], &[]);
    let client = support::client_with(setup.token.as_deref().unwrap());
    setup_sensor(&client, &setup.api, "sat-big", "bad", &big).await;
    setup_sensor(&client, &setup.api, "sat-small", "good", &small).await;
    setup.terminate(Duration::from_secs(30)).expect("exits");

    // The idle address space of the service under the same settings, and a limit 64 MiB
    // above it: the big job holds about 40 bytes per sample of the window (and the
    // calibration's sums), 10⁶ samples; a small job needs far less.
    let probe = Service::spawn_command(
        limited_magcal(64 * 1024 * 1024),
        &db,
        &["--workers", "1"],
        &[],
    );
    let idle_kib = vm_size_kib(probe.pid());
    probe.terminate(Duration::from_secs(30)).expect("exits");
    let limit_kib = idle_kib + 64 * 1024;
    eprintln!("idle address space {idle_kib} KiB; limit {limit_kib} KiB");

    let (bad, good) = &queue_in_order(
        &db,
        &[("sat-big", "bad", &big), ("sat-small", "good", &small)],
    )
    .await;

    let args = ["--workers", "1", "--lease-s", "1"];
    let (service, done_bad, done_good, aborts) = supervise(
        || Service::spawn_command(limited_magcal(limit_kib), &db, &args, &[]),
        &client,
        bad,
        good,
    )
    .await;
    // The allocation fails where the memory runs out: usually on the job's own path (an
    // abort, then the next attempt), sometimes inside SQLite's worker thread, which sqlx turns
    // into an error of that attempt. Either way the job ends failed with a reason, after at most
    // three attempts, and the queue goes on.
    assert_eq!(done_bad["status"], "failed", "{done_bad}");
    let reason = done_bad["error"].as_str().unwrap();
    if aborts == 3 {
        assert_eq!(done_bad["attempts"], 3, "{done_bad}");
        assert!(
            reason.starts_with(
                "the job stopped its worker 3 times (last: the lease of service instance "
            ),
            "{reason}"
        );
    } else {
        assert!(aborts < 3, "{aborts} aborts: {done_bad}");
        assert_eq!(done_bad["attempts"], aborts + 1, "{done_bad}");
        assert!(
            reason.contains("crashed background worker") || reason.contains("out of memory"),
            "{reason}"
        );
    }
    assert_eq!(done_good["status"], "succeeded", "{done_good}");
    assert_eq!(done_good["attempts"], 1, "{done_good}");
    service.kill();
}

crate::on_both_backends!(
    two_services_on_one_file_run_each_job_once_and_take_over_a_killed_ones_jobs,
    a_job_that_aborts_the_process_fails_after_three_attempts_and_the_next_job_runs,
    a_panicking_job_fails_with_a_reason_and_the_worker_goes_on,
    a_window_over_the_sample_cap_fails_naming_the_count_and_the_limit,
    sigterm_releases_a_job_in_a_long_stage_at_once_without_counting_an_attempt,
    a_job_that_runs_out_of_memory_fails_after_three_attempts_and_the_next_job_runs,
);
