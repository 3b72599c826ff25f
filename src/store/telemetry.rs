//! Telemetry samples over packed blocks (see [`super::telemetry_blocks`] for the stored
//! form): all-or-nothing ingest with duplicate and conflict counting across blocks and
//! within a request, and window reads ([`super::telemetry_read`]).
//!
//! An ingest sorts and deduplicates the request, and encodes it as new blocks, before it
//! takes the write lock; inside the lock it only resolves channel ids, looks at the blocks
//! around the request's span and either inserts the prepared blocks (nothing stored in the
//! span: the common append), merges a small request into the block before it, or merges into
//! the overlapping blocks, rewriting only those that gain samples.

use std::collections::HashMap;

use sqlx::AnyConnection;

use super::telemetry_aux::Dictionary;
use super::telemetry_blocks::{
    BlockRow, Fingerprint, MAX_BLOCK_SAMPLES, Rows, block_spans, delete_block, insert_blocks,
    load_block,
};
use super::{Backend, Lock, Store, StoreError, query};
use crate::telemetry::{AuxColumns, TelemetryBatch, TelemetrySample};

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

/// A later occurrence of an instant in a request: (index in [`Prepared::rows`] of the first
/// one, the sample, its channel values by request column).
type Repeat = (usize, TelemetrySample, Vec<(u16, f64)>);

/// A request's samples of one sensor, made ready outside the write lock.
struct Prepared {
    sensor_key: i64,
    received: usize,
    /// The request's channel names; column `c` of [`Self::rows`] has key `c`.
    names: Vec<String>,
    /// The first occurrence of every instant, in time order.
    rows: Rows,
    /// The later occurrences of instants.
    repeats: Vec<Repeat>,
    /// `rows` encoded as blocks with the channel ids the dictionary would give (the ids).
    blocks: Option<(Vec<u16>, Vec<BlockRow>)>,
}

fn prepare(
    sensor_key: i64,
    samples: &[TelemetrySample],
    aux: &AuxColumns,
    dictionary: Option<&Dictionary>,
) -> Result<Prepared, StoreError> {
    if !aux.is_empty() && aux.rows() != samples.len() {
        return Err(StoreError::Corrupt(format!(
            "auxiliary channels for {} samples given with {} samples",
            aux.rows(),
            samples.len()
        )));
    }
    let sorted = samples
        .iter()
        .zip(samples.iter().skip(1))
        .all(|(a, b)| a.time < b.time);
    let mut order: Vec<usize> = (0..samples.len()).collect();
    if !sorted {
        // Stable: the first occurrence of an instant comes first.
        order.sort_by_key(|&i| samples.get(i).map(|s| s.time));
    }
    let values = |i: usize| {
        aux.channels().iter().enumerate().map(move |(c, ch)| {
            let v = ch.values.get(i).copied().unwrap_or(f64::NAN);
            (u16::try_from(c).unwrap_or(u16::MAX), v)
        })
    };
    let mut rows = Rows {
        samples: Vec::with_capacity(samples.len()),
        channels: Vec::new(),
    };
    let mut repeats = Vec::new();
    for i in order {
        let Some(s) = samples.get(i) else { continue };
        match rows.samples.last() {
            Some(last) if last.time == s.time => {
                repeats.push((rows.len() - 1, *s, values(i).collect()));
            }
            _ => rows.push(*s, values(i)),
        }
    }
    let names: Vec<String> = aux.channels().iter().map(|c| c.name.clone()).collect();
    let assumed = match dictionary {
        Some(d) => d.assumed_ids(names.iter().map(String::as_str)),
        None => Some(Vec::new()),
    };
    let blocks = match assumed {
        Some(ids) if ids.len() == names.len() => {
            let blocks = rows.encode(|c| id_at(&ids, c))?;
            Some((ids, blocks))
        }
        _ => None,
    };
    Ok(Prepared {
        sensor_key,
        received: samples.len(),
        names,
        rows,
        repeats,
        blocks,
    })
}

/// [`prepare`] for a batch handed over. In the common append (no channels, every instant once
/// and in order) the rows are the samples themselves, not a copy.
fn prepare_owned(
    sensor_key: i64,
    batch: TelemetryBatch,
    dictionary: Option<&Dictionary>,
) -> Result<Prepared, StoreError> {
    let TelemetryBatch { samples, aux } = batch;
    let strictly_sorted = samples
        .iter()
        .zip(samples.iter().skip(1))
        .all(|(a, b)| a.time < b.time);
    if !aux.is_empty() || !strictly_sorted {
        return prepare(sensor_key, &samples, &aux, dictionary);
    }
    let received = samples.len();
    let rows = Rows {
        samples,
        channels: Vec::new(),
    };
    let blocks = rows.encode(|c| id_at(&[], c))?;
    Ok(Prepared {
        sensor_key,
        received,
        names: Vec::new(),
        rows,
        repeats: Vec::new(),
        blocks: Some((Vec::new(), blocks)),
    })
}

/// The stored id of request column `c`.
fn id_at(ids: &[u16], c: u16) -> u16 {
    ids.get(usize::from(c)).copied().unwrap_or(u16::MAX)
}

/// Stores a prepared request inside the caller's write transaction.
async fn store_prepared(tx: &mut AnyConnection, p: &Prepared) -> Result<IngestCounts, StoreError> {
    let key = p.sensor_key;
    let ids = if p.names.is_empty() {
        Vec::new()
    } else {
        let mut dictionary = Dictionary::load(tx, key).await?;
        dictionary
            .ids_for(tx, key, p.names.iter().map(String::as_str))
            .await?
    };
    let id_of = |c: u16| id_at(&ids, c);
    let rows = &p.rows;
    let (Some(lo), Some(hi)) = (rows.samples.first(), rows.samples.last()) else {
        return Ok(IngestCounts {
            received: p.received,
            stored: 0,
            duplicates: 0,
            conflicts: 0,
        });
    };
    let (lo, hi) = (lo.time.unix_ns(), hi.time.unix_ns());
    let spans = block_spans(tx, key, lo, hi).await?;
    let overlapping: Vec<i64> = spans
        .iter()
        .filter(|(_, last, _)| *last >= lo)
        .map(|(first, _, _)| *first)
        .collect();
    // The stored fingerprint at the instants of `rows` the sensor already had.
    let mut kept: HashMap<usize, Fingerprint> = HashMap::new();
    let mut stored = 0;
    let mut conflicts = 0;
    if overlapping.is_empty() {
        stored = rows.len();
        let before = spans.last().filter(|(_, _, n)| {
            usize::try_from(*n).is_ok_and(|n| n + rows.len() <= MAX_BLOCK_SAMPLES)
        });
        if let Some(&(first, _, _)) = before {
            // A small request after a block with room: one block rewritten.
            let mut merged = Rows::from_block(load_block(tx, key, first).await?);
            for (k, s) in rows.samples.iter().enumerate() {
                merged.push(*s, rows.row(k).map(|(c, v)| (id_of(c), v)));
            }
            delete_block(tx, key, first).await?;
            insert_blocks(tx, key, &merged.encode(|id| id)?).await?;
        } else {
            match &p.blocks {
                Some((assumed, blocks)) if *assumed == ids => {
                    insert_blocks(tx, key, blocks).await?;
                }
                _ => insert_blocks(tx, key, &rows.encode(id_of)?).await?,
            }
        }
    } else {
        let mut j = 0;
        for (t, &first) in overlapping.iter().enumerate() {
            let upper = overlapping.get(t + 1).copied();
            let begin = j;
            while rows
                .samples
                .get(j)
                .is_some_and(|s| upper.is_none_or(|u| s.time.unix_ns() < u))
            {
                j += 1;
            }
            if begin == j {
                continue;
            }
            let block = Rows::from_block(load_block(tx, key, first).await?);
            let mut merged = Rows::default();
            let (mut a, mut b, mut inserted) = (0, begin, 0);
            loop {
                let ta = block.samples.get(a).map(|s| s.time);
                let tb = rows.samples.get(b).filter(|_| b < j).map(|s| s.time);
                match (ta, tb) {
                    (None, None) => break,
                    (Some(x), Some(y)) if x == y => {
                        let old = block.fingerprint(a, |id| id);
                        if old != rows.fingerprint(b, id_of) {
                            conflicts += 1;
                        }
                        if let Some(old) = old {
                            kept.insert(b, old);
                        }
                        if let Some(s) = block.samples.get(a) {
                            merged.push(*s, block.row(a));
                        }
                        (a, b) = (a + 1, b + 1);
                    }
                    (Some(x), y) if y.is_none_or(|y| x < y) => {
                        if let Some(s) = block.samples.get(a) {
                            merged.push(*s, block.row(a));
                        }
                        a += 1;
                    }
                    _ => {
                        if let Some(s) = rows.samples.get(b) {
                            merged.push(*s, rows.row(b).map(|(c, v)| (id_of(c), v)));
                        }
                        (b, inserted) = (b + 1, inserted + 1);
                    }
                }
            }
            if inserted > 0 {
                delete_block(tx, key, first).await?;
                insert_blocks(tx, key, &merged.encode(|id| id)?).await?;
                stored += inserted;
            }
        }
    }
    for (first, sample, values) in &p.repeats {
        let this = Fingerprint::of(sample, values.iter().copied(), id_of);
        let winner = match kept.get(first) {
            Some(k) => Some(k.clone()),
            None => rows.fingerprint(*first, id_of),
        };
        if winner.as_ref() != Some(&this) {
            conflicts += 1;
        }
    }
    Ok(IngestCounts {
        received: p.received,
        stored,
        duplicates: p.received - stored - conflicts,
        conflicts,
    })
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
    /// several sensors in one transaction (all or nothing), returning the counts per entry;
    /// an entry's instants that an earlier entry of the same sensor stored count as
    /// duplicates or conflicts. Sorting, deduplicating and encoding happen before the write
    /// transaction begins. Under a [`WriteGate`](super::WriteGate) the commit happens only if
    /// the gate allows it.
    pub async fn insert_telemetry_many(
        &self,
        batches: &[(i64, &[TelemetrySample], &AuxColumns)],
    ) -> Result<Vec<IngestCounts>, StoreError> {
        let mut dictionaries: HashMap<i64, Dictionary> = HashMap::new();
        for &(sensor_key, _, aux) in batches {
            if !aux.is_empty() && !dictionaries.contains_key(&sensor_key) {
                let mut conn = self.pool().acquire().await?;
                dictionaries.insert(sensor_key, Dictionary::load(&mut conn, sensor_key).await?);
            }
        }
        let prepared = batches
            .iter()
            .map(|&(key, samples, aux)| {
                let dictionary = (!aux.is_empty()).then(|| dictionaries.get(&key)).flatten();
                prepare(key, samples, aux, dictionary)
            })
            .collect::<Result<Vec<_>, _>>()?;
        self.write_prepared(&prepared).await
    }

    /// [`Self::insert_telemetry_with_aux`] for a batch the caller hands over: the sorting,
    /// deduplication and block encoding run on the ingest threads (`task::spawn_ingest`: CPU work of the
    /// order of the parsing), and the batch is freed there; then the write as there.
    pub async fn insert_telemetry_batch(
        &self,
        sensor_key: i64,
        batch: TelemetryBatch,
    ) -> Result<IngestCounts, StoreError> {
        let dictionary = if batch.aux.is_empty() {
            None
        } else {
            let mut conn = self.pool().acquire().await?;
            Some(Dictionary::load(&mut conn, sensor_key).await?)
        };
        let task =
            crate::task::ingest_cpu(move || prepare_owned(sensor_key, batch, dictionary.as_ref()));
        let prepared = match task.await {
            Ok(prepared) => prepared?,
            // As if `prepare` had run here: its panic is this task's.
            Err(crate::task::BlockingError::Panicked(m)) => panic!("{m}"),
            // Cancelled: only when the runtime shuts down, the pool with it.
            Err(crate::task::BlockingError::Cancelled) => {
                return Err(StoreError::Database(sqlx::Error::PoolClosed));
            }
        };
        let counts = self.write_prepared(std::slice::from_ref(&prepared)).await?;
        counts
            .first()
            .copied()
            .ok_or_else(|| StoreError::Corrupt("no counts for the batch".into()))
    }

    /// Writes prepared requests in one transaction, in turn with the other bulk writes.
    async fn write_prepared(&self, prepared: &[Prepared]) -> Result<Vec<IngestCounts>, StoreError> {
        let _turn = self.queued_bulk_write().await;
        let mut tx = self.begin_write(Lock::Rows).await?;
        let mut keys: Vec<i64> = prepared.iter().map(|p| p.sensor_key).collect();
        keys.sort_unstable();
        keys.dedup();
        lock_sensors(&mut tx, &keys).await?;
        let mut counts = Vec::with_capacity(prepared.len());
        for p in prepared {
            counts.push(store_prepared(&mut tx, p).await?);
        }
        self.begin_commit()?;
        tx.commit().await?;
        Ok(counts)
    }
}

/// On PostgreSQL, locks the rows of `sensor_keys` (sorted, so two writers never wait for each
/// other in a cycle) until the transaction ends: writes of one sensor's telemetry take
/// turns across every instance, writes of other sensors run in parallel. Nothing on SQLite
/// (the write transaction holds the file).
pub(super) async fn lock_sensors(
    conn: &mut AnyConnection,
    sensor_keys: &[i64],
) -> Result<(), StoreError> {
    if Backend::of(conn) != Backend::Postgres {
        return Ok(());
    }
    for key in sensor_keys {
        query("SELECT key FROM sensors WHERE key = ? FOR UPDATE")
            .bind(*key)
            .execute(&mut *conn)
            .await?;
    }
    Ok(())
}
