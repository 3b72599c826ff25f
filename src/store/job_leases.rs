//! What a worker does with a job it holds: claiming it under a lease, renewing the lease,
//! recording progress and the outcome (success with its version in one transaction, failure,
//! release at shutdown, requeue after a transient error), and the sweep that takes jobs back
//! from service instances whose lease expired.
//!
//! Every update a worker makes names its [`Claim`] (the job, the service instance and the
//! job's claim counter) and changes nothing when the claim is no longer held: the job was
//! cancelled, or another instance took it over after the lease expired. A worker that stalled
//! past its lease can therefore never overwrite a job another instance runs.

use std::time::Duration;

use super::calibrations::{NewCalibration, insert_version};
use super::{Job, Store, StoreError, now};
use super::{Lock, query, query_as, query_scalar};
use crate::time::Epoch;

/// A running job whose lease expired, as [`Store::expire_leases`] selects it.
#[derive(sqlx::FromRow)]
struct ExpiredRow {
    id: String,
    claimed_by: Option<String>,
    claims: i64,
    attempts: i64,
    lease_until_ns: Option<i64>,
    stage: Option<String>,
}

/// The hold of one service instance on one running job.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Claim {
    /// The job's id.
    pub job_id: String,
    /// The service instance that holds it.
    pub instance: String,
    /// The job's claim counter when it was claimed ([`Job::claims`]).
    pub seq: i64,
}

/// What a lease sweep did.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct LeaseSweep {
    /// Jobs queued again, each with the reason.
    pub requeued: Vec<(String, String)>,
    /// Jobs failed because they had used up their attempts, each with the reason.
    pub failed: Vec<(String, String)>,
}

/// The guard every update of a claimed job carries.
const HELD: &str = "id = ? AND status = 'running' AND claimed_by = ? AND claims = ?";

fn nanos(d: Duration) -> i64 {
    i64::try_from(d.as_nanos()).unwrap_or(i64::MAX)
}

fn after(at: Epoch, d: Duration) -> i64 {
    at.unix_ns().saturating_add(nanos(d))
}

impl Store {
    /// Atomically claims the oldest queued job that is not held back for a retry: sets it
    /// running, held by `instance` until now + `lease`, and counts an attempt. `None` when no
    /// job is ready.
    pub async fn claim_job(
        &self,
        instance: &str,
        lease: Duration,
    ) -> Result<Option<(Job, Claim)>, StoreError> {
        let turn = self.queued_write().await;
        let at = now();
        // On PostgreSQL instances claiming at once skip each other's candidate row instead of
        // queueing on its lock and finding it taken.
        let row: Option<(String, i64)> = query_as(format!(
            "UPDATE jobs SET status = 'running', started_ns = ?1, attempts = attempts + 1, claims = claims + 1, \
             claimed_by = ?2, lease_until_ns = ?3, not_before_ns = NULL, progress = 0, stage = 'claimed' \
             WHERE id = (SELECT id FROM jobs WHERE status = 'queued' AND (not_before_ns IS NULL OR not_before_ns <= ?1) \
                         ORDER BY created_ns, id LIMIT 1{}) \
               AND status = 'queued' \
             RETURNING id, claims",
            self.backend().skip_locked()
        ))
        .bind(at.unix_ns())
        .bind(instance)
        .bind(after(at, lease))
        .fetch_optional(self.pool())
        .await?;
        drop(turn);
        let Some((job_id, seq)) = row else {
            return Ok(None);
        };
        let claim = Claim {
            job_id,
            instance: instance.to_string(),
            seq,
        };
        let job = self.job(&claim.job_id).await?;
        Ok(Some((job, claim)))
    }

    /// Pushes the lease of a held job to now + `lease`; `false` when the claim is no longer
    /// held (cancelled or taken over).
    pub async fn renew_lease(&self, claim: &Claim, lease: Duration) -> Result<bool, StoreError> {
        let _turn = self.queued_write().await;
        let done = query(format!("UPDATE jobs SET lease_until_ns = ? WHERE {HELD}"))
            .bind(after(now(), lease))
            .bind(&claim.job_id)
            .bind(&claim.instance)
            .bind(claim.seq)
            .execute(self.pool())
            .await?;
        Ok(done.rows_affected() == 1)
    }

    /// Records the progress (0..1) and stage of a held job; `false` when the claim is no
    /// longer held.
    pub async fn set_job_progress(
        &self,
        claim: &Claim,
        progress: f64,
        stage: &str,
    ) -> Result<bool, StoreError> {
        let _turn = self.queued_write().await;
        let done = query(format!(
            "UPDATE jobs SET progress = ?, stage = ? WHERE {HELD}"
        ))
        .bind(progress)
        .bind(stage)
        .bind(&claim.job_id)
        .bind(&claim.instance)
        .bind(claim.seq)
        .execute(self.pool())
        .await?;
        Ok(done.rows_affected() == 1)
    }

    /// Marks a held job failed with a reason a person can act on; `false` when the claim is
    /// no longer held.
    pub async fn fail_job(&self, claim: &Claim, error: &str) -> Result<bool, StoreError> {
        let _turn = self.queued_write().await;
        let done = query(format!(
            "UPDATE jobs SET status = 'failed', error = ?, finished_ns = ?, stage = 'failed', lease_until_ns = NULL WHERE {HELD}"
        ))
        .bind(error)
        .bind(now().unix_ns())
        .bind(&claim.job_id)
        .bind(&claim.instance)
        .bind(claim.seq)
        .execute(self.pool())
        .await?;
        Ok(done.rows_affected() == 1)
    }

    /// Puts a held job back in the queue because its instance is shutting down; the attempt
    /// does not count. `false` when the claim is no longer held.
    pub async fn release_job(&self, claim: &Claim) -> Result<bool, StoreError> {
        let _turn = self.queued_write().await;
        let done = query(format!(
            "UPDATE jobs SET status = 'queued', attempts = CASE WHEN attempts > 0 THEN attempts - 1 ELSE 0 END, progress = 0, \
             stage = 'released at shutdown', claimed_by = NULL, lease_until_ns = NULL WHERE {HELD}"
        ))
        .bind(&claim.job_id)
        .bind(&claim.instance)
        .bind(claim.seq)
        .execute(self.pool())
        .await?;
        Ok(done.rows_affected() == 1)
    }

    /// Puts a held job back in the queue after a transient database error, held back for a
    /// backoff of `base` · 2^(earlier retries), at most `max`; the attempt does not count.
    /// Returns the backoff, or `None` when the claim is no longer held.
    pub async fn retry_job_later(
        &self,
        claim: &Claim,
        reason: &str,
        base: Duration,
        max: Duration,
    ) -> Result<Option<Duration>, StoreError> {
        let _turn = self.queued_write().await;
        let mut tx = self.begin_write(Lock::Rows).await?;
        let retries: Option<i64> = query_scalar(format!(
            "SELECT retries FROM jobs WHERE {HELD}{}",
            self.backend().for_update()
        ))
        .bind(&claim.job_id)
        .bind(&claim.instance)
        .bind(claim.seq)
        .fetch_optional(&mut *tx)
        .await?;
        let Some(retries) = retries else {
            return Ok(None);
        };
        let shift = u32::try_from(retries.clamp(0, 20)).unwrap_or(20);
        let backoff = base.saturating_mul(1 << shift).min(max);
        query(format!(
            "UPDATE jobs SET status = 'queued', attempts = CASE WHEN attempts > 0 THEN attempts - 1 ELSE 0 END, retries = retries + 1, \
             not_before_ns = ?, progress = 0, stage = ?, claimed_by = NULL, lease_until_ns = NULL WHERE {HELD}"
        ))
        .bind(after(now(), backoff))
        .bind(format!(
            "waiting {:.1} s to retry after a database error: {reason}",
            backoff.as_secs_f64()
        ))
        .bind(&claim.job_id)
        .bind(&claim.instance)
        .bind(claim.seq)
        .execute(&mut *tx)
        .await?;
        tx.commit().await?;
        Ok(Some(backoff))
    }

    /// Completes a held job with its calibration version, in one transaction: the next
    /// version number of the sensor, the version, its audit entry and the job's success.
    /// `Conflict` when the claim is no longer held (cancelled or taken over): nothing is
    /// written.
    pub async fn complete_job(
        &self,
        claim: &Claim,
        calibration: &NewCalibration,
    ) -> Result<i64, StoreError> {
        let _turn = self.queued_write().await;
        let mut tx = self.begin_write(Lock::Rows).await?;
        let row: Option<(String, Option<String>, i64)> = query_as(format!(
            "SELECT status, claimed_by, claims FROM jobs WHERE id = ?{}",
            self.backend().for_update()
        ))
        .bind(&claim.job_id)
        .fetch_optional(&mut *tx)
        .await?;
        let Some((status, holder, claims)) = row else {
            return Err(StoreError::NotFound(format!("job {:?}", claim.job_id)));
        };
        if status != "running"
            || holder.as_deref() != Some(claim.instance.as_str())
            || claims != claim.seq
        {
            return Err(StoreError::Conflict(format!(
                "job {} is {status}, held by {} (claim {claims}), no longer by {} (claim {})",
                claim.job_id,
                holder.as_deref().unwrap_or("nobody"),
                claim.instance,
                claim.seq
            )));
        }
        let job_id = claim.job_id.as_str();
        let version =
            insert_version(&mut tx, calibration, Some(job_id), &format!("job {job_id}")).await?;
        query(
            "UPDATE jobs SET status = 'succeeded', progress = 1, stage = 'done', finished_ns = ?, lease_until_ns = NULL WHERE id = ?",
        )
        .bind(now().unix_ns())
        .bind(job_id)
        .execute(&mut *tx)
        .await?;
        tx.commit().await?;
        Ok(version)
    }

    /// Takes back the running jobs whose lease has expired, except those of `instance` (the
    /// caller, whose own workers are alive): a job that has used `max_attempts` attempts
    /// fails ("the job stopped its worker N times (last: …)"), the others are queued again.
    /// A running job without a lease (left by a version without leases) counts as expired.
    pub async fn expire_leases(
        &self,
        instance: &str,
        max_attempts: u32,
    ) -> Result<LeaseSweep, StoreError> {
        let _turn = self.queued_write().await;
        const EXPIRED: &str = "SELECT id, claimed_by, claims, attempts, lease_until_ns, stage FROM jobs \
             WHERE status = 'running' AND (lease_until_ns IS NULL OR lease_until_ns < ?) AND claimed_by IS DISTINCT FROM ?";
        let at = now();
        // A read first, so that a sweep with nothing to do takes no write lock.
        let any: Option<ExpiredRow> = query_as(EXPIRED)
            .bind(at.unix_ns())
            .bind(instance)
            .fetch_optional(self.pool())
            .await?;
        if any.is_none() {
            return Ok(LeaseSweep::default());
        }
        let mut tx = self.begin_write(Lock::Rows).await?;
        // Sweeping instances on PostgreSQL each take the rows the others have not locked.
        let rows: Vec<ExpiredRow> = query_as(format!("{EXPIRED}{}", self.backend().skip_locked()))
            .bind(at.unix_ns())
            .bind(instance)
            .fetch_all(&mut *tx)
            .await?;
        let mut sweep = LeaseSweep::default();
        for row in rows {
            let ExpiredRow {
                id,
                claimed_by: holder,
                claims,
                attempts,
                lease_until_ns: lease,
                stage,
            } = row;
            let stage = stage.unwrap_or_else(|| "unknown".into());
            let cause = match (&holder, lease) {
                (Some(holder), Some(lease)) => format!(
                    "the lease of service instance {holder} expired at {} during stage {stage:?}",
                    Epoch::from_unix_ns(lease)
                ),
                _ => format!("left running by a service without leases during stage {stage:?}"),
            };
            let exhausted = attempts >= i64::from(max_attempts);
            let guard = "id = ? AND status = 'running' AND claimed_by IS NOT DISTINCT FROM ? AND claims = ?";
            if exhausted {
                let reason = format!("the job stopped its worker {attempts} times (last: {cause})");
                let done = query(format!(
                    "UPDATE jobs SET status = 'failed', error = ?, finished_ns = ?, stage = 'failed', lease_until_ns = NULL WHERE {guard}"
                ))
                .bind(&reason)
                .bind(at.unix_ns())
                .bind(&id)
                .bind(&holder)
                .bind(claims)
                .execute(&mut *tx)
                .await?;
                if done.rows_affected() == 1 {
                    sweep.failed.push((id, reason));
                }
            } else {
                let reason = format!("requeued: {cause}");
                let done = query(format!(
                    "UPDATE jobs SET status = 'queued', progress = 0, stage = ?, claimed_by = NULL, lease_until_ns = NULL WHERE {guard}"
                ))
                .bind(&reason)
                .bind(&id)
                .bind(&holder)
                .bind(claims)
                .execute(&mut *tx)
                .await?;
                if done.rows_affected() == 1 {
                    sweep.requeued.push((id, reason));
                }
            }
        }
        tx.commit().await?;
        Ok(sweep)
    }
}
