//! Telemetry CSV cut into pieces that parse in parallel, for a body that streams in.
//!
//! [`CsvIngest`] takes the bytes as they arrive. It reads the lines up to the header itself
//! (they are few), then hands out [`CsvPiece`]s: runs of whole lines of about
//! [`PIECE_BYTES`], cut at a `\n`. A piece owns its bytes and parses on any thread
//! ([`CsvPiece::parse`], numbering its lines from 1). The caller gives the results back to
//! [`CsvIngest::accept`] in the order the pieces were cut, which renumbers the lines and
//! appends the samples, so the first error by line is the one reported and the result is the
//! one the line-by-line reader ([`super::csv::CsvTelemetry`] behind a
//! [`super::LineSplitter`]) gives, errors included: the same line limit, UTF-8 check and
//! general reader for every line the fast path declines.

use std::sync::Arc;

use super::aux::{AuxColumns, TelemetryBatch};
use super::csv::{CsvLayout, CsvTelemetry};
use super::{TelemetryError, TelemetrySample};
use crate::calibration::flight::Channel;
use crate::tabular::{CsvError, MAX_LINE_BYTES};

/// The size a piece is cut at, bytes (1 MiB: about 18 000 samples of four columns).
pub const PIECE_BYTES: usize = 1 << 20;

/// The samples of one piece, with their channel values (`channels[c][k]`, `NAN` where
/// absent), and the number of lines it held.
#[derive(Debug, Default)]
pub struct CsvChunk {
    samples: Vec<TelemetrySample>,
    channels: Vec<Vec<f64>>,
    lines: usize,
    /// The piece's text buffer, emptied, for [`CsvIngest`] to fill again (fresh memory costs
    /// a page fault per page).
    buffer: Vec<u8>,
}

/// A run of whole data lines (after the header) with the layout to read them; owned, so it
/// parses on any thread.
#[derive(Debug)]
pub struct CsvPiece {
    layout: Arc<CsvLayout>,
    bytes: Vec<u8>,
    max_line_bytes: usize,
    /// The line after this piece's lines is already longer than the limit.
    then_too_long: bool,
}

impl CsvPiece {
    /// Whether the input ends with this piece for the reader: a line after it is too long,
    /// so [`Self::parse`] ends in an error (when no line of the piece has one first).
    pub fn ends_input(&self) -> bool {
        self.then_too_long
    }

    /// Parses the piece; lines are numbered from 1 within it ([`CsvIngest::accept`] renumbers
    /// an error). A last line without `\n` counts.
    pub fn parse(self) -> Result<CsvChunk, TelemetryError> {
        let layout = &*self.layout;
        let n = layout.channel_count();
        let estimate = self.bytes.len() / 40;
        let mut out = CsvChunk {
            samples: Vec::with_capacity(estimate),
            channels: (0..n).map(|_| Vec::with_capacity(estimate)).collect(),
            lines: 0,
            buffer: Vec::new(),
        };
        let mut values = vec![f64::NAN; n];
        let mut rest: &[u8] = &self.bytes;
        while !rest.is_empty() {
            let (raw, next) = match memchr::memchr(b'\n', rest) {
                Some(p) => rest.split_at(p),
                None => (rest, &[][..]),
            };
            rest = next.get(1..).unwrap_or_default();
            out.lines += 1;
            let line = out.lines;
            let content = raw.strip_suffix(b"\r").unwrap_or(raw);
            if content.len() > self.max_line_bytes {
                return Err(TelemetryError::LineTooLong {
                    line,
                    limit: self.max_line_bytes,
                });
            }
            let sample = match layout.fast(content, &mut values) {
                Some(s) => Some(s),
                None => {
                    let text =
                        std::str::from_utf8(content).map_err(|_| TelemetryError::Utf8 { line })?;
                    layout.general(line, text, &mut values)?
                }
            };
            if let Some(s) = sample {
                out.samples.push(s);
                for (column, &v) in out.channels.iter_mut().zip(&values) {
                    column.push(v);
                }
            }
        }
        if self.then_too_long {
            return Err(TelemetryError::LineTooLong {
                line: out.lines + 1,
                limit: self.max_line_bytes,
            });
        }
        let mut buffer = self.bytes;
        buffer.clear();
        out.buffer = buffer;
        Ok(out)
    }
}

/// Cuts a CSV byte stream into [`CsvPiece`]s and puts their results together (see the module
/// doc). Sans I/O: the caller feeds bytes and runs the pieces where it likes.
#[derive(Debug)]
pub struct CsvIngest {
    /// The reader of the lines up to the header.
    head: CsvTelemetry,
    layout: Option<Arc<CsvLayout>>,
    /// Bytes not yet handed out.
    pending: Vec<u8>,
    /// Bytes of `pending` that are whole lines (up to its last `\n`).
    complete: usize,
    /// Before the header: the lines read. After: the number of the last line accepted.
    lines: usize,
    piece_bytes: usize,
    max_line_bytes: usize,
    /// The results accepted, in order (put together once, at the end).
    accepted: Vec<CsvChunk>,
    /// Emptied piece buffers to cut the next pieces into.
    spare: Vec<Vec<u8>>,
}

impl Default for CsvIngest {
    fn default() -> Self {
        Self::new(PIECE_BYTES, MAX_LINE_BYTES)
    }
}

impl CsvIngest {
    /// A reader that cuts pieces of about `piece_bytes` and rejects lines longer than
    /// `max_line_bytes` (without the `\n`, and a `\r` before it), as
    /// [`super::LineSplitter::with_max_line_bytes`] does.
    pub fn new(piece_bytes: usize, max_line_bytes: usize) -> Self {
        Self {
            head: CsvTelemetry::new(),
            layout: None,
            pending: Vec::new(),
            complete: 0,
            lines: 0,
            piece_bytes: piece_bytes.max(1),
            max_line_bytes,
            accepted: Vec::new(),
            spare: Vec::new(),
        }
    }

    /// Whether the header has been read.
    pub fn has_header(&self) -> bool {
        self.layout.is_some()
    }

    /// Feeds bytes; returns a piece once enough whole lines have arrived (or when the line
    /// that is arriving is already too long: then the piece [ends the
    /// input](CsvPiece::ends_input)). An error is one in the lines up to the header, with
    /// nothing handed out before it.
    pub fn push(&mut self, bytes: &[u8]) -> Result<Option<CsvPiece>, TelemetryError> {
        let before = self.pending.len();
        let wanted = before + bytes.len();
        if wanted > self.pending.capacity() && wanted > self.piece_bytes / 16 {
            // Room for a whole piece at once: growing by doubling would copy it several times
            // into fresh memory.
            let room = wanted.max(self.piece_bytes + self.piece_bytes / 8);
            self.pending.reserve_exact(room - before);
        }
        self.pending.extend_from_slice(bytes);
        if let Some(p) = memchr::memrchr(b'\n', bytes) {
            self.complete = before + p + 1;
        }
        if self.layout.is_none() {
            self.read_header()?;
            if self.layout.is_none() {
                if self.tail_too_long() {
                    return Err(TelemetryError::LineTooLong {
                        line: self.lines + 1,
                        limit: self.max_line_bytes,
                    });
                }
                return Ok(None);
            }
        }
        if self.tail_too_long() {
            return Ok(self.cut(true));
        }
        if self.complete >= self.piece_bytes {
            return Ok(self.cut(false));
        }
        Ok(None)
    }

    /// Hands out the whole lines that have arrived, if any (after the header).
    pub fn flush(&mut self) -> Option<CsvPiece> {
        if self.complete == 0 {
            return None;
        }
        self.cut(false)
    }

    /// Ends the input: the rest, with a last line that had no `\n`. An error is one in the
    /// lines up to the header.
    pub fn finish(&mut self) -> Result<Option<CsvPiece>, TelemetryError> {
        if self.layout.is_none() {
            if !self.pending.is_empty() {
                let last = std::mem::take(&mut self.pending);
                self.lines += 1;
                self.head_line(&last)?;
                if self.head.has_header() {
                    self.layout = self.head.layout().cloned().map(Arc::new);
                }
            }
            self.complete = 0;
            return Ok(None);
        }
        self.complete = self.pending.len();
        if self.complete == 0 {
            return Ok(None);
        }
        Ok(self.cut(false))
    }

    /// Takes the result of the next piece (in the order they were handed out); an error
    /// gets its line number in the whole input.
    pub fn accept(
        &mut self,
        parsed: Result<CsvChunk, TelemetryError>,
    ) -> Result<(), TelemetryError> {
        let base = self.lines;
        let mut chunk = parsed.map_err(|e| shifted(e, base))?;
        self.lines += chunk.lines;
        if self.spare.len() < 4 {
            self.spare.push(std::mem::take(&mut chunk.buffer));
        }
        if !chunk.samples.is_empty() {
            self.accepted.push(chunk);
        }
        Ok(())
    }

    /// The samples accepted, with their channels (no channels, no samples before the header).
    pub fn into_batch(self) -> Result<TelemetryBatch, TelemetryError> {
        let Some(layout) = self.layout else {
            return Ok(TelemetryBatch {
                samples: Vec::new(),
                aux: AuxColumns::new(),
            });
        };
        let rows: usize = self.accepted.iter().map(|c| c.samples.len()).sum();
        let mut chunks = self.accepted.into_iter();
        let mut out = chunks.next().unwrap_or_default();
        if chunks.len() > 0 {
            out.samples.reserve_exact(rows - out.samples.len());
            for column in &mut out.channels {
                column.reserve_exact(rows - column.len());
            }
            for chunk in chunks {
                out.samples.extend_from_slice(&chunk.samples);
                for (column, more) in out.channels.iter_mut().zip(&chunk.channels) {
                    column.extend_from_slice(more);
                }
            }
        }
        let mut columns = out.channels.into_iter();
        let channels: Vec<Channel> = layout
            .channel_names()
            .into_iter()
            .map(|name| Channel {
                name,
                values: columns.next().unwrap_or_else(|| vec![f64::NAN; rows]),
            })
            .collect();
        let aux = AuxColumns::from_channels(rows, channels)
            .map_err(|m| TelemetryError::Csv(CsvError::at_line(0, m)))?;
        Ok(TelemetryBatch {
            samples: out.samples,
            aux,
        })
    }

    /// Reads the whole lines of `pending` until the header is found.
    fn read_header(&mut self) -> Result<(), TelemetryError> {
        let mut start = 0;
        let pending = std::mem::take(&mut self.pending);
        let result = loop {
            if self.head.has_header() {
                break Ok(());
            }
            let whole = pending.get(start..self.complete).unwrap_or_default();
            let Some(nl) = memchr::memchr(b'\n', whole) else {
                break Ok(());
            };
            self.lines += 1;
            let line = whole.get(..nl).unwrap_or_default();
            if let Err(e) = self.head_line(line) {
                break Err(e);
            }
            start += nl + 1;
        };
        self.pending = pending;
        self.pending.drain(..start.min(self.pending.len()));
        self.complete = self.complete.saturating_sub(start);
        if self.head.has_header() {
            self.layout = self.head.layout().cloned().map(Arc::new);
        }
        result
    }

    /// One line before (or of) the header, numbered `self.lines`.
    fn head_line(&mut self, raw: &[u8]) -> Result<(), TelemetryError> {
        let line = self.lines;
        let content = raw.strip_suffix(b"\r").unwrap_or(raw);
        if content.len() > self.max_line_bytes {
            return Err(TelemetryError::LineTooLong {
                line,
                limit: self.max_line_bytes,
            });
        }
        let text = std::str::from_utf8(content).map_err(|_| TelemetryError::Utf8 { line })?;
        self.head.line(line, text)?;
        Ok(())
    }

    /// Whether the line still arriving (after the last `\n`) is longer than the limit.
    fn tail_too_long(&self) -> bool {
        let tail = self.pending.get(self.complete..).unwrap_or_default();
        let cr = usize::from(tail.last() == Some(&b'\r'));
        tail.len().saturating_sub(cr) > self.max_line_bytes
    }

    /// Hands out the whole lines of `pending`. Only called after the header.
    fn cut(&mut self, then_too_long: bool) -> Option<CsvPiece> {
        let layout = self.layout.clone()?;
        let mut rest = self.spare.pop().unwrap_or_default();
        rest.extend_from_slice(self.pending.get(self.complete..).unwrap_or_default());
        self.pending.truncate(self.complete);
        let bytes = std::mem::replace(&mut self.pending, rest);
        self.complete = 0;
        Some(CsvPiece {
            layout,
            bytes,
            max_line_bytes: self.max_line_bytes,
            then_too_long,
        })
    }
}

/// `e` with its line number moved `by` lines on.
fn shifted(e: TelemetryError, by: usize) -> TelemetryError {
    match e {
        TelemetryError::Csv(mut c) => {
            c.line += by;
            TelemetryError::Csv(c)
        }
        TelemetryError::Utf8 { line } => TelemetryError::Utf8 { line: line + by },
        TelemetryError::LineTooLong { line, limit } => TelemetryError::LineTooLong {
            line: line + by,
            limit,
        },
        other => other,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::telemetry::LineSplitter;
    use proptest::prelude::*;

    type Outcome = Result<(Vec<(i64, [u64; 3])>, Vec<(String, Vec<u64>)>, bool), TelemetryError>;

    fn outcome(batch: TelemetryBatch, has_header: bool) -> Outcome {
        let samples = batch
            .samples
            .iter()
            .map(|s| (s.time.unix_ns(), s.b_nt.map(f64::to_bits)))
            .collect();
        let channels = batch
            .aux
            .channels()
            .iter()
            .map(|c| {
                (
                    c.name.clone(),
                    c.values.iter().map(|v| v.to_bits()).collect(),
                )
            })
            .collect();
        Ok((samples, channels, has_header))
    }

    /// The line-by-line reader the pieces must agree with.
    fn by_lines(bytes: &[u8], arrival: usize, max_line_bytes: usize) -> Outcome {
        let mut splitter = LineSplitter::with_max_line_bytes(max_line_bytes);
        let mut csv = CsvTelemetry::new();
        let mut samples = Vec::new();
        let mut on_line = |n: usize, t: &str| -> Result<(), TelemetryError> {
            samples.extend(csv.line(n, t)?);
            Ok(())
        };
        for part in bytes.chunks(arrival) {
            splitter.push(part, &mut on_line)?;
        }
        splitter.finish(&mut on_line)?;
        let has_header = csv.has_header();
        let aux = csv.into_aux();
        outcome(TelemetryBatch { samples, aux }, has_header)
    }

    fn by_pieces(bytes: &[u8], arrival: usize, piece: usize, max_line_bytes: usize) -> Outcome {
        let mut ingest = CsvIngest::new(piece, max_line_bytes);
        let mut pieces = Vec::new();
        let mut ended = false;
        for part in bytes.chunks(arrival) {
            if let Some(p) = ingest.push(part)? {
                ended = p.ends_input();
                pieces.push(p);
                if ended {
                    break;
                }
            }
        }
        if !ended {
            pieces.extend(ingest.finish()?);
        }
        for p in pieces {
            ingest.accept(p.parse())?;
        }
        let has_header = ingest.has_header();
        outcome(ingest.into_batch()?, has_header)
    }

    const HEADERS: [&str; 4] = [
        "time,bx_nt,by_nt,bz_nt",
        "temp_c, time ,bx_nt,by_nt,bz_nt,i_a",
        "bz_nt,by_nt,bx_nt,time",
        "time,bx_nt,by_nt",
    ];

    const LINES: [&str; 24] = [
        "2026-01-01T00:00:00Z,1,2,3",
        "2026-01-01T00:00:00.1Z,-1.5,+2.25,3e2",
        "2026-01-01T00:00:01.123456789Z,21000.125,-3200.5,40100",
        "2026-01-01T00:00:01.1234567891Z,1,2,3",
        "2026-01-01 00:00:02+01:00,1,2,3",
        "2026-01-01t00:00:03z,1,2,3",
        "2026-12-31T23:59:60Z,1,2,3",
        "2026-02-29T00:00:00Z,1,2,3",
        " 2026-01-01T00:00:04Z , 1 ,\t2, 3 ",
        "2026-01-01T00:00:05Z,1,2,3,4,5",
        ",2026-01-01T00:00:06Z,1,2,3,",
        "21.5,2026-01-01T00:00:07Z,1,2,3,0.25",
        "x,2026-01-01T00:00:07Z,1,2,3,",
        "2026-01-01T00:00:08Z,NaN,2,3",
        "2026-01-01T00:00:09Z,inf,2,3",
        "2026-01-01T00:00:10Z,1,zz,3",
        "2026-01-01T00:00:11Z,1,2,3\u{a0}",
        "2026-01-01T00:00:12Z,1.,.5,3",
        "2026-01-01T00:00:13Z,12345678901234567890,2,3",
        "# a comment",
        "   ",
        "",
        "2026-01-01T00:00:00Z,\u{fffd},2,3",
        "2026-01-01T00:00:14Z,1,2,3,,,,,,,,,,,,,,,,,,,,,,,,,,,,,,,,,,,,,",
    ];

    fn text() -> impl Strategy<Value = Vec<u8>> {
        (
            proptest::collection::vec(0..LINES.len() + 2, 0..40),
            0..HEADERS.len() + 1,
            proptest::bool::ANY,
            proptest::bool::ANY,
        )
            .prop_map(|(picks, header, crlf, newline_at_end)| {
                let eol: &[u8] = if crlf { b"\r\n" } else { b"\n" };
                let mut out = Vec::new();
                if let Some(h) = HEADERS.get(header) {
                    out.extend_from_slice(h.as_bytes());
                    out.extend_from_slice(eol);
                }
                for (k, pick) in picks.iter().enumerate() {
                    match LINES.get(*pick) {
                        Some(l) => out.extend_from_slice(l.as_bytes()),
                        None if *pick == LINES.len() => {
                            out.extend_from_slice(b"2026-01-01\xffT,1,2,3")
                        }
                        None => out.extend_from_slice(&[b'7'; 90]),
                    }
                    if k + 1 < picks.len() || newline_at_end {
                        out.extend_from_slice(eol);
                    }
                }
                out
            })
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(1024))]

        /// Whatever the arrival and piece sizes, the pieces give what the line-by-line reader
        /// gives: the same samples and channels bit for bit, or the same first error.
        #[test]
        fn pieces_agree_with_the_line_reader(
            bytes in text(),
            arrival in 1_usize..80,
            piece in 1_usize..300,
            max_line_bytes in proptest::sample::select(vec![60_usize, 80, MAX_LINE_BYTES]),
        ) {
            let expected = by_lines(&bytes, arrival, max_line_bytes);
            let got = by_pieces(&bytes, arrival, piece, max_line_bytes);
            prop_assert_eq!(got, expected, "{}", String::from_utf8_lossy(&bytes));
        }
    }

    #[test]
    fn an_error_in_a_later_piece_names_its_line_in_the_whole_input() {
        let mut text = String::from("# telemetry\ntime,bx_nt,by_nt,bz_nt\n");
        for k in 0..10_000 {
            let cell = if k == 7_000 { "oops" } else { "1.5" };
            text.push_str(&format!(
                "2026-01-01T00:00:{:02}.{:03}Z,{cell},2,3\n",
                k / 1000,
                k % 1000
            ));
        }
        let mut ingest = CsvIngest::new(4096, MAX_LINE_BYTES);
        let mut pieces = Vec::new();
        for part in text.as_bytes().chunks(1000) {
            pieces.extend(ingest.push(part).unwrap());
        }
        pieces.extend(ingest.finish().unwrap());
        assert!(pieces.len() > 50, "{} pieces", pieces.len());
        let e = pieces
            .into_iter()
            .try_for_each(|p| ingest.accept(p.parse()))
            .unwrap_err();
        assert_eq!(
            e.to_string(),
            "line 7003, column \"bx_nt\": \"oops\" is not a number"
        );
    }
}
