//! Auxiliary channels of telemetry: named per-sample values (a temperature in °C, a coil
//! current in A, a mask flag) carried beside the samples, column by column.
//!
//! [`TelemetrySample`](super::TelemetrySample) stays a small `Copy` value (the hot path);
//! the channels of a batch of samples are an [`AuxColumns`]: one [`Channel`] per name with one
//! value per sample. A sample that lacks a channel other samples have holds `f64::NAN` in that
//! channel's column: every value that was given is finite (the readers refuse anything else),
//! so NaN always and only means "absent".
//!
//! Channel names: 1 to [`MAX_NAME_BYTES`] ASCII characters, a letter or `_` first, then
//! letters, digits, `_`, `.` or `-`; not one of the sample's own columns (`time`, `bx_nt`,
//! `by_nt`, `bz_nt`). At most [`MAX_CHANNELS`] channels in one input.

use crate::calibration::flight::Channel;

/// The most channels one input (one upload, one MCAP sensor) may carry.
pub const MAX_CHANNELS: usize = 64;

/// The longest channel name, bytes.
pub const MAX_NAME_BYTES: usize = 64;

/// The column names of the sample itself, which no channel may take.
pub const RESERVED_NAMES: [&str; 4] = ["time", "bx_nt", "by_nt", "bz_nt"];

/// Checks a channel name against the rules of the module doc; the error says what is wrong
/// (without the name: the caller names the place).
pub fn check_channel_name(name: &str) -> Result<(), String> {
    if name.is_empty() {
        return Err("empty channel name".into());
    }
    if name.len() > MAX_NAME_BYTES {
        return Err(format!("channel name longer than {MAX_NAME_BYTES} bytes"));
    }
    let mut chars = name.chars();
    let first_ok = chars
        .next()
        .is_some_and(|c| c.is_ascii_alphabetic() || c == '_');
    let rest_ok = chars.all(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '.' | '-'));
    if !first_ok || !rest_ok {
        return Err(format!(
            "channel name {name:?} is not a letter or _ followed by letters, digits, _, . or -"
        ));
    }
    if RESERVED_NAMES.contains(&name) {
        return Err(format!(
            "{name:?} is a column of the sample, not a channel name"
        ));
    }
    Ok(())
}

/// The channels of a batch of samples, column-oriented: `channels[c].values[k]` is channel
/// `c` at sample `k`, `NAN` when sample `k` lacks it (see the module doc).
///
/// Every column has [`Self::rows`] values. A batch without channels has no columns (its row
/// count still follows the samples when it is built row by row).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct AuxColumns {
    rows: usize,
    channels: Vec<Channel>,
}

impl AuxColumns {
    /// No channels, no rows.
    pub fn new() -> Self {
        Self::default()
    }

    /// Columns from channels of equal length (`rows` values each); an error names a channel
    /// of another length, a bad or repeated name, or a non-finite value other than `NAN`
    /// (infinities).
    pub fn from_channels(rows: usize, channels: Vec<Channel>) -> Result<Self, String> {
        if channels.len() > MAX_CHANNELS {
            return Err(format!(
                "{} channels, more than the limit of {MAX_CHANNELS}",
                channels.len()
            ));
        }
        for (i, c) in channels.iter().enumerate() {
            check_channel_name(&c.name)?;
            if channels.iter().take(i).any(|o| o.name == c.name) {
                return Err(format!("channel {:?} appears twice", c.name));
            }
            if c.values.len() != rows {
                return Err(format!(
                    "channel {:?} has {} values for {rows} samples",
                    c.name,
                    c.values.len()
                ));
            }
            if let Some(k) = c.values.iter().position(|v| v.is_infinite()) {
                return Err(format!("channel {:?}: value {k} is not finite", c.name));
            }
        }
        Ok(Self { rows, channels })
    }

    /// Columns named `names` (already checked by the caller), no rows yet.
    pub(crate) fn with_names(names: Vec<String>) -> Self {
        Self {
            rows: 0,
            channels: names
                .into_iter()
                .map(|name| Channel {
                    name,
                    values: Vec::new(),
                })
                .collect(),
        }
    }

    /// Number of samples the columns cover.
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Whether there is no channel at all.
    pub fn is_empty(&self) -> bool {
        self.channels.is_empty()
    }

    /// The channels, in first-seen order.
    pub fn channels(&self) -> &[Channel] {
        &self.channels
    }

    /// The channels, in first-seen order.
    pub fn into_channels(self) -> Vec<Channel> {
        self.channels
    }

    /// Appends a row (a sample) in which every channel is absent (`NAN`).
    pub fn push_row(&mut self) {
        self.rows += 1;
        for c in &mut self.channels {
            c.values.push(f64::NAN);
        }
    }

    /// Sets column `index` of the last row (a no-op when there is no such column or row).
    pub(crate) fn set_last_at(&mut self, index: usize, value: f64) {
        if let Some(slot) = self
            .channels
            .get_mut(index)
            .and_then(|c| c.values.last_mut())
        {
            *slot = value;
        }
    }

    /// Sets channel `name` of the last row, adding the channel (absent in the earlier rows)
    /// when it is new. Errors: a bad name, more than [`MAX_CHANNELS`] channels, a value that
    /// is not finite, or no row yet.
    pub fn set_last(&mut self, name: &str, value: f64) -> Result<(), String> {
        if !value.is_finite() {
            return Err(format!("channel {name:?}: {value} is not finite"));
        }
        if self.rows == 0 {
            return Err("no sample to set a channel of".into());
        }
        let index = match self.channels.iter().position(|c| c.name == name) {
            Some(i) => i,
            None => {
                check_channel_name(name)?;
                if self.channels.len() >= MAX_CHANNELS {
                    return Err(format!(
                        "channel {name:?} would be channel {}, more than the limit of {MAX_CHANNELS}",
                        self.channels.len() + 1
                    ));
                }
                self.channels.push(Channel {
                    name: name.to_string(),
                    values: vec![f64::NAN; self.rows],
                });
                self.channels.len() - 1
            }
        };
        self.set_last_at(index, value);
        Ok(())
    }

    /// The channels sample `k` has, `(name, value)` in column order (none when `k` is out of
    /// range).
    pub fn row(&self, k: usize) -> impl Iterator<Item = (&str, f64)> + '_ {
        self.channels.iter().filter_map(move |c| {
            c.values
                .get(k)
                .copied()
                .filter(|v| !v.is_nan())
                .map(|v| (c.name.as_str(), v))
        })
    }

    /// Keeps the first `rows` rows (no-op when there are fewer), then drops the channels
    /// no remaining row has.
    pub fn truncate(&mut self, rows: usize) {
        if rows >= self.rows {
            return;
        }
        self.rows = rows;
        for c in &mut self.channels {
            c.values.truncate(rows);
        }
        self.channels
            .retain(|c| c.values.iter().any(|v| !v.is_nan()));
    }
}

/// Samples with their channels: what the telemetry readers produce (`aux` row `k` belongs to
/// `samples[k]`).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TelemetryBatch {
    /// The samples, in input order.
    pub samples: Vec<super::TelemetrySample>,
    /// Their channels (empty when the input had none).
    pub aux: AuxColumns,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_follow_the_rules() {
        for ok in ["temp_c", "_x", "coil.x-1", "A9"] {
            assert_eq!(check_channel_name(ok), Ok(()), "{ok}");
        }
        for bad in [
            "",
            "9a",
            "temp c",
            "é",
            "time",
            "bz_nt",
            ".x",
            &"a".repeat(65),
        ] {
            assert!(check_channel_name(bad).is_err(), "{bad:?}");
        }
    }

    #[test]
    fn a_channel_seen_late_is_absent_before() {
        let mut aux = AuxColumns::new();
        aux.push_row();
        aux.push_row();
        aux.set_last("temp_c", 21.5).unwrap();
        aux.push_row();
        assert_eq!(aux.rows(), 3);
        let v = &aux.channels()[0].values;
        assert!(v[0].is_nan() && v[2].is_nan());
        assert_eq!(v[1], 21.5);
        assert_eq!(aux.row(1).collect::<Vec<_>>(), vec![("temp_c", 21.5)]);
        assert_eq!(aux.row(0).count(), 0);
        assert!(aux.set_last("t", f64::INFINITY).is_err());
        assert!(aux.set_last("bad name", 1.0).is_err());
        aux.truncate(1);
        assert!(aux.is_empty(), "the only value was in row 1");
    }

    #[test]
    fn the_channel_count_is_bounded() {
        let mut aux = AuxColumns::new();
        aux.push_row();
        for i in 0..MAX_CHANNELS {
            aux.set_last(&format!("c{i}"), 1.0).unwrap();
        }
        let e = aux.set_last("one_more", 1.0).unwrap_err();
        assert!(e.contains("limit of 64"), "{e}");
    }

    #[test]
    fn from_channels_checks_lengths_and_names() {
        let ch = |n: &str, v: Vec<f64>| Channel {
            name: n.into(),
            values: v,
        };
        assert!(AuxColumns::from_channels(2, vec![ch("a", vec![1.0, f64::NAN])]).is_ok());
        assert!(AuxColumns::from_channels(2, vec![ch("a", vec![1.0])]).is_err());
        assert!(
            AuxColumns::from_channels(1, vec![ch("a", vec![1.0]), ch("a", vec![2.0])]).is_err()
        );
        assert!(AuxColumns::from_channels(1, vec![ch("a", vec![f64::INFINITY])]).is_err());
    }
}
