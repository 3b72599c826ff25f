//! Uploaded ephemerides: the original text, its kind, frame and parsed usable span.

use sha2::{Digest, Sha256};

use super::{Store, StoreError, now};
use super::{query_as, query_scalar};
use crate::time::Epoch;

/// An ephemeris to store.
#[derive(Debug, Clone)]
pub struct NewEphemeris<'a> {
    /// Satellite it belongs to.
    pub satellite_id: &'a str,
    /// `oem`, `tle` or `csv`.
    pub kind: &'a str,
    /// The frame stated by the caller (state-vector CSV) or the file, if any.
    pub frame: Option<&'a str>,
    /// OBJECT_NAME or the TLE title, if any.
    pub object_name: Option<&'a str>,
    /// First usable instant.
    pub start: Epoch,
    /// Last usable instant.
    pub end: Epoch,
    /// The text as uploaded.
    pub text: &'a str,
}

/// A stored ephemeris (without its text).
#[derive(Debug, Clone, PartialEq)]
pub struct EphemerisRecord {
    /// Store id.
    pub id: i64,
    /// Satellite it belongs to.
    pub satellite_id: String,
    /// `oem`, `tle` or `csv`.
    pub kind: String,
    /// Frame, if stated.
    pub frame: Option<String>,
    /// OBJECT_NAME or the TLE title, if any.
    pub object_name: Option<String>,
    /// First usable instant.
    pub start: Epoch,
    /// Last usable instant.
    pub end: Epoch,
    /// SHA-256 of the text, hex.
    pub sha256: String,
    /// When it was uploaded.
    pub created: Epoch,
}

const COLUMNS: &str =
    "id, satellite_id, kind, frame, object_name, start_ns, end_ns, sha256, created_ns";

/// An `ephemerides` row as selected by [`COLUMNS`].
#[derive(sqlx::FromRow)]
struct EphemerisRow {
    id: i64,
    satellite_id: String,
    kind: String,
    frame: Option<String>,
    object_name: Option<String>,
    start_ns: i64,
    end_ns: i64,
    sha256: String,
    created_ns: i64,
}

impl From<EphemerisRow> for EphemerisRecord {
    fn from(row: EphemerisRow) -> Self {
        EphemerisRecord {
            id: row.id,
            satellite_id: row.satellite_id,
            kind: row.kind,
            frame: row.frame,
            object_name: row.object_name,
            start: Epoch::from_unix_ns(row.start_ns),
            end: Epoch::from_unix_ns(row.end_ns),
            sha256: row.sha256,
            created: Epoch::from_unix_ns(row.created_ns),
        }
    }
}

/// Lower-case hex SHA-256 of bytes.
pub fn sha256_hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

impl Store {
    /// Stores an ephemeris of an existing satellite.
    pub async fn insert_ephemeris(
        &self,
        e: &NewEphemeris<'_>,
    ) -> Result<EphemerisRecord, StoreError> {
        self.satellite(e.satellite_id).await?;
        let created = now();
        let sha256 = sha256_hex(e.text.as_bytes());
        let id: i64 = query_scalar(
            "INSERT INTO ephemerides (satellite_id, kind, frame, object_name, start_ns, end_ns, sha256, text, created_ns) \
             VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?) RETURNING id",
        )
        .bind(e.satellite_id)
        .bind(e.kind)
        .bind(e.frame)
        .bind(e.object_name)
        .bind(e.start.unix_ns())
        .bind(e.end.unix_ns())
        .bind(&sha256)
        .bind(e.text)
        .bind(created.unix_ns())
        .fetch_one(self.pool())
        .await?;
        Ok(EphemerisRecord {
            id,
            satellite_id: e.satellite_id.to_string(),
            kind: e.kind.to_string(),
            frame: e.frame.map(str::to_string),
            object_name: e.object_name.map(str::to_string),
            start: e.start,
            end: e.end,
            sha256,
            created,
        })
    }

    /// The ephemerides of a satellite, newest first.
    pub async fn ephemerides(
        &self,
        satellite_id: &str,
    ) -> Result<Vec<EphemerisRecord>, StoreError> {
        self.satellite(satellite_id).await?;
        let rows: Vec<EphemerisRow> = query_as(format!(
            "SELECT {COLUMNS} FROM ephemerides WHERE satellite_id = ? ORDER BY created_ns DESC, id DESC"
        ))
        .bind(satellite_id)
        .fetch_all(self.pool())
        .await?;
        Ok(rows.into_iter().map(EphemerisRecord::from).collect())
    }

    /// The ephemerides of a satellite whose span contains `[start, end]`, newest first.
    pub async fn ephemerides_covering(
        &self,
        satellite_id: &str,
        start: Epoch,
        end: Epoch,
    ) -> Result<Vec<EphemerisRecord>, StoreError> {
        let rows: Vec<EphemerisRow> = query_as(format!(
            "SELECT {COLUMNS} FROM ephemerides WHERE satellite_id = ? AND start_ns <= ? AND end_ns >= ? \
             ORDER BY created_ns DESC, id DESC"
        ))
        .bind(satellite_id)
        .bind(start.unix_ns())
        .bind(end.unix_ns())
        .fetch_all(self.pool())
        .await?;
        Ok(rows.into_iter().map(EphemerisRecord::from).collect())
    }

    /// The text of a stored ephemeris.
    pub async fn ephemeris_text(&self, id: i64) -> Result<String, StoreError> {
        query_scalar("SELECT text FROM ephemerides WHERE id = ?")
            .bind(id)
            .fetch_optional(self.pool())
            .await?
            .ok_or_else(|| StoreError::NotFound(format!("ephemeris {id}")))
    }
}
