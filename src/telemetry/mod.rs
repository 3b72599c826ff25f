//! Magnetometer telemetry: the sample type and the readers of the formats the service accepts
//! (CSV, JSON, NDJSON, and MCAP recordings with ROS 2 CDR or JSON channels: [`mcap`]).
//!
//! Readers are incremental where the format allows it: [`LineSplitter`] turns a byte stream
//! (an HTTP body arriving in chunks) into numbered lines, and [`csv::CsvTelemetry`] and
//! [`json::NdjsonTelemetry`] turn lines into samples, so an upload is never held as text. Every
//! error names the line (and column or field) of the problem. Pure: no I/O.

pub mod cdr;
pub mod csv;
pub mod json;
pub mod mcap;

use crate::tabular::CsvError;
use crate::time::Epoch;

/// One magnetometer sample: the instant and the raw field vector in the sensor frame, nT.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TelemetrySample {
    /// Sample instant (UTC).
    pub time: Epoch,
    /// Raw sensor output, sensor frame, nT.
    pub b_nt: [f64; 3],
}

/// Why telemetry input was rejected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TelemetryError {
    /// A CSV problem, with line and column.
    #[error("{0}")]
    Csv(#[from] CsvError),
    /// A JSON or NDJSON problem.
    #[error("{location}: {message}")]
    Json {
        /// Where: `line N` (NDJSON, or JSON syntax), or `element N` (JSON array, 0-based).
        location: String,
        /// What is wrong.
        message: String,
    },
    /// A line is not valid UTF-8.
    #[error("line {line}: not valid UTF-8")]
    Utf8 {
        /// 1-based line number.
        line: usize,
    },
    /// The input holds no samples.
    #[error("no samples in the input")]
    Empty,
}

/// Splits a byte stream into lines, across chunk boundaries, numbering them from 1.
///
/// `\n` ends a line; a trailing `\r` is removed. Bytes are kept only until their line is
/// complete, so memory is bounded by the longest line.
#[derive(Debug, Default)]
pub struct LineSplitter {
    pending: Vec<u8>,
    line: usize,
}

impl LineSplitter {
    /// An empty splitter.
    pub fn new() -> Self {
        Self::default()
    }

    /// Feeds a chunk; calls `f(line_number, text)` for every line it completes.
    pub fn push<E: From<TelemetryError>>(
        &mut self,
        chunk: &[u8],
        mut f: impl FnMut(usize, &str) -> Result<(), E>,
    ) -> Result<(), E> {
        let mut rest = chunk;
        while let Some(pos) = rest.iter().position(|&b| b == b'\n') {
            let (head, tail) = rest.split_at(pos);
            self.line += 1;
            if self.pending.is_empty() {
                emit(self.line, head, &mut f)?;
            } else {
                self.pending.extend_from_slice(head);
                let full = std::mem::take(&mut self.pending);
                emit(self.line, &full, &mut f)?;
            }
            rest = &tail[1..];
        }
        self.pending.extend_from_slice(rest);
        Ok(())
    }

    /// Ends the stream: emits a last line that had no `\n`.
    pub fn finish<E: From<TelemetryError>>(
        &mut self,
        mut f: impl FnMut(usize, &str) -> Result<(), E>,
    ) -> Result<(), E> {
        if !self.pending.is_empty() {
            self.line += 1;
            let full = std::mem::take(&mut self.pending);
            emit(self.line, &full, &mut f)?;
        }
        Ok(())
    }
}

fn emit<E: From<TelemetryError>>(
    line: usize,
    bytes: &[u8],
    f: &mut impl FnMut(usize, &str) -> Result<(), E>,
) -> Result<(), E> {
    let bytes = bytes.strip_suffix(b"\r").unwrap_or(bytes);
    let text = std::str::from_utf8(bytes).map_err(|_| TelemetryError::Utf8 { line })?;
    f(line, text)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lines_survive_chunk_boundaries() {
        let mut s = LineSplitter::new();
        let mut got = Vec::new();
        let mut collect = |n: usize, t: &str| -> Result<(), TelemetryError> {
            got.push((n, t.to_string()));
            Ok(())
        };
        s.push(b"ab", &mut collect).unwrap();
        s.push(b"c\r\nde", &mut collect).unwrap();
        s.push(b"f\n\ng", &mut collect).unwrap();
        s.finish(&mut collect).unwrap();
        let expected = [(1, "abc"), (2, "def"), (3, ""), (4, "g")];
        assert_eq!(got, expected.map(|(n, t)| (n, t.to_string())));
        let mut bad = LineSplitter::new();
        let err = bad
            .push(b"ok\n\xff\n", |_, _| Ok::<(), TelemetryError>(()))
            .unwrap_err();
        assert_eq!(err, TelemetryError::Utf8 { line: 2 });
    }
}
