//! Earth-orientation (EOP) tables uploaded over the API: the IERS text as received, with its
//! format, SHA-256, span and row count.
//!
//! Every upload is a new row; the newest (highest id) is the one in force and older ones stay,
//! so the SHA-256 and span a calibration version recorded can be checked against the text it
//! names. The text is stored rather than parsed rows: a reader parses it again with
//! [`parse_iers`](crate::orbit::eop::parse_iers), which the upload already did once.

use sqlx::Row;
use sqlx::any::AnyRow;

use super::ephemerides::sha256_hex;
use super::{Lock, query, query_scalar};
use super::{Store, StoreError, decode, now};
use crate::orbit::EarthOrientation;
use crate::orbit::eop::EopFormat;
use crate::time::Epoch;

/// A stored Earth-orientation upload (without its text).
#[derive(Debug, Clone, PartialEq)]
pub struct EarthOrientationRecord {
    /// Upload number, increasing: the highest is the one in force.
    pub id: i64,
    /// The IERS format of the text.
    pub format: EopFormat,
    /// SHA-256 (hex) of the uploaded text.
    pub sha256: String,
    /// MJD (UTC) of the first row.
    pub first_mjd: f64,
    /// MJD (UTC) of the last row.
    pub last_mjd: f64,
    /// The instant of the first row (0h UTC of its MJD for a daily table).
    pub first: Epoch,
    /// The instant of the last row.
    pub last: Epoch,
    /// Number of rows of the table.
    pub rows: usize,
    /// The name of the token that uploaded it, if known.
    pub uploaded_by: Option<String>,
    /// When it was stored.
    pub created: Epoch,
}

/// The Earth-orientation upload in force: its record and the text as uploaded (parse it with
/// [`parse_iers`](crate::orbit::eop::parse_iers)).
#[derive(Debug, Clone, PartialEq)]
pub struct StoredEarthOrientation {
    /// The record.
    pub record: EarthOrientationRecord,
    /// The uploaded IERS text.
    pub text: String,
}

const COLUMNS: &str = "id, format, sha256, first_mjd, last_mjd, first_ns, last_ns, row_count, \
                       uploaded_by, created_ns";

fn record_from(row: &AnyRow) -> Result<EarthOrientationRecord, StoreError> {
    let rows: i64 = row.try_get("row_count")?;
    let format: String = row.try_get("format")?;
    Ok(EarthOrientationRecord {
        id: row.try_get("id")?,
        format: decode(&format, "EOP format")?,
        sha256: row.try_get("sha256")?,
        first_mjd: row.try_get("first_mjd")?,
        last_mjd: row.try_get("last_mjd")?,
        first: Epoch::from_unix_ns(row.try_get("first_ns")?),
        last: Epoch::from_unix_ns(row.try_get("last_ns")?),
        rows: usize::try_from(rows)
            .map_err(|_| StoreError::Corrupt(format!("EOP row count {rows}")))?,
        uploaded_by: row.try_get("uploaded_by")?,
        created: Epoch::from_unix_ns(row.try_get("created_ns")?),
    })
}

impl Store {
    /// Stores an Earth-orientation upload: `text` as received, `format` and `table` what
    /// [`parse_iers`](crate::orbit::eop::parse_iers) made of it, `uploaded_by` the token name.
    /// It becomes the one in force; earlier uploads are kept. Commits under the store's gate.
    /// A `table` without rows is a `Conflict` (nothing stored).
    pub async fn insert_earth_orientation(
        &self,
        format: EopFormat,
        table: &EarthOrientation,
        text: &str,
        uploaded_by: Option<&str>,
    ) -> Result<EarthOrientationRecord, StoreError> {
        let (Some((first_mjd, last_mjd)), Some((first, last))) =
            (table.table_mjd_range(), table.table_span())
        else {
            return Err(StoreError::Conflict(
                "the Earth-orientation table has no rows".into(),
            ));
        };
        let rows = table.row_count();
        let sha256 = sha256_hex(text.as_bytes());
        let created = now();
        let mut tx = self.begin_write(Lock::Rows).await?;
        let id: i64 = query_scalar(
            "INSERT INTO earth_orientation (format, sha256, first_mjd, last_mjd, first_ns, \
             last_ns, row_count, text, uploaded_by, created_ns) \
             VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?) RETURNING id",
        )
        .bind(format.as_str())
        .bind(&sha256)
        .bind(first_mjd)
        .bind(last_mjd)
        .bind(first.unix_ns())
        .bind(last.unix_ns())
        .bind(i64::try_from(rows).unwrap_or(i64::MAX))
        .bind(text)
        .bind(uploaded_by)
        .bind(created.unix_ns())
        .fetch_one(&mut *tx)
        .await?;
        self.begin_commit()?;
        tx.commit().await?;
        Ok(EarthOrientationRecord {
            id,
            format,
            sha256,
            first_mjd,
            last_mjd,
            first,
            last,
            rows,
            uploaded_by: uploaded_by.map(str::to_string),
            created,
        })
    }

    /// The Earth-orientation upload in force (the newest) with its text; `None` when none was
    /// uploaded.
    pub async fn earth_orientation(&self) -> Result<Option<StoredEarthOrientation>, StoreError> {
        let row = query(format!(
            "SELECT {COLUMNS}, text FROM earth_orientation ORDER BY id DESC LIMIT 1"
        ))
        .fetch_optional(self.pool())
        .await?;
        row.map(|row| {
            Ok(StoredEarthOrientation {
                record: record_from(&row)?,
                text: row.try_get("text")?,
            })
        })
        .transpose()
    }

    /// Every Earth-orientation upload, newest first, without their texts.
    pub async fn earth_orientation_history(
        &self,
    ) -> Result<Vec<EarthOrientationRecord>, StoreError> {
        let rows = query(format!(
            "SELECT {COLUMNS} FROM earth_orientation ORDER BY id DESC"
        ))
        .fetch_all(self.pool())
        .await?;
        rows.iter().map(record_from).collect()
    }

    /// One Earth-orientation upload with its text, by SHA-256 (the newest of that content);
    /// `NotFound` when no upload has it. What a version's recorded SHA-256 is checked against.
    pub async fn earth_orientation_by_sha256(
        &self,
        sha256: &str,
    ) -> Result<StoredEarthOrientation, StoreError> {
        let row = query(format!(
            "SELECT {COLUMNS}, text FROM earth_orientation WHERE sha256 = ? ORDER BY id DESC LIMIT 1"
        ))
        .bind(sha256)
        .fetch_optional(self.pool())
        .await?
        .ok_or_else(|| StoreError::NotFound(format!("Earth-orientation upload {sha256:?}")))?;
        Ok(StoredEarthOrientation {
            record: record_from(&row)?,
            text: row.try_get("text")?,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::orbit::eop::parse_iers;

    const C04: &str = "2016  12  31  57753   0.017591   0.283226   0.5935430   0.0012000   0.000160  -0.000050   0.000030   0.000030  0.0000100  0.0000100    0.000060    0.000060\n\
2017   1   1  57754   0.017026   0.283690  -0.4074680   0.0012000   0.000166  -0.000050   0.000030   0.000030  0.0000100  0.0000100    0.000060    0.000060\n";

    #[tokio::test]
    async fn the_newest_upload_is_in_force_and_the_history_stays() {
        let dir = tempfile::tempdir().unwrap();
        let store = Store::open(&dir.path().join("m.db")).await.unwrap();
        assert_eq!(store.earth_orientation().await.unwrap(), None);
        let (format, table) = parse_iers(C04).unwrap();
        let first = store
            .insert_earth_orientation(format, &table, C04, Some("ops"))
            .await
            .unwrap();
        assert_eq!(first.rows, 2);
        assert_eq!(first.first.to_rfc3339(), "2016-12-31T00:00:00Z");
        let second_text = C04.lines().next().unwrap();
        let (format, table) = parse_iers(second_text).unwrap();
        let second = store
            .insert_earth_orientation(format, &table, second_text, None)
            .await
            .unwrap();
        assert!(second.id > first.id);
        let current = store.earth_orientation().await.unwrap().unwrap();
        assert_eq!(current.record, second);
        assert_eq!(current.text, second_text);
        let history = store.earth_orientation_history().await.unwrap();
        assert_eq!(history, vec![second, first.clone()]);
        let old = store
            .earth_orientation_by_sha256(&first.sha256)
            .await
            .unwrap();
        assert_eq!(old.record, first);
        assert_eq!(old.text, C04);
        assert!(matches!(
            store.earth_orientation_by_sha256("00").await,
            Err(StoreError::NotFound(_))
        ));
        assert!(matches!(
            store
                .insert_earth_orientation(EopFormat::C04, &EarthOrientation::none(), "", None)
                .await,
            Err(StoreError::Conflict(_))
        ));
    }
}
