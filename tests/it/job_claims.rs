//! The store's job claims: a lease is taken back only once it expired and never from the
//! caller's own instance; a worker whose job was taken over changes nothing; attempts run out
//! into a failure with the reason; a release and a transient requeue do not count.

use crate::support::db::TestDb;
use std::time::Duration;

use magcal::store::{Claim, JobStatus, NewCalibration, NewJob, Store, StoredVersion};
use magcal::time::Epoch;

async fn store_with_job(dir: TestDb) -> (TestDb, Store, String, i64) {
    let store = dir.open().await;
    store.insert_satellite("sat", "sat").await.unwrap();
    let sensor = store.insert_sensor("sat", "mag", Some(5.0)).await.unwrap();
    let job = store
        .insert_job(&NewJob {
            sensor_key: sensor.key,
            start: Epoch::from_unix_ns(0),
            end: Epoch::from_unix_ns(1_000_000_000),
            method: "consistent".into(),
            fit: "symmetric".into(),
            model: None,
            tle_max_age_days: None,
            time_shift: false,
        })
        .await
        .unwrap();
    (dir, store, job.id, sensor.key)
}

fn calibration(sensor_key: i64) -> NewCalibration {
    // Any well-formed stored document will do: the one of the store-v0 fixture's version 1.
    let body: StoredVersion =
        serde_json::from_str(include_str!("../data/store-v0/v1.json")).unwrap();
    NewCalibration {
        sensor_key,
        start: Epoch::from_unix_ns(0),
        end: Epoch::from_unix_ns(1_000_000_000),
        body,
        residuals: None,
        axis_residuals: None,
    }
}

const SHORT: Duration = Duration::from_millis(200);
const LONG: Duration = Duration::from_secs(60);

async fn a_live_lease_is_kept_and_an_expired_one_is_taken_over_with_the_stale_worker_locked_out(
    db: TestDb,
) {
    let (_dir, store, id, key) = store_with_job(db).await;
    let (job, a) = store.claim_job("a", LONG).await.unwrap().unwrap();
    assert_eq!(
        (job.id.as_str(), job.attempts, job.claims),
        (id.as_str(), 1, 1)
    );
    assert_eq!(job.claimed_by.as_deref(), Some("a"));
    assert!(store.claim_job("b", SHORT).await.unwrap().is_none());

    // Live: B's sweep leaves it; A's own sweep never takes A's jobs, even expired.
    assert_eq!(store.expire_leases("b", 3).await.unwrap().requeued.len(), 0);
    assert!(
        store
            .renew_lease(&a, Duration::from_millis(1))
            .await
            .unwrap()
    );
    tokio::time::sleep(SHORT).await;
    assert_eq!(store.expire_leases("a", 3).await.unwrap().requeued.len(), 0);

    // Expired: B takes it back and claims it.
    let sweep = store.expire_leases("b", 3).await.unwrap();
    assert_eq!(sweep.requeued.len(), 1, "{sweep:?}");
    assert!(sweep.requeued[0].1.contains("service instance a expired"));
    let (job, b) = store.claim_job("b", LONG).await.unwrap().unwrap();
    assert_eq!((job.attempts, job.claims), (2, 2));

    // A, stale, can change nothing.
    assert!(!store.renew_lease(&a, SHORT).await.unwrap());
    assert!(!store.set_job_progress(&a, 0.5, "stale").await.unwrap());
    assert!(!store.fail_job(&a, "stale").await.unwrap());
    assert!(!store.release_job(&a).await.unwrap());
    assert!(store.complete_job(&a, &calibration(key)).await.is_err());
    // The same instance with an old claim number is stale too.
    let old = Claim {
        instance: "b".into(),
        seq: 1,
        ..b.clone()
    };
    assert!(!store.set_job_progress(&old, 0.5, "stale").await.unwrap());

    let job = store.job(&id).await.unwrap();
    assert_eq!(job.status, JobStatus::Running);
    assert_eq!(job.claimed_by.as_deref(), Some("b"));
    assert_eq!(store.complete_job(&b, &calibration(key)).await.unwrap(), 1);
    let job = store.job(&id).await.unwrap();
    assert_eq!((job.status, job.attempts), (JobStatus::Succeeded, 2));
}

async fn attempts_run_out_into_a_failure_but_releases_and_retries_do_not_count(db: TestDb) {
    let (_dir, store, id, _) = store_with_job(db).await;
    // A release at shutdown and a transient requeue: no attempt counted.
    let (_, c) = store.claim_job("a", SHORT).await.unwrap().unwrap();
    assert!(store.release_job(&c).await.unwrap());
    let (_, c) = store.claim_job("a", SHORT).await.unwrap().unwrap();
    let second = Duration::from_secs(1);
    let backoff = store
        .retry_job_later(&c, "database is locked", second, Duration::from_secs(5))
        .await
        .unwrap();
    assert_eq!(backoff, Some(second));
    let job = store.job(&id).await.unwrap();
    assert_eq!(
        (job.status, job.attempts, job.claims),
        (JobStatus::Queued, 0, 2)
    );
    assert!(
        store.claim_job("a", SHORT).await.unwrap().is_none(),
        "held back"
    );
    assert!(job.stage.unwrap().contains("database is locked"));
    tokio::time::sleep(second + Duration::from_millis(50)).await;

    // Three claims whose lease expires: requeued twice, then failed.
    for attempt in 1..=3 {
        let (job, _) = store.claim_job("dead", SHORT).await.unwrap().unwrap();
        assert_eq!(job.attempts, attempt);
        store
            .set_job_progress(
                &Claim {
                    job_id: id.clone(),
                    instance: "dead".into(),
                    seq: job.claims,
                },
                0.3,
                "computing the reference field",
            )
            .await
            .unwrap();
        tokio::time::sleep(SHORT + Duration::from_millis(50)).await;
        let sweep = store.expire_leases("live", 3).await.unwrap();
        if attempt < 3 {
            assert_eq!(
                (sweep.requeued.len(), sweep.failed.len()),
                (1, 0),
                "{sweep:?}"
            );
        } else {
            assert_eq!(
                (sweep.requeued.len(), sweep.failed.len()),
                (0, 1),
                "{sweep:?}"
            );
        }
    }
    let job = store.job(&id).await.unwrap();
    assert_eq!(job.status, JobStatus::Failed);
    let reason = job.error.unwrap();
    assert!(
        reason.starts_with(
            "the job stopped its worker 3 times (last: the lease of service instance dead expired at "
        ) && reason.ends_with("during stage \"computing the reference field\")"),
        "{reason}"
    );
}

crate::on_both_backends!(
    a_live_lease_is_kept_and_an_expired_one_is_taken_over_with_the_stale_worker_locked_out,
    attempts_run_out_into_a_failure_but_releases_and_retries_do_not_count,
);
