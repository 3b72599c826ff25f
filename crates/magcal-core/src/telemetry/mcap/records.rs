//! The MCAP records the importer reads itself: header, schema, channel, metadata, statistics and
//! attachment.
//!
//! The `mcap` crate's record parser reserves a string or map by its declared length before it
//! checks that the record holds that many bytes, so a 21-byte file could make it ask for 4 GiB.
//! Here every length prefix is checked against the bytes left in its record (or its map) before
//! anything is read or allocated: no allocation is ever larger than the record itself, which the
//! linear reader has already bounded by `max_record_bytes`.
//!
//! Layouts (little endian; spec <https://mcap.dev/spec>): a string is a `u32` byte length and
//! UTF-8 bytes; a map is a `u32` byte length and that many bytes of key-value pairs. Bytes after
//! the last field a record defines are ignored, as the spec asks (room for later fields).

#![warn(clippy::string_slice, clippy::indexing_slicing)]

use std::collections::BTreeMap;

use ::mcap::records::op;

/// The header record.
#[derive(Debug)]
pub(super) struct Header {
    pub profile: String,
    pub library: String,
}

/// A schema record; `data` borrows from the record.
#[derive(Debug)]
pub(super) struct Schema<'a> {
    pub id: u16,
    pub name: String,
    pub encoding: String,
    pub data: &'a [u8],
}

/// A channel record.
#[derive(Debug)]
pub(super) struct Channel {
    pub id: u16,
    pub schema_id: u16,
    pub topic: String,
    pub message_encoding: String,
}

/// A metadata record.
#[derive(Debug)]
pub(super) struct Metadata {
    pub name: String,
    pub metadata: BTreeMap<String, String>,
}

/// The parts of a statistics record the importer checks.
#[derive(Debug)]
pub(super) struct Statistics {
    pub message_count: u64,
    pub channel_message_counts: BTreeMap<u16, u64>,
}

/// One parsed record.
#[derive(Debug)]
pub(super) enum Parsed<'a> {
    Header(Header),
    Schema(Schema<'a>),
    Channel(Channel),
    Metadata(Metadata),
    Statistics(Statistics),
}

/// The record name of an opcode, for error messages.
pub(super) fn name(opcode: u8) -> &'static str {
    match opcode {
        op::HEADER => "header",
        op::SCHEMA => "schema",
        op::CHANNEL => "channel",
        op::METADATA => "metadata",
        op::STATISTICS => "statistics",
        _ => "unknown",
    }
}

/// Parses a header, schema, channel, metadata or statistics record body (`None` for any other
/// opcode). The error says which field is malformed and at which byte of the record.
pub(super) fn parse(opcode: u8, data: &[u8]) -> Option<Result<Parsed<'_>, String>> {
    let mut c = Cursor { data, at: 0 };
    let parsed = match opcode {
        op::HEADER => (|| {
            Ok(Parsed::Header(Header {
                profile: c.string("profile")?,
                library: c.string("library")?,
            }))
        })(),
        op::SCHEMA => (|| {
            let id = c.u16("id")?;
            let name = c.string("name")?;
            let encoding = c.string("encoding")?;
            let len = c.len32("data")?;
            let data = c.take(len, "data")?;
            Ok(Parsed::Schema(Schema {
                id,
                name,
                encoding,
                data,
            }))
        })(),
        op::CHANNEL => (|| {
            let id = c.u16("id")?;
            let schema_id = c.u16("schema_id")?;
            let topic = c.string("topic")?;
            let message_encoding = c.string("message_encoding")?;
            c.string_map("metadata")?;
            Ok(Parsed::Channel(Channel {
                id,
                schema_id,
                topic,
                message_encoding,
            }))
        })(),
        op::METADATA => (|| {
            let name = c.string("name")?;
            let metadata = c.string_map("metadata")?;
            Ok(Parsed::Metadata(Metadata { name, metadata }))
        })(),
        op::STATISTICS => (|| {
            let message_count = c.u64("message_count")?;
            // schema, channel, attachment, metadata and chunk counts; start and end times.
            c.take(2 + 4 * 4 + 8 + 8, "counts and times")?;
            let channel_message_counts = c.count_map("channel_message_counts")?;
            Ok(Parsed::Statistics(Statistics {
                message_count,
                channel_message_counts,
            }))
        })(),
        _ => return None,
    };
    Some(parsed)
}

/// A reader over one record (or one map inside it) that never reads past its end.
struct Cursor<'a> {
    data: &'a [u8],
    at: usize,
}

impl<'a> Cursor<'a> {
    fn is_empty(&self) -> bool {
        self.at >= self.data.len()
    }

    /// The next `n` bytes, or an error naming the field when fewer are left.
    fn take(&mut self, n: usize, what: &str) -> Result<&'a [u8], String> {
        let bytes = self
            .at
            .checked_add(n)
            .and_then(|end| self.data.get(self.at..end))
            .ok_or_else(|| {
                format!(
                    "field {what} ({n} bytes at byte {}) runs past the end of the {}-byte record",
                    self.at,
                    self.data.len()
                )
            })?;
        self.at += n;
        Ok(bytes)
    }

    fn array<const N: usize>(&mut self, what: &str) -> Result<[u8; N], String> {
        let bytes = self.take(N, what)?;
        // `take` returned exactly N bytes.
        Ok(bytes.try_into().unwrap_or([0; N]))
    }

    fn u16(&mut self, what: &str) -> Result<u16, String> {
        self.array(what).map(u16::from_le_bytes)
    }

    fn u64(&mut self, what: &str) -> Result<u64, String> {
        self.array(what).map(u64::from_le_bytes)
    }

    /// A `u32` length prefix, checked against the bytes left before it is used.
    fn len32(&mut self, what: &str) -> Result<usize, String> {
        let at = self.at;
        let len = u32::from_le_bytes(self.array(what)?);
        let left = self.data.len().saturating_sub(self.at);
        match usize::try_from(len) {
            Ok(n) if n <= left => Ok(n),
            _ => Err(format!(
                "field {what}: length {len} (at byte {at}) is more than the {left} bytes left in the record"
            )),
        }
    }

    fn string(&mut self, what: &str) -> Result<String, String> {
        let at = self.at;
        let len = self.len32(what)?;
        let bytes = self.take(len, what)?;
        String::from_utf8(bytes.to_vec())
            .map_err(|_| format!("field {what} (at byte {at}) is not UTF-8"))
    }

    /// The bytes of a map, as a cursor of their own (offsets in errors stay record offsets).
    fn map(&mut self, what: &str) -> Result<Cursor<'a>, String> {
        let len = self.len32(what)?;
        let start = self.at;
        self.take(len, what)?;
        Ok(Cursor {
            data: self.data.get(..start + len).unwrap_or_default(),
            at: start,
        })
    }

    fn string_map(&mut self, what: &str) -> Result<BTreeMap<String, String>, String> {
        let mut map = self.map(what)?;
        let mut out = BTreeMap::new();
        while !map.is_empty() {
            let key = map.string(&format!("{what} key"))?;
            let value = map.string(&format!("{what} value of {key:?}"))?;
            out.insert(key, value);
        }
        Ok(out)
    }

    fn count_map(&mut self, what: &str) -> Result<BTreeMap<u16, u64>, String> {
        let mut map = self.map(what)?;
        let mut out = BTreeMap::new();
        while !map.is_empty() {
            let id = map.u16(&format!("{what} channel id"))?;
            let n = map.u64(&format!("{what} count of channel {id}"))?;
            if out.insert(id, n).is_some() {
                return Err(format!("field {what}: channel {id} is listed twice"));
            }
        }
        Ok(out)
    }
}

/// Reads an attachment record body: log_time, create_time, name, media_type, data, crc.
pub(super) fn parse_attachment(data: &[u8]) -> Result<super::AttachmentInfo, String> {
    let mut at = 16usize;
    let mut string = |what: &str| -> Result<String, String> {
        let len = data
            .get(at..at + 4)
            .and_then(|b| b.try_into().ok())
            .map(|b| u32::from_le_bytes(b) as usize)
            .ok_or_else(|| format!("ends before the {what} length"))?;
        let bytes = at
            .checked_add(4 + len)
            .and_then(|end| data.get(at + 4..end))
            .ok_or_else(|| format!("{what} length {len} runs past the end"))?;
        at += 4 + len;
        String::from_utf8(bytes.to_vec()).map_err(|_| format!("{what} is not UTF-8"))
    };
    let name = string("name")?;
    let media_type = string("media type")?;
    let len_bytes = data.get(at..at + 8).ok_or("ends before the data length")?;
    let len = u64::from_le_bytes(len_bytes.try_into().unwrap_or_default());
    let end = usize::try_from(len)
        .ok()
        .and_then(|n| (at + 8).checked_add(n))
        .filter(|&end| end.checked_add(4) == Some(data.len()))
        .ok_or_else(|| format!("data length {len} does not match the record length"))?;
    let (body, crc) = data.split_at(end);
    let saved = u32::from_le_bytes(crc.try_into().unwrap_or_default());
    if saved != 0 {
        let calculated = crc32fast::hash(body);
        if calculated != saved {
            return Err(format!(
                "attachment {name:?}: CRC {calculated:08X} does not match the stored {saved:08X}"
            ));
        }
    }
    Ok(super::AttachmentInfo {
        name,
        media_type,
        bytes: len,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_string_length_beyond_the_record_is_rejected_before_any_allocation() {
        // The header record of the 21-byte file: profile length 0xFFFFFFFF in a 4-byte body.
        let err = parse(op::HEADER, &[0xFF; 4]).unwrap().unwrap_err();
        assert!(err.contains("field profile"), "{err}");
        assert!(err.contains("4294967295"), "{err}");
    }

    #[test]
    fn a_map_entry_cannot_run_past_its_map() {
        let mut body = Vec::new();
        body.extend_from_slice(&1u32.to_le_bytes());
        body.push(b'n');
        // Map of 4 bytes whose key claims 2 bytes more than the map holds.
        body.extend_from_slice(&4u32.to_le_bytes());
        body.extend_from_slice(&2u32.to_le_bytes());
        body.extend_from_slice(b"xxxxxxxx");
        let err = parse(op::METADATA, &body).unwrap().unwrap_err();
        assert!(err.contains("metadata key"), "{err}");
        let mut ok = Vec::new();
        ok.extend_from_slice(&1u32.to_le_bytes());
        ok.push(b'n');
        ok.extend_from_slice(&10u32.to_le_bytes());
        for s in ["k", "v"] {
            ok.extend_from_slice(&1u32.to_le_bytes());
            ok.extend_from_slice(s.as_bytes());
        }
        let Some(Ok(Parsed::Metadata(m))) = parse(op::METADATA, &ok) else {
            panic!("well-formed metadata rejected");
        };
        assert_eq!(m.metadata.get("k").map(String::as_str), Some("v"));
    }
}
