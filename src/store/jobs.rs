//! Calibration jobs: queueing, reading and cancelling them. What a worker does with a job it
//! holds (claiming, progress, completion, failure, release, lease expiry) is in
//! [`super::job_leases`].

use std::fmt;
use std::str::FromStr;

use super::{JobModel, Store, StoreError, decode, now};
use super::{query, query_as};
use crate::time::Epoch;

/// Lifecycle of a job: `queued` (waiting for a worker), `running`, `succeeded` (with a
/// calibration version), `failed` (`error` says why) or `cancelled`.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize, utoipa::ToSchema,
)]
#[serde(rename_all = "lowercase")]
pub enum JobStatus {
    /// Waiting for a worker.
    Queued,
    /// A worker is running it.
    Running,
    /// Finished with a calibration version.
    Succeeded,
    /// Finished without one; `error` says why.
    Failed,
    /// Cancelled before it finished.
    Cancelled,
}

impl JobStatus {
    /// The stored name.
    pub fn as_str(self) -> &'static str {
        match self {
            JobStatus::Queued => "queued",
            JobStatus::Running => "running",
            JobStatus::Succeeded => "succeeded",
            JobStatus::Failed => "failed",
            JobStatus::Cancelled => "cancelled",
        }
    }
}

impl fmt::Display for JobStatus {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for JobStatus {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Ok(match s {
            "queued" => JobStatus::Queued,
            "running" => JobStatus::Running,
            "succeeded" => JobStatus::Succeeded,
            "failed" => JobStatus::Failed,
            "cancelled" => JobStatus::Cancelled,
            other => return Err(format!("unknown job status {other:?}")),
        })
    }
}

/// A job to create.
#[derive(Debug, Clone)]
pub struct NewJob {
    /// The sensor's internal key.
    pub sensor_key: i64,
    /// Window start (inclusive).
    pub start: Epoch,
    /// Window end (exclusive).
    pub end: Epoch,
    /// Estimator name.
    pub method: String,
    /// Fit kind name.
    pub fit: String,
    /// The flight-model options (`None`: the 9-parameter model).
    pub model: Option<JobModel>,
    /// Days on either side of a TLE's epoch that it serves (`None`: the service default).
    pub tle_max_age_days: Option<f64>,
    /// Estimate the time shift of the magnetometer's time tags (method `vector` only).
    pub time_shift: bool,
}

/// A stored job.
#[derive(Debug, Clone, PartialEq)]
pub struct Job {
    /// UUID.
    pub id: String,
    /// Satellite id.
    pub satellite_id: String,
    /// Sensor id.
    pub sensor_id: String,
    /// Sensor key.
    pub sensor_key: i64,
    /// Window start (inclusive).
    pub start: Epoch,
    /// Window end (exclusive).
    pub end: Epoch,
    /// Estimator name.
    pub method: String,
    /// Fit kind name.
    pub fit: String,
    /// The flight-model options (`None`: the 9-parameter model).
    pub model: Option<JobModel>,
    /// Days on either side of a TLE's epoch that it serves (`None`: the service default).
    pub tle_max_age_days: Option<f64>,
    /// Estimate the time shift of the magnetometer's time tags (method `vector` only).
    pub time_shift: bool,
    /// Status.
    pub status: JobStatus,
    /// Progress 0..1.
    pub progress: f64,
    /// What the worker is doing.
    pub stage: Option<String>,
    /// Why it failed.
    pub error: Option<String>,
    /// The version it produced.
    pub calibration_version: Option<i64>,
    /// Attempts that counted: claims by a worker, less those released at shutdown or after a
    /// transient database error.
    pub attempts: i64,
    /// Every claim by a worker (the counter a worker's updates are guarded by).
    pub claims: i64,
    /// The service instance that holds (or last held) it.
    pub claimed_by: Option<String>,
    /// Until when the holder's lease runs (`running` jobs).
    pub lease_until: Option<Epoch>,
    /// A job requeued after a transient error is not claimed before this instant.
    pub not_before: Option<Epoch>,
    /// Creation instant.
    pub created: Epoch,
    /// When a worker last started it.
    pub started: Option<Epoch>,
    /// When it finished.
    pub finished: Option<Epoch>,
}

const SELECT: &str = "SELECT j.id, s.satellite_id, s.id AS sensor_id, j.sensor_key, j.start_ns, j.end_ns, j.method, j.fit, j.model, j.tle_max_age_days, j.time_shift, \
    j.status, j.progress, j.stage, j.error, c.version AS calibration_version, j.attempts, j.claims, j.claimed_by, j.lease_until_ns, j.not_before_ns, \
    j.created_ns, j.started_ns, j.finished_ns \
    FROM jobs j JOIN sensors s ON s.key = j.sensor_key LEFT JOIN calibrations c ON c.job_id = j.id";

/// A row of [`SELECT`].
#[derive(sqlx::FromRow)]
struct JobRow {
    id: String,
    satellite_id: String,
    sensor_id: String,
    sensor_key: i64,
    start_ns: i64,
    end_ns: i64,
    method: String,
    fit: String,
    model: Option<String>,
    tle_max_age_days: Option<f64>,
    time_shift: i64,
    status: String,
    progress: f64,
    stage: Option<String>,
    error: Option<String>,
    calibration_version: Option<i64>,
    attempts: i64,
    claims: i64,
    claimed_by: Option<String>,
    lease_until_ns: Option<i64>,
    not_before_ns: Option<i64>,
    created_ns: i64,
    started_ns: Option<i64>,
    finished_ns: Option<i64>,
}

impl TryFrom<JobRow> for Job {
    type Error = StoreError;
    fn try_from(row: JobRow) -> Result<Self, StoreError> {
        Ok(Job {
            id: row.id,
            satellite_id: row.satellite_id,
            sensor_id: row.sensor_id,
            sensor_key: row.sensor_key,
            start: Epoch::from_unix_ns(row.start_ns),
            end: Epoch::from_unix_ns(row.end_ns),
            method: row.method,
            fit: row.fit,
            model: JobModel::from_column(row.model, "job")?,
            tle_max_age_days: row.tle_max_age_days,
            time_shift: row.time_shift != 0,
            status: decode(&row.status, "job status")?,
            progress: row.progress,
            stage: row.stage,
            error: row.error,
            calibration_version: row.calibration_version,
            attempts: row.attempts,
            claims: row.claims,
            claimed_by: row.claimed_by,
            lease_until: row.lease_until_ns.map(Epoch::from_unix_ns),
            not_before: row.not_before_ns.map(Epoch::from_unix_ns),
            created: Epoch::from_unix_ns(row.created_ns),
            started: row.started_ns.map(Epoch::from_unix_ns),
            finished: row.finished_ns.map(Epoch::from_unix_ns),
        })
    }
}

/// Inserts a queued job created at `created` (on a pool or inside a transaction); returns its
/// new id.
pub(super) async fn insert_job_row<'e>(
    executor: impl sqlx::Executor<'e, Database = sqlx::Any>,
    job: &NewJob,
    created: Epoch,
) -> Result<String, StoreError> {
    let id = uuid::Uuid::new_v4().to_string();
    query(
        "INSERT INTO jobs (id, sensor_key, start_ns, end_ns, method, fit, model, tle_max_age_days, time_shift, status, created_ns) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, 'queued', ?)",
    )
    .bind(&id)
    .bind(job.sensor_key)
    .bind(job.start.unix_ns())
    .bind(job.end.unix_ns())
    .bind(&job.method)
    .bind(&job.fit)
    .bind(job.model.as_ref().map(JobModel::to_column).transpose()?)
    .bind(job.tle_max_age_days)
    .bind(i64::from(job.time_shift))
    .bind(created.unix_ns())
    .execute(executor)
    .await?;
    Ok(id)
}

impl Store {
    /// Queues a job.
    pub async fn insert_job(&self, job: &NewJob) -> Result<Job, StoreError> {
        let _turn = self.queued_write().await;
        let id = insert_job_row(self.pool(), job, now()).await?;
        self.job(&id).await
    }

    /// One job.
    pub async fn job(&self, id: &str) -> Result<Job, StoreError> {
        let row: JobRow = query_as(format!("{SELECT} WHERE j.id = ?"))
            .bind(id)
            .fetch_optional(self.pool())
            .await?
            .ok_or_else(|| StoreError::NotFound(format!("job {id:?}")))?;
        row.try_into()
    }

    /// Jobs, newest first, optionally of one status; at most `limit`.
    pub async fn jobs(
        &self,
        status: Option<JobStatus>,
        limit: i64,
    ) -> Result<Vec<Job>, StoreError> {
        let rows: Vec<JobRow> = query_as(format!(
            "{SELECT} WHERE (?1 IS NULL OR j.status = ?1) ORDER BY j.created_ns DESC, j.id DESC LIMIT ?2"
        ))
        .bind(status.map(JobStatus::as_str))
        .bind(limit)
        .fetch_all(self.pool())
        .await?;
        rows.into_iter().map(Job::try_from).collect()
    }

    /// The newest job of every sensor that has one (newest by creation, as in [`Store::jobs`]).
    pub async fn latest_job_per_sensor(&self) -> Result<Vec<Job>, StoreError> {
        let rows: Vec<JobRow> = query_as(format!(
            "{SELECT} WHERE j.id IN (SELECT id FROM (SELECT id, ROW_NUMBER() OVER \
             (PARTITION BY sensor_key ORDER BY created_ns DESC, id DESC) AS n FROM jobs) AS ranked WHERE n = 1)"
        ))
        .fetch_all(self.pool())
        .await?;
        rows.into_iter().map(Job::try_from).collect()
    }

    /// Cancels a queued or running job (a running job's worker stops at its next heartbeat or
    /// stage).
    pub async fn cancel_job(&self, id: &str) -> Result<Job, StoreError> {
        let _turn = self.queued_write().await;
        let done = query(
            "UPDATE jobs SET status = 'cancelled', finished_ns = ?, stage = 'cancelled', lease_until_ns = NULL WHERE id = ? AND status IN ('queued', 'running')",
        )
        .bind(now().unix_ns())
        .bind(id)
        .execute(self.pool())
        .await?;
        let job = self.job(id).await?;
        if done.rows_affected() == 0 {
            return Err(StoreError::Conflict(format!(
                "job {id} is {} and cannot be cancelled",
                job.status
            )));
        }
        Ok(job)
    }
}

impl Store {
    /// The number of jobs in each status (statuses without jobs are absent).
    pub async fn job_counts(&self) -> Result<Vec<(String, i64)>, StoreError> {
        Ok(
            query_as("SELECT status, COUNT(*) AS n FROM jobs GROUP BY status")
                .fetch_all(self.pool())
                .await?,
        )
    }
}
