//! Uploaded attitude histories: the original text, its kind, the frames of its segments, its
//! parsed usable span and record count (the design of [`super::ephemerides`]).

use super::ephemerides::sha256_hex;
use super::{Store, StoreError, now};
use super::{query_as, query_scalar};
use crate::time::Epoch;

/// The two stored forms of an attitude upload.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize, utoipa::ToSchema,
)]
#[serde(rename_all = "lowercase")]
pub enum AttitudeUploadKind {
    /// A CCSDS AEM in KVN form.
    Aem,
    /// The attitude CSV `time,qw,qx,qy,qz` (its frame given with the upload).
    Csv,
}

impl AttitudeUploadKind {
    /// The stored name (`aem` or `csv`).
    pub fn name(self) -> &'static str {
        match self {
            Self::Aem => "aem",
            Self::Csv => "csv",
        }
    }

    /// The kind of a stored name.
    pub fn from_name(name: &str) -> Option<Self> {
        match name {
            "aem" => Some(Self::Aem),
            "csv" => Some(Self::Csv),
            _ => None,
        }
    }
}

/// An attitude history to store.
#[derive(Debug, Clone)]
pub struct NewAttitude<'a> {
    /// Satellite it belongs to.
    pub satellite_id: &'a str,
    /// Its form.
    pub kind: AttitudeUploadKind,
    /// The distinct reference frames of its segments, canonical names (`EME2000`, `GCRF`,
    /// `ICRF`, `ITRF`), in order of first use.
    pub frames: Vec<String>,
    /// OBJECT_NAME of an AEM, if any.
    pub object_name: Option<&'a str>,
    /// First usable instant (UTC).
    pub start: Epoch,
    /// Last usable instant (UTC).
    pub end: Epoch,
    /// Attitude records in all segments.
    pub records: usize,
    /// The text as uploaded.
    pub text: &'a str,
}

/// A stored attitude history (without its text).
#[derive(Debug, Clone, PartialEq)]
pub struct AttitudeRecordStored {
    /// Store id.
    pub id: i64,
    /// Satellite it belongs to.
    pub satellite_id: String,
    /// Its form.
    pub kind: AttitudeUploadKind,
    /// The distinct reference frames of its segments, in order of first use.
    pub frames: Vec<String>,
    /// OBJECT_NAME of an AEM, if any.
    pub object_name: Option<String>,
    /// First usable instant (UTC).
    pub start: Epoch,
    /// Last usable instant (UTC).
    pub end: Epoch,
    /// Attitude records in all segments.
    pub records: usize,
    /// SHA-256 of the text, hex.
    pub sha256: String,
    /// When it was uploaded.
    pub created: Epoch,
}

const COLUMNS: &str =
    "id, satellite_id, kind, frames, object_name, start_ns, end_ns, records, sha256, created_ns";

/// An `attitudes` row as selected by [`COLUMNS`].
#[derive(sqlx::FromRow)]
struct AttitudeRow {
    id: i64,
    satellite_id: String,
    kind: String,
    frames: String,
    object_name: Option<String>,
    start_ns: i64,
    end_ns: i64,
    records: i64,
    sha256: String,
    created_ns: i64,
}

impl TryFrom<AttitudeRow> for AttitudeRecordStored {
    type Error = StoreError;
    fn try_from(row: AttitudeRow) -> Result<Self, StoreError> {
        let kind = AttitudeUploadKind::from_name(&row.kind).ok_or_else(|| {
            StoreError::Corrupt(format!("attitude {}: kind {:?}", row.id, row.kind))
        })?;
        Ok(Self {
            id: row.id,
            satellite_id: row.satellite_id,
            kind,
            frames: row
                .frames
                .split(' ')
                .filter(|f| !f.is_empty())
                .map(str::to_string)
                .collect(),
            object_name: row.object_name,
            start: Epoch::from_unix_ns(row.start_ns),
            end: Epoch::from_unix_ns(row.end_ns),
            records: usize::try_from(row.records).unwrap_or(0),
            sha256: row.sha256,
            created: Epoch::from_unix_ns(row.created_ns),
        })
    }
}

impl Store {
    /// Stores an attitude history of an existing satellite (one statement: all or nothing).
    pub async fn insert_attitude(
        &self,
        a: &NewAttitude<'_>,
    ) -> Result<AttitudeRecordStored, StoreError> {
        self.satellite(a.satellite_id).await?;
        let created = now();
        let sha256 = sha256_hex(a.text.as_bytes());
        let records = i64::try_from(a.records)
            .map_err(|_| StoreError::Corrupt(format!("{} attitude records", a.records)))?;
        let id: i64 = query_scalar(
            "INSERT INTO attitudes (satellite_id, kind, frames, object_name, start_ns, end_ns, records, sha256, text, created_ns) \
             VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?) RETURNING id",
        )
        .bind(a.satellite_id)
        .bind(a.kind.name())
        .bind(a.frames.join(" "))
        .bind(a.object_name)
        .bind(a.start.unix_ns())
        .bind(a.end.unix_ns())
        .bind(records)
        .bind(&sha256)
        .bind(a.text)
        .bind(created.unix_ns())
        .fetch_one(self.pool())
        .await?;
        Ok(AttitudeRecordStored {
            id,
            satellite_id: a.satellite_id.to_string(),
            kind: a.kind,
            frames: a.frames.clone(),
            object_name: a.object_name.map(str::to_string),
            start: a.start,
            end: a.end,
            records: a.records,
            sha256,
            created,
        })
    }

    /// The attitude histories of a satellite, newest first.
    pub async fn attitudes(
        &self,
        satellite_id: &str,
    ) -> Result<Vec<AttitudeRecordStored>, StoreError> {
        self.satellite(satellite_id).await?;
        let rows: Vec<AttitudeRow> = query_as(format!(
            "SELECT {COLUMNS} FROM attitudes WHERE satellite_id = ? ORDER BY created_ns DESC, id DESC"
        ))
        .bind(satellite_id)
        .fetch_all(self.pool())
        .await?;
        rows.into_iter().map(TryInto::try_into).collect()
    }

    /// The attitude histories of a satellite whose span meets `[start, end]`, newest first.
    pub async fn attitudes_meeting(
        &self,
        satellite_id: &str,
        start: Epoch,
        end: Epoch,
    ) -> Result<Vec<AttitudeRecordStored>, StoreError> {
        let rows: Vec<AttitudeRow> = query_as(format!(
            "SELECT {COLUMNS} FROM attitudes WHERE satellite_id = ? AND start_ns <= ? AND end_ns >= ? \
             ORDER BY created_ns DESC, id DESC"
        ))
        .bind(satellite_id)
        .bind(end.unix_ns())
        .bind(start.unix_ns())
        .fetch_all(self.pool())
        .await?;
        rows.into_iter().map(TryInto::try_into).collect()
    }

    /// The text of a stored attitude history.
    pub async fn attitude_text(&self, id: i64) -> Result<String, StoreError> {
        query_scalar("SELECT text FROM attitudes WHERE id = ?")
            .bind(id)
            .fetch_optional(self.pool())
            .await?
            .ok_or_else(|| StoreError::NotFound(format!("attitude {id}")))
    }
}
