//! The stored form of telemetry (migration 0014): `telemetry_blocks`, one row per block of up
//! to [`MAX_BLOCK_SAMPLES`] consecutive samples of a sensor, encoded by
//! [`crate::telemetry::block`]; the blocks of a sensor never overlap in time. This module
//! holds the in-memory rows of a block ([`Rows`]), the block reads and writes shared by
//! ingest and read-back, and the one-time conversion of the old one-row-per-sample table.

use sqlx::{AnyConnection, AnyPool, Row};

use super::StoreError;
use super::telemetry_aux::legacy_pairs;
use super::{query, query_as, query_scalar};
use crate::telemetry::TelemetrySample;
use crate::telemetry::block::{self, Block};
use crate::time::Epoch;

/// The most samples a block holds when the service writes it.
pub(super) const MAX_BLOCK_SAMPLES: usize = 4096;

/// Old rows read per page by the conversion.
const LEGACY_PAGE_ROWS: i64 = 65_536;

/// One `telemetry_blocks` row (of a sensor known from context).
#[derive(Debug, Clone)]
pub(super) struct BlockRow {
    /// First instant, unix ns.
    pub first_ns: i64,
    /// Last instant, unix ns.
    pub last_ns: i64,
    /// Samples in the block.
    pub samples: i64,
    /// The encoded block.
    pub data: Vec<u8>,
}

/// Samples in strictly increasing time order with channel columns by key (a stored channel id,
/// or a request's column index before the ids are known). Columns may be shorter than the
/// samples: a missing tail is absent (`NaN`).
#[derive(Debug, Clone, Default)]
pub(super) struct Rows {
    pub samples: Vec<TelemetrySample>,
    pub channels: Vec<(u16, Vec<f64>)>,
}

impl Rows {
    /// The rows of a decoded block.
    pub fn from_block(block: Block) -> Self {
        Self {
            samples: block.samples,
            channels: block
                .channels
                .into_iter()
                .map(|c| (c.id, c.values))
                .collect(),
        }
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.samples.len()
    }

    /// Appends a sample with its present channel values `(key, value)` (`NaN`: absent).
    pub fn push(&mut self, sample: TelemetrySample, values: impl Iterator<Item = (u16, f64)>) {
        let k = self.samples.len();
        self.samples.push(sample);
        for (key, v) in values {
            if v.is_nan() {
                continue;
            }
            let column = match self.channels.iter().position(|(c, _)| *c == key) {
                Some(i) => i,
                None => {
                    self.channels.push((key, Vec::new()));
                    self.channels.len() - 1
                }
            };
            if let Some((_, values)) = self.channels.get_mut(column) {
                values.resize(k, f64::NAN);
                values.push(v);
            }
        }
    }

    /// The present channel values of sample `k`, `(key, value)`.
    pub fn row(&self, k: usize) -> impl Iterator<Item = (u16, f64)> + '_ {
        self.channels.iter().filter_map(move |(key, values)| {
            values
                .get(k)
                .copied()
                .filter(|v| !v.is_nan())
                .map(|v| (*key, v))
        })
    }

    /// Sample `k` and its channel values as bits, the keys mapped to stored ids by `id_of`
    /// (for comparing two samples bit for bit).
    pub fn fingerprint(&self, k: usize, id_of: impl Fn(u16) -> u16) -> Option<Fingerprint> {
        let s = self.samples.get(k)?;
        Some(Fingerprint::of(s, self.row(k), id_of))
    }

    /// Encodes the rows as blocks of at most [`MAX_BLOCK_SAMPLES`], the column keys mapped to
    /// stored ids by `id_of`.
    pub fn encode(&self, id_of: impl Fn(u16) -> u16) -> Result<Vec<BlockRow>, StoreError> {
        let n = self.samples.len();
        let mut padded: Vec<(u16, Vec<f64>)> = self
            .channels
            .iter()
            .map(|(key, values)| {
                let mut v = values.clone();
                v.resize(n, f64::NAN);
                (id_of(*key), v)
            })
            .collect();
        padded.sort_unstable_by_key(|(id, _)| *id);
        let mut out = Vec::with_capacity(n.div_ceil(MAX_BLOCK_SAMPLES));
        let mut start = 0;
        for chunk in self.samples.chunks(MAX_BLOCK_SAMPLES) {
            let end = start + chunk.len();
            let channels: Vec<(u16, &[f64])> = padded
                .iter()
                .map(|(id, v)| (*id, v.get(start..end).unwrap_or_default()))
                .collect();
            let data = block::encode(chunk, &channels)
                .map_err(|e| StoreError::Corrupt(format!("encoding a block: {e}")))?;
            let (Some(first), Some(last)) = (chunk.first(), chunk.last()) else {
                continue;
            };
            out.push(BlockRow {
                first_ns: first.time.unix_ns(),
                last_ns: last.time.unix_ns(),
                samples: i64::try_from(chunk.len()).unwrap_or(i64::MAX),
                data,
            });
            start = end;
        }
        Ok(out)
    }
}

/// A sample's field and channel values as bits (channels sorted by stored id).
#[derive(Debug, Clone, PartialEq, Eq)]
pub(super) struct Fingerprint {
    b: [u64; 3],
    channels: Vec<(u16, u64)>,
}

impl Fingerprint {
    /// The fingerprint of `sample` with channel values `(key, value)` (`NaN`: absent), the
    /// keys mapped to stored ids by `id_of`.
    pub fn of(
        sample: &TelemetrySample,
        values: impl Iterator<Item = (u16, f64)>,
        id_of: impl Fn(u16) -> u16,
    ) -> Self {
        let mut channels: Vec<(u16, u64)> = values
            .filter(|(_, v)| !v.is_nan())
            .map(|(c, v)| (id_of(c), v.to_bits()))
            .collect();
        channels.sort_unstable();
        Self {
            b: sample.b_nt.map(f64::to_bits),
            channels,
        }
    }
}

/// Decodes a stored block; `sensor_key` and `first_ns` name it in an error.
pub(super) fn decode_row(sensor_key: i64, first_ns: i64, data: &[u8]) -> Result<Block, StoreError> {
    block::decode(data).map_err(|e| {
        StoreError::Corrupt(format!(
            "telemetry block of sensor {sensor_key} starting {}: {e}",
            Epoch::from_unix_ns(first_ns)
        ))
    })
}

/// The (first_ns, last_ns, samples) of the blocks of a sensor that may hold an instant in
/// `lo..=hi`: those overlapping it and the block before `lo` (the last block starting at or
/// before `lo`, overlapping or not), in time order.
pub(super) async fn block_spans(
    conn: &mut AnyConnection,
    sensor_key: i64,
    lo: i64,
    hi: i64,
) -> Result<Vec<(i64, i64, i64)>, StoreError> {
    Ok(query_as(
        "SELECT first_ns, last_ns, samples FROM telemetry_blocks WHERE sensor_key = ? \
         AND first_ns >= COALESCE((SELECT MAX(first_ns) FROM telemetry_blocks \
         WHERE sensor_key = ? AND first_ns <= ?), ?) AND first_ns <= ? ORDER BY first_ns",
    )
    .bind(sensor_key)
    .bind(sensor_key)
    .bind(lo)
    .bind(lo)
    .bind(hi)
    .fetch_all(conn)
    .await?)
}

/// The decoded block of a sensor starting at `first_ns`.
pub(super) async fn load_block(
    conn: &mut AnyConnection,
    sensor_key: i64,
    first_ns: i64,
) -> Result<Block, StoreError> {
    let data: Vec<u8> =
        query_scalar("SELECT data FROM telemetry_blocks WHERE sensor_key = ? AND first_ns = ?")
            .bind(sensor_key)
            .bind(first_ns)
            .fetch_one(&mut *conn)
            .await?;
    decode_row(sensor_key, first_ns, &data)
}

/// Deletes the block of a sensor starting at `first_ns`.
pub(super) async fn delete_block(
    conn: &mut AnyConnection,
    sensor_key: i64,
    first_ns: i64,
) -> Result<(), StoreError> {
    query("DELETE FROM telemetry_blocks WHERE sensor_key = ? AND first_ns = ?")
        .bind(sensor_key)
        .bind(first_ns)
        .execute(conn)
        .await?;
    Ok(())
}

/// Inserts blocks of a sensor.
pub(super) async fn insert_blocks(
    conn: &mut AnyConnection,
    sensor_key: i64,
    blocks: &[BlockRow],
) -> Result<(), StoreError> {
    for b in blocks {
        query(
            "INSERT INTO telemetry_blocks (sensor_key, first_ns, last_ns, samples, data) \
             VALUES (?, ?, ?, ?, ?)",
        )
        .bind(sensor_key)
        .bind(b.first_ns)
        .bind(b.last_ns)
        .bind(b.samples)
        .bind(b.data.as_slice())
        .execute(&mut *conn)
        .await?;
    }
    Ok(())
}

/// Converts the rows of the old one-row-per-sample `telemetry` table (schema 1 to 13) into
/// blocks and drops it, in one transaction; a no-op once the table is gone (so it is safe to
/// run at every start, and a conversion interrupted by a crash is redone whole).
pub(super) async fn convert_legacy(pool: &AnyPool) -> Result<(), StoreError> {
    const EXISTS: &str =
        "SELECT COUNT(*) FROM sqlite_master WHERE type = 'table' AND name = 'telemetry'";
    let found: i64 = query_scalar(EXISTS).fetch_one(pool).await?;
    if found == 0 {
        return Ok(());
    }
    let mut tx = pool.begin_with("BEGIN IMMEDIATE").await?;
    let found: i64 = query_scalar(EXISTS).fetch_one(&mut *tx).await?;
    if found == 0 {
        return Ok(());
    }
    let mut after: (i64, i64) = (i64::MIN, i64::MIN);
    let mut current: Option<(i64, Rows)> = None;
    loop {
        let page = query(
            "SELECT sensor_key, t_ns, bx_nt, by_nt, bz_nt, aux FROM telemetry \
             WHERE (sensor_key, t_ns) > (?, ?) ORDER BY sensor_key, t_ns LIMIT ?",
        )
        .bind(after.0)
        .bind(after.1)
        .bind(LEGACY_PAGE_ROWS)
        .fetch_all(&mut *tx)
        .await?;
        let Some(last) = page.last() else { break };
        after = (last.try_get(0)?, last.try_get(1)?);
        for r in &page {
            let sensor_key: i64 = r.try_get(0)?;
            let t_ns: i64 = r.try_get(1)?;
            let sample = TelemetrySample {
                time: Epoch::from_unix_ns(t_ns),
                b_nt: [r.try_get(2)?, r.try_get(3)?, r.try_get(4)?],
            };
            let pairs = legacy_pairs(r.try_get(5)?, || {
                format!("sensor {sensor_key}, sample {}", sample.time)
            })?;
            let flush = current
                .as_ref()
                .is_some_and(|(k, rows)| *k != sensor_key || rows.len() >= MAX_BLOCK_SAMPLES);
            if flush && let Some((key, rows)) = current.take() {
                insert_blocks(&mut tx, key, &rows.encode(|id| id)?).await?;
            }
            let (_, rows) = current.get_or_insert_with(|| (sensor_key, Rows::default()));
            rows.push(sample, pairs.into_iter());
        }
    }
    if let Some((key, rows)) = current.take() {
        insert_blocks(&mut tx, key, &rows.encode(|id| id)?).await?;
    }
    query("DROP TABLE telemetry").execute(&mut *tx).await?;
    tx.commit().await?;
    Ok(())
}
