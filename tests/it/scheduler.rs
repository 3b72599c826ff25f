//! The recalibration scheduler against a manual clock (no real waiting) and a real SQLite file:
//! one job per due time with the right window, no duplicate across a restart or between two
//! schedulers on the same file, missed due times, skipped runs with their reasons, minimum
//! sample counts, deletion, and the wake-up on a new schedule.

use crate::support::db::TestDb;
use std::time::Duration;

use magcal::jobs::scheduler::MISSED_REASON;
use magcal::jobs::{
    Clock, JobQueue, ManualClock, PassReport, Scheduler, SchedulerConfig, SchedulerWake,
};
use magcal::store::{
    Job, NewSchedule, RunOutcome, RunStatus, Schedule, ScheduleRun, Store, StoreError,
};
use magcal::telemetry::TelemetrySample;
use magcal::time::Epoch;
use tokio::sync::watch;

fn t(s: &str) -> Epoch {
    Epoch::parse_rfc3339(s).unwrap()
}

/// `2026-06-01T{hh:mm:ss}Z`.
fn at(hms: &str) -> Epoch {
    t(&format!("2026-06-01T{hms}Z"))
}

async fn open(db: &TestDb) -> Store {
    db.open().await
}

/// A satellite and a sensor; returns the sensor key.
async fn sensor(store: &Store) -> i64 {
    store.insert_satellite("sat-1", "Sat 1").await.unwrap();
    store
        .insert_sensor("sat-1", "mag-1", Some(5.0))
        .await
        .unwrap()
        .key
}

/// One sample every `step_s` seconds from `from` (inclusive) to `to` (exclusive).
async fn telemetry(store: &Store, key: i64, from: Epoch, to: Epoch, step_s: i64) {
    let mut samples = Vec::new();
    let mut time = from;
    while time < to {
        samples.push(TelemetrySample {
            time,
            b_nt: [20_000.0, -5_000.0, 30_000.0],
        });
        time = time.checked_add_ns(step_s * 1_000_000_000).unwrap();
    }
    store.insert_telemetry(key, &samples).await.unwrap();
}

async fn schedule(
    store: &Store,
    key: i64,
    cron: &str,
    min_samples: Option<i64>,
    created: Epoch,
) -> Schedule {
    store
        .insert_schedule(
            &NewSchedule {
                sensor_key: key,
                cron: cron.into(),
                window_s: 3600,
                method: "consistent".into(),
                fit: "symmetric".into(),
                min_samples,
                model: None,
                tle_max_age_days: None,
                time_shift: false,
            },
            created,
        )
        .await
        .unwrap()
}

fn scheduler(store: &Store, clock: &ManualClock, wake: &SchedulerWake) -> Scheduler<ManualClock> {
    Scheduler::new(
        store.clone(),
        JobQueue::new(),
        clock.clone(),
        wake.clone(),
        SchedulerConfig::default(),
    )
}

/// The runs of a schedule, oldest first.
async fn runs(store: &Store, id: &str) -> Vec<ScheduleRun> {
    let mut r = store.schedule_runs(id, 10_000).await.unwrap();
    r.reverse();
    r
}

/// All jobs, oldest window first.
async fn jobs(store: &Store) -> Vec<Job> {
    let mut j = store.jobs(None, 10_000).await.unwrap();
    j.sort_by_key(|j| (j.start, j.end));
    j
}

/// Waits (real time, at most 20 s) for a completed pass that read the clock at `t` or later.
async fn pass_at(rx: &mut watch::Receiver<Option<PassReport>>, t: Epoch) -> PassReport {
    let seen = tokio::time::timeout(
        Duration::from_secs(20),
        rx.wait_for(|p| p.as_ref().is_some_and(|p| p.at >= t)),
    )
    .await
    .unwrap_or_else(|_| panic!("no scheduler pass at {t}"))
    .unwrap();
    seen.clone().unwrap()
}

async fn each_due_time_queues_exactly_one_job_for_its_window(db: TestDb) {
    let store = open(&db).await;
    let key = sensor(&store).await;
    telemetry(&store, key, at("00:00:00"), at("07:00:00"), 60).await;
    let clock = ManualClock::new(at("00:00:30"));
    let s = schedule(&store, key, "0 * * * *", None, clock.now()).await;
    let wake = SchedulerWake::new();
    let handle = scheduler(&store, &clock, &wake).start();
    let mut passes = handle.passes();

    let first = pass_at(&mut passes, at("00:00:30")).await;
    assert_eq!(first.enqueued, 0);
    assert_eq!(first.next_due, Some(at("01:00:00")));
    // One second before the due time: nothing.
    clock.set(at("00:59:59"));
    let before = pass_at(&mut passes, at("00:59:59")).await;
    assert_eq!((before.enqueued, before.skipped), (0, 0));
    assert!(runs(&store, &s.id).await.is_empty());

    for hour in 1..=6 {
        let due = at(&format!("{hour:02}:00:00"));
        clock.set(due);
        let report = pass_at(&mut passes, due).await;
        assert_eq!(
            (
                report.enqueued,
                report.skipped,
                report.missed,
                report.errors
            ),
            (1, 0, 0, 0),
            "{report:?}"
        );
        assert_eq!(report.next_due, due.checked_add_ns(3_600_000_000_000));
    }
    // Later in the hour, and a wake-up at the same instant: nothing more.
    clock.set(at("06:30:00"));
    assert_eq!(pass_at(&mut passes, at("06:30:00")).await.enqueued, 0);
    passes.mark_unchanged();
    wake.wake();
    tokio::time::timeout(Duration::from_secs(20), passes.changed())
        .await
        .unwrap()
        .unwrap();
    assert_eq!(passes.borrow().as_ref().unwrap().enqueued, 0);
    handle.shutdown(Duration::from_secs(10)).await;

    let runs = runs(&store, &s.id).await;
    let jobs = jobs(&store).await;
    assert_eq!(runs.len(), 6);
    assert_eq!(jobs.len(), 6);
    for (k, (run, job)) in runs.iter().zip(&jobs).enumerate() {
        let due = at(&format!("{:02}:00:00", k + 1));
        assert_eq!(run.due, due);
        assert_eq!(run.status, RunStatus::Enqueued);
        assert_eq!(run.job_id.as_deref(), Some(job.id.as_str()));
        assert_eq!(run.reason, None);
        assert_eq!((job.start, job.end), (at(&format!("{k:02}:00:00")), due));
        assert_eq!(
            (job.method.as_str(), job.fit.as_str()),
            ("consistent", "symmetric")
        );
        assert_eq!(job.sensor_key, key);
    }
    assert_eq!(
        store.schedule(&s.id).await.unwrap().last_due,
        Some(at("06:00:00"))
    );
}

async fn a_restart_at_the_same_instant_queues_nothing_twice(db: TestDb) {
    let clock = ManualClock::new(at("00:00:30"));
    let wake = SchedulerWake::new();
    let id = {
        let store = open(&db).await;
        let key = sensor(&store).await;
        telemetry(&store, key, at("00:00:00"), at("06:00:00"), 60).await;
        let s = schedule(&store, key, "0 * * * *", None, clock.now()).await;
        let first = scheduler(&store, &clock, &wake);
        for hms in ["01:00:00", "02:00:00", "03:00:00"] {
            clock.set(at(hms));
            assert_eq!(first.run_pass().await.unwrap().enqueued, 1);
        }
        drop(first);
        store.close().await;
        s.id
    };
    assert_eq!(clock.now(), at("03:00:00"));

    // Reopen the same file and start again with the clock where it was.
    let store = open(&db).await;
    assert_eq!(jobs(&store).await.len(), 3);
    let handle = scheduler(&store, &clock, &wake).start();
    let mut passes = handle.passes();
    let again = pass_at(&mut passes, at("03:00:00")).await;
    assert_eq!(
        (again.enqueued, again.skipped, again.missed, again.errors),
        (0, 0, 0, 0)
    );
    assert_eq!(runs(&store, &id).await.len(), 3);
    assert_eq!(jobs(&store).await.len(), 3);

    // The key itself refuses a second run of a recorded due time, whatever the caller thinks.
    let s = store.schedule(&id).await.unwrap();
    for hms in ["01:00:00", "03:00:00"] {
        assert_eq!(
            store
                .record_due_run(&s, at(hms), clock.now())
                .await
                .unwrap(),
            RunOutcome::AlreadyRecorded
        );
        assert_eq!(
            store
                .record_skipped_run(&id, at(hms), "test", clock.now())
                .await
                .unwrap(),
            RunOutcome::AlreadyRecorded
        );
    }
    assert_eq!(jobs(&store).await.len(), 3);

    // The next hour is queued once.
    clock.set(at("04:00:00"));
    assert_eq!(pass_at(&mut passes, at("04:00:00")).await.enqueued, 1);
    handle.shutdown(Duration::from_secs(10)).await;
    let jobs = jobs(&store).await;
    assert_eq!(jobs.len(), 4);
    assert_eq!(
        (jobs[3].start, jobs[3].end),
        (at("03:00:00"), at("04:00:00"))
    );
}

async fn two_schedulers_on_one_file_queue_a_due_time_once(db: TestDb) {
    let store_a = open(&db).await;
    let key = sensor(&store_a).await;
    telemetry(&store_a, key, at("00:00:00"), at("02:00:00"), 10).await;
    let clock = ManualClock::new(at("00:00:30"));
    let mut ids = Vec::new();
    for _ in 0..5 {
        ids.push(
            schedule(&store_a, key, "0 * * * *", None, clock.now())
                .await
                .id,
        );
    }
    let store_b = open(&db).await;
    let wake = SchedulerWake::new();
    let (a, b) = (
        scheduler(&store_a, &clock, &wake),
        scheduler(&store_b, &clock, &wake),
    );
    clock.set(at("01:00:00"));
    let (ra, rb) = tokio::join!(a.run_pass(), b.run_pass());
    let (ra, rb) = (ra.unwrap(), rb.unwrap());
    assert_eq!(ra.enqueued + rb.enqueued, 5, "{ra:?} {rb:?}");
    assert_eq!(jobs(&store_a).await.len(), 5);
    for id in &ids {
        assert_eq!(runs(&store_a, id).await.len(), 1);
    }
}

async fn three_schedulers_queue_each_of_50_due_times_exactly_once(db: TestDb) {
    let store = open(&db).await;
    let key = sensor(&store).await;
    telemetry(&store, key, at("00:00:00"), at("02:00:00"), 10).await;
    let clock = ManualClock::new(at("01:00:30"));
    let s = schedule(&store, key, "* * * * *", None, clock.now()).await;
    let wake = SchedulerWake::new();
    let stores = [store.clone(), open(&db).await, open(&db).await];
    let [a, b, c] = [0, 1, 2].map(|i| scheduler(&stores[i], &clock, &wake));
    for minute in 1..=50 {
        clock.set(at(&format!("01:{minute:02}:00")));
        let (ra, rb, rc) = tokio::join!(a.run_pass(), b.run_pass(), c.run_pass());
        let (ra, rb, rc) = (ra.unwrap(), rb.unwrap(), rc.unwrap());
        assert_eq!(
            ra.enqueued + rb.enqueued + rc.enqueued,
            1,
            "due time 01:{minute:02}: {ra:?} {rb:?} {rc:?}"
        );
    }
    let runs = runs(&store, &s.id).await;
    assert_eq!(runs.len(), 50);
    let mut due: Vec<Epoch> = runs.iter().map(|r| r.due).collect();
    due.dedup();
    assert_eq!(due.len(), 50, "one run per due time");
    let jobs = jobs(&store).await;
    assert_eq!(jobs.len(), 50, "one job per due time");
    let mut windows: Vec<(Epoch, Epoch)> = jobs.iter().map(|j| (j.start, j.end)).collect();
    windows.dedup();
    assert_eq!(windows.len(), 50);
}

async fn missed_due_times_are_skipped_and_only_the_latest_runs(db: TestDb) {
    let store = open(&db).await;
    let key = sensor(&store).await;
    telemetry(&store, key, at("00:00:00"), at("06:00:00"), 60).await;
    let clock = ManualClock::new(at("00:00:30"));
    let s = schedule(&store, key, "0 * * * *", None, clock.now()).await;
    let wake = SchedulerWake::new();
    let sched = scheduler(&store, &clock, &wake);
    assert_eq!(sched.run_pass().await.unwrap().enqueued, 0);
    // The service is down from 00:00:30 to 05:30.
    clock.set(at("05:30:00"));
    let report = sched.run_pass().await.unwrap();
    assert_eq!(
        (report.enqueued, report.skipped, report.missed),
        (1, 0, 4),
        "{report:?}"
    );
    assert_eq!(report.next_due, Some(at("06:00:00")));
    let runs = runs(&store, &s.id).await;
    let dues: Vec<Epoch> = runs.iter().map(|r| r.due).collect();
    assert_eq!(
        dues,
        ["01", "02", "03", "04", "05"].map(|h| at(&format!("{h}:00:00")))
    );
    for r in &runs[..4] {
        assert_eq!(r.status, RunStatus::Skipped);
        assert_eq!(r.reason.as_deref(), Some(MISSED_REASON));
        assert_eq!(r.job_id, None);
        assert_eq!(r.at, at("05:30:00"));
    }
    assert_eq!(runs[4].status, RunStatus::Enqueued);
    let jobs = jobs(&store).await;
    assert_eq!(jobs.len(), 1);
    assert_eq!(
        (jobs[0].start, jobs[0].end),
        (at("04:00:00"), at("05:00:00"))
    );
}

async fn a_window_without_telemetry_records_a_skipped_run_with_its_reason(db: TestDb) {
    let store = open(&db).await;
    let key = sensor(&store).await;
    // Telemetry until 02:00 only.
    telemetry(&store, key, at("00:00:00"), at("02:00:00"), 60).await;
    let clock = ManualClock::new(at("00:00:30"));
    let s = schedule(&store, key, "0 * * * *", None, clock.now()).await;
    let wake = SchedulerWake::new();
    let sched = scheduler(&store, &clock, &wake);
    let mut reports = Vec::new();
    for hms in ["01:00:00", "02:00:00", "03:00:00"] {
        clock.set(at(hms));
        reports.push(sched.run_pass().await.unwrap());
    }
    let counts: Vec<(usize, usize)> = reports.iter().map(|r| (r.enqueued, r.skipped)).collect();
    assert_eq!(counts, [(1, 0), (1, 0), (0, 1)]);
    let runs = runs(&store, &s.id).await;
    assert_eq!(runs.len(), 3);
    assert_eq!(runs[2].due, at("03:00:00"));
    assert_eq!(runs[2].status, RunStatus::Skipped);
    assert_eq!(runs[2].job_id, None);
    assert_eq!(
        runs[2].reason.as_deref(),
        Some("no telemetry in 2026-06-01T02:00:00Z to 2026-06-01T03:00:00Z")
    );
    assert_eq!(jobs(&store).await.len(), 2);
}

async fn min_samples_is_respected_and_the_window_end_is_exclusive(db: TestDb) {
    let store = open(&db).await;
    let key = sensor(&store).await;
    // 12 samples in [00:00, 01:00) and one exactly at 01:00 (outside that window).
    telemetry(&store, key, at("00:00:00"), at("01:00:01"), 300).await;
    assert_eq!(
        store
            .telemetry_count(key, at("00:00:00"), at("01:00:00"))
            .await
            .unwrap(),
        12
    );
    let clock = ManualClock::new(at("00:00:30"));
    let many = schedule(&store, key, "0 1 * * *", Some(100), clock.now()).await;
    let exact = schedule(&store, key, "0 1 * * *", Some(12), clock.now()).await;
    let one_more = schedule(&store, key, "0 1 * * *", Some(13), clock.now()).await;
    let wake = SchedulerWake::new();
    clock.set(at("01:00:00"));
    let report = scheduler(&store, &clock, &wake).run_pass().await.unwrap();
    assert_eq!((report.enqueued, report.skipped), (1, 2), "{report:?}");

    let reason = |r: &[ScheduleRun]| r[0].reason.clone();
    assert_eq!(
        reason(&runs(&store, &many.id).await).as_deref(),
        Some("only 12 samples in 2026-06-01T00:00:00Z to 2026-06-01T01:00:00Z, minimum 100")
    );
    assert_eq!(
        reason(&runs(&store, &one_more.id).await).as_deref(),
        Some("only 12 samples in 2026-06-01T00:00:00Z to 2026-06-01T01:00:00Z, minimum 13")
    );
    let exact_runs = runs(&store, &exact.id).await;
    assert_eq!(exact_runs[0].status, RunStatus::Enqueued);
    let jobs = jobs(&store).await;
    assert_eq!(jobs.len(), 1);
    assert_eq!(exact_runs[0].job_id.as_deref(), Some(jobs[0].id.as_str()));
}

async fn a_deleted_schedule_gets_no_more_runs(db: TestDb) {
    let store = open(&db).await;
    let key = sensor(&store).await;
    telemetry(&store, key, at("00:00:00"), at("03:00:00"), 60).await;
    let clock = ManualClock::new(at("00:00:30"));
    let kept = schedule(&store, key, "0 * * * *", None, clock.now()).await;
    let gone = schedule(&store, key, "0 * * * *", None, clock.now()).await;
    let wake = SchedulerWake::new();
    let sched = scheduler(&store, &clock, &wake);
    clock.set(at("01:00:00"));
    assert_eq!(sched.run_pass().await.unwrap().enqueued, 2);
    store
        .delete_schedule(&gone.id, at("01:30:00"))
        .await
        .unwrap();
    clock.set(at("02:00:00"));
    assert_eq!(sched.run_pass().await.unwrap().enqueued, 1);
    assert_eq!(runs(&store, &kept.id).await.len(), 2);
    // Its history stays; it is no longer listed, found or deletable.
    assert_eq!(runs(&store, &gone.id).await.len(), 1);
    assert!(matches!(
        store.schedule(&gone.id).await,
        Err(StoreError::NotFound(_))
    ));
    assert!(matches!(
        store.delete_schedule(&gone.id, at("02:00:00")).await,
        Err(StoreError::NotFound(_))
    ));
    let listed: Vec<String> = store
        .schedules()
        .await
        .unwrap()
        .into_iter()
        .map(|s| s.id)
        .collect();
    assert_eq!(listed, vec![kept.id]);
    let stale = Schedule {
        last_due: None,
        ..gone
    };
    assert_eq!(
        store
            .record_due_run(&stale, at("02:00:00"), at("02:00:00"))
            .await
            .unwrap(),
        RunOutcome::Deleted
    );
    assert_eq!(jobs(&store).await.len(), 3);
}

async fn a_new_schedule_wakes_the_sleeping_scheduler(db: TestDb) {
    let store = open(&db).await;
    let key = sensor(&store).await;
    let clock = ManualClock::new(at("00:00:30"));
    let wake = SchedulerWake::new();
    let handle = scheduler(&store, &clock, &wake).start();
    let mut passes = handle.passes();
    let first = pass_at(&mut passes, at("00:00:30")).await;
    assert_eq!(first.next_due, None);
    passes.mark_unchanged();
    // The clock does not move: only the wake-up can start another pass.
    schedule(&store, key, "15 0 * * *", None, clock.now()).await;
    wake.wake();
    tokio::time::timeout(Duration::from_secs(20), passes.changed())
        .await
        .expect("the scheduler did not wake up")
        .unwrap();
    assert_eq!(
        passes.borrow().as_ref().unwrap().next_due,
        Some(at("00:15:00"))
    );
    handle.shutdown(Duration::from_secs(10)).await;
}

crate::on_both_backends!(
    three_schedulers_queue_each_of_50_due_times_exactly_once,
    each_due_time_queues_exactly_one_job_for_its_window,
    a_restart_at_the_same_instant_queues_nothing_twice,
    two_schedulers_on_one_file_queue_a_due_time_once,
    missed_due_times_are_skipped_and_only_the_latest_runs,
    a_window_without_telemetry_records_a_skipped_run_with_its_reason,
    min_samples_is_respected_and_the_window_end_is_exclusive,
    a_deleted_schedule_gets_no_more_runs,
    a_new_schedule_wakes_the_sleeping_scheduler,
);
