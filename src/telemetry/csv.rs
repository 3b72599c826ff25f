//! Telemetry CSV: a header with `time,bx_nt,by_nt,bz_nt` (other columns ignored), then one
//! sample per line; RFC 3339 UTC times; finite numbers. Blank and `#` lines are skipped.

use super::TelemetrySample;
use crate::tabular::{CsvError, Header};

/// An incremental reader: feed it numbered lines, it returns samples.
#[derive(Debug, Default)]
pub struct CsvTelemetry {
    columns: Option<(Header, [usize; 4])>,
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
        let Some((header, idx)) = &self.columns else {
            let header = Header::parse(text, line)?;
            let idx = [
                header.require("time")?,
                header.require("bx_nt")?,
                header.require("by_nt")?,
                header.require("bz_nt")?,
            ];
            self.columns = Some((header, idx));
            return Ok(None);
        };
        let record = header.record(text, line)?;
        Ok(Some(TelemetrySample {
            time: record.epoch(idx[0])?,
            b_nt: [
                record.finite(idx[1])?,
                record.finite(idx[2])?,
                record.finite(idx[3])?,
            ],
        }))
    }

    /// Whether the header has been read.
    pub fn has_header(&self) -> bool {
        self.columns.is_some()
    }
}

/// Reads a whole CSV text.
pub fn parse(text: &str) -> Result<Vec<TelemetrySample>, CsvError> {
    let mut reader = CsvTelemetry::new();
    let mut out = Vec::new();
    for (i, line) in text.split('\n').enumerate() {
        let line = line.strip_suffix('\r').unwrap_or(line);
        if let Some(s) = reader.line(i + 1, line)? {
            out.push(s);
        }
    }
    if !reader.has_header() {
        return Err(CsvError::at_line(0, "empty input: expected a header line"));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_samples_and_names_bad_cells() {
        let ok = parse("time,bx_nt,by_nt,bz_nt,temp\n2026-01-01T00:00:00Z,1,2,3,x\n").unwrap();
        assert_eq!(ok[0].b_nt, [1.0, 2.0, 3.0]);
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
}
