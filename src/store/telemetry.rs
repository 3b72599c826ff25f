//! Telemetry samples: all-or-nothing ingest with duplicate and conflict counting, and window
//! reads; with their auxiliary channels (see [`super::telemetry_aux`] for the stored form).

use std::collections::{HashMap, HashSet};

use sqlx::Row;

use super::telemetry_aux::{ColumnBuilder, Dictionary, encode_rows};
use super::{Store, StoreError};
use crate::calibration::flight::Channel;
use crate::telemetry::{AuxColumns, TelemetryBatch, TelemetrySample};
use crate::time::Epoch;

/// What an ingest did.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub struct IngestCounts {
    /// Samples in the request.
    pub received: usize,
    /// Samples newly stored.
    pub stored: usize,
    /// Samples not stored because the sensor already had a sample at that instant (or the
    /// request repeated it) with the same field values and the same channel values (bit for
    /// bit; a channel absent in both counts as the same).
    pub duplicates: usize,
    /// Samples not stored because the sensor already had a sample at that instant (or the
    /// request repeated it) with different field or channel values; the first stored sample
    /// (vector and channels) is kept.
    pub conflicts: usize,
}

/// Rows per INSERT statement (6 parameters each; SQLite allows 32 766).
const ROWS_PER_STATEMENT: usize = 1000;

/// Instants per lookup of stored values (one parameter each).
const INSTANTS_PER_LOOKUP: usize = 1000;

fn insert_sql(rows: usize) -> String {
    let mut sql = String::with_capacity(96 + rows * 12);
    sql.push_str(
        "INSERT OR IGNORE INTO telemetry (sensor_key, t_ns, bx_nt, by_nt, bz_nt, aux) VALUES ",
    );
    for i in 0..rows {
        if i > 0 {
            sql.push(',');
        }
        sql.push_str("(?,?,?,?,?,?)");
    }
    sql.push_str(" RETURNING t_ns");
    sql
}

fn lookup_sql(instants: usize) -> String {
    let mut sql = String::from(
        "SELECT t_ns, bx_nt, by_nt, bz_nt, aux FROM telemetry WHERE sensor_key = ? AND t_ns IN (",
    );
    for i in 0..instants {
        if i > 0 {
            sql.push(',');
        }
        sql.push('?');
    }
    sql.push(')');
    sql
}

impl Store {
    /// Stores samples of a sensor in one transaction: all or nothing. A sample at an instant
    /// the sensor already has (or that the request repeats) is not stored: it is counted as a
    /// duplicate when its values are the stored ones, as a conflict otherwise.
    pub async fn insert_telemetry(
        &self,
        sensor_key: i64,
        samples: &[TelemetrySample],
    ) -> Result<IngestCounts, StoreError> {
        self.insert_telemetry_with_aux(sensor_key, samples, &AuxColumns::new())
            .await
    }

    /// [`Self::insert_telemetry`] for samples with auxiliary channels: row `k` of `aux` belongs
    /// to `samples[k]` (an `aux` without channels: none). A channel the sensor has not had
    /// before is added to its dictionary in the same transaction.
    pub async fn insert_telemetry_with_aux(
        &self,
        sensor_key: i64,
        samples: &[TelemetrySample],
        aux: &AuxColumns,
    ) -> Result<IngestCounts, StoreError> {
        let counts = self
            .insert_telemetry_many(&[(sensor_key, samples, aux)])
            .await?;
        counts
            .first()
            .copied()
            .ok_or_else(|| StoreError::Corrupt("no counts for the batch".into()))
    }

    /// Stores the samples (with their channels, as in [`Self::insert_telemetry_with_aux`]) of
    /// several sensors in one transaction (all or nothing), returning the counts per entry.
    /// Under a [`WriteGate`](super::WriteGate) the commit happens only if the gate allows it.
    pub async fn insert_telemetry_many(
        &self,
        batches: &[(i64, &[TelemetrySample], &AuxColumns)],
    ) -> Result<Vec<IngestCounts>, StoreError> {
        let mut tx = self.pool().begin_with("BEGIN IMMEDIATE").await?;
        let full_sql = insert_sql(ROWS_PER_STATEMENT);
        let mut counts = Vec::with_capacity(batches.len());
        for &(sensor_key, samples, aux) in batches {
            let blobs = if aux.is_empty() {
                Vec::new()
            } else {
                if aux.rows() != samples.len() {
                    return Err(StoreError::Corrupt(format!(
                        "auxiliary channels for {} samples given with {} samples",
                        aux.rows(),
                        samples.len()
                    )));
                }
                let mut dictionary = Dictionary::load(&mut tx, sensor_key).await?;
                let names = aux.channels().iter().map(|c| c.name.as_str());
                let ids = dictionary.ids_for(&mut tx, sensor_key, names).await?;
                encode_rows(aux, &ids)
            };
            let blob = |k: usize| blobs.get(k).and_then(Option::as_deref);
            let mut inserted: Vec<i64> = Vec::new();
            for (c, chunk) in samples.chunks(ROWS_PER_STATEMENT).enumerate() {
                let sql = if chunk.len() == ROWS_PER_STATEMENT {
                    full_sql.clone()
                } else {
                    insert_sql(chunk.len())
                };
                let mut query = sqlx::query_scalar::<_, i64>(sqlx::AssertSqlSafe(sql));
                for (i, s) in chunk.iter().enumerate() {
                    query = query
                        .bind(sensor_key)
                        .bind(s.time.unix_ns())
                        .bind(s.b_nt[0])
                        .bind(s.b_nt[1])
                        .bind(s.b_nt[2])
                        .bind(blob(c * ROWS_PER_STATEMENT + i));
                }
                inserted.extend(query.fetch_all(&mut *tx).await?);
            }
            let stored = inserted.len();
            let mut conflicts = 0;
            if stored < samples.len() {
                // The samples not stored: every occurrence of an instant but the inserted one
                // (SQLite inserts the rows of a statement in order, so the first occurrence).
                let mut fresh: HashSet<i64> = inserted.into_iter().collect();
                let rejected: Vec<(&TelemetrySample, Option<&[u8]>)> = samples
                    .iter()
                    .enumerate()
                    .filter(|(_, s)| !fresh.remove(&s.time.unix_ns()))
                    .map(|(k, s)| (s, blob(k)))
                    .collect();
                let mut instants: Vec<i64> =
                    rejected.iter().map(|(s, _)| s.time.unix_ns()).collect();
                instants.sort_unstable();
                instants.dedup();
                let mut kept: HashMap<i64, ([f64; 3], Option<Vec<u8>>)> =
                    HashMap::with_capacity(instants.len());
                for chunk in instants.chunks(INSTANTS_PER_LOOKUP) {
                    let mut query = sqlx::query_as::<_, (i64, f64, f64, f64, Option<Vec<u8>>)>(
                        sqlx::AssertSqlSafe(lookup_sql(chunk.len())),
                    )
                    .bind(sensor_key);
                    for t in chunk {
                        query = query.bind(*t);
                    }
                    for (t_ns, bx, by, bz, aux) in query.fetch_all(&mut *tx).await? {
                        kept.insert(t_ns, ([bx, by, bz], aux));
                    }
                }
                conflicts = rejected
                    .iter()
                    .filter(|(s, blob)| {
                        kept.get(&s.time.unix_ns()).is_none_or(|(b, stored)| {
                            b.map(f64::to_bits) != s.b_nt.map(f64::to_bits)
                                || stored.as_deref() != *blob
                        })
                    })
                    .count();
            }
            counts.push(IngestCounts {
                received: samples.len(),
                stored,
                duplicates: samples.len() - stored - conflicts,
                conflicts,
            });
        }
        self.begin_commit()?;
        tx.commit().await?;
        Ok(counts)
    }

    /// The samples of a sensor with `start <= time < end`, in time order, at most `limit`
    /// (`None`: all).
    pub async fn telemetry(
        &self,
        sensor_key: i64,
        start: Epoch,
        end: Epoch,
    ) -> Result<Vec<TelemetrySample>, StoreError> {
        self.telemetry_page(sensor_key, start, end, None).await
    }

    /// The first `limit` samples (all with `None`) of a sensor with `start <= time < end`, in
    /// time order.
    pub async fn telemetry_page(
        &self,
        sensor_key: i64,
        start: Epoch,
        end: Epoch,
        limit: Option<u64>,
    ) -> Result<Vec<TelemetrySample>, StoreError> {
        let limit = limit.map_or(-1, |l| i64::try_from(l).unwrap_or(i64::MAX));
        let rows: Vec<(i64, f64, f64, f64)> = sqlx::query_as(
            "SELECT t_ns, bx_nt, by_nt, bz_nt FROM telemetry WHERE sensor_key = ? AND t_ns >= ? AND t_ns < ? ORDER BY t_ns LIMIT ?",
        )
        .bind(sensor_key)
        .bind(start.unix_ns())
        .bind(end.unix_ns())
        .bind(limit)
        .fetch_all(self.pool())
        .await?;
        Ok(rows
            .into_iter()
            .map(|(t_ns, bx, by, bz)| TelemetrySample {
                time: Epoch::from_unix_ns(t_ns),
                b_nt: [bx, by, bz],
            })
            .collect())
    }

    /// The samples of a sensor with `start <= time < end` in time order, at most `limit` (`None`:
    /// all), with their auxiliary channels (one consistent read: row `k` of `aux` belongs to
    /// `samples[k]`). The channels are those present in the returned samples, in the order
    /// they first arrived at the sensor; a sample lacking one holds `NAN` in its column.
    pub async fn telemetry_batch_page(
        &self,
        sensor_key: i64,
        start: Epoch,
        end: Epoch,
        limit: Option<u64>,
    ) -> Result<TelemetryBatch, StoreError> {
        let limit = limit.map_or(-1, |l| i64::try_from(l).unwrap_or(i64::MAX));
        // One read transaction: the rows and the dictionary from the same snapshot.
        let mut tx = self.pool().begin().await?;
        let rows = sqlx::query(
            "SELECT t_ns, bx_nt, by_nt, bz_nt, aux FROM telemetry WHERE sensor_key = ? AND t_ns >= ? AND t_ns < ? ORDER BY t_ns LIMIT ?",
        )
        .bind(sensor_key)
        .bind(start.unix_ns())
        .bind(end.unix_ns())
        .bind(limit)
        .fetch_all(&mut *tx)
        .await?;
        let mut samples = Vec::with_capacity(rows.len());
        let mut columns = ColumnBuilder::default();
        for r in &rows {
            let time = Epoch::from_unix_ns(r.try_get(0)?);
            samples.push(TelemetrySample {
                time,
                b_nt: [r.try_get(1)?, r.try_get(2)?, r.try_get(3)?],
            });
            let blob: Option<&[u8]> = r.try_get(4)?;
            columns.push(blob, || format!("sensor {sensor_key}, sample {time}"))?;
        }
        let aux = if columns.is_empty() {
            AuxColumns::new()
        } else {
            columns.finish(&Dictionary::load(&mut tx, sensor_key).await?)?
        };
        tx.commit().await?;
        Ok(TelemetryBatch { samples, aux })
    }

    /// The samples and channels of a sensor with `start <= time < end`, from one consistent
    /// read: the samples are those of [`Self::telemetry`] in the same order, and the channels
    /// those of [`Self::telemetry_channels`] (one value per sample, `NAN` where absent).
    pub async fn telemetry_with_channels(
        &self,
        sensor_key: i64,
        start: Epoch,
        end: Epoch,
    ) -> Result<(Vec<TelemetrySample>, Vec<Channel>), StoreError> {
        let batch = self
            .telemetry_batch_page(sensor_key, start, end, None)
            .await?;
        Ok((batch.samples, batch.aux.into_channels()))
    }

    /// The auxiliary channels of the samples [`Self::telemetry`] returns for the same
    /// arguments: one [`Channel`] per channel present in the window, in the order the channels
    /// first arrived at the sensor, each with one value per sample in the same (time) order;
    /// a sample lacking the channel holds `f64::NAN` (stored values are always finite). Empty
    /// when no sample of the window has a channel.
    ///
    /// Two separate calls see two snapshots: an ingest between them can change the window.
    /// To get samples and channels that certainly belong together, call
    /// [`Self::telemetry_with_channels`].
    pub async fn telemetry_channels(
        &self,
        sensor_key: i64,
        start: Epoch,
        end: Epoch,
    ) -> Result<Vec<Channel>, StoreError> {
        Ok(self
            .telemetry_with_channels(sensor_key, start, end)
            .await?
            .1)
    }

    /// Number of samples of a sensor with `start <= time < end`.
    pub async fn telemetry_count(
        &self,
        sensor_key: i64,
        start: Epoch,
        end: Epoch,
    ) -> Result<i64, StoreError> {
        Ok(sqlx::query_scalar(
            "SELECT COUNT(*) FROM telemetry WHERE sensor_key = ? AND t_ns >= ? AND t_ns < ?",
        )
        .bind(sensor_key)
        .bind(start.unix_ns())
        .bind(end.unix_ns())
        .fetch_one(self.pool())
        .await?)
    }
}
