//! Auxiliary telemetry channels in the store: a per-sensor dictionary of channel names
//! (`telemetry_channels`, migration 0010: id 1, 2, … in order of first arrival); the values
//! live in the telemetry blocks by id (see [`super::telemetry_blocks`]). Also the decoder of
//! the old per-sample form (`telemetry.aux`, schema 10 to 13: (u16 id, f64 value) pairs,
//! little-endian, 10 bytes each), used once by the conversion to blocks.

use sqlx::{AnyConnection, Row};

use super::StoreError;
use super::query;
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
        conn: &mut AnyConnection,
        sensor_key: i64,
    ) -> Result<Self, StoreError> {
        let rows =
            query("SELECT id, name FROM telemetry_channels WHERE sensor_key = ? ORDER BY id")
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

    /// The ids [`Self::ids_for`] would give `names` if nothing changes the dictionary before
    /// (`None` past the last id).
    pub(super) fn assumed_ids<'a>(&self, names: impl Iterator<Item = &'a str>) -> Option<Vec<u16>> {
        let mut next = self
            .entries
            .last()
            .map_or(Some(1), |(i, _)| i.checked_add(1));
        let mut ids = Vec::new();
        for name in names {
            match self.entries.iter().find(|(_, n)| n == name) {
                Some((id, _)) => ids.push(*id),
                None => {
                    let id = next?;
                    ids.push(id);
                    next = id.checked_add(1);
                }
            }
        }
        Some(ids)
    }

    /// The ids of `names`, adding (and storing, inside the caller's transaction) those the
    /// sensor has not had before.
    pub(super) async fn ids_for(
        &mut self,
        conn: &mut AnyConnection,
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
            query("INSERT INTO telemetry_channels (sensor_key, id, name) VALUES (?, ?, ?)")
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

/// The channel values of one row of the old `telemetry` table (schema 10 to 13): its `aux`
/// blob of (u16 id, f64 value) pairs, little-endian, 10 bytes each (`None`: no channel).
/// `what` names the row in an error.
pub(super) fn legacy_pairs(
    blob: Option<&[u8]>,
    what: impl Fn() -> String,
) -> Result<Vec<(u16, f64)>, StoreError> {
    let Some(blob) = blob else {
        return Ok(Vec::new());
    };
    if blob.is_empty() || blob.len() % PAIR_BYTES != 0 {
        return Err(StoreError::Corrupt(format!(
            "{}: auxiliary channel blob of {} bytes",
            what(),
            blob.len()
        )));
    }
    let mut pairs = Vec::with_capacity(blob.len() / PAIR_BYTES);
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
        pairs.push((id, value));
    }
    Ok(pairs)
}

/// Names stored channel columns from `dictionary`, in id order (first arrival at the
/// sensor), dropping those without a value: the [`AuxColumns`] of `rows` samples.
pub(super) fn name_columns(
    rows: usize,
    mut columns: Vec<(u16, Vec<f64>)>,
    dictionary: &Dictionary,
) -> Result<AuxColumns, StoreError> {
    columns.retain(|(_, v)| v.iter().any(|x| !x.is_nan()));
    if columns.is_empty() {
        return Ok(AuxColumns::new());
    }
    columns.sort_unstable_by_key(|(id, _)| *id);
    let channels = columns
        .into_iter()
        .map(|(id, mut values)| {
            values.resize(rows, f64::NAN);
            let name = dictionary.name(id).ok_or_else(|| {
                StoreError::Corrupt(format!("telemetry channel id {id} has no name"))
            })?;
            Ok(Channel {
                name: name.to_string(),
                values,
            })
        })
        .collect::<Result<Vec<_>, StoreError>>()?;
    AuxColumns::from_channels(rows, channels).map_err(StoreError::Corrupt)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn legacy_blobs_decode_and_columns_get_their_names() {
        let mut blob = vec![1, 0];
        blob.extend_from_slice(&2.0f64.to_le_bytes());
        blob.extend_from_slice(&[2, 0]);
        blob.extend_from_slice(&(-0.0f64).to_le_bytes());
        let pairs = legacy_pairs(Some(&blob), || "row".into()).unwrap();
        assert_eq!(pairs.len(), 2);
        assert_eq!((pairs[1].0, pairs[1].1.to_bits()), (2, (-0.0f64).to_bits()));
        assert!(legacy_pairs(None, || "row".into()).unwrap().is_empty());
        let e = legacy_pairs(Some(&[1, 0, 0]), || "row 7".into()).unwrap_err();
        assert!(e.to_string().contains("row 7"), "{e}");
        let mut nan = vec![1, 0];
        nan.extend_from_slice(&f64::INFINITY.to_le_bytes());
        assert!(legacy_pairs(Some(&nan), || "row".into()).is_err());
        let dictionary = Dictionary {
            entries: vec![(1, "a".into()), (2, "b".into())],
        };
        let aux = name_columns(
            3,
            vec![(2, vec![1.0]), (1, vec![f64::NAN, 2.0]), (1, vec![3.0])],
            &dictionary,
        );
        assert!(aux.is_err(), "a repeated channel is refused");
        let aux = name_columns(
            3,
            vec![
                (2, vec![1.0]),
                (1, vec![f64::NAN, 2.0]),
                (3, vec![f64::NAN]),
            ],
            &dictionary,
        )
        .unwrap();
        let names: Vec<&str> = aux.channels().iter().map(|c| c.name.as_str()).collect();
        assert_eq!(names, ["a", "b"]);
        assert_eq!(aux.row(1).collect::<Vec<_>>(), [("a", 2.0)]);
        assert!(name_columns(1, vec![(9, vec![1.0])], &dictionary).is_err());
    }
}
