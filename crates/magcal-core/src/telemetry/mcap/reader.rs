//! The record loop of [`super::read_mcap`]: drives the `mcap` crate's sans-IO linear reader
//! over a [`Read`], keeps the schema and channel tables, decodes the messages of magnetometer
//! channels (and, through [`super::aux`], the auxiliary sources) and collects provenance records.

use std::collections::HashMap;
use std::io::{ErrorKind, Read};

use ::mcap::records::op;
use ::mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};

use super::aux::AuxState;
use super::guard::Guard;
use super::json;
use super::records::{self, Parsed};
use super::{
    AttachmentInfo, ChannelReport, McapContents, McapError, McapOptions, MessageRef, MetadataInfo,
    TimeSource, TopicSelection,
};
use crate::telemetry::TelemetrySample;
use crate::telemetry::cdr::decode_magnetic_field;
use crate::time::Epoch;

/// The largest read handed to the source at once, bytes.
const MAX_READ: usize = 1 << 20;
/// Nanotesla per tesla.
const NT_PER_T: f64 = 1e9;
/// The ROS 2 magnetometer message type.
const MAGNETIC_FIELD: &str = "sensor_msgs/msg/MagneticField";

pub(super) fn read<R: Read>(source: R, options: &McapOptions) -> Result<McapContents, McapError> {
    check_mapping(&options.topics)?;
    super::aux::check_mappings(&options.aux)?;
    let mut state = State::new(options);
    drive(
        source,
        options.max_record_bytes,
        options.max_decompressed_bytes,
        &mut state,
    )?;
    state.finish()
}

/// What the record loop ([`drive`]) hands the records of a file to.
pub(super) trait RecordSink {
    /// Bytes of the input read so far (for the sink's own errors).
    fn set_offset(&mut self, offset: u64);
    /// The last message read without error, for error messages.
    fn last_message(&self) -> Option<MessageRef>;
    /// One record (chunks are opened by the reader: their records come one by one).
    fn record(&mut self, opcode: u8, data: &[u8]) -> Result<(), McapError>;
}

/// Drives the `mcap` crate's sans-IO linear reader over `source` with every CRC checked,
/// records at most `max_record_bytes` long and `max_decompressed_bytes` in all, and hands
/// each record to `sink`.
pub(super) fn drive<R: Read, S: RecordSink>(
    mut source: R,
    max_record_bytes: usize,
    max_decompressed_bytes: u64,
    sink: &mut S,
) -> Result<(), McapError> {
    let mut linear = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_prevalidate_chunk_crcs(true)
            .with_validate_chunk_crcs(true)
            .with_validate_data_section_crc(true)
            .with_validate_summary_section_crc(true)
            .with_check_finishes_after_end_magic(true)
            .with_record_length_limit(max_record_bytes),
    );
    let mut guard = Guard::new();
    let mut offset: u64 = 0;
    let mut record_bytes: u64 = 0;
    while let Some(event) = linear.next_event() {
        let event = event.map_err(|source| McapError::Format {
            source,
            offset,
            last: sink.last_message(),
        })?;
        match event {
            LinearReadEvent::ReadRequest(need) => {
                let buf = linear.insert(need.clamp(1, MAX_READ));
                let n = loop {
                    match source.read(buf) {
                        Ok(n) => break n,
                        Err(e) if e.kind() == ErrorKind::Interrupted => continue,
                        Err(source) => return Err(McapError::Io { source, offset }),
                    }
                };
                if let Err(detail) = guard.feed(buf.get(..n).unwrap_or_default()) {
                    return Err(McapError::Record {
                        record: "chunk",
                        offset: offset + n as u64,
                        detail,
                    });
                }
                linear.notify_read(n);
                offset += n as u64;
                sink.set_offset(offset);
            }
            LinearReadEvent::Record { opcode, data } => {
                // 1 opcode byte and 8 length bytes, then the body.
                record_bytes = record_bytes.saturating_add(9 + data.len() as u64);
                if record_bytes > max_decompressed_bytes {
                    return Err(McapError::TooLarge {
                        limit: max_decompressed_bytes,
                        offset,
                    });
                }
                sink.record(opcode, data)?
            }
        }
    }
    Ok(())
}

fn check_mapping(topics: &TopicSelection) -> Result<(), McapError> {
    if let TopicSelection::Map(list) = topics {
        if list.is_empty() {
            return Err(McapError::Mapping("no topic given".into()));
        }
        let mut seen = std::collections::HashSet::with_capacity(list.len());
        if let Some(m) = list.iter().find(|m| !seen.insert(m.topic.as_str())) {
            return Err(McapError::Mapping(format!(
                "topic {:?} is mapped twice",
                m.topic
            )));
        }
    }
    Ok(())
}

/// How the messages of a channel are handled.
#[derive(Debug)]
enum Kind {
    /// ROS 2 `sensor_msgs/msg/MagneticField` in CDR.
    Cdr,
    /// JSON, not yet recognised (no message seen).
    JsonPending,
    /// JSON, recognised as magnetometer samples.
    Json,
    /// Not imported, for this reason.
    Skipped(String),
}

#[derive(Debug)]
struct Schema {
    name: String,
    encoding: String,
    data: Vec<u8>,
}

#[derive(Debug)]
struct Channel {
    id: u16,
    topic: String,
    schema_id: u16,
    schema_name: String,
    schema_encoding: String,
    message_encoding: String,
    /// Whether the topic is listed in a [`TopicSelection::Map`].
    mapped: bool,
    sensor_id: Option<String>,
    kind: Kind,
    messages: u64,
    samples: Vec<TelemetrySample>,
    /// The auxiliary mappings (indices of [`McapOptions::aux`]) that read this channel.
    aux: Vec<usize>,
    /// Header stamps that do not move while the log time does.
    stamps: StampCheck,
}

/// A message payload compressed as one zstd frame, inflated; at most `limit` bytes.
fn inflate_message(payload: &[u8], limit: usize) -> Result<Vec<u8>, String> {
    let decoder = zstd::stream::read::Decoder::with_buffer(payload)
        .map_err(|e| format!("zstd-compressed message: {e}"))?;
    let mut out = Vec::with_capacity(payload.len().saturating_mul(4).min(limit));
    let cap = u64::try_from(limit).unwrap_or(u64::MAX).saturating_add(1);
    decoder
        .take(cap)
        .read_to_end(&mut out)
        .map_err(|e| format!("zstd-compressed message: {e}"))?;
    if out.len() > limit {
        return Err(format!(
            "zstd-compressed message inflates to more than {limit} bytes (max_record_bytes)"
        ));
    }
    Ok(out)
}

/// The fewest samples of a channel on which the header-stamp check judges.
const STAMP_CHECK_MIN_SAMPLES: u64 = 10;

/// Counts the samples of a channel whose header stamp is zero, or equals the previous
/// sample's while the log time differs: the sign of a driver that never sets `header.stamp`
/// (streaming, no memory per sample).
#[derive(Debug, Default)]
struct StampCheck {
    samples: u64,
    stuck: u64,
    /// The previous sample's (stamp, log time).
    last: Option<(i64, u64)>,
}

impl StampCheck {
    fn add(&mut self, stamp_ns: i64, log_time: u64) {
        self.samples += 1;
        let repeats = self
            .last
            .is_some_and(|(stamp, log)| stamp == stamp_ns && log != log_time);
        if stamp_ns == 0 || repeats {
            self.stuck += 1;
        }
        self.last = Some((stamp_ns, log_time));
    }

    /// Whether more than a tenth of the samples are stuck, on a channel of at least
    /// [`STAMP_CHECK_MIN_SAMPLES`] samples (a ratio over a handful of messages says nothing).
    fn fails(&self) -> bool {
        self.samples >= STAMP_CHECK_MIN_SAMPLES && self.stuck.saturating_mul(10) > self.samples
    }
}

struct State<'o> {
    options: &'o McapOptions,
    /// Bytes read from the source so far.
    offset: u64,
    profile: String,
    library: String,
    schemas: HashMap<u16, Schema>,
    /// Channel index by id (`usize::MAX`: none).
    by_id: Vec<usize>,
    channels: Vec<Channel>,
    attachments: Vec<AttachmentInfo>,
    metadata: Vec<MetadataInfo>,
    past_data_end: bool,
    total_messages: u64,
    last: Option<(usize, u64)>,
    aux: AuxState,
}

impl<'o> State<'o> {
    fn new(options: &'o McapOptions) -> Self {
        Self {
            options,
            offset: 0,
            profile: String::new(),
            library: String::new(),
            schemas: HashMap::new(),
            by_id: Vec::new(),
            channels: Vec::new(),
            attachments: Vec::new(),
            metadata: Vec::new(),
            past_data_end: false,
            total_messages: 0,
            last: None,
            aux: AuxState::new(&options.aux),
        }
    }

    fn last_read(&self) -> Option<MessageRef> {
        let (c, index) = self.last?;
        let ch = self.channels.get(c)?;
        Some(MessageRef {
            topic: ch.topic.clone(),
            channel_id: ch.id,
            index,
        })
    }

    fn format_error(&self, source: ::mcap::McapError) -> McapError {
        McapError::Format {
            source,
            offset: self.offset,
            last: self.last_read(),
        }
    }

    fn on_record(&mut self, opcode: u8, data: &[u8]) -> Result<(), McapError> {
        match opcode {
            op::MESSAGE => self.message(data),
            op::DATA_END => {
                self.past_data_end = true;
                Ok(())
            }
            op::ATTACHMENT if !self.past_data_end => self.attachment(data),
            op::HEADER | op::SCHEMA | op::CHANNEL | op::METADATA | op::STATISTICS => {
                match records::parse(opcode, data) {
                    Some(Ok(record)) => self.parsed(record),
                    Some(Err(detail)) => Err(McapError::Record {
                        record: records::name(opcode),
                        offset: self.offset,
                        detail,
                    }),
                    None => Ok(()),
                }
            }
            // Chunks are opened by the linear reader; indexes, summary offsets, the footer and
            // private records carry nothing to import.
            _ => Ok(()),
        }
    }

    fn parsed(&mut self, record: Parsed<'_>) -> Result<(), McapError> {
        match record {
            Parsed::Header(h) => {
                self.profile = h.profile;
                self.library = h.library;
            }
            // The summary repeats schemas and channels; the data section's are authoritative.
            Parsed::Schema(_) | Parsed::Channel(_) if self.past_data_end => {}
            Parsed::Schema(schema) => self.schema(schema)?,
            Parsed::Channel(channel) => self.channel(channel)?,
            Parsed::Metadata(m) if !self.past_data_end => self.metadata.push(MetadataInfo {
                name: m.name,
                metadata: m.metadata,
            }),
            Parsed::Statistics(s) if self.past_data_end => self.statistics(&s)?,
            _ => {}
        }
        Ok(())
    }

    fn schema(&mut self, header: records::Schema<'_>) -> Result<(), McapError> {
        let data = header.data;
        if header.id == 0 {
            return Err(self.format_error(::mcap::McapError::InvalidSchemaId));
        }
        if let Some(old) = self.schemas.get(&header.id) {
            if old.name != header.name || old.encoding != header.encoding || old.data != data {
                return Err(self.format_error(::mcap::McapError::ConflictingSchemas(header.name)));
            }
            return Ok(());
        }
        self.schemas.insert(
            header.id,
            Schema {
                name: header.name,
                encoding: header.encoding,
                data: data.to_vec(),
            },
        );
        Ok(())
    }

    fn channel(&mut self, record: records::Channel) -> Result<(), McapError> {
        let id = usize::from(record.id);
        // `by_id` holds indices of `channels`, or usize::MAX (no channel), which `get` misses.
        if let Some(old) = self.by_id.get(id).and_then(|&c| self.channels.get(c)) {
            if old.topic != record.topic
                || old.schema_id != record.schema_id
                || old.message_encoding != record.message_encoding
            {
                return Err(McapError::Channel {
                    topic: record.topic,
                    channel_id: record.id,
                    detail: "two channel records with this id disagree".into(),
                });
            }
            return Ok(());
        }
        let schema = match record.schema_id {
            0 => None,
            sid => Some(self.schemas.get(&sid).ok_or_else(|| McapError::Channel {
                topic: record.topic.clone(),
                channel_id: record.id,
                detail: format!(
                    "refers to schema id {sid}, which no schema record defines before it"
                ),
            })?),
        };
        let mut kind = match (record.message_encoding.as_str(), schema) {
            ("cdr", Some(s))
                if s.name == MAGNETIC_FIELD
                    && matches!(s.encoding.as_str(), "ros2msg" | "ros2idl") =>
            {
                Kind::Cdr
            }
            ("cdr", Some(s)) => Kind::Skipped(format!(
                "schema {:?} ({}) is not {MAGNETIC_FIELD} (ros2msg)",
                s.name, s.encoding
            )),
            ("cdr", None) => Kind::Skipped("cdr channel without a schema".into()),
            ("json", _) => Kind::JsonPending,
            (other, _) => Kind::Skipped(format!(
                "message encoding {other:?} is not supported (cdr {MAGNETIC_FIELD}, or json)"
            )),
        };
        let (mapped, sensor_id) = match &self.options.topics {
            TopicSelection::Single => (false, None),
            TopicSelection::Map(list) => match list.iter().find(|m| m.topic == record.topic) {
                Some(m) => (true, m.sensor.clone()),
                None => (false, None),
            },
        };
        if let Kind::Skipped(reason) = &kind
            && mapped
        {
            return Err(McapError::TopicNotMagnetometer {
                topic: record.topic,
                reason: format!("channel id {}: {reason}", record.id),
            });
        }
        if matches!(self.options.topics, TopicSelection::Map(_))
            && !mapped
            && !matches!(kind, Kind::Skipped(_))
        {
            kind = Kind::Skipped("topic not in the topic mapping".into());
        }
        if self.by_id.len() <= id {
            self.by_id.resize(id + 1, usize::MAX);
        }
        if let Some(slot) = self.by_id.get_mut(id) {
            *slot = self.channels.len();
        }
        let aux = self.aux.sources_for(
            &self.options.aux,
            record.id,
            &record.topic,
            &record.message_encoding,
            schema.map(|s| (s.name.as_str(), s.encoding.as_str())),
        )?;
        if let Kind::Skipped(reason) = &mut kind
            && !aux.is_empty()
        {
            *reason = format!("auxiliary source, not magnetometer data ({reason})");
        }
        let (schema_name, schema_encoding) = schema
            .map(|s| (s.name.clone(), s.encoding.clone()))
            .unwrap_or_default();
        self.channels.push(Channel {
            id: record.id,
            topic: record.topic,
            schema_id: record.schema_id,
            schema_name,
            schema_encoding,
            message_encoding: record.message_encoding,
            mapped,
            sensor_id,
            kind,
            messages: 0,
            samples: Vec::new(),
            aux,
            stamps: StampCheck::default(),
        });
        Ok(())
    }

    fn message(&mut self, data: &[u8]) -> Result<(), McapError> {
        // channel_id u16, sequence u32, log_time u64, publish_time u64 (little endian).
        let (Some(id), Some(log_time), Some(payload)) =
            (data.get(0..2), data.get(6..14), data.get(22..))
        else {
            return Err(McapError::Record {
                record: "message",
                offset: self.offset,
                detail: format!(
                    "{} bytes, shorter than the 22-byte message header",
                    data.len()
                ),
            });
        };
        let channel_id = u16::from_le_bytes(id.try_into().unwrap_or_default());
        let log_time = u64::from_le_bytes(log_time.try_into().unwrap_or_default());
        if self.past_data_end {
            return Err(McapError::AfterDataEnd {
                offset: self.offset,
            });
        }
        let Some(&c) = self
            .by_id
            .get(usize::from(channel_id))
            .filter(|&&c| c != usize::MAX)
        else {
            return Err(McapError::UnknownChannel {
                channel_id,
                offset: self.offset,
            });
        };
        self.total_messages += 1;
        let time_source = self.options.time_source;
        let Some(ch) = self.channels.get_mut(c) else {
            return Err(McapError::UnknownChannel {
                channel_id,
                offset: self.offset,
            });
        };
        let index = ch.messages;
        ch.messages += 1;
        let inflated;
        let read_here = !matches!(ch.kind, Kind::Skipped(_)) || !ch.aux.is_empty();
        let payload = if read_here && payload.starts_with(&super::ZSTD_MAGIC) {
            // rosbag2's `compression_mode: message`: each payload is one zstd frame.
            inflated =
                inflate_message(payload, self.options.max_record_bytes).map_err(|detail| {
                    McapError::Message {
                        at: MessageRef {
                            topic: ch.topic.clone(),
                            channel_id,
                            index,
                        },
                        log_time,
                        detail,
                    }
                })?;
            inflated.as_slice()
        } else {
            payload
        };
        let sample = decode(ch, payload, log_time, time_source)
            .and_then(|s| {
                self.aux
                    .message(&self.options.aux, &ch.aux, payload, log_time, time_source)?;
                Ok(s)
            })
            .map_err(|detail| McapError::Message {
                at: MessageRef {
                    topic: ch.topic.clone(),
                    channel_id,
                    index,
                },
                log_time,
                detail,
            })?;
        if let Some(s) = sample {
            if time_source == TimeSource::HeaderStamp {
                ch.stamps.add(s.time.unix_ns(), log_time);
            }
            ch.samples.push(s);
        }
        self.last = Some((c, index));
        Ok(())
    }

    fn attachment(&mut self, data: &[u8]) -> Result<(), McapError> {
        let bad = |detail: String| McapError::Record {
            record: "attachment",
            offset: self.offset,
            detail,
        };
        let info = records::parse_attachment(data).map_err(bad)?;
        self.attachments.push(info);
        Ok(())
    }

    fn statistics(&self, s: &records::Statistics) -> Result<(), McapError> {
        if s.message_count != self.total_messages {
            return Err(McapError::Statistics(format!(
                "message_count {} but {} messages read",
                s.message_count, self.total_messages
            )));
        }
        // An empty map means the statistic is not available.
        if s.channel_message_counts.is_empty() {
            return Ok(());
        }
        for ch in &self.channels {
            let listed = s.channel_message_counts.get(&ch.id).copied().unwrap_or(0);
            if listed != ch.messages {
                return Err(McapError::Statistics(format!(
                    "channel {:?} (id {}): {listed} messages listed, {} read",
                    ch.topic, ch.id, ch.messages
                )));
            }
        }
        for (&id, &n) in &s.channel_message_counts {
            let known = self
                .by_id
                .get(usize::from(id))
                .is_some_and(|&c| c != usize::MAX);
            if !known && n > 0 {
                return Err(McapError::Statistics(format!(
                    "{n} messages listed for channel id {id}, which the data section does not have"
                )));
            }
        }
        Ok(())
    }

    fn finish(self) -> Result<McapContents, McapError> {
        if let TopicSelection::Map(list) = &self.options.topics {
            for m in list {
                if !self.channels.iter().any(|c| c.topic == m.topic) {
                    let mut available: Vec<String> = self
                        .channels
                        .iter()
                        .map(|c| format!("{:?}", c.topic))
                        .collect();
                    available.dedup();
                    return Err(McapError::TopicNotFound {
                        topic: m.topic.clone(),
                        available,
                    });
                }
            }
        }
        if let Some(c) = self.channels.iter().find(|c| c.stamps.fails()) {
            return Err(McapError::StampsRepeat {
                topic: c.topic.clone(),
                stuck: c.stamps.stuck,
                messages: c.stamps.samples,
            });
        }
        let topics: Vec<&str> = self.channels.iter().map(|c| c.topic.as_str()).collect();
        let join = self.aux.finish(&self.options.aux, &topics)?;
        let mut channels: Vec<ChannelReport> = self.channels.into_iter().map(report).collect();
        for c in channels.iter_mut().filter(|c| c.skipped.is_none()) {
            (c.aux, c.aux_counts) = join.join(&c.samples, self.options.aux_tolerance_ns);
        }
        if self.options.topics == TopicSelection::Single {
            let mut topics: Vec<String> = Vec::new();
            for c in channels.iter().filter(|c| !c.samples.is_empty()) {
                if !topics.contains(&c.topic) {
                    topics.push(c.topic.clone());
                }
            }
            if topics.len() > 1 {
                return Err(McapError::SeveralTopics { topics });
            }
        }
        if channels.iter().all(|c| c.samples.is_empty()) {
            return Err(McapError::NoMagnetometer {
                skipped: channels
                    .iter_mut()
                    .map(|c| {
                        let reason = c.skipped.take().unwrap_or_else(|| "no messages".into());
                        (std::mem::take(&mut c.topic), reason)
                    })
                    .collect(),
            });
        }
        Ok(McapContents {
            profile: self.profile,
            library: self.library,
            time_source: self.options.time_source,
            channels,
            attachments: self.attachments,
            metadata: self.metadata,
            aux_tolerance_ns: self.options.aux_tolerance_ns,
            aux_sources: join.sources,
        })
    }
}

impl RecordSink for State<'_> {
    fn set_offset(&mut self, offset: u64) {
        self.offset = offset;
    }

    fn last_message(&self) -> Option<MessageRef> {
        self.last_read()
    }

    fn record(&mut self, opcode: u8, data: &[u8]) -> Result<(), McapError> {
        self.on_record(opcode, data)
    }
}

/// A message payload that is one zstd frame (rosbag2's `compression_mode: message`), inflated
/// to at most `limit` bytes; other payloads as they are.
pub(super) fn maybe_inflate(
    payload: &[u8],
    limit: usize,
) -> Result<std::borrow::Cow<'_, [u8]>, String> {
    if payload.starts_with(&super::ZSTD_MAGIC) {
        inflate_message(payload, limit).map(std::borrow::Cow::Owned)
    } else {
        Ok(std::borrow::Cow::Borrowed(payload))
    }
}

fn report(c: Channel) -> ChannelReport {
    let skipped = match c.kind {
        Kind::Skipped(reason) => Some(reason),
        Kind::JsonPending => Some("no messages, so the JSON shape is unknown".into()),
        Kind::Cdr | Kind::Json => None,
    };
    ChannelReport {
        channel_id: c.id,
        topic: c.topic,
        schema_name: c.schema_name,
        schema_encoding: c.schema_encoding,
        message_encoding: c.message_encoding,
        messages: c.messages,
        sensor_id: if skipped.is_some() { None } else { c.sensor_id },
        samples: c.samples,
        aux: Default::default(),
        aux_counts: Vec::new(),
        skipped,
    }
}

/// Decodes one message of a channel into a sample (`None` for a skipped channel).
fn decode(
    ch: &mut Channel,
    payload: &[u8],
    log_time: u64,
    time_source: TimeSource,
) -> Result<Option<TelemetrySample>, String> {
    let (own_time, b_nt) = match &ch.kind {
        Kind::Skipped(_) => return Ok(None),
        Kind::Cdr => {
            let m = decode_magnetic_field(payload).map_err(|e| e.to_string())?;
            let b = m.field_t;
            (
                Some(m.stamp_unix_ns()),
                [b[0] * NT_PER_T, b[1] * NT_PER_T, b[2] * NT_PER_T],
            )
        }
        Kind::JsonPending => {
            if let Err(reason) = json::recognise(payload) {
                if ch.mapped {
                    return Err(format!(
                        "topic is mapped but not magnetometer data: {reason}"
                    ));
                }
                ch.kind = Kind::Skipped(format!("json channel: {reason}"));
                return Ok(None);
            }
            ch.kind = Kind::Json;
            let s = json::decode(payload)?;
            (s.time_ns, s.b_nt)
        }
        Kind::Json => {
            let s = json::decode(payload)?;
            (s.time_ns, s.b_nt)
        }
    };
    if !b_nt.iter().all(|v| v.is_finite()) {
        return Err(format!("magnetic field {b_nt:?} nT is not finite"));
    }
    let time_ns = match time_source {
        TimeSource::HeaderStamp => own_time.ok_or(
            "no time in the message (t_ns, time or header.stamp); use the log time instead",
        )?,
        TimeSource::LogTime => i64::try_from(log_time)
            .map_err(|_| format!("log time {log_time} ns is beyond the year 2262"))?,
    };
    Ok(Some(TelemetrySample {
        time: Epoch::from_unix_ns(time_ns),
        b_nt,
    }))
}
