//! Calibration versions: numbered per sensor (1, 2, 3, …; never renumbered), their lifecycle
//! (candidate → approved → uplinked, or rejected; a newer approval supersedes an older one) and
//! the audit trail of every change.

use std::fmt;
use std::str::FromStr;

use sqlx::{Any, Transaction};

use super::{Lock, lock_named, query, query_as, query_scalar};
use super::{Store, StoreError, StoredVersion, VersionDigest, decode, now};
use crate::time::Epoch;
use crate::uplink::{UplinkAux, UplinkError, UplinkFields, UplinkTable};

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

/// Stored as its name ([`CalibrationStatus::as_str`]) in a text column.
impl sqlx::Type<sqlx::Any> for CalibrationStatus {
    fn type_info() -> sqlx::any::AnyTypeInfo {
        <String as sqlx::Type<sqlx::Any>>::type_info()
    }

    fn compatible(ty: &sqlx::any::AnyTypeInfo) -> bool {
        <String as sqlx::Type<sqlx::Any>>::compatible(ty)
    }
}

impl<'q> sqlx::Encode<'q, sqlx::Any> for CalibrationStatus {
    fn encode_by_ref(
        &self,
        buf: &mut <sqlx::Any as sqlx::Database>::ArgumentBuffer,
    ) -> Result<sqlx::encode::IsNull, sqlx::error::BoxDynError> {
        <&str as sqlx::Encode<'q, sqlx::Any>>::encode_by_ref(&self.as_str(), buf)
    }
}

impl<'r> sqlx::Decode<'r, sqlx::Any> for CalibrationStatus {
    fn decode(value: sqlx::any::AnyValueRef<'r>) -> Result<Self, sqlx::error::BoxDynError> {
        let text = <String as sqlx::Decode<'r, sqlx::Any>>::decode(value)?;
        Ok(text.parse::<CalibrationStatus>()?)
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
    /// Window start.
    pub start: Epoch,
    /// Window end.
    pub end: Epoch,
    /// The full parameter set, diagnostics and provenance (method, fit and the input SHA-256
    /// are also stored as columns, from it).
    pub body: StoredVersion,
    /// The stored form of its residual series
    /// ([`crate::calibration::residuals::ResidualSeries::to_bytes`]), if computed.
    pub residuals: Option<Vec<u8>>,
    /// The stored form of the per-axis residual series of a vector version
    /// ([`crate::calibration::axis_residuals::AxisResidualSeries::to_bytes`]), stored with
    /// `residuals` (not without it).
    pub axis_residuals: Option<Vec<u8>>,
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
    /// Window start.
    pub start: Epoch,
    /// Window end.
    pub end: Epoch,
    /// Parameters, diagnostics and provenance, typed.
    pub body: StoredVersion,
    /// When it was computed.
    pub created: Epoch,
    /// Whether a residual series is stored with it (none for versions stored before series
    /// existed, or whose series could not be computed).
    pub has_residuals: bool,
}

impl CalibrationRecord {
    /// The uplink table of a stored version: only an approved or uplinked version is exportable;
    /// valid from the end of its window, open-ended.
    pub fn uplink_table(&self, satellite: &str, sensor: &str) -> Result<UplinkTable, UplinkError> {
        let record = self;
        if !matches!(
            record.status,
            CalibrationStatus::Approved | CalibrationStatus::Uplinked
        ) {
            return Err(UplinkError::NotExportable {
                version: record.version,
                status: record.status.to_string(),
            });
        }
        let version = u32::try_from(record.version).map_err(|_| UplinkError::Field {
            field: "version",
            reason: format!("{} is outside 1..={}", record.version, u32::MAX),
        })?;
        let body = &record.body;
        // A vector version's table gives the body-frame field: C = Q (I + D) is stored, and
        // the bias and channel coefficients are rotated by Q (see `crate::uplink`).
        let rotate = |v: &[f64; 3]| match &body.vector {
            Some(vector) => mat_vec(&vector.rotation, v),
            None => *v,
        };
        let aux = match &body.vector {
            Some(vector) => &vector.aux[..],
            None => body.model.as_ref().map_or(&[][..], |m| &m.aux[..]),
        };
        UplinkTable::new(UplinkFields {
            satellite: satellite.to_string(),
            sensor: sensor.to_string(),
            version,
            method: body.method,
            fit: body.fit,
            correction: body.correction,
            bias_nt: rotate(&body.bias),
            valid_from: body.window.end,
            valid_to: None,
            input_sha256: body.input_sha256.clone(),
            aux: aux
                .iter()
                .map(|a| UplinkAux {
                    name: a.name.clone(),
                    reference: a.reference,
                    bias_nt_per_unit: rotate(&a.bias_nt_per_unit),
                })
                .collect(),
            misalignment_deg: body
                .vector
                .as_ref()
                .map(|v| v.misalignment.rotation_vector_deg),
        })
    }
}

/// `m v` for a row-major 3×3 matrix.
fn mat_vec(m: &[[f64; 3]; 3], v: &[f64; 3]) -> [f64; 3] {
    std::array::from_fn(|i| m[i][0] * v[0] + m[i][1] * v[1] + m[i][2] * v[2])
}

/// A page of a sensor's version list (newest first): the versions numbered below `before`
/// (all when `None`), at most `limit` of them (all when `None`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Page {
    /// Only versions with a smaller number.
    pub before: Option<i64>,
    /// At most this many.
    pub limit: Option<u32>,
}

impl Page {
    fn before_or_all(self) -> i64 {
        self.before.unwrap_or(i64::MAX)
    }

    /// `i64::MAX` for no limit (valid on both backends).
    fn limit_or_all(self) -> i64 {
        self.limit.map_or(i64::MAX, i64::from)
    }
}

/// A version's record columns with the digest of its document (the summary form of the list).
#[derive(Debug, Clone, PartialEq)]
pub struct DigestRecord {
    /// Version number.
    pub version: i64,
    /// Lifecycle state.
    pub status: CalibrationStatus,
    /// When it was computed.
    pub created: Epoch,
    /// What the summary shows of the document.
    pub digest: VersionDigest,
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

/// A `calibration_events` row.
#[derive(sqlx::FromRow)]
struct EventRow {
    from_status: Option<String>,
    to_status: String,
    actor: String,
    note: Option<String>,
    at_ns: i64,
}

impl TryFrom<EventRow> for CalibrationEvent {
    type Error = StoreError;
    fn try_from(row: EventRow) -> Result<Self, StoreError> {
        Ok(CalibrationEvent {
            from: row
                .from_status
                .map(|f| decode(&f, "calibration status"))
                .transpose()?,
            to: decode(&row.to_status, "calibration status")?,
            actor: row.actor,
            note: row.note,
            at: Epoch::from_unix_ns(row.at_ns).to_rfc3339(),
        })
    }
}

const COLUMNS: &str = "sensor_key, version, status, job_id, start_ns, end_ns, body, created_ns, \
    CASE WHEN EXISTS (SELECT 1 FROM calibration_residuals r WHERE r.sensor_key = calibrations.sensor_key \
    AND r.version = calibrations.version) THEN 1 ELSE 0 END AS has_residuals";

/// A `calibrations` row as stored.
#[derive(sqlx::FromRow)]
struct CalibrationRow {
    sensor_key: i64,
    version: i64,
    status: CalibrationStatus,
    job_id: Option<String>,
    start_ns: i64,
    end_ns: i64,
    body: String,
    created_ns: i64,
    /// 1 or 0.
    has_residuals: i64,
}

impl TryFrom<CalibrationRow> for CalibrationRecord {
    type Error = StoreError;
    fn try_from(row: CalibrationRow) -> Result<Self, StoreError> {
        let body = StoredVersion::from_json(&row.body).map_err(|e| {
            StoreError::Corrupt(format!(
                "calibration version {} of sensor {}: {e}",
                row.version, row.sensor_key
            ))
        })?;
        Ok(CalibrationRecord {
            sensor_key: row.sensor_key,
            version: row.version,
            status: row.status,
            job_id: row.job_id,
            start: Epoch::from_unix_ns(row.start_ns),
            end: Epoch::from_unix_ns(row.end_ns),
            body,
            created: Epoch::from_unix_ns(row.created_ns),
            has_residuals: row.has_residuals != 0,
        })
    }
}

/// The PostgreSQL advisory lock that serialises the versions of one sensor.
fn versions_lock(sensor_key: i64) -> String {
    format!("versions:{sensor_key}")
}

/// Inserts a version with the next number of its sensor, inside `tx`; returns the number.
pub(crate) async fn insert_version(
    tx: &mut Transaction<'static, Any>,
    c: &NewCalibration,
    job_id: Option<&str>,
    actor: &str,
) -> Result<i64, StoreError> {
    // Numbering and lifecycle of one sensor's versions take turns across instances.
    lock_named(tx, &versions_lock(c.sensor_key)).await?;
    let version: i64 =
        query_scalar("SELECT COALESCE(MAX(version), 0) + 1 FROM calibrations WHERE sensor_key = ?")
            .bind(c.sensor_key)
            .fetch_one(&mut **tx)
            .await?;
    let body = c
        .body
        .to_json()
        .map_err(|e| StoreError::Corrupt(format!("calibration body: {e}")))?;
    let at = now().unix_ns();
    query(
        "INSERT INTO calibrations (sensor_key, version, status, job_id, method, fit, start_ns, end_ns, input_sha256, body, created_ns) \
         VALUES (?, ?, 'candidate', ?, ?, ?, ?, ?, ?, ?, ?)",
    )
    .bind(c.sensor_key)
    .bind(version)
    .bind(job_id)
    .bind(c.body.method.as_str())
    .bind(c.body.fit.as_str())
    .bind(c.start.unix_ns())
    .bind(c.end.unix_ns())
    .bind(&c.body.input_sha256)
    .bind(body)
    .bind(at)
    .execute(&mut **tx)
    .await?;
    if let Some(series) = &c.residuals {
        super::residuals::insert(
            tx,
            c.sensor_key,
            version,
            series,
            c.axis_residuals.as_deref(),
        )
        .await?;
    }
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
    tx: &mut Transaction<'static, Any>,
    sensor_key: i64,
    version: i64,
    from: Option<CalibrationStatus>,
    to: CalibrationStatus,
    actor: &str,
    note: Option<&str>,
    at_ns: i64,
) -> Result<(), StoreError> {
    query(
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
    /// The rows of a sensor's versions in `page`, newest first.
    async fn page_rows(
        &self,
        sensor_key: i64,
        page: Page,
    ) -> Result<Vec<CalibrationRow>, StoreError> {
        Ok(query_as(format!(
            "SELECT {COLUMNS} FROM calibrations WHERE sensor_key = ? AND version < ? ORDER BY version DESC LIMIT ?"
        ))
        .bind(sensor_key)
        .bind(page.before_or_all())
        .bind(page.limit_or_all())
        .fetch_all(self.pool())
        .await?)
    }

    /// The versions of a sensor in `page`, newest first.
    pub async fn calibrations(
        &self,
        sensor_key: i64,
        page: Page,
    ) -> Result<Vec<CalibrationRecord>, StoreError> {
        let rows = self.page_rows(sensor_key, page).await?;
        rows.into_iter().map(CalibrationRecord::try_from).collect()
    }

    /// The digests of the versions of a sensor in `page`, newest first: the record columns and
    /// [`VersionDigest`] of each document, without its history.
    pub async fn calibration_digests(
        &self,
        sensor_key: i64,
        page: Page,
    ) -> Result<Vec<DigestRecord>, StoreError> {
        let rows = self.page_rows(sensor_key, page).await?;
        rows.into_iter()
            .map(|row| {
                let digest = VersionDigest::from_json(&row.body).map_err(|e| {
                    StoreError::Corrupt(format!(
                        "calibration version {} of sensor {}: {e}",
                        row.version, row.sensor_key
                    ))
                })?;
                Ok(DigestRecord {
                    version: row.version,
                    status: row.status,
                    created: Epoch::from_unix_ns(row.created_ns),
                    digest,
                })
            })
            .collect()
    }

    /// One version.
    pub async fn calibration(
        &self,
        sensor_key: i64,
        version: i64,
    ) -> Result<CalibrationRecord, StoreError> {
        let row: CalibrationRow = query_as(format!(
            "SELECT {COLUMNS} FROM calibrations WHERE sensor_key = ? AND version = ?"
        ))
        .bind(sensor_key)
        .bind(version)
        .fetch_optional(self.pool())
        .await?
        .ok_or_else(|| StoreError::NotFound(format!("calibration version {version}")))?;
        row.try_into()
    }

    /// The version in force: the newest approved or uplinked one.
    pub async fn current_calibration(
        &self,
        sensor_key: i64,
    ) -> Result<Option<CalibrationRecord>, StoreError> {
        let row: Option<CalibrationRow> = query_as(format!(
            "SELECT {COLUMNS} FROM calibrations WHERE sensor_key = ? AND status IN ('approved', 'uplinked') ORDER BY version DESC LIMIT 1"
        ))
        .bind(sensor_key)
        .fetch_optional(self.pool())
        .await?;
        row.map(CalibrationRecord::try_from).transpose()
    }

    /// The number of the version in force (the newest approved or uplinked one), without
    /// reading its document.
    pub async fn in_force_version(&self, sensor_key: i64) -> Result<Option<i64>, StoreError> {
        Ok(query_scalar(
            "SELECT MAX(version) FROM calibrations WHERE sensor_key = ? AND status IN ('approved', 'uplinked')",
        )
        .bind(sensor_key)
        .fetch_one(self.pool())
        .await?)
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
        let mut tx = self
            .begin_write(Lock::Named(&versions_lock(sensor_key)))
            .await?;
        let status: Option<String> =
            query_scalar("SELECT status FROM calibrations WHERE sensor_key = ? AND version = ?")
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
            let others: Vec<i64> = query_scalar("SELECT version FROM calibrations WHERE sensor_key = ? AND status = ? AND version <> ?")
                .bind(sensor_key)
                .bind(to.as_str())
                .bind(version)
                .fetch_all(&mut *tx)
                .await?;
            for other in others {
                query("UPDATE calibrations SET status = 'superseded' WHERE sensor_key = ? AND version = ?")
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
        query("UPDATE calibrations SET status = ? WHERE sensor_key = ? AND version = ?")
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
        let rows: Vec<EventRow> = query_as(
            "SELECT from_status, to_status, actor, note, at_ns FROM calibration_events WHERE sensor_key = ? AND version = ? ORDER BY id",
        )
        .bind(sensor_key)
        .bind(version)
        .fetch_all(self.pool())
        .await?;
        rows.into_iter().map(CalibrationEvent::try_from).collect()
    }
}
