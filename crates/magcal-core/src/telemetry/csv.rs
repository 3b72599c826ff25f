//! Telemetry CSV: a header with `time,bx_nt,by_nt,bz_nt`, then one sample per line; RFC 3339
//! UTC times; finite numbers. Blank and `#` lines are skipped.
//!
//! Every other column is an auxiliary channel named by its header (see [`super::aux`] for the
//! naming rules and the limit on their number). A channel cell is a finite number, or empty
//! when the sample lacks that channel (stored as absent, read back as an empty cell).

use super::TelemetrySample;
use super::aux::{AuxColumns, MAX_CHANNELS, TelemetryBatch, check_channel_name};
use crate::tabular::{CsvError, Header};

#[derive(Debug)]
struct Columns {
    header: Header,
    /// time, bx, by, bz.
    vector: [usize; 4],
    /// The header index of each channel column, in channel order.
    channels: Vec<usize>,
}

/// An incremental reader: feed it numbered lines, it returns samples and keeps their channels
/// (row `k` of [`Self::aux`] belongs to the `k`-th sample returned).
#[derive(Debug, Default)]
pub struct CsvTelemetry {
    columns: Option<Columns>,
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
        let trimmed = text.trim();
        if trimmed.is_empty() || trimmed.starts_with('#') {
            return Ok(None);
        }
        let Some(columns) = &self.columns else {
            self.columns = Some(self.header(line, text)?);
            return Ok(None);
        };
        let record = columns.header.record(text, line)?;
        let idx = columns.vector;
        let sample = TelemetrySample {
            time: record.epoch(idx[0])?,
            b_nt: [
                record.finite(idx[1])?,
                record.finite(idx[2])?,
                record.finite(idx[3])?,
            ],
        };
        if !columns.channels.is_empty() {
            let mut values = [f64::NAN; MAX_CHANNELS];
            for (slot, &i) in values.iter_mut().zip(&columns.channels) {
                if !record.text(i).is_empty() {
                    *slot = record.finite(i)?;
                }
            }
            self.aux.push_row();
            for (c, &v) in values.iter().take(columns.channels.len()).enumerate() {
                self.aux.set_last_at(c, v);
            }
        } else {
            self.aux.push_row();
        }
        Ok(Some(sample))
    }

    fn header(&mut self, line: usize, text: &str) -> Result<Columns, CsvError> {
        let header = Header::parse(text, line)?;
        let vector = [
            header.require("time")?,
            header.require("bx_nt")?,
            header.require("by_nt")?,
            header.require("bz_nt")?,
        ];
        let mut channels = Vec::new();
        let mut names = Vec::new();
        for (i, name) in header.names().iter().enumerate() {
            if vector.contains(&i) {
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
            channels.push(i);
            names.push(name.clone());
        }
        self.aux = AuxColumns::with_names(names);
        Ok(Columns {
            header,
            vector,
            channels,
        })
    }

    /// Whether the header has been read.
    pub fn has_header(&self) -> bool {
        self.columns.is_some()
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
