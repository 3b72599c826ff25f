//! The recalibration scheduler: a task that turns the due times of every schedule into queued
//! jobs, each exactly once.
//!
//! A pass reads the clock once (`now`) and, for every schedule, takes the due times after the
//! schedule's latest run (or after its creation) up to and including `now`
//! ([`CronSchedule::due_between`]). The latest of them is recorded with
//! [`Store::record_due_run`]: a job for `[due − window, due)` when the window has enough
//! samples, otherwise a skipped run with the reason. Exactly once: the store's primary key
//! (schedule, due time) admits one run per due time, and the job is inserted in the same
//! transaction as its run, so neither a restart nor a second scheduler on the same file can
//! queue a due time twice.
//!
//! **Missed due times.** When a pass finds more than one due time of a schedule (the service
//! was down, or the scheduler could not run), only the latest is run; the earlier ones are
//! recorded as skipped with the reason [`MISSED_REASON`]. A calibration of a stale window is
//! rarely wanted, and a long outage must not flood the queue; the skipped runs still show
//! what was missed. At most [`MAX_CATCH_UP`] due times per schedule are recorded in one pass
//! (the latest ones); older missed ones are only logged.
//!
//! Between passes the task sleeps until the earliest next due time, at most
//! [`SchedulerConfig::max_sleep`], and wakes early when a schedule is created or deleted
//! ([`SchedulerWake`]) or the service shuts down.

use std::sync::Arc;
use std::time::Duration;

use tokio::sync::{Notify, watch};
use tokio::task::JoinHandle;

use super::JobQueue;
use super::clock::Clock;
use super::cron::CronSchedule;
use crate::store::{RunOutcome, Schedule, Store, StoreError};
use crate::time::Epoch;

/// The reason recorded for a due time that was missed and not run (only the latest missed
/// due time of a schedule is run).
pub const MISSED_REASON: &str = "missed while the service was down";

/// The most due times of one schedule that a pass records (the latest ones).
pub const MAX_CATCH_UP: usize = 1000;

/// Settings of the scheduler.
#[derive(Debug, Clone)]
pub struct SchedulerConfig {
    /// The longest sleep between passes (clock time), also when nothing is due.
    pub max_sleep: Duration,
    /// The sleep after a pass that met a database error.
    pub retry_after: Duration,
}

impl Default for SchedulerConfig {
    fn default() -> Self {
        Self {
            max_sleep: Duration::from_secs(60),
            retry_after: Duration::from_secs(5),
        }
    }
}

/// A handle to wake the scheduler when schedules change (created or deleted).
#[derive(Debug, Clone, Default)]
pub struct SchedulerWake {
    notify: Arc<Notify>,
}

impl SchedulerWake {
    /// A new handle.
    pub fn new() -> Self {
        Self::default()
    }

    /// Makes the scheduler run a pass now (a wake-up during a pass runs another one after it).
    pub fn wake(&self) {
        self.notify.notify_one();
    }
}

/// What one pass did.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PassReport {
    /// The clock reading the pass worked with.
    pub at: Epoch,
    /// Due times that queued a job.
    pub enqueued: usize,
    /// Due times skipped for lack of data.
    pub skipped: usize,
    /// Due times recorded as missed.
    pub missed: usize,
    /// Schedules whose handling failed (logged; retried after [`SchedulerConfig::retry_after`]).
    pub errors: usize,
    /// The earliest next due time of any schedule, if any.
    pub next_due: Option<Epoch>,
}

/// The scheduler, before it is started.
pub struct Scheduler<C: Clock> {
    store: Store,
    queue: JobQueue,
    clock: C,
    wake: SchedulerWake,
    config: SchedulerConfig,
}

impl<C: Clock> Scheduler<C> {
    /// A scheduler of the schedules in `store`, queuing into `queue`, reading `clock`, woken
    /// by `wake`.
    pub fn new(
        store: Store,
        queue: JobQueue,
        clock: C,
        wake: SchedulerWake,
        config: SchedulerConfig,
    ) -> Self {
        Self {
            store,
            queue,
            clock,
            wake,
            config,
        }
    }

    /// One pass at the clock's current reading (see the module documentation). Fails only
    /// when the schedules cannot be read; a failure of one schedule is logged and counted.
    pub async fn run_pass(&self) -> Result<PassReport, StoreError> {
        let now = self.clock.now();
        let mut report = PassReport {
            at: now,
            enqueued: 0,
            skipped: 0,
            missed: 0,
            errors: 0,
            next_due: None,
        };
        for schedule in self.store.schedules().await? {
            if let Err(e) = self.handle(&schedule, now, &mut report).await {
                report.errors += 1;
                tracing::error!(schedule = %schedule.id, error = %e, "cannot record the schedule's due time");
            }
        }
        if report.enqueued > 0 {
            self.queue.wake();
        }
        Ok(report)
    }

    async fn handle(
        &self,
        schedule: &Schedule,
        now: Epoch,
        report: &mut PassReport,
    ) -> Result<(), StoreError> {
        let cron: CronSchedule = match schedule.cron.parse() {
            Ok(c) => c,
            Err(e) => {
                tracing::error!(schedule = %schedule.id, error = %e, "stored cron expression does not parse; schedule not run");
                return Ok(());
            }
        };
        let after = schedule
            .last_due
            .map_or(schedule.created, |d| d.max(schedule.created));
        let (due, truncated) = cron.due_between(after, now, MAX_CATCH_UP);
        if truncated {
            tracing::warn!(schedule = %schedule.id, "more than {MAX_CATCH_UP} due times missed; only the latest are recorded");
        }
        if let Some((&latest, missed)) = due.split_last() {
            for &d in missed {
                match self
                    .store
                    .record_skipped_run(&schedule.id, d, MISSED_REASON, now)
                    .await?
                {
                    RunOutcome::Skipped { .. } => report.missed += 1,
                    RunOutcome::Deleted => return Ok(()),
                    RunOutcome::Enqueued { .. } | RunOutcome::AlreadyRecorded => {}
                }
            }
            if !missed.is_empty() {
                tracing::warn!(schedule = %schedule.id, missed = missed.len(), "due times missed while the service was down; running the latest");
            }
            match self.store.record_due_run(schedule, latest, now).await? {
                RunOutcome::Enqueued { job_id } => {
                    report.enqueued += 1;
                    tracing::info!(schedule = %schedule.id, due = %latest, job = %job_id, "scheduled job queued");
                }
                RunOutcome::Skipped { reason } => {
                    report.skipped += 1;
                    tracing::info!(schedule = %schedule.id, due = %latest, %reason, "scheduled run skipped");
                }
                RunOutcome::Deleted => return Ok(()),
                RunOutcome::AlreadyRecorded => {}
            }
        }
        match cron.next_after(now.max(after)) {
            Ok(next) => {
                report.next_due = Some(report.next_due.map_or(next, |n| n.min(next)));
            }
            Err(e) => {
                tracing::warn!(schedule = %schedule.id, error = %e, "schedule has no next due time")
            }
        }
        Ok(())
    }

    /// Starts the scheduler task on the current runtime.
    pub fn start(self) -> SchedulerHandle {
        let (stop_tx, stop_rx) = watch::channel(false);
        let (pass_tx, pass_rx) = watch::channel(None);
        let join = tokio::spawn(self.run(stop_rx, pass_tx));
        SchedulerHandle {
            stop: stop_tx,
            passes: pass_rx,
            join,
        }
    }

    async fn run(self, mut stop: watch::Receiver<bool>, passes: watch::Sender<Option<PassReport>>) {
        tracing::debug!("scheduler started");
        while !*stop.borrow() {
            let wake_at = match self.run_pass().await {
                Ok(report) => {
                    let pause = if report.errors > 0 {
                        self.config.retry_after
                    } else {
                        self.config.max_sleep
                    };
                    let cap = later(report.at, pause);
                    let at = report.next_due.map_or(cap, |n| n.min(cap));
                    passes.send_replace(Some(report));
                    at
                }
                Err(e) => {
                    tracing::error!(error = %e, "scheduler cannot read the schedules");
                    later(self.clock.now(), self.config.retry_after)
                }
            };
            tokio::select! {
                _ = self.clock.sleep_until(wake_at) => {}
                _ = self.wake.notify.notified() => {}
                _ = stop.wait_for(|s| *s) => break,
            }
        }
        tracing::debug!("scheduler stopped");
    }
}

/// The running scheduler task.
pub struct SchedulerHandle {
    stop: watch::Sender<bool>,
    passes: watch::Receiver<Option<PassReport>>,
    join: JoinHandle<()>,
}

impl SchedulerHandle {
    /// The report of the latest completed pass (`None` before the first), to watch for passes.
    pub fn passes(&self) -> watch::Receiver<Option<PassReport>> {
        self.passes.clone()
    }

    /// Stops the task, waiting up to `grace` for a pass in progress; after that the pass is
    /// abandoned (its open transaction rolls back; a due time is then recorded at the next
    /// start).
    pub async fn shutdown(self, grace: Duration) {
        self.stop.send_replace(true);
        let abort = self.join.abort_handle();
        if tokio::time::timeout(grace, self.join).await.is_err() {
            tracing::warn!(
                "scheduler pass still running after the shutdown grace period; abandoned"
            );
            abort.abort();
        }
    }
}

/// `t + d`, saturating at the end of the `Epoch` range.
fn later(t: Epoch, d: Duration) -> Epoch {
    let ns = i64::try_from(d.as_nanos()).unwrap_or(i64::MAX);
    Epoch::from_unix_ns(t.unix_ns().saturating_add(ns))
}
