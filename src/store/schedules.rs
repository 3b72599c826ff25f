//! Recalibration schedules and their runs.
//!
//! A schedule names a sensor, a cron expression (UTC), a window length, the method, fit and
//! flight-model options (passed to every job it queues),
//! and optionally the fewest samples worth a calibration. Each due time gets exactly one run,
//! enforced by the primary key (schedule, due time): either a queued job for the window
//! `[due − window, due)`, inserted in the same transaction as the run, or a skipped run with
//! its reason. Deleting a schedule marks it deleted; its runs and their jobs stay.

use std::fmt;
use std::str::FromStr;

use super::jobs::insert_job_row;
use super::{JobModel, JobStatus, NewJob, Store, StoreError, decode};
use super::{Lock, query, query_as, query_scalar};
use crate::time::{Epoch, NANOS_PER_SECOND};

/// A schedule to create.
#[derive(Debug, Clone)]
pub struct NewSchedule {
    /// The sensor's internal key.
    pub sensor_key: i64,
    /// Five-field cron expression, UTC (validated by the caller).
    pub cron: String,
    /// Window length, seconds (> 0): a run at due time `d` calibrates `[d − window, d)`.
    pub window_s: i64,
    /// Estimator name.
    pub method: String,
    /// Fit kind name.
    pub fit: String,
    /// The fewest samples in the window for a job to be queued (at least 1 in any case).
    pub min_samples: Option<i64>,
    /// The flight-model options of its jobs (`None`: the 9-parameter model).
    pub model: Option<JobModel>,
    /// Days on either side of a TLE's epoch that it serves, for its jobs (`None`: the
    /// service default).
    pub tle_max_age_days: Option<f64>,
    /// Its jobs estimate the time shift of the magnetometer's time tags (method `vector`).
    pub time_shift: bool,
}

/// A stored schedule (not deleted).
#[derive(Debug, Clone, PartialEq)]
pub struct Schedule {
    /// UUID.
    pub id: String,
    /// Satellite id.
    pub satellite_id: String,
    /// Sensor id.
    pub sensor_id: String,
    /// Sensor key.
    pub sensor_key: i64,
    /// Five-field cron expression, UTC.
    pub cron: String,
    /// Window length, seconds.
    pub window_s: i64,
    /// Estimator name.
    pub method: String,
    /// Fit kind name.
    pub fit: String,
    /// The fewest samples in the window for a job to be queued.
    pub min_samples: Option<i64>,
    /// The flight-model options of its jobs (`None`: the 9-parameter model).
    pub model: Option<JobModel>,
    /// Days on either side of a TLE's epoch that it serves, for its jobs (`None`: the
    /// service default).
    pub tle_max_age_days: Option<f64>,
    /// Its jobs estimate the time shift of the magnetometer's time tags (method `vector`).
    pub time_shift: bool,
    /// Creation instant: due times are counted from here.
    pub created: Epoch,
    /// The latest due time that has a run (the scheduler resumes after it).
    pub last_due: Option<Epoch>,
}

impl Schedule {
    /// The window `[due − window, due)` of a due time (`None` if it leaves the `Epoch` range).
    pub fn window(&self, due: Epoch) -> Option<(Epoch, Epoch)> {
        let start = self
            .window_s
            .checked_mul(NANOS_PER_SECOND)
            .and_then(|ns| due.checked_add_ns(-ns))?;
        Some((start, due))
    }

    /// Samples needed in a window for a job: `max(min_samples, 1)`.
    pub fn required_samples(&self) -> i64 {
        self.min_samples.unwrap_or(1).max(1)
    }
}

/// What a run of a schedule did: `enqueued` (a job was queued) or `skipped` (no job; the
/// run's `reason` says why).
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize, utoipa::ToSchema,
)]
#[serde(rename_all = "lowercase")]
pub enum RunStatus {
    /// A job was queued.
    Enqueued,
    /// No job: the run's `reason` says why.
    Skipped,
}

impl RunStatus {
    /// The stored name.
    pub fn as_str(self) -> &'static str {
        match self {
            RunStatus::Enqueued => "enqueued",
            RunStatus::Skipped => "skipped",
        }
    }
}

impl fmt::Display for RunStatus {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for RunStatus {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "enqueued" => Ok(RunStatus::Enqueued),
            "skipped" => Ok(RunStatus::Skipped),
            other => Err(format!("unknown run status {other:?}")),
        }
    }
}

/// One due time of a schedule and what the scheduler did at it.
#[derive(Debug, Clone, PartialEq)]
pub struct ScheduleRun {
    /// The schedule.
    pub schedule_id: String,
    /// The due time (the window's end).
    pub due: Epoch,
    /// Enqueued or skipped.
    pub status: RunStatus,
    /// The queued job, when enqueued.
    pub job_id: Option<String>,
    /// That job's current status.
    pub job_status: Option<JobStatus>,
    /// Why it was skipped.
    pub reason: Option<String>,
    /// When the run was recorded (scheduler clock).
    pub at: Epoch,
}

/// The result of recording a due time.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum RunOutcome {
    /// A job was queued for the window.
    Enqueued {
        /// The job's id.
        job_id: String,
    },
    /// A skipped run was recorded.
    Skipped {
        /// Why.
        reason: String,
    },
    /// The due time already had a run: nothing was written.
    AlreadyRecorded,
    /// The schedule was deleted meanwhile: nothing was written.
    Deleted,
}

const SELECT: &str = "SELECT sc.id, s.satellite_id, s.id AS sensor_id, sc.sensor_key, sc.cron, sc.window_s, \
    sc.method, sc.fit, sc.min_samples, sc.model, sc.tle_max_age_days, sc.time_shift, sc.created_ns, \
    (SELECT MAX(r.due_ns) FROM schedule_runs r WHERE r.schedule_id = sc.id) AS last_due_ns \
    FROM schedules sc JOIN sensors s ON s.key = sc.sensor_key WHERE sc.deleted_ns IS NULL";

/// A row of [`SELECT`].
#[derive(sqlx::FromRow)]
struct ScheduleRow {
    id: String,
    satellite_id: String,
    sensor_id: String,
    sensor_key: i64,
    cron: String,
    window_s: i64,
    method: String,
    fit: String,
    min_samples: Option<i64>,
    model: Option<String>,
    tle_max_age_days: Option<f64>,
    time_shift: i64,
    created_ns: i64,
    last_due_ns: Option<i64>,
}

impl TryFrom<ScheduleRow> for Schedule {
    type Error = StoreError;
    fn try_from(row: ScheduleRow) -> Result<Self, StoreError> {
        Ok(Schedule {
            id: row.id,
            satellite_id: row.satellite_id,
            sensor_id: row.sensor_id,
            sensor_key: row.sensor_key,
            cron: row.cron,
            window_s: row.window_s,
            method: row.method,
            fit: row.fit,
            min_samples: row.min_samples,
            model: JobModel::from_column(row.model, "schedule")?,
            tle_max_age_days: row.tle_max_age_days,
            time_shift: row.time_shift != 0,
            created: Epoch::from_unix_ns(row.created_ns),
            last_due: row.last_due_ns.map(Epoch::from_unix_ns),
        })
    }
}

/// A `schedule_runs` row with its job's status.
#[derive(sqlx::FromRow)]
struct RunRow {
    schedule_id: String,
    due_ns: i64,
    status: String,
    job_id: Option<String>,
    job_status: Option<String>,
    reason: Option<String>,
    at_ns: i64,
}

impl TryFrom<RunRow> for ScheduleRun {
    type Error = StoreError;
    fn try_from(row: RunRow) -> Result<Self, StoreError> {
        Ok(ScheduleRun {
            schedule_id: row.schedule_id,
            due: Epoch::from_unix_ns(row.due_ns),
            status: decode(&row.status, "run status")?,
            job_id: row.job_id,
            job_status: row
                .job_status
                .map(|s| decode(&s, "job status"))
                .transpose()?,
            reason: row.reason,
            at: Epoch::from_unix_ns(row.at_ns),
        })
    }
}

/// Inserts a run unless its due time already has one; `true` when inserted.
async fn insert_run<'e>(
    executor: impl sqlx::Executor<'e, Database = sqlx::Any>,
    schedule_id: &str,
    due: Epoch,
    job_id: Option<&str>,
    reason: Option<&str>,
    at: Epoch,
) -> Result<bool, StoreError> {
    let status = if job_id.is_some() {
        RunStatus::Enqueued
    } else {
        RunStatus::Skipped
    };
    let done = query(
        "INSERT INTO schedule_runs (schedule_id, due_ns, status, job_id, reason, at_ns) VALUES (?, ?, ?, ?, ?, ?) \
         ON CONFLICT (schedule_id, due_ns) DO NOTHING",
    )
    .bind(schedule_id)
    .bind(due.unix_ns())
    .bind(status.as_str())
    .bind(job_id)
    .bind(reason)
    .bind(at.unix_ns())
    .execute(executor)
    .await?;
    Ok(done.rows_affected() == 1)
}

impl Store {
    /// Creates a schedule at `created` (due times are counted from then).
    pub async fn insert_schedule(
        &self,
        schedule: &NewSchedule,
        created: Epoch,
    ) -> Result<Schedule, StoreError> {
        let id = uuid::Uuid::new_v4().to_string();
        query(
            "INSERT INTO schedules (id, sensor_key, cron, window_s, method, fit, min_samples, model, tle_max_age_days, time_shift, created_ns) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
        )
        .bind(&id)
        .bind(schedule.sensor_key)
        .bind(&schedule.cron)
        .bind(schedule.window_s)
        .bind(&schedule.method)
        .bind(&schedule.fit)
        .bind(schedule.min_samples)
        .bind(schedule.model.as_ref().map(JobModel::to_column).transpose()?)
        .bind(schedule.tle_max_age_days)
        .bind(i64::from(schedule.time_shift))
        .bind(created.unix_ns())
        .execute(self.pool())
        .await?;
        self.schedule(&id).await
    }

    /// The schedules that are not deleted, newest first.
    pub async fn schedules(&self) -> Result<Vec<Schedule>, StoreError> {
        let rows: Vec<ScheduleRow> =
            query_as(format!("{SELECT} ORDER BY sc.created_ns DESC, sc.id DESC"))
                .fetch_all(self.pool())
                .await?;
        rows.into_iter().map(Schedule::try_from).collect()
    }

    /// One schedule (`NotFound` when unknown or deleted).
    pub async fn schedule(&self, id: &str) -> Result<Schedule, StoreError> {
        let row: ScheduleRow = query_as(format!("{SELECT} AND sc.id = ?"))
            .bind(id)
            .fetch_optional(self.pool())
            .await?
            .ok_or_else(|| StoreError::NotFound(format!("schedule {id:?}")))?;
        row.try_into()
    }

    /// Deletes a schedule as of `at`: it gets no further runs; its runs and jobs stay.
    /// `NotFound` when unknown or already deleted.
    pub async fn delete_schedule(&self, id: &str, at: Epoch) -> Result<(), StoreError> {
        let done = query("UPDATE schedules SET deleted_ns = ? WHERE id = ? AND deleted_ns IS NULL")
            .bind(at.unix_ns())
            .bind(id)
            .execute(self.pool())
            .await?;
        if done.rows_affected() == 0 {
            return Err(StoreError::NotFound(format!("schedule {id:?}")));
        }
        Ok(())
    }

    /// The runs of a schedule, newest due time first; at most `limit`.
    pub async fn schedule_runs(
        &self,
        schedule_id: &str,
        limit: i64,
    ) -> Result<Vec<ScheduleRun>, StoreError> {
        let rows: Vec<RunRow> = query_as(
            "SELECT r.schedule_id, r.due_ns, r.status, r.job_id, j.status AS job_status, r.reason, r.at_ns \
             FROM schedule_runs r LEFT JOIN jobs j ON j.id = r.job_id \
             WHERE r.schedule_id = ? ORDER BY r.due_ns DESC LIMIT ?",
        )
        .bind(schedule_id)
        .bind(limit)
        .fetch_all(self.pool())
        .await?;
        rows.into_iter().map(ScheduleRun::try_from).collect()
    }

    /// Records due time `due` of `schedule` at scheduler time `now`, exactly once: when the
    /// sensor has at least [`Schedule::required_samples`] samples in `[due − window, due)`, a
    /// job for that window is queued and the run recorded in one transaction; otherwise a
    /// skipped run with the reason. Nothing is written when the due time already has a run or
    /// the schedule was deleted.
    pub async fn record_due_run(
        &self,
        schedule: &Schedule,
        due: Epoch,
        now: Epoch,
    ) -> Result<RunOutcome, StoreError> {
        let (start, end) = schedule.window(due).ok_or_else(|| {
            StoreError::Corrupt(format!(
                "schedule {} window of {} s before {due}",
                schedule.id, schedule.window_s
            ))
        })?;
        if self.has_run(&schedule.id, due).await? {
            return Ok(RunOutcome::AlreadyRecorded);
        }
        let count = self
            .telemetry_count(schedule.sensor_key, start, end)
            .await?;
        let needed = schedule.required_samples();
        if count < needed {
            let reason = if count == 0 {
                format!("no telemetry in {start} to {end}")
            } else {
                format!("only {count} samples in {start} to {end}, minimum {needed}")
            };
            return self
                .record_skipped_run(&schedule.id, due, &reason, now)
                .await;
        }
        let mut tx = self
            .begin_write(Lock::Named(&schedule_lock(&schedule.id)))
            .await?;
        if !active(&mut tx, &schedule.id).await? {
            return Ok(RunOutcome::Deleted);
        }
        let job = NewJob {
            sensor_key: schedule.sensor_key,
            start,
            end,
            method: schedule.method.clone(),
            fit: schedule.fit.clone(),
            model: schedule.model.clone(),
            tle_max_age_days: schedule.tle_max_age_days,
            time_shift: schedule.time_shift,
        };
        let job_id = insert_job_row(&mut *tx, &job, now).await?;
        if !insert_run(&mut *tx, &schedule.id, due, Some(&job_id), None, now).await? {
            // Another scheduler recorded it since the check: roll the job back with the run.
            return Ok(RunOutcome::AlreadyRecorded);
        }
        tx.commit().await?;
        Ok(RunOutcome::Enqueued { job_id })
    }

    /// Records due time `due` of a schedule as skipped with `reason`, exactly once (nothing is
    /// written when it already has a run or the schedule was deleted).
    pub async fn record_skipped_run(
        &self,
        schedule_id: &str,
        due: Epoch,
        reason: &str,
        now: Epoch,
    ) -> Result<RunOutcome, StoreError> {
        let mut tx = self
            .begin_write(Lock::Named(&schedule_lock(schedule_id)))
            .await?;
        if !active(&mut tx, schedule_id).await? {
            return Ok(RunOutcome::Deleted);
        }
        if !insert_run(&mut *tx, schedule_id, due, None, Some(reason), now).await? {
            return Ok(RunOutcome::AlreadyRecorded);
        }
        tx.commit().await?;
        Ok(RunOutcome::Skipped {
            reason: reason.to_string(),
        })
    }

    async fn has_run(&self, schedule_id: &str, due: Epoch) -> Result<bool, StoreError> {
        let found: Option<i64> =
            query_scalar("SELECT 1 FROM schedule_runs WHERE schedule_id = ? AND due_ns = ?")
                .bind(schedule_id)
                .bind(due.unix_ns())
                .fetch_optional(self.pool())
                .await?;
        Ok(found.is_some())
    }
}

/// The PostgreSQL advisory lock under which the runs of one schedule are recorded (the
/// primary key `(schedule_id, due_ns)` makes a due time run once whatever the lock; the lock
/// keeps a losing instance from inserting and rolling back a job).
fn schedule_lock(schedule_id: &str) -> String {
    format!("schedule:{schedule_id}")
}

/// Whether a schedule exists and is not deleted (`NotFound` when it never existed).
async fn active(conn: &mut sqlx::AnyConnection, schedule_id: &str) -> Result<bool, StoreError> {
    let deleted: Option<Option<i64>> =
        query_scalar("SELECT deleted_ns FROM schedules WHERE id = ?")
            .bind(schedule_id)
            .fetch_optional(&mut *conn)
            .await?;
    match deleted {
        None => Err(StoreError::NotFound(format!("schedule {schedule_id:?}"))),
        Some(deleted) => Ok(deleted.is_none()),
    }
}
