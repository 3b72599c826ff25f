//! The worker loop around the [`pipeline`](super::pipeline): claim a job under a lease, keep
//! the lease alive with a heartbeat of its own, run the pipeline with its panics caught, and
//! record the outcome, retrying while the database cannot take it. Also the sweep that takes
//! back the jobs of instances whose lease expired.
//!
//! Outcomes:
//! - success: stored by the pipeline (the version and the job's success, one transaction);
//! - failure (bad data, a limit, a panic, a permanent database error): `failed` with a reason;
//! - a transient database error (busy, full, I/O): queued again after a growing backoff,
//!   without counting an attempt;
//! - shutdown: the pipeline is dropped at once (a blocking stage finishes in the background,
//!   its result unused) and the job is released to the queue, without counting an attempt;
//! - the claim is no longer held (cancelled, or taken over after the lease expired): the
//!   pipeline is dropped and nothing is written.

use std::any::Any;
use std::panic::AssertUnwindSafe;
use std::sync::Arc;
use std::time::{Duration, Instant};

use futures_util::FutureExt;
use tokio_util::sync::CancellationToken;
use tracing::Instrument;

use super::pipeline::{self, JobContext, Stop};
use super::{JobQueue, WorkerConfig};
use crate::metrics::Metrics;
use crate::store::{Claim, Job, JobStatus, Store, StoreError};

/// What a worker shares with the others of its pool.
pub(crate) struct WorkerShared {
    pub store: Store,
    pub queue: JobQueue,
    pub config: WorkerConfig,
    pub metrics: Arc<Metrics>,
    /// This service instance (a new id at every process start).
    pub instance: String,
    /// Cancelled when the service shuts down.
    pub stop: CancellationToken,
}

/// Whether a database error is worth retrying: busy or locked, disk full, an I/O error, no
/// connection available in time.
pub(crate) fn is_transient(e: &StoreError) -> bool {
    // SQLite primary result codes (the low byte of the extended code).
    const BUSY: i64 = 5;
    const LOCKED: i64 = 6;
    const IOERR: i64 = 10;
    const FULL: i64 = 13;
    const CANTOPEN: i64 = 14;
    if e.is_connection_lost() || e.is_retryable_conflict() {
        return true;
    }
    match e {
        StoreError::Database(sqlx::Error::Database(db))
            if db
                .try_downcast_ref::<sqlx::postgres::PgDatabaseError>()
                .is_none() =>
        {
            db.code()
                .and_then(|c| c.parse::<i64>().ok())
                .is_some_and(|code| matches!(code & 0xff, BUSY | LOCKED | IOERR | FULL | CANTOPEN))
        }
        StoreError::Database(sqlx::Error::Io(_) | sqlx::Error::PoolTimedOut) => true,
        _ => false,
    }
}

/// The text of a panic's payload.
pub(crate) fn panic_message(payload: &(dyn Any + Send)) -> String {
    if let Some(s) = payload.downcast_ref::<&str>() {
        (*s).to_string()
    } else if let Some(s) = payload.downcast_ref::<String>() {
        s.clone()
    } else {
        "a panic without a message".to_string()
    }
}

/// One worker: claims and runs jobs until the service stops.
pub(crate) async fn worker(n: usize, shared: Arc<WorkerShared>) {
    tracing::debug!(worker = n, "worker started");
    let poll = shared.config.poll_interval;
    while !shared.stop.is_cancelled() {
        match shared
            .store
            .claim_job(&shared.instance, shared.config.lease)
            .await
        {
            Ok(Some((job, claim))) => {
                let span = tracing::info_span!("job", id = %job.id, worker = n, claim = claim.seq);
                run_claimed(&shared, &job, &claim).instrument(span).await;
            }
            Ok(None) => {
                tokio::select! {
                    _ = shared.queue.notified() => {}
                    _ = shared.stop.cancelled() => {}
                    _ = tokio::time::sleep(poll) => {}
                }
            }
            Err(e) => {
                tracing::error!(worker = n, error = %e, "cannot claim a job");
                tokio::select! {
                    _ = shared.stop.cancelled() => {}
                    _ = tokio::time::sleep(poll) => {}
                }
            }
        }
    }
    tracing::debug!(worker = n, "worker stopped");
}

/// How a claimed job ended, before it is recorded.
enum Outcome {
    Succeeded(i64),
    Failed(String),
    Retry(String),
    Release,
    Lost,
}

async fn run_claimed(shared: &WorkerShared, job: &Job, claim: &Claim) {
    let started = Instant::now();
    let lost = CancellationToken::new();
    // The heartbeat is its own task: it renews the lease also while a stage blocks for long,
    // and notices a cancellation or a takeover.
    let heartbeat = tokio::spawn(heartbeat(
        shared.store.clone(),
        claim.clone(),
        shared.config.lease,
        lost.clone(),
    ));
    let _stop_heartbeat = AbortOnDrop(heartbeat);
    let ctx = JobContext {
        store: &shared.store,
        claim,
        config: &shared.config,
    };
    let run = AssertUnwindSafe(pipeline::run(&ctx, job)).catch_unwind();
    let outcome = tokio::select! {
        biased;
        result = run => match result {
            Ok(Ok(version)) => Outcome::Succeeded(version),
            Ok(Err(Stop::Failed(reason))) => Outcome::Failed(reason),
            Ok(Err(Stop::Lost)) => Outcome::Lost,
            Ok(Err(Stop::Store(e))) if is_transient(&e) => Outcome::Retry(e.to_string()),
            Ok(Err(Stop::Store(e))) => {
                tracing::error!(error = %e, "job failed on a database error");
                Outcome::Failed(format!("internal error: {e}"))
            }
            Err(payload) => Outcome::Failed(format!(
                "internal error: the job panicked: {}",
                panic_message(payload.as_ref())
            )),
        },
        _ = lost.cancelled() => Outcome::Lost,
        _ = shared.stop.cancelled() => Outcome::Release,
    };
    let label = match &outcome {
        Outcome::Succeeded(_) => "succeeded",
        Outcome::Failed(_) => "failed",
        Outcome::Retry(_) => "retried",
        Outcome::Release => "released",
        Outcome::Lost => "lost",
    };
    shared
        .metrics
        .observe_job(label, started.elapsed().as_secs_f64());
    match &outcome {
        Outcome::Succeeded(version) => {
            let seconds = started.elapsed().as_secs_f64();
            tracing::info!(version, seconds, "job succeeded");
        }
        Outcome::Failed(reason) => tracing::info!(%reason, "job failed"),
        Outcome::Retry(reason) => tracing::warn!(%reason, "job requeued after a database error"),
        Outcome::Release => tracing::info!("job released at shutdown"),
        Outcome::Lost => match shared.store.job(&job.id).await {
            Ok(j) if j.status == JobStatus::Cancelled => tracing::info!("job cancelled"),
            Ok(j) => tracing::warn!(
                status = %j.status,
                holder = j.claimed_by.as_deref().unwrap_or("nobody"),
                "job taken over by another service instance after its lease expired; this run is dropped"
            ),
            Err(e) => tracing::warn!(error = %e, "job no longer held"),
        },
    }
    record(shared, claim, &outcome).await;
}

/// Records an outcome, retrying with a growing pause until the database takes it (a job is
/// never left `running` because its failure could not be written); gives up only when the
/// claim is no longer held.
async fn record(shared: &WorkerShared, claim: &Claim, outcome: &Outcome) {
    let config = &shared.config;
    let mut pause = config.retry_backoff;
    loop {
        let written = match outcome {
            Outcome::Succeeded(_) | Outcome::Lost => return,
            Outcome::Failed(reason) => shared.store.fail_job(claim, reason).await,
            Outcome::Release => shared.store.release_job(claim).await,
            Outcome::Retry(reason) => shared
                .store
                .retry_job_later(
                    claim,
                    reason,
                    config.retry_backoff,
                    config.retry_backoff_max,
                )
                .await
                .map(|backoff| backoff.is_some()),
        };
        match written {
            Ok(true) => {
                if matches!(outcome, Outcome::Release | Outcome::Retry(_)) {
                    shared.queue.wake();
                }
                return;
            }
            Ok(false) => {
                tracing::warn!(
                    "job no longer held (cancelled or taken over): outcome not recorded"
                );
                return;
            }
            Err(e) => {
                tracing::error!(error = %e, retry_in_s = pause.as_secs_f64(), "cannot record the job outcome yet");
                tokio::time::sleep(pause).await;
                pause = (pause * 2).min(config.retry_backoff_max);
            }
        }
    }
}

/// Renews the lease every quarter lease until the claim is no longer held (then cancels
/// `lost`). A failed renewal is logged and tried again at the next beat.
async fn heartbeat(store: Store, claim: Claim, lease: Duration, lost: CancellationToken) {
    let beat = (lease / 4).max(Duration::from_millis(20));
    loop {
        tokio::time::sleep(beat).await;
        match store.renew_lease(&claim, lease).await {
            Ok(true) => {}
            Ok(false) => {
                lost.cancel();
                return;
            }
            Err(e) => tracing::warn!(error = %e, "cannot renew the job's lease"),
        }
    }
}

/// The lease sweep: at start-up and every half lease, takes back the jobs of other instances
/// whose lease expired (queued again, or failed after `max_attempts`).
pub(crate) async fn sweeper(shared: Arc<WorkerShared>) {
    let every = (shared.config.lease / 2).max(Duration::from_millis(20));
    loop {
        match shared
            .store
            .expire_leases(&shared.instance, shared.config.max_attempts)
            .await
        {
            Ok(sweep) => {
                for (job, reason) in &sweep.requeued {
                    tracing::warn!(job = %job, %reason, "job queued again");
                }
                for (job, reason) in &sweep.failed {
                    tracing::warn!(job = %job, %reason, "job failed");
                }
                if !sweep.requeued.is_empty() {
                    shared.queue.wake();
                }
            }
            Err(e) => tracing::warn!(error = %e, "cannot sweep expired job leases"),
        }
        tokio::select! {
            _ = shared.stop.cancelled() => return,
            _ = tokio::time::sleep(every) => {}
        }
    }
}

/// Aborts a task when dropped.
struct AbortOnDrop(tokio::task::JoinHandle<()>);

impl Drop for AbortOnDrop {
    fn drop(&mut self) {
        self.0.abort();
    }
}
