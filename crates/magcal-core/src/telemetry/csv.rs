//! Telemetry CSV: a header with `time,bx_nt,by_nt,bz_nt`, then one sample per line; RFC 3339
//! UTC times; finite numbers. Blank and `#` lines are skipped.
//!
//! Every other column is an auxiliary channel named by its header (see [`super::aux`] for the
//! naming rules and the limit on their number). A channel cell is a finite number, or empty
//! when the sample lacks that channel (stored as absent, read back as an empty cell).

use super::TelemetrySample;
use super::aux::{AuxColumns, MAX_CHANNELS, TelemetryBatch, check_channel_name};
use crate::tabular::{CsvError, Header, parse_short_decimal, trim_ascii_cell};
use crate::time::Epoch;

/// What a header column holds.
#[derive(Debug, Clone, Copy)]
enum Role {
    Time,
    /// Component 0, 1 or 2 of the field.
    Field(usize),
    /// Channel `c` (in channel order).
    Channel(usize),
}

/// The column layout of a telemetry CSV, read from its header line.
#[derive(Debug, Clone)]
pub struct CsvLayout {
    header: Header,
    /// time, bx, by, bz.
    vector: [usize; 4],
    /// The header index of each channel column, in channel order.
    channels: Vec<usize>,
    /// The role of every header column, in header order.
    roles: Vec<Role>,
}

impl CsvLayout {
    /// Reads a header line (`line` is its 1-based number, used in errors).
    fn parse(line: usize, text: &str) -> Result<Self, CsvError> {
        let header = Header::parse(text, line)?;
        let vector = [
            header.require("time")?,
            header.require("bx_nt")?,
            header.require("by_nt")?,
            header.require("bz_nt")?,
        ];
        let mut channels = Vec::new();
        let mut roles = Vec::with_capacity(header.names().len());
        for (i, name) in header.names().iter().enumerate() {
            if let Some(k) = vector.iter().position(|&v| v == i) {
                roles.push(if k == 0 {
                    Role::Time
                } else {
                    Role::Field(k - 1)
                });
                continue;
            }
            check_channel_name(name).map_err(|m| CsvError::at_cell(line, name, m))?;
            if channels.len() == MAX_CHANNELS {
                return Err(CsvError::at_cell(
                    line,
                    name,
                    format!("more than {MAX_CHANNELS} channel columns"),
                ));
            }
            roles.push(Role::Channel(channels.len()));
            channels.push(i);
        }
        Ok(Self {
            header,
            vector,
            channels,
            roles,
        })
    }

    /// The channel names, in channel order.
    pub fn channel_names(&self) -> Vec<String> {
        let names = self.header.names();
        self.channels
            .iter()
            .filter_map(|&i| names.get(i).cloned())
            .collect()
    }

    /// Number of channel columns.
    pub fn channel_count(&self) -> usize {
        self.channels.len()
    }

    /// Reads one data line: the sample, with the value of channel `c` in `values[c]` (`NAN`
    /// where the cell is empty); `Ok(None)` for a blank or comment line. `values` has
    /// [`Self::channel_count`] slots.
    ///
    /// Takes the fast path (ASCII bytes, memchr splitting, fixed-layout times, short decimals)
    /// when it applies; anything it declines goes through the general reader, which alone
    /// decides what is wrong, so the results and the errors are those of the general reader.
    pub fn record(
        &self,
        line: usize,
        text: &str,
        values: &mut [f64],
    ) -> Result<Option<TelemetrySample>, CsvError> {
        if let Some(sample) = self.fast(text.as_bytes(), values) {
            return Ok(Some(sample));
        }
        self.general(line, text, values)
    }

    /// The fast path of [`Self::record`]: `None` when any cell is not of the simple forms.
    /// A line it accepts is ASCII (every cell is digits, signs, `.`, the fixed time layout or
    /// ASCII whitespace), so it needs no UTF-8 check.
    pub fn fast(&self, bytes: &[u8], values: &mut [f64]) -> Option<TelemetrySample> {
        let mut time = None;
        let mut b_nt = [0.0; 3];
        let mut rest = bytes;
        let last = self.roles.len().checked_sub(1)?;
        for (k, role) in self.roles.iter().enumerate() {
            let cell = if k < last {
                let comma = memchr::memchr(b',', rest)?;
                let (cell, tail) = rest.split_at(comma);
                rest = tail.get(1..)?;
                cell
            } else if memchr::memchr(b',', rest).is_some() {
                return None;
            } else {
                rest
            };
            let cell = trim_ascii_cell(cell);
            match *role {
                Role::Time => time = Some(Epoch::parse_rfc3339_fixed(cell)?),
                Role::Field(i) => *b_nt.get_mut(i)? = parse_short_decimal(cell)?,
                Role::Channel(c) => {
                    *values.get_mut(c)? = if cell.is_empty() {
                        f64::NAN
                    } else {
                        parse_short_decimal(cell)?
                    };
                }
            }
        }
        Some(TelemetrySample { time: time?, b_nt })
    }

    /// The general reader of one line (the definition of the format).
    pub(super) fn general(
        &self,
        line: usize,
        text: &str,
        values: &mut [f64],
    ) -> Result<Option<TelemetrySample>, CsvError> {
        let trimmed = text.trim();
        if trimmed.is_empty() || trimmed.starts_with('#') {
            return Ok(None);
        }
        let record = self.header.record(text, line)?;
        let idx = self.vector;
        let sample = TelemetrySample {
            time: record.epoch(idx[0])?,
            b_nt: [
                record.finite(idx[1])?,
                record.finite(idx[2])?,
                record.finite(idx[3])?,
            ],
        };
        for (slot, &i) in values.iter_mut().zip(&self.channels) {
            *slot = if record.text(i).is_empty() {
                f64::NAN
            } else {
                record.finite(i)?
            };
        }
        Ok(Some(sample))
    }
}

/// An incremental reader: feed it numbered lines, it returns samples and keeps their channels
/// (row `k` of [`Self::aux`] belongs to the `k`-th sample returned).
#[derive(Debug, Default)]
pub struct CsvTelemetry {
    layout: Option<CsvLayout>,
    aux: AuxColumns,
}

impl CsvTelemetry {
    /// A reader that expects the header first.
    pub fn new() -> Self {
        Self::default()
    }

    /// Reads one line (`line` is its 1-based number); `Ok(None)` for the header and for blank or
    /// comment lines.
    pub fn line(&mut self, line: usize, text: &str) -> Result<Option<TelemetrySample>, CsvError> {
        let Some(layout) = &self.layout else {
            let trimmed = text.trim();
            if trimmed.is_empty() || trimmed.starts_with('#') {
                return Ok(None);
            }
            let layout = CsvLayout::parse(line, text)?;
            self.aux = AuxColumns::with_names(layout.channel_names());
            self.layout = Some(layout);
            return Ok(None);
        };
        let mut values = [f64::NAN; MAX_CHANNELS];
        let values = values.get_mut(..layout.channel_count()).unwrap_or_default();
        let Some(sample) = layout.record(line, text, values)? else {
            return Ok(None);
        };
        self.aux.push_row();
        for (c, &v) in values.iter().enumerate() {
            self.aux.set_last_at(c, v);
        }
        Ok(Some(sample))
    }

    /// Whether the header has been read.
    pub fn has_header(&self) -> bool {
        self.layout.is_some()
    }

    /// The column layout, once the header has been read.
    pub fn layout(&self) -> Option<&CsvLayout> {
        self.layout.as_ref()
    }

    /// The channels of the samples returned so far.
    pub fn aux(&self) -> &AuxColumns {
        &self.aux
    }

    /// The channels of the samples returned, ending the reader.
    pub fn into_aux(self) -> AuxColumns {
        self.aux
    }
}

/// Reads a whole CSV text.
pub fn parse(text: &str) -> Result<TelemetryBatch, CsvError> {
    let mut reader = CsvTelemetry::new();
    let mut samples = Vec::new();
    for (i, line) in text.split('\n').enumerate() {
        let line = line.strip_suffix('\r').unwrap_or(line);
        if let Some(s) = reader.line(i + 1, line)? {
            samples.push(s);
        }
    }
    if !reader.has_header() {
        return Err(CsvError::at_line(0, "empty input: expected a header line"));
    }
    Ok(TelemetryBatch {
        samples,
        aux: reader.into_aux(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_samples_and_names_bad_cells() {
        let ok = parse("time,bx_nt,by_nt,bz_nt\n2026-01-01T00:00:00Z,1,2,3\n").unwrap();
        assert_eq!(ok.samples[0].b_nt, [1.0, 2.0, 3.0]);
        assert!(ok.aux.is_empty());
        let e = parse(
            "time,bx_nt,by_nt,bz_nt\n2026-01-01T00:00:00Z,1,2,3\n2026-01-01T00:00:01Z,1,zz,3\n",
        )
        .unwrap_err();
        assert_eq!((e.line, e.column.as_deref()), (3, Some("by_nt")));
        let e = parse("time,bx_nt,by_nt,bz_nt\n2026-01-01T25:00:00Z,1,2,3\n").unwrap_err();
        assert_eq!((e.line, e.column.as_deref()), (2, Some("time")));
        assert!(parse("time,bx_nt,by_nt\n").is_err());
        assert!(parse("").is_err());
    }

    #[test]
    fn extra_columns_are_channels_and_empty_cells_absent() {
        let b = parse(
            "temp_c,time,bx_nt,by_nt,bz_nt,i_a\n\
             21.5,2026-01-01T00:00:00Z,1,2,3,0.25\n\
             # comment\n\
             ,2026-01-01T00:00:01Z,4,5,6,-1e-3\n",
        )
        .unwrap();
        assert_eq!(b.samples.len(), 2);
        assert_eq!(b.samples[1].b_nt, [4.0, 5.0, 6.0]);
        assert_eq!(b.aux.rows(), 2);
        let names: Vec<&str> = b.aux.channels().iter().map(|c| c.name.as_str()).collect();
        assert_eq!(names, ["temp_c", "i_a"]);
        assert_eq!(
            b.aux.row(0).collect::<Vec<_>>(),
            [("temp_c", 21.5), ("i_a", 0.25)]
        );
        assert_eq!(b.aux.row(1).collect::<Vec<_>>(), [("i_a", -1e-3)]);
    }

    fn cell() -> impl proptest::strategy::Strategy<Value = String> {
        proptest::prop_oneof![
            "[-+]?[0-9]{1,8}(\\.[0-9]{1,8})?",
            "[-+]?[0-9]{0,20}\\.?[0-9]{0,20}([eE][-+]?[0-9]{1,3})?",
            "[ \t]{0,2}[-+0-9.]{1,6}[ \t\u{a0}]{0,2}",
            "",
            "(NaN|inf|x|1_0)",
        ]
    }

    fn time() -> impl proptest::strategy::Strategy<Value = String> {
        proptest::prop_oneof![
            "20[0-9]{2}-[01][0-9]-[0-3][0-9]T[0-2][0-9]:[0-6][0-9]:[0-6][0-9](\\.[0-9]{1,10})?Z",
            "2026-06-01[Tt ]12:00:00(\\.5)?([Zz]|[+-]0[0-9]:[0-5][0-9])",
            " 2026-06-01T12:00:00Z\t",
        ]
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(4096))]

        /// The fast path of a record gives, bit for bit, what the general reader gives, and
        /// declines whatever it rejects.
        #[test]
        fn the_record_fast_path_agrees_with_the_general_reader(
            t in time(),
            b in proptest::collection::vec(cell(), 3),
            aux in proptest::collection::vec(cell(), 2),
            extra in proptest::bool::ANY,
        ) {
            let mut reader = CsvTelemetry::new();
            reader.line(1, "temp_c,time,bx_nt,by_nt,bz_nt,i_a").unwrap();
            let layout = reader.layout().unwrap();
            let mut line = format!("{},{t},{},{},{},{}", aux[0], b[0], b[1], b[2], aux[1]);
            if extra {
                line.push(',');
            }
            let (mut fast_values, mut general_values) = ([0.0; 2], [0.0; 2]);
            let fast = layout.fast(line.as_bytes(), &mut fast_values);
            let general = layout.general(2, &line, &mut general_values);
            if let Some(f) = fast {
                let g = general.clone().unwrap().unwrap();
                proptest::prop_assert_eq!(f.time, g.time, "{}", line);
                proptest::prop_assert_eq!(f.b_nt.map(f64::to_bits), g.b_nt.map(f64::to_bits), "{}", line);
                proptest::prop_assert_eq!(
                    fast_values.map(f64::to_bits),
                    general_values.map(f64::to_bits),
                    "{}",
                    line
                );
            }
            let trim = |c: &str| crate::tabular::trim_ascii_cell(c.as_bytes()).to_vec();
            let simple = |c: &str| {
                let c = trim(c);
                c.is_empty() || crate::tabular::parse_short_decimal(&c).is_some()
            };
            let plain = !extra
                && Epoch::parse_rfc3339_fixed(&trim(&t)).is_some()
                && b.iter().all(|c| !trim(c).is_empty() && simple(c))
                && aux.iter().all(|c| simple(c));
            proptest::prop_assert_eq!(fast.is_some(), plain, "{}: {:?}", line, general);
        }
    }

    #[test]
    fn typical_lines_take_the_fast_path() {
        let mut reader = CsvTelemetry::new();
        reader.line(1, "time,bx_nt,by_nt,bz_nt").unwrap();
        let layout = reader.layout().unwrap();
        let line = b"2026-06-01T00:00:00.100Z,21000.125,-3200.250,40100.000";
        let s = layout.fast(line, &mut []).unwrap();
        assert_eq!(s.b_nt, [21000.125, -3200.25, 40100.0]);
        assert_eq!(s.time.to_rfc3339(), "2026-06-01T00:00:00.100Z");
        assert!(layout.fast(b"2026-06-01T00:00:00Z,1,2", &mut []).is_none());
        assert!(
            layout
                .fast(b"2026-06-01T00:00:00Z,1,2,3,4", &mut [])
                .is_none()
        );
    }

    #[test]
    fn a_bad_channel_value_or_name_names_line_and_channel() {
        for (cell, what) in [
            ("NaN", "not finite"),
            ("inf", "not finite"),
            ("x", "not a number"),
        ] {
            let text = format!(
                "time,bx_nt,by_nt,bz_nt,temp_c\n2026-01-01T00:00:00Z,1,2,3,1\n2026-01-01T00:00:01Z,1,2,3,{cell}\n"
            );
            let e = parse(&text).unwrap_err();
            assert_eq!((e.line, e.column.as_deref()), (3, Some("temp_c")), "{e}");
            assert!(e.message.contains(what), "{e}");
        }
        let e = parse("time,bx_nt,by_nt,bz_nt,temp c\n").unwrap_err();
        assert_eq!((e.line, e.column.as_deref()), (1, Some("temp c")), "{e}");
        let e = parse("time,bx_nt,by_nt,bz_nt,t,t\n").unwrap_err();
        assert_eq!(e.column.as_deref(), Some("t"), "{e}");
        assert!(e.message.contains("twice"), "{e}");
        let many: Vec<String> = (0..=MAX_CHANNELS).map(|i| format!("c{i}")).collect();
        let e = parse(&format!("time,bx_nt,by_nt,bz_nt,{}\n", many.join(","))).unwrap_err();
        assert_eq!(e.column.as_deref(), Some("c64"), "{e}");
    }
}
