//! A pass-through check of the file's top-level records, ahead of the `mcap` crate.
//!
//! The crate's linear reader subtracts an uncompressed chunk's inner record lengths from the
//! bytes left in the chunk without checking them (an overflow: a panic with overflow checks, a
//! wrap-around without, after which records past the chunk are read as its contents). The guard
//! sees every byte before the crate does, follows the top-level records, and for an
//! uncompressed chunk checks that each inner record fits in what is left of the chunk, so such
//! a file is rejected with the byte offset before the crate reaches it.

#![warn(clippy::string_slice, clippy::indexing_slicing)]

/// Magic at the start of a file, bytes.
const MAGIC_LEN: u64 = 8;
/// Opcode and length of a record, bytes.
const RECORD_HEADER: usize = 9;
/// The fixed part of a chunk header up to the compression string: start and end time,
/// uncompressed size, uncompressed CRC, compression length.
const CHUNK_FIXED: usize = 8 + 8 + 8 + 4 + 4;
/// Longest compression name followed; a longer one is skipped (the crate rejects it anyway).
const MAX_COMPRESSION: usize = 16;
const CHUNK: u8 = 0x06;

#[derive(Debug)]
enum Step {
    /// Skipping this many more bytes (magic, or a record body not looked into).
    Skip(u64),
    /// Reading a top-level record header.
    Header,
    /// Reading a chunk header; the chunk body has `body` bytes in all.
    ChunkHeader { body: u64 },
    /// Inside an uncompressed chunk's records: `left` bytes of records, then `after` more bytes
    /// of the chunk record.
    Inner { left: u64, after: u64 },
    /// Skipping an inner record body, then back to `Inner`.
    InnerSkip { n: u64, left: u64, after: u64 },
}

/// The guard's state over the bytes seen so far.
#[derive(Debug)]
pub(super) struct Guard {
    step: Step,
    buf: Vec<u8>,
    /// Bytes seen so far.
    offset: u64,
}

impl Guard {
    pub(super) fn new() -> Self {
        Self {
            step: Step::Skip(MAGIC_LEN),
            buf: Vec::with_capacity(64),
            offset: 0,
        }
    }

    /// Looks at the next bytes of the file; `Err` names the problem and its byte offset.
    pub(super) fn feed(&mut self, mut bytes: &[u8]) -> Result<(), String> {
        while !bytes.is_empty() {
            match self.step {
                Step::Skip(n) | Step::InnerSkip { n, .. } => {
                    let take = n.min(bytes.len() as u64);
                    bytes = bytes.get(take as usize..).unwrap_or_default();
                    self.offset += take;
                    self.step = match self.step {
                        Step::InnerSkip { left, after, .. } if take == n => {
                            Step::Inner { left, after }
                        }
                        Step::InnerSkip { left, after, .. } => Step::InnerSkip {
                            n: n - take,
                            left,
                            after,
                        },
                        _ if take == n => Step::Header,
                        _ => Step::Skip(n - take),
                    };
                    self.settle();
                }
                Step::Header | Step::ChunkHeader { .. } | Step::Inner { .. } => {
                    let want = self.wanted();
                    let take = want.saturating_sub(self.buf.len()).min(bytes.len());
                    let (head, rest) = bytes.split_at(take);
                    self.buf.extend_from_slice(head);
                    self.offset += take as u64;
                    bytes = rest;
                    if self.buf.len() >= want {
                        self.advance()?;
                    }
                }
            }
        }
        Ok(())
    }

    /// How many buffered bytes the current step needs.
    fn wanted(&self) -> usize {
        match self.step {
            Step::ChunkHeader { .. } => match self.buf.get(CHUNK_FIXED - 4..CHUNK_FIXED) {
                Some(len) => {
                    let len = u32::from_le_bytes(len.try_into().unwrap_or_default()) as usize;
                    CHUNK_FIXED + len.min(MAX_COMPRESSION + 1) + 8
                }
                None => CHUNK_FIXED,
            },
            _ => RECORD_HEADER,
        }
    }

    fn advance(&mut self) -> Result<(), String> {
        match self.step {
            Step::Header => {
                let (opcode, len) = record_header(&self.buf);
                self.step = if opcode == CHUNK {
                    Step::ChunkHeader { body: len }
                } else {
                    Step::Skip(len)
                };
                self.buf.clear();
                if matches!(self.step, Step::Skip(0)) {
                    self.step = Step::Header;
                }
            }
            Step::ChunkHeader { body } => {
                let wanted = self.wanted();
                if self.buf.len() < wanted {
                    return Ok(());
                }
                let compression_len = wanted - CHUNK_FIXED - 8;
                let compressed = self
                    .buf
                    .get(wanted - 8..wanted)
                    .and_then(|b| b.try_into().ok())
                    .map_or(0, u64::from_le_bytes);
                self.buf.clear();
                let rest = body.saturating_sub(wanted as u64);
                self.step = if compression_len == 0 && compressed <= rest {
                    Step::Inner {
                        left: compressed,
                        after: rest - compressed,
                    }
                } else {
                    // Compressed, a long compression name, or a chunk the crate rejects
                    // itself: not looked into.
                    Step::Skip(rest)
                };
                if matches!(self.step, Step::Skip(0)) {
                    self.step = Step::Header;
                }
                self.settle();
            }
            Step::Inner { left, after } => {
                let (opcode, len) = record_header(&self.buf);
                self.buf.clear();
                let need = len.checked_add(RECORD_HEADER as u64);
                match need {
                    Some(need) if need <= left => {
                        self.step = Step::InnerSkip {
                            n: len,
                            left: left - need,
                            after,
                        };
                        if len == 0 {
                            self.step = Step::Inner {
                                left: left - need,
                                after,
                            };
                            self.settle();
                        }
                    }
                    _ => {
                        return Err(format!(
                            "a record (opcode 0x{opcode:02x}, {len} bytes) at byte {} runs past the end of its uncompressed chunk ({} bytes left)",
                            self.offset - RECORD_HEADER as u64,
                            left.saturating_sub(RECORD_HEADER as u64)
                        ));
                    }
                }
            }
            Step::Skip(_) | Step::InnerSkip { .. } => {}
        }
        Ok(())
    }

    /// Leaves an exhausted chunk: skips its trailing bytes, or reads the next record header.
    fn settle(&mut self) {
        if let Step::Inner { left: 0, after } = self.step {
            self.step = if after == 0 {
                Step::Header
            } else {
                Step::Skip(after)
            };
        }
    }
}

/// Opcode and length of a 9-byte record header.
fn record_header(buf: &[u8]) -> (u8, u64) {
    let opcode = buf.first().copied().unwrap_or(0);
    let len = buf
        .get(1..RECORD_HEADER)
        .and_then(|b| b.try_into().ok())
        .map_or(0, u64::from_le_bytes);
    (opcode, len)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(opcode: u8, body: &[u8]) -> Vec<u8> {
        let mut out = vec![opcode];
        out.extend_from_slice(&(body.len() as u64).to_le_bytes());
        out.extend_from_slice(body);
        out
    }

    fn chunk(records: &[u8]) -> Vec<u8> {
        let mut body = vec![0u8; 28];
        body.extend_from_slice(&0u32.to_le_bytes());
        body.extend_from_slice(&(records.len() as u64).to_le_bytes());
        body.extend_from_slice(records);
        record(CHUNK, &body)
    }

    fn file(parts: &[Vec<u8>]) -> Vec<u8> {
        let mut out = b"\x89MCAP0\r\n".to_vec();
        for p in parts {
            out.extend_from_slice(p);
        }
        out
    }

    #[test]
    fn well_formed_chunks_pass_in_any_read_sizes() {
        let inner = [record(0x0F, &[]), record(0x05, &[1; 30])].concat();
        let bytes = file(&[
            record(0x01, &[0; 8]),
            chunk(&inner),
            record(0x07, &[0; 54]),
            chunk(&inner),
            record(0x0F, &[0; 4]),
        ]);
        for step in [1, 2, 7, 9, bytes.len()] {
            let mut g = Guard::new();
            for piece in bytes.chunks(step) {
                g.feed(piece).unwrap();
            }
        }
    }

    #[test]
    fn an_inner_record_past_its_chunk_is_rejected_with_its_offset() {
        let mut inner = record(0x05, &[1; 30]);
        // Declare 40 bytes where the chunk holds 30.
        inner[1] = 40;
        let bytes = file(&[record(0x01, &[0; 8]), chunk(&inner)]);
        for step in [1, 5, bytes.len()] {
            let mut g = Guard::new();
            let err = bytes
                .chunks(step)
                .find_map(|piece| g.feed(piece).err())
                .expect("rejected");
            // Magic 8 + header record 17 + chunk record header 9 + chunk header 40 = 74.
            assert!(err.contains("at byte 74"), "{err}");
        }
    }
}
