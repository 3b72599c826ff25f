//! Calibration jobs: queueing, atomic claiming, progress, completion (with its version, in one
//! transaction), failure, cancellation and recovery after a crash.

use std::fmt;
use std::str::FromStr;

use sqlx::Row;
use sqlx::sqlite::SqliteRow;

use super::calibrations::{NewCalibration, insert_version};
use super::{Store, StoreError, decode, now};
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
    /// Times a worker started it.
    pub attempts: i64,
    /// Creation instant.
    pub created: Epoch,
    /// When a worker last started it.
    pub started: Option<Epoch>,
    /// When it finished.
    pub finished: Option<Epoch>,
}

const SELECT: &str = "SELECT j.id, s.satellite_id, s.id AS sensor_id, j.sensor_key, j.start_ns, j.end_ns, j.method, j.fit, \
    j.status, j.progress, j.stage, j.error, c.version AS calibration_version, j.attempts, j.created_ns, j.started_ns, j.finished_ns \
    FROM jobs j JOIN sensors s ON s.key = j.sensor_key LEFT JOIN calibrations c ON c.job_id = j.id";

fn job_from(row: &SqliteRow) -> Result<Job, StoreError> {
    let opt = |name: &str| -> Result<Option<Epoch>, StoreError> {
        Ok(row
            .try_get::<Option<i64>, _>(name)?
            .map(Epoch::from_unix_ns))
    };
    Ok(Job {
        id: row.try_get("id")?,
        satellite_id: row.try_get("satellite_id")?,
        sensor_id: row.try_get("sensor_id")?,
        sensor_key: row.try_get("sensor_key")?,
        start: Epoch::from_unix_ns(row.try_get("start_ns")?),
        end: Epoch::from_unix_ns(row.try_get("end_ns")?),
        method: row.try_get("method")?,
        fit: row.try_get("fit")?,
        status: decode(&row.try_get::<String, _>("status")?, "job status")?,
        progress: row.try_get("progress")?,
        stage: row.try_get("stage")?,
        error: row.try_get("error")?,
        calibration_version: row.try_get("calibration_version")?,
        attempts: row.try_get("attempts")?,
        created: Epoch::from_unix_ns(row.try_get("created_ns")?),
        started: opt("started_ns")?,
        finished: opt("finished_ns")?,
    })
}

/// Inserts a queued job created at `created` (on a pool or inside a transaction); returns its
/// new id.
pub(super) async fn insert_job_row<'e>(
    executor: impl sqlx::SqliteExecutor<'e>,
    job: &NewJob,
    created: Epoch,
) -> Result<String, StoreError> {
    let id = uuid::Uuid::new_v4().to_string();
    sqlx::query(
        "INSERT INTO jobs (id, sensor_key, start_ns, end_ns, method, fit, status, created_ns) VALUES (?, ?, ?, ?, ?, ?, 'queued', ?)",
    )
    .bind(&id)
    .bind(job.sensor_key)
    .bind(job.start.unix_ns())
    .bind(job.end.unix_ns())
    .bind(&job.method)
    .bind(&job.fit)
    .bind(created.unix_ns())
    .execute(executor)
    .await?;
    Ok(id)
}

impl Store {
    /// Queues a job.
    pub async fn insert_job(&self, job: &NewJob) -> Result<Job, StoreError> {
        let id = insert_job_row(self.pool(), job, now()).await?;
        self.job(&id).await
    }

    /// One job.
    pub async fn job(&self, id: &str) -> Result<Job, StoreError> {
        let row = sqlx::query(sqlx::AssertSqlSafe(format!("{SELECT} WHERE j.id = ?")))
            .bind(id)
            .fetch_optional(self.pool())
            .await?
            .ok_or_else(|| StoreError::NotFound(format!("job {id:?}")))?;
        job_from(&row)
    }

    /// Jobs, newest first, optionally of one status; at most `limit`.
    pub async fn jobs(
        &self,
        status: Option<JobStatus>,
        limit: i64,
    ) -> Result<Vec<Job>, StoreError> {
        let rows = sqlx::query(sqlx::AssertSqlSafe(format!(
            "{SELECT} WHERE (?1 IS NULL OR j.status = ?1) ORDER BY j.created_ns DESC, j.id DESC LIMIT ?2"
        )))
        .bind(status.map(JobStatus::as_str))
        .bind(limit)
        .fetch_all(self.pool())
        .await?;
        rows.iter().map(job_from).collect()
    }

    /// Atomically claims the oldest queued job (sets it running); `None` when none is queued.
    pub async fn claim_job(&self) -> Result<Option<Job>, StoreError> {
        let id: Option<String> = sqlx::query_scalar(
            "UPDATE jobs SET status = 'running', started_ns = ?, attempts = attempts + 1, progress = 0, stage = 'claimed' \
             WHERE id = (SELECT id FROM jobs WHERE status = 'queued' ORDER BY created_ns, id LIMIT 1) AND status = 'queued' \
             RETURNING id",
        )
        .bind(now().unix_ns())
        .fetch_optional(self.pool())
        .await?;
        match id {
            Some(id) => self.job(&id).await.map(Some),
            None => Ok(None),
        }
    }

    /// Records progress of a running job; `false` if it is no longer running (cancelled).
    pub async fn set_job_progress(
        &self,
        id: &str,
        progress: f64,
        stage: &str,
    ) -> Result<bool, StoreError> {
        let done = sqlx::query(
            "UPDATE jobs SET progress = ?, stage = ? WHERE id = ? AND status = 'running'",
        )
        .bind(progress)
        .bind(stage)
        .bind(id)
        .execute(self.pool())
        .await?;
        Ok(done.rows_affected() == 1)
    }

    /// Marks a running job failed with a reason a person can act on.
    pub async fn fail_job(&self, id: &str, error: &str) -> Result<(), StoreError> {
        sqlx::query("UPDATE jobs SET status = 'failed', error = ?, finished_ns = ?, stage = 'failed' WHERE id = ? AND status = 'running'")
            .bind(error)
            .bind(now().unix_ns())
            .bind(id)
            .execute(self.pool())
            .await?;
        Ok(())
    }

    /// Cancels a queued or running job (a running job's worker stops at its next check).
    pub async fn cancel_job(&self, id: &str) -> Result<Job, StoreError> {
        let done = sqlx::query(
            "UPDATE jobs SET status = 'cancelled', finished_ns = ?, stage = 'cancelled' WHERE id = ? AND status IN ('queued', 'running')",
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

    /// Puts a running job back in the queue (its worker is shutting down).
    pub async fn release_job(&self, id: &str) -> Result<(), StoreError> {
        sqlx::query("UPDATE jobs SET status = 'queued', progress = 0, stage = 'released at shutdown' WHERE id = ? AND status = 'running'")
            .bind(id)
            .execute(self.pool())
            .await?;
        Ok(())
    }

    /// At start-up: queues again every job left running by a process that died. Returns how many.
    pub async fn requeue_running_jobs(&self) -> Result<u64, StoreError> {
        let done = sqlx::query("UPDATE jobs SET status = 'queued', progress = 0, stage = 'requeued after restart' WHERE status = 'running'")
            .execute(self.pool())
            .await?;
        Ok(done.rows_affected())
    }

    /// Completes a running job with its calibration version, in one transaction: the next
    /// version number of the sensor, the version, its audit entry and the job's success.
    /// `Conflict` when the job is no longer running (cancelled meanwhile): nothing is written.
    pub async fn complete_job(
        &self,
        job_id: &str,
        calibration: &NewCalibration,
    ) -> Result<i64, StoreError> {
        let mut tx = self.pool().begin_with("BEGIN IMMEDIATE").await?;
        let status: Option<String> = sqlx::query_scalar("SELECT status FROM jobs WHERE id = ?")
            .bind(job_id)
            .fetch_optional(&mut *tx)
            .await?;
        match status.as_deref() {
            Some("running") => {}
            Some(other) => return Err(StoreError::Conflict(format!("job {job_id} is {other}"))),
            None => return Err(StoreError::NotFound(format!("job {job_id:?}"))),
        }
        let version =
            insert_version(&mut tx, calibration, Some(job_id), &format!("job {job_id}")).await?;
        sqlx::query("UPDATE jobs SET status = 'succeeded', progress = 1, stage = 'done', finished_ns = ? WHERE id = ?")
            .bind(now().unix_ns())
            .bind(job_id)
            .execute(&mut *tx)
            .await?;
        tx.commit().await?;
        Ok(version)
    }
}

impl Store {
    /// The number of jobs in each status (statuses without jobs are absent).
    pub async fn job_counts(&self) -> Result<Vec<(String, i64)>, StoreError> {
        let rows = sqlx::query("SELECT status, COUNT(*) AS n FROM jobs GROUP BY status")
            .fetch_all(self.pool())
            .await?;
        rows.iter()
            .map(|r| Ok((r.try_get("status")?, r.try_get("n")?)))
            .collect()
    }
}
