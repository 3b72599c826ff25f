//! Magnetometer telemetry: the sample type and the readers of the formats the service accepts
//! (CSV, JSON, NDJSON, and MCAP recordings with ROS 2 CDR or JSON channels: [`mcap`]).
//!
//! Readers are incremental where the format allows it: [`LineSplitter`] turns a byte stream
//! (an HTTP body arriving in chunks) into numbered lines, and [`csv::CsvTelemetry`] and
//! [`json::NdjsonTelemetry`] turn lines into samples, so an upload is never held as text. Every
//! error names the line (and column or field) of the problem. Auxiliary channels (named
//! per-sample values) are read into [`AuxColumns`] beside the samples ([`aux`]). Pure: no I/O.

#![warn(clippy::string_slice, clippy::indexing_slicing)]

pub mod aux;
pub mod block;
pub mod cdr;
pub mod cdr_attitude;
pub mod csv;
pub mod csv_chunks;
pub mod json;
pub mod mcap;
pub mod rosbag2;

pub use aux::{AuxColumns, TelemetryBatch};

use crate::tabular::{CsvError, MAX_LINE_BYTES};
use crate::time::Epoch;

/// One magnetometer sample: the instant and the raw field vector in the sensor frame, nT.
///
/// Small and `Copy` (32 bytes): auxiliary channels travel beside the samples, column by
/// column, in an [`AuxColumns`].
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
    /// A line is longer than the limit (the memory bound of the streaming readers).
    #[error("line {line}: longer than the limit of {limit} bytes")]
    LineTooLong {
        /// 1-based line number.
        line: usize,
        /// The limit, bytes.
        limit: usize,
    },
    /// The input holds no samples.
    #[error("no samples in the input")]
    Empty,
}

/// Splits a byte stream into lines, across chunk boundaries, numbering them from 1.
///
/// `\n` ends a line; a trailing `\r` is removed. Bytes are kept only until their line is
/// complete, and a line may be at most [`MAX_LINE_BYTES`] long (else
/// [`TelemetryError::LineTooLong`]), so memory is bounded.
#[derive(Debug)]
pub struct LineSplitter {
    pending: Vec<u8>,
    line: usize,
    max_line_bytes: usize,
}

impl Default for LineSplitter {
    fn default() -> Self {
        Self {
            pending: Vec::new(),
            line: 0,
            max_line_bytes: MAX_LINE_BYTES,
        }
    }
}

impl LineSplitter {
    /// An empty splitter with the default line limit, [`MAX_LINE_BYTES`].
    pub fn new() -> Self {
        Self::default()
    }

    /// An empty splitter that rejects lines longer than `max_line_bytes` (without the `\n`).
    pub fn with_max_line_bytes(max_line_bytes: usize) -> Self {
        Self {
            max_line_bytes,
            ..Self::default()
        }
    }

    /// Checks the length of the line made of the pending bytes and `head` (a `\r` at its end
    /// does not count).
    fn check_length(&self, head: &[u8]) -> Result<(), TelemetryError> {
        let last = head.last().or(self.pending.last());
        let cr = usize::from(last == Some(&b'\r'));
        let len = (self.pending.len() + head.len()).saturating_sub(cr);
        if len > self.max_line_bytes {
            return Err(TelemetryError::LineTooLong {
                line: self.line + 1,
                limit: self.max_line_bytes,
            });
        }
        Ok(())
    }

    /// Feeds a chunk; calls `f(line_number, text)` for every line it completes.
    pub fn push<E: From<TelemetryError>>(
        &mut self,
        chunk: &[u8],
        mut f: impl FnMut(usize, &str) -> Result<(), E>,
    ) -> Result<(), E> {
        let mut rest = chunk;
        while let Some(pos) = memchr::memchr(b'\n', rest) {
            let (head, tail) = rest.split_at(pos);
            self.check_length(head)?;
            self.line += 1;
            if self.pending.is_empty() {
                emit(self.line, head, &mut f)?;
            } else {
                self.pending.extend_from_slice(head);
                let full = std::mem::take(&mut self.pending);
                emit(self.line, &full, &mut f)?;
            }
            // `tail` starts with the `\n` found above.
            rest = tail.get(1..).unwrap_or_default();
        }
        self.check_length(rest)?;
        self.pending.extend_from_slice(rest);
        Ok(())
    }

    /// Ends the stream: emits a last line that had no `\n`.
    pub fn finish<E: From<TelemetryError>>(
        &mut self,
        mut f: impl FnMut(usize, &str) -> Result<(), E>,
    ) -> Result<(), E> {
        if !self.pending.is_empty() {
            self.check_length(&[])?;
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

    #[test]
    fn a_line_longer_than_the_limit_is_an_error_naming_it_even_across_chunks() {
        let ok = |_: usize, _: &str| Ok::<(), TelemetryError>(());
        let mut s = LineSplitter::with_max_line_bytes(4);
        s.push(b"abcd\r\nab", ok).unwrap();
        let err = s.push(b"cde", ok).unwrap_err();
        assert_eq!(err, TelemetryError::LineTooLong { line: 2, limit: 4 });
        let mut s = LineSplitter::with_max_line_bytes(4);
        let err = s.push(b"a\nabcdefgh\n", ok).unwrap_err();
        assert_eq!(err, TelemetryError::LineTooLong { line: 2, limit: 4 });
    }
}
