//! Calibration versions: numbered per sensor (1, 2, 3, …; never renumbered), their lifecycle
//! (candidate → approved → uplinked, or rejected; a newer approval supersedes an older one) and
//! the audit trail of every change.

use std::fmt;
use std::str::FromStr;

use sqlx::sqlite::SqliteRow;
use sqlx::{Row, Sqlite, Transaction};

use super::{Store, StoreError, decode, now};
use crate::time::Epoch;

/// Lifecycle state of a calibration version: `candidate` (computed, awaiting review),
/// `approved` (for uplink), `rejected`, `uplinked` (loaded on board) or `superseded` (replaced
/// by a newer approved or uplinked version).
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize, utoipa::ToSchema,
)]
#[serde(rename_all = "lowercase")]
pub enum CalibrationStatus {
    /// Computed, awaiting review.
    Candidate,
    /// Approved for uplink.
    Approved,
    /// Rejected by a reviewer.
    Rejected,
    /// Loaded on board.
    Uplinked,
    /// Replaced by a newer approved or uplinked version.
    Superseded,
}

impl CalibrationStatus {
    /// The stored name.
    pub fn as_str(self) -> &'static str {
        match self {
            CalibrationStatus::Candidate => "candidate",
            CalibrationStatus::Approved => "approved",
            CalibrationStatus::Rejected => "rejected",
            CalibrationStatus::Uplinked => "uplinked",
            CalibrationStatus::Superseded => "superseded",
        }
    }

    /// Whether a version in this state may move to `to`.
    pub fn can_become(self, to: CalibrationStatus) -> bool {
        use CalibrationStatus::*;
        matches!(
            (self, to),
            (Candidate, Approved)
                | (Candidate, Rejected)
                | (Approved, Rejected)
                | (Approved, Uplinked)
        )
    }
}

impl fmt::Display for CalibrationStatus {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for CalibrationStatus {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Ok(match s {
            "candidate" => CalibrationStatus::Candidate,
            "approved" => CalibrationStatus::Approved,
            "rejected" => CalibrationStatus::Rejected,
            "uplinked" => CalibrationStatus::Uplinked,
            "superseded" => CalibrationStatus::Superseded,
            other => return Err(format!("unknown calibration status {other:?}")),
        })
    }
}

/// A version to store (its number is assigned by the store).
#[derive(Debug, Clone)]
pub struct NewCalibration {
    /// Sensor key.
    pub sensor_key: i64,
    /// Estimator name.
    pub method: String,
    /// Fit kind name.
    pub fit: String,
    /// Window start.
    pub start: Epoch,
    /// Window end.
    pub end: Epoch,
    /// SHA-256 (hex) of the input samples.
    pub input_sha256: String,
    /// The full parameter set and diagnostics, as JSON.
    pub body: serde_json::Value,
}

/// A stored version.
#[derive(Debug, Clone, PartialEq)]
pub struct CalibrationRecord {
    /// Sensor key.
    pub sensor_key: i64,
    /// Version number, 1, 2, 3, … per sensor.
    pub version: i64,
    /// Lifecycle state.
    pub status: CalibrationStatus,
    /// The job that produced it.
    pub job_id: Option<String>,
    /// Estimator name.
    pub method: String,
    /// Fit kind name.
    pub fit: String,
    /// Window start.
    pub start: Epoch,
    /// Window end.
    pub end: Epoch,
    /// SHA-256 (hex) of the input samples.
    pub input_sha256: String,
    /// Parameters and diagnostics.
    pub body: serde_json::Value,
    /// When it was computed.
    pub created: Epoch,
}

/// One lifecycle change.
#[derive(Debug, Clone, PartialEq, serde::Serialize, utoipa::ToSchema)]
pub struct CalibrationEvent {
    /// State before (none for creation).
    pub from: Option<CalibrationStatus>,
    /// State after.
    pub to: CalibrationStatus,
    /// Who made the change.
    pub actor: String,
    /// Optional comment.
    pub note: Option<String>,
    /// When (RFC 3339).
    #[schema(format = DateTime)]
    pub at: String,
}

const COLUMNS: &str = "sensor_key, version, status, job_id, method, fit, start_ns, end_ns, input_sha256, body, created_ns";

fn record_from(row: &SqliteRow) -> Result<CalibrationRecord, StoreError> {
    let body: String = row.try_get("body")?;
    Ok(CalibrationRecord {
        sensor_key: row.try_get("sensor_key")?,
        version: row.try_get("version")?,
        status: decode(&row.try_get::<String, _>("status")?, "calibration status")?,
        job_id: row.try_get("job_id")?,
        method: row.try_get("method")?,
        fit: row.try_get("fit")?,
        start: Epoch::from_unix_ns(row.try_get("start_ns")?),
        end: Epoch::from_unix_ns(row.try_get("end_ns")?),
        input_sha256: row.try_get("input_sha256")?,
        body: serde_json::from_str(&body)
            .map_err(|e| StoreError::Corrupt(format!("calibration body: {e}")))?,
        created: Epoch::from_unix_ns(row.try_get("created_ns")?),
    })
}

/// Inserts a version with the next number of its sensor, inside `tx`; returns the number.
pub(crate) async fn insert_version(
    tx: &mut Transaction<'static, Sqlite>,
    c: &NewCalibration,
    job_id: Option<&str>,
    actor: &str,
) -> Result<i64, StoreError> {
    let version: i64 = sqlx::query_scalar(
        "SELECT COALESCE(MAX(version), 0) + 1 FROM calibrations WHERE sensor_key = ?",
    )
    .bind(c.sensor_key)
    .fetch_one(&mut **tx)
    .await?;
    let at = now().unix_ns();
    sqlx::query(
        "INSERT INTO calibrations (sensor_key, version, status, job_id, method, fit, start_ns, end_ns, input_sha256, body, created_ns) \
         VALUES (?, ?, 'candidate', ?, ?, ?, ?, ?, ?, ?, ?)",
    )
    .bind(c.sensor_key)
    .bind(version)
    .bind(job_id)
    .bind(&c.method)
    .bind(&c.fit)
    .bind(c.start.unix_ns())
    .bind(c.end.unix_ns())
    .bind(&c.input_sha256)
    .bind(c.body.to_string())
    .bind(at)
    .execute(&mut **tx)
    .await?;
    record_event(
        tx,
        c.sensor_key,
        version,
        None,
        CalibrationStatus::Candidate,
        actor,
        None,
        at,
    )
    .await?;
    Ok(version)
}

#[allow(clippy::too_many_arguments)]
async fn record_event(
    tx: &mut Transaction<'static, Sqlite>,
    sensor_key: i64,
    version: i64,
    from: Option<CalibrationStatus>,
    to: CalibrationStatus,
    actor: &str,
    note: Option<&str>,
    at_ns: i64,
) -> Result<(), StoreError> {
    sqlx::query(
        "INSERT INTO calibration_events (sensor_key, version, from_status, to_status, actor, note, at_ns) VALUES (?, ?, ?, ?, ?, ?, ?)",
    )
    .bind(sensor_key)
    .bind(version)
    .bind(from.map(CalibrationStatus::as_str))
    .bind(to.as_str())
    .bind(actor)
    .bind(note)
    .bind(at_ns)
    .execute(&mut **tx)
    .await?;
    Ok(())
}

impl Store {
    /// The versions of a sensor, newest first.
    pub async fn calibrations(
        &self,
        sensor_key: i64,
    ) -> Result<Vec<CalibrationRecord>, StoreError> {
        let rows = sqlx::query(sqlx::AssertSqlSafe(format!(
            "SELECT {COLUMNS} FROM calibrations WHERE sensor_key = ? ORDER BY version DESC"
        )))
        .bind(sensor_key)
        .fetch_all(self.pool())
        .await?;
        rows.iter().map(record_from).collect()
    }

    /// One version.
    pub async fn calibration(
        &self,
        sensor_key: i64,
        version: i64,
    ) -> Result<CalibrationRecord, StoreError> {
        let row = sqlx::query(sqlx::AssertSqlSafe(format!(
            "SELECT {COLUMNS} FROM calibrations WHERE sensor_key = ? AND version = ?"
        )))
        .bind(sensor_key)
        .bind(version)
        .fetch_optional(self.pool())
        .await?
        .ok_or_else(|| StoreError::NotFound(format!("calibration version {version}")))?;
        record_from(&row)
    }

    /// The version in force: the newest approved or uplinked one.
    pub async fn current_calibration(
        &self,
        sensor_key: i64,
    ) -> Result<Option<CalibrationRecord>, StoreError> {
        let row = sqlx::query(sqlx::AssertSqlSafe(format!(
            "SELECT {COLUMNS} FROM calibrations WHERE sensor_key = ? AND status IN ('approved', 'uplinked') ORDER BY version DESC LIMIT 1"
        )))
        .bind(sensor_key)
        .fetch_optional(self.pool())
        .await?;
        row.as_ref().map(record_from).transpose()
    }

    /// Moves a version to `to`, recording who and when. Approving supersedes the sensor's other
    /// approved version; marking uplinked supersedes its other uplinked version. An invalid
    /// transition is a `Conflict`.
    pub async fn transition_calibration(
        &self,
        sensor_key: i64,
        version: i64,
        to: CalibrationStatus,
        actor: &str,
        note: Option<&str>,
    ) -> Result<CalibrationRecord, StoreError> {
        let mut tx = self.pool().begin_with("BEGIN IMMEDIATE").await?;
        let status: Option<String> = sqlx::query_scalar(
            "SELECT status FROM calibrations WHERE sensor_key = ? AND version = ?",
        )
        .bind(sensor_key)
        .bind(version)
        .fetch_optional(&mut *tx)
        .await?;
        let from: CalibrationStatus = decode(
            &status
                .ok_or_else(|| StoreError::NotFound(format!("calibration version {version}")))?,
            "calibration status",
        )?;
        if !from.can_become(to) {
            return Err(StoreError::Conflict(format!(
                "calibration version {version} is {from} and cannot become {to}"
            )));
        }
        let at = now().unix_ns();
        if matches!(
            to,
            CalibrationStatus::Approved | CalibrationStatus::Uplinked
        ) {
            let others: Vec<i64> = sqlx::query_scalar("SELECT version FROM calibrations WHERE sensor_key = ? AND status = ? AND version <> ?")
                .bind(sensor_key)
                .bind(to.as_str())
                .bind(version)
                .fetch_all(&mut *tx)
                .await?;
            for other in others {
                sqlx::query("UPDATE calibrations SET status = 'superseded' WHERE sensor_key = ? AND version = ?")
                    .bind(sensor_key)
                    .bind(other)
                    .execute(&mut *tx)
                    .await?;
                let why = format!("superseded by version {version}");
                record_event(
                    &mut tx,
                    sensor_key,
                    other,
                    Some(to),
                    CalibrationStatus::Superseded,
                    actor,
                    Some(&why),
                    at,
                )
                .await?;
            }
        }
        sqlx::query("UPDATE calibrations SET status = ? WHERE sensor_key = ? AND version = ?")
            .bind(to.as_str())
            .bind(sensor_key)
            .bind(version)
            .execute(&mut *tx)
            .await?;
        record_event(
            &mut tx,
            sensor_key,
            version,
            Some(from),
            to,
            actor,
            note,
            at,
        )
        .await?;
        tx.commit().await?;
        self.calibration(sensor_key, version).await
    }

    /// The audit trail of a version, oldest first.
    pub async fn calibration_events(
        &self,
        sensor_key: i64,
        version: i64,
    ) -> Result<Vec<CalibrationEvent>, StoreError> {
        let rows = sqlx::query(
            "SELECT from_status, to_status, actor, note, at_ns FROM calibration_events WHERE sensor_key = ? AND version = ? ORDER BY id",
        )
        .bind(sensor_key)
        .bind(version)
        .fetch_all(self.pool())
        .await?;
        rows.iter()
            .map(|r| {
                let from: Option<String> = r.try_get("from_status")?;
                Ok(CalibrationEvent {
                    from: from.map(|f| decode(&f, "calibration status")).transpose()?,
                    to: decode(&r.try_get::<String, _>("to_status")?, "calibration status")?,
                    actor: r.try_get("actor")?,
                    note: r.try_get("note")?,
                    at: Epoch::from_unix_ns(r.try_get("at_ns")?).to_rfc3339(),
                })
            })
            .collect()
    }
}
