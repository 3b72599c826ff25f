//! The stored form of auxiliary telemetry channels (migration 0010): a per-sensor dictionary
//! of channel names (`telemetry_channels`: id 1, 2, … in order of first arrival) and, per
//! sample, `telemetry.aux`: (u16 id, f64 value) pairs, little-endian, 10 bytes each, in
//! increasing id order; NULL when the sample has no channel. The encoding is canonical (one
//! blob for one set of values), so two samples carry the same channel values exactly when
//! their blobs are equal.

use std::collections::HashMap;

use sqlx::{Row, SqliteConnection};

use super::StoreError;
use crate::calibration::flight::Channel;
use crate::telemetry::AuxColumns;

/// Bytes per (id, value) pair.
const PAIR_BYTES: usize = 10;

/// A sensor's channel dictionary.
#[derive(Debug, Default)]
pub(super) struct Dictionary {
    /// (id, name), in id order.
    entries: Vec<(u16, String)>,
}

impl Dictionary {
    /// Reads the dictionary of a sensor.
    pub(super) async fn load(
        conn: &mut SqliteConnection,
        sensor_key: i64,
    ) -> Result<Self, StoreError> {
        let rows =
            sqlx::query("SELECT id, name FROM telemetry_channels WHERE sensor_key = ? ORDER BY id")
                .bind(sensor_key)
                .fetch_all(conn)
                .await?;
        let mut entries = Vec::with_capacity(rows.len());
        for r in rows {
            let id: i64 = r.try_get(0)?;
            let id = u16::try_from(id)
                .map_err(|_| StoreError::Corrupt(format!("telemetry channel id {id}")))?;
            entries.push((id, r.try_get(1)?));
        }
        Ok(Self { entries })
    }

    /// The name of channel `id`.
    pub(super) fn name(&self, id: u16) -> Option<&str> {
        self.entries
            .binary_search_by_key(&id, |(i, _)| *i)
            .ok()
            .and_then(|i| self.entries.get(i))
            .map(|(_, n)| n.as_str())
    }

    /// The ids of `names`, adding (and storing, inside the caller's transaction) those the
    /// sensor has not had before.
    pub(super) async fn ids_for(
        &mut self,
        conn: &mut SqliteConnection,
        sensor_key: i64,
        names: impl Iterator<Item = &str>,
    ) -> Result<Vec<u16>, StoreError> {
        let mut ids = Vec::new();
        for name in names {
            if let Some((id, _)) = self.entries.iter().find(|(_, n)| n == name) {
                ids.push(*id);
                continue;
            }
            let next = self
                .entries
                .last()
                .map_or(Some(1), |(i, _)| i.checked_add(1));
            let Some(id) = next else {
                return Err(StoreError::Conflict(format!(
                    "channel {name:?}: the sensor already has {} channels, the most it can have",
                    u16::MAX
                )));
            };
            sqlx::query("INSERT INTO telemetry_channels (sensor_key, id, name) VALUES (?, ?, ?)")
                .bind(sensor_key)
                .bind(i64::from(id))
                .bind(name)
                .execute(&mut *conn)
                .await?;
            self.entries.push((id, name.to_string()));
            ids.push(id);
        }
        Ok(ids)
    }
}

/// The blob of every row of `aux` (`None` for a row without a channel); `ids[c]` is the
/// stored id of column `c`.
pub(super) fn encode_rows(aux: &AuxColumns, ids: &[u16]) -> Vec<Option<Vec<u8>>> {
    let mut order: Vec<(u16, &[f64])> = ids
        .iter()
        .zip(aux.channels())
        .map(|(&id, c)| (id, c.values.as_slice()))
        .collect();
    order.sort_unstable_by_key(|(id, _)| *id);
    (0..aux.rows())
        .map(|k| {
            let mut blob = Vec::new();
            for (id, values) in &order {
                if let Some(v) = values.get(k).filter(|v| !v.is_nan()) {
                    blob.extend_from_slice(&id.to_le_bytes());
                    blob.extend_from_slice(&v.to_le_bytes());
                }
            }
            (!blob.is_empty()).then_some(blob)
        })
        .collect()
}

/// Builds the channel columns of rows read in order, one blob (or NULL) at a time.
#[derive(Debug, Default)]
pub(super) struct ColumnBuilder {
    rows: usize,
    /// (id, values) per channel seen, in first-seen order.
    columns: Vec<(u16, Vec<f64>)>,
    by_id: HashMap<u16, usize>,
}

impl ColumnBuilder {
    /// Adds the next row; `what` names it in an error.
    pub(super) fn push(
        &mut self,
        blob: Option<&[u8]>,
        what: impl Fn() -> String,
    ) -> Result<(), StoreError> {
        let k = self.rows;
        self.rows += 1;
        let Some(blob) = blob else { return Ok(()) };
        if blob.is_empty() || blob.len() % PAIR_BYTES != 0 {
            return Err(StoreError::Corrupt(format!(
                "{}: auxiliary channel blob of {} bytes",
                what(),
                blob.len()
            )));
        }
        for pair in blob.chunks_exact(PAIR_BYTES) {
            let (id, value) = pair.split_at(2);
            let id = u16::from_le_bytes(id.try_into().unwrap_or_default());
            let value = f64::from_le_bytes(value.try_into().unwrap_or_default());
            if !value.is_finite() {
                return Err(StoreError::Corrupt(format!(
                    "{}: channel id {id} holds {value}",
                    what()
                )));
            }
            let c = *self.by_id.entry(id).or_insert_with(|| {
                self.columns.push((id, Vec::new()));
                self.columns.len() - 1
            });
            if let Some((_, values)) = self.columns.get_mut(c) {
                values.resize(k, f64::NAN);
                values.push(value);
            }
        }
        Ok(())
    }

    /// Whether no row had a channel.
    pub(super) fn is_empty(&self) -> bool {
        self.columns.is_empty()
    }

    /// The columns, named from `dictionary`, in id order (first arrival at the sensor); every
    /// column has one value per row, `NAN` where the row lacks the channel.
    pub(super) fn finish(self, dictionary: &Dictionary) -> Result<AuxColumns, StoreError> {
        let mut columns = self.columns;
        columns.sort_unstable_by_key(|(id, _)| *id);
        let channels = columns
            .into_iter()
            .map(|(id, mut values)| {
                values.resize(self.rows, f64::NAN);
                let name = dictionary.name(id).ok_or_else(|| {
                    StoreError::Corrupt(format!("telemetry channel id {id} has no name"))
                })?;
                Ok(Channel {
                    name: name.to_string(),
                    values,
                })
            })
            .collect::<Result<Vec<_>, StoreError>>()?;
        AuxColumns::from_channels(self.rows, channels).map_err(StoreError::Corrupt)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_encode_canonically_and_decode_back() {
        let aux = AuxColumns::from_channels(
            3,
            vec![
                Channel {
                    name: "b".into(),
                    values: vec![1.5, f64::NAN, -0.0],
                },
                Channel {
                    name: "a".into(),
                    values: vec![2.0, f64::NAN, f64::NAN],
                },
            ],
        )
        .unwrap();
        // Stored ids: b = 2, a = 1; the blob lists id 1 first.
        let blobs = encode_rows(&aux, &[2, 1]);
        let mut want0 = vec![1, 0];
        want0.extend_from_slice(&2.0f64.to_le_bytes());
        want0.extend_from_slice(&[2, 0]);
        want0.extend_from_slice(&1.5f64.to_le_bytes());
        assert_eq!(blobs[0].as_deref(), Some(want0.as_slice()));
        assert_eq!(blobs[1], None);
        assert_eq!(blobs[2].as_ref().map(Vec::len), Some(10));
        let dictionary = Dictionary {
            entries: vec![(1, "a".into()), (2, "b".into())],
        };
        let mut b = ColumnBuilder::default();
        for blob in &blobs {
            b.push(blob.as_deref(), || "row".into()).unwrap();
        }
        let back = b.finish(&dictionary).unwrap();
        assert_eq!(back.rows(), 3);
        assert_eq!(back.channels()[0].name, "a");
        assert_eq!(back.channels()[1].name, "b");
        for k in 0..3 {
            let mut got: Vec<(&str, u64)> = back.row(k).map(|(n, v)| (n, v.to_bits())).collect();
            let mut want: Vec<(&str, u64)> = aux.row(k).map(|(n, v)| (n, v.to_bits())).collect();
            got.sort_unstable();
            want.sort_unstable();
            assert_eq!(got, want, "row {k}");
        }
        let mut bad = ColumnBuilder::default();
        assert!(bad.push(Some(&[1, 0, 0]), || "row 0".into()).is_err());
        let mut unnamed = ColumnBuilder::default();
        unnamed.push(blobs[0].as_deref(), || "row".into()).unwrap();
        assert!(unnamed.finish(&Dictionary::default()).is_err());
    }
}
