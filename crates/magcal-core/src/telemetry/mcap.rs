//! Magnetometer telemetry from MCAP recordings (ROS 2 bags, Foxglove): a streaming reader that
//! turns a file into per-channel samples, and the per-channel report of an import.
//!
//! [`read_mcap`] reads any [`std::io::Read`] from start to end with the `mcap` crate's sans-IO
//! linear reader: chunked or unchunked files, lz4, zstd or no compression, with or without a
//! summary section. Memory is bounded by one record or chunk plus the decoded samples (32 bytes
//! each). Every CRC the file carries is checked (chunks before their messages are used, the
//! data section, the summary section, attachments), and the statistics record, when present,
//! must agree with the messages read.
//!
//! Channels recognised as magnetometer data:
//! - message encoding `cdr` with the schema `sensor_msgs/msg/MagneticField` (schema encoding
//!   `ros2msg` or `ros2idl`): see [`super::cdr`]; tesla converted to nT;
//! - message encoding `json` whose first message is an object with a field member: see the
//!   shapes in [`json`] (`t_ns` / `time` / `header.stamp`, and `b_nt` in nT or
//!   `magnetic_field` in T).
//!
//! Auxiliary channels ([`AuxMapping`], [`McapOptions::aux`]): a `sensor_msgs/msg/Temperature`
//! topic or a numeric member of a JSON topic becomes a named channel of the magnetometer
//! samples, joined nearest in time within [`McapOptions::aux_tolerance_ns`]; see [`aux`].
//!
//! Every other channel is skipped, with the reason in its [`ChannelReport`]. The sample instant
//! is the time the message carries (ROS header stamp, JSON time) by default, or the MCAP log
//! time ([`TimeSource`]). Topics go to sensors per [`TopicSelection`].
//!
//! All or nothing: a malformed file, a bad CRC, or a message of a magnetometer channel that does
//! not decode is an [`McapError`] naming the channel (topic and id) and the 0-based message
//! index within the channel, or the file byte up to which the input had been read. A file
//! without magnetometer samples is an error too ([`McapError::NoMagnetometer`]).
//!
//! Pure: no database, no async; the store side is `Store::import_mcap`.

pub mod attitude;
pub mod aux;
mod guard;
mod json;
mod reader;
mod records;

use std::collections::BTreeMap;
use std::fmt;
use std::io::Read as _;
use std::str::FromStr;

use serde::Serialize;

use super::{AuxColumns, TelemetrySample};
pub use aux::{
    AuxJoinCounts, AuxMapping, AuxSourceReport, DEFAULT_AUX_TOLERANCE_NS, parse_tolerance_s,
};

/// Which instant a sample gets; `header` or `log` in JSON and query strings.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, serde::Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub enum TimeSource {
    /// The time the message carries: the ROS `header.stamp`, or the JSON `t_ns` / `time` /
    /// `header.stamp` member (required in every message).
    #[default]
    #[serde(rename = "header")]
    HeaderStamp,
    /// The MCAP message record's `log_time` (ns since the Unix epoch).
    #[serde(rename = "log")]
    LogTime,
}

impl TimeSource {
    /// A short human-readable description.
    pub fn describe(self) -> &'static str {
        match self {
            TimeSource::HeaderStamp => "header stamp (the time in each message)",
            TimeSource::LogTime => "MCAP log time",
        }
    }
}

/// One topic of a [`TopicSelection::Map`]: its channels go to `sensor`, or to the default
/// sensor of the request when `sensor` is `None`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TopicMapping {
    /// The MCAP channel topic, exactly (e.g. `/mag`).
    pub topic: String,
    /// The sensor id (slug) its samples are stored under.
    pub sensor: Option<String>,
}

impl FromStr for TopicMapping {
    type Err = String;

    /// Parses `TOPIC=SENSOR` (split at the last `=`), or `TOPIC` alone for the default sensor.
    fn from_str(text: &str) -> Result<Self, String> {
        let (topic, sensor) = match text.rsplit_once('=') {
            Some((_, "")) => return Err(format!("{text:?}: empty sensor id")),
            Some((t, s)) => (t, Some(s.to_string())),
            None => (text, None),
        };
        if topic.is_empty() {
            return Err(format!("{text:?}: empty topic"));
        }
        Ok(Self {
            topic: topic.to_string(),
            sensor,
        })
    }
}

/// Which channels are imported, and into which sensor.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub enum TopicSelection {
    /// Every magnetometer channel goes to the default sensor; the file must have samples on one
    /// topic only (several topics are an error: they are different sensors).
    #[default]
    Single,
    /// Only the listed topics are imported, each into its sensor. A listed topic that is not in
    /// the file, or is not magnetometer data, is an error; magnetometer channels on other topics
    /// are skipped.
    Map(Vec<TopicMapping>),
}

/// Options of [`read_mcap`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct McapOptions {
    /// Which instant a sample gets.
    pub time_source: TimeSource,
    /// Which channels are imported.
    pub topics: TopicSelection,
    /// The largest record or (uncompressed) chunk accepted, bytes: the memory bound.
    pub max_record_bytes: usize,
    /// The most record bytes read from a file in all, chunk contents counted decompressed
    /// (default 4 GiB): the bound on work a small compressed file can cause.
    pub max_decompressed_bytes: u64,
    /// Auxiliary channels to read and join to the magnetometer samples (default none).
    pub aux: Vec<AuxMapping>,
    /// The join tolerance, ns: a sample gets a source's value when a message of it is at most
    /// this far in time (default [`DEFAULT_AUX_TOLERANCE_NS`], 1 s).
    pub aux_tolerance_ns: u64,
}

impl Default for McapOptions {
    fn default() -> Self {
        Self {
            time_source: TimeSource::default(),
            topics: TopicSelection::default(),
            max_record_bytes: 256 << 20,
            max_decompressed_bytes: 4 << 30,
            aux: Vec::new(),
            aux_tolerance_ns: DEFAULT_AUX_TOLERANCE_NS,
        }
    }
}

/// What a file held, channel by channel, ready to be stored.
#[derive(Debug, Clone, PartialEq)]
pub struct McapContents {
    /// The header record's profile (`ros2`, or empty).
    pub profile: String,
    /// The header record's library (the writer).
    pub library: String,
    /// The instant every sample got.
    pub time_source: TimeSource,
    /// Every channel of the data section, in the order their records appear.
    pub channels: Vec<ChannelReport>,
    /// The attachments (provenance).
    pub attachments: Vec<AttachmentInfo>,
    /// The metadata records (provenance).
    pub metadata: Vec<MetadataInfo>,
    /// The join tolerance used, ns.
    pub aux_tolerance_ns: u64,
    /// The auxiliary sources read, in mapping order.
    pub aux_sources: Vec<AuxSourceReport>,
}

/// One channel of a file.
#[derive(Debug, Clone, PartialEq)]
pub struct ChannelReport {
    /// The channel id in the file.
    pub channel_id: u16,
    /// The topic.
    pub topic: String,
    /// The schema name (empty when the channel has none).
    pub schema_name: String,
    /// The schema encoding (empty when the channel has none).
    pub schema_encoding: String,
    /// The message encoding (`cdr`, `json`, ...).
    pub message_encoding: String,
    /// Messages of the channel in the file.
    pub messages: u64,
    /// The sensor an imported channel goes to; `None` means the default sensor of the request
    /// (and nothing when the channel is skipped).
    pub sensor_id: Option<String>,
    /// The decoded samples (nT, UTC), in file order; empty when skipped.
    pub samples: Vec<TelemetrySample>,
    /// The auxiliary channels joined to `samples` (row `k` belongs to `samples[k]`).
    pub aux: AuxColumns,
    /// How each auxiliary mapping joined `samples` (empty when skipped or without mappings).
    pub aux_counts: Vec<AuxJoinCounts>,
    /// Why the channel is not imported; `None` when it is.
    pub skipped: Option<String>,
}

impl ChannelReport {
    /// The sensor this channel is stored under, `default_sensor` filled in; `None` if skipped.
    pub fn sensor<'a>(&'a self, default_sensor: &'a str) -> Option<&'a str> {
        match &self.skipped {
            Some(_) => None,
            None => Some(self.sensor_id.as_deref().unwrap_or(default_sensor)),
        }
    }
}

/// An attachment record (its bytes are not kept).
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct AttachmentInfo {
    /// Attachment name.
    pub name: String,
    /// Media type.
    pub media_type: String,
    /// Size of its data, bytes.
    pub bytes: u64,
}

/// A metadata record.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct MetadataInfo {
    /// Record name.
    pub name: String,
    /// Its key-value map.
    pub metadata: BTreeMap<String, String>,
}

impl McapContents {
    /// The samples to store, per imported channel in channel order: (sensor id, samples,
    /// their channels).
    pub fn batches<'a>(
        &'a self,
        default_sensor: &'a str,
    ) -> Vec<(&'a str, &'a [TelemetrySample], &'a AuxColumns)> {
        self.channels
            .iter()
            .filter_map(|c| Some((c.sensor(default_sensor)?, c.samples.as_slice(), &c.aux)))
            .collect()
    }

    /// The distinct sensor ids the import writes to, in first-use order.
    pub fn sensor_ids<'a>(&'a self, default_sensor: &'a str) -> Vec<&'a str> {
        let mut ids: Vec<&str> = Vec::new();
        for (id, _, _) in self.batches(default_sensor) {
            if !ids.contains(&id) {
                ids.push(id);
            }
        }
        ids
    }

    /// The import report, given the `(stored, duplicates)` counts of each entry of
    /// [`Self::batches`], in the same order.
    pub fn report(&self, default_sensor: &str, counts: &[StoredCounts]) -> McapImportReport {
        let mut counts = counts.iter();
        let channels = self
            .channels
            .iter()
            .map(|c| {
                let sensor = c.sensor(default_sensor);
                let stored = match sensor {
                    Some(_) => counts.next().copied().unwrap_or_default(),
                    None => StoredCounts::default(),
                };
                ChannelCounts {
                    topic: c.topic.clone(),
                    channel_id: c.channel_id,
                    schema: c.schema_name.clone(),
                    message_encoding: c.message_encoding.clone(),
                    messages: c.messages,
                    sensor: sensor.map(str::to_string),
                    imported: stored.imported,
                    duplicates: stored.duplicates,
                    conflicts: stored.conflicts,
                    skipped: c.skipped.clone(),
                    aux: c.aux_counts.clone(),
                }
            })
            .collect();
        McapImportReport {
            time_source: self.time_source,
            profile: self.profile.clone(),
            library: self.library.clone(),
            channels,
            attachments: self.attachments.clone(),
            metadata: self.metadata.clone(),
            aux_tolerance_s: self.aux_tolerance_ns as f64 / 1e9,
            aux_sources: self.aux_sources.clone(),
        }
    }
}

/// What storing one imported channel did: the input of [`McapContents::report`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct StoredCounts {
    /// Samples newly stored.
    pub imported: usize,
    /// Samples not stored: the instant was stored with the same values.
    pub duplicates: usize,
    /// Samples not stored: the instant was stored with different values.
    pub conflicts: usize,
}

/// What an MCAP import did (the JSON answer of the CLI and of the HTTP endpoint).
#[derive(Debug, Clone, PartialEq, Serialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct McapImportReport {
    /// The instant the samples got: `header` or `log`.
    pub time_source: TimeSource,
    /// The file's header profile.
    pub profile: String,
    /// The file's header library.
    pub library: String,
    /// One entry per channel of the file.
    pub channels: Vec<ChannelCounts>,
    /// The file's attachments (provenance).
    pub attachments: Vec<AttachmentInfo>,
    /// The file's metadata records (provenance).
    pub metadata: Vec<MetadataInfo>,
    /// The auxiliary join tolerance, s.
    pub aux_tolerance_s: f64,
    /// The auxiliary sources read (topic, field, channel name, messages), in mapping order.
    pub aux_sources: Vec<AuxSourceReport>,
}

/// The outcome for one channel.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct ChannelCounts {
    /// The topic.
    pub topic: String,
    /// The channel id in the file.
    pub channel_id: u16,
    /// The schema name (empty when none).
    pub schema: String,
    /// The message encoding.
    pub message_encoding: String,
    /// Messages of the channel in the file.
    pub messages: u64,
    /// The sensor id it was stored under (`null` when skipped).
    pub sensor: Option<String>,
    /// Samples newly stored.
    pub imported: usize,
    /// Samples already stored for that sensor and instant with the same values (or repeated
    /// so in the file): not stored again.
    pub duplicates: usize,
    /// Samples at an instant already stored (or earlier in the file) with different values:
    /// not stored, the first value is kept.
    pub conflicts: usize,
    /// Why the channel was not imported (`null` when it was).
    pub skipped: Option<String>,
    /// Per auxiliary channel: how many imported samples got a value (`matched`) and how many
    /// had no message within the tolerance (`unmatched`); empty without auxiliary mappings.
    pub aux: Vec<AuxJoinCounts>,
}

/// A message of a channel: where an error happened.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MessageRef {
    /// The channel's topic.
    pub topic: String,
    /// The channel id.
    pub channel_id: u16,
    /// 0-based index of the message within its channel.
    pub index: u64,
}

impl fmt::Display for MessageRef {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "channel {:?} (id {}), message {}",
            self.topic, self.channel_id, self.index
        )
    }
}

/// Why an MCAP file was rejected. Nothing of a rejected file is imported.
#[derive(Debug, thiserror::Error)]
pub enum McapError {
    /// The file is malformed (truncated, bad magic, bad CRC, bad compression, bad record).
    #[error("{source} (input read up to byte {offset}{})", last_read(.last))]
    Format {
        /// The `mcap` crate's diagnosis.
        source: ::mcap::McapError,
        /// Bytes of the input read when it was detected: the problem is at or before.
        offset: u64,
        /// The last message read without error, if any.
        last: Option<MessageRef>,
    },
    /// A record the importer parses itself is malformed.
    #[error("malformed {record} record (input read up to byte {offset}): {detail}")]
    Record {
        /// The record kind.
        record: &'static str,
        /// Bytes of the input read when it was detected.
        offset: u64,
        /// What is wrong.
        detail: String,
    },
    /// The records of the file, decompressed, exceed [`McapOptions::max_decompressed_bytes`].
    #[error(
        "the file's records exceed {limit} bytes once decompressed (input read up to byte {offset}); the limit is max_decompressed_bytes"
    )]
    TooLarge {
        /// The limit, bytes.
        limit: u64,
        /// Bytes of the input read when the limit was passed.
        offset: u64,
    },
    /// Reading the input failed.
    #[error("cannot read the input after byte {offset}: {source}")]
    Io {
        /// The I/O error.
        source: std::io::Error,
        /// Bytes read before the failure.
        offset: u64,
    },
    /// A message of a magnetometer channel does not decode.
    #[error("{at} (log time {log_time} ns): {detail}")]
    Message {
        /// Which message.
        at: MessageRef,
        /// Its MCAP log time, ns.
        log_time: u64,
        /// What is wrong.
        detail: String,
    },
    /// A channel or schema record is inconsistent.
    #[error("channel {topic:?} (id {channel_id}): {detail}")]
    Channel {
        /// The topic.
        topic: String,
        /// The channel id.
        channel_id: u16,
        /// What is wrong.
        detail: String,
    },
    /// A message refers to a channel no record defined before it.
    #[error(
        "a message (input read up to byte {offset}) refers to channel id {channel_id}, which no channel record defines before it"
    )]
    UnknownChannel {
        /// The channel id.
        channel_id: u16,
        /// Bytes of the input read.
        offset: u64,
    },
    /// A message record follows the data end record.
    #[error("a message record follows the data end record (input read up to byte {offset})")]
    AfterDataEnd {
        /// Bytes of the input read.
        offset: u64,
    },
    /// The statistics record disagrees with the messages read.
    #[error("the summary statistics disagree with the data section: {0}")]
    Statistics(String),
    /// No magnetometer samples in the file.
    #[error("no magnetometer channel with messages in the file{}", skipped_list(.skipped))]
    NoMagnetometer {
        /// The channels skipped: (topic, reason).
        skipped: Vec<(String, String)>,
    },
    /// More than a tenth of a channel's header stamps are zero or repeat the previous one
    /// while the log times differ: the stamps do not tell the sample times.
    #[error(
        "{stuck} of {messages} messages on topic {topic:?} have a header stamp that is zero or repeats the previous one while their log times differ: the recorder's stamps are not the sample times; import with time_source=log (CLI: --time-source log)"
    )]
    StampsRepeat {
        /// The topic.
        topic: String,
        /// Messages with a zero or repeated stamp.
        stuck: u64,
        /// Messages of the channel with a sample.
        messages: u64,
    },
    /// Several topics carry magnetometer data and no mapping says which sensor each is.
    #[error("the file has magnetometer data on several topics ({}); map each topic to a sensor (TOPIC=SENSOR)", .topics.join(", "))]
    SeveralTopics {
        /// The topics.
        topics: Vec<String>,
    },
    /// A mapped topic is not in the file.
    #[error("topic {topic:?} is not in the file (topics: {})", .available.join(", "))]
    TopicNotFound {
        /// The topic asked for.
        topic: String,
        /// The topics of the file.
        available: Vec<String>,
    },
    /// A mapped topic is not magnetometer data.
    #[error("topic {topic:?} is not magnetometer data: {reason}")]
    TopicNotMagnetometer {
        /// The topic asked for.
        topic: String,
        /// Why it is not.
        reason: String,
    },
    /// The topic mapping itself is unusable.
    #[error("topic mapping: {0}")]
    Mapping(String),
}

fn last_read(last: &Option<MessageRef>) -> String {
    match last {
        Some(m) => format!("; last message read: {m}"),
        None => "; no message read before".to_string(),
    }
}

fn skipped_list(skipped: &[(String, String)]) -> String {
    if skipped.is_empty() {
        return " (it has no channels)".to_string();
    }
    let parts: Vec<String> = skipped
        .iter()
        .map(|(topic, reason)| format!("{topic:?}: {reason}"))
        .collect();
    format!("; skipped: {}", parts.join("; "))
}

/// Reads a whole MCAP stream and decodes its magnetometer channels (see the module doc).
pub fn read_mcap<R: std::io::Read>(
    reader: R,
    options: &McapOptions,
) -> Result<McapContents, McapError> {
    reader::read(open_stream(reader)?, options)
}

/// The MCAP bytes of a stream: the stream itself, or, for a file compressed as a whole
/// (`.mcap.zstd`, as rosbag2's `compression_mode: file` writes it), a streaming decoder over it
/// (offsets in errors are then offsets in the decompressed stream).
pub(crate) fn open_stream<'a, R: std::io::Read + 'a>(
    mut reader: R,
) -> Result<Box<dyn std::io::Read + 'a>, McapError> {
    let mut head = [0u8; 4];
    let mut got = 0;
    while got < head.len() {
        match reader.read(head.get_mut(got..).unwrap_or_default()) {
            Ok(0) => break,
            Ok(n) => got += n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(source) => return Err(McapError::Io { source, offset: 0 }),
        }
    }
    let head = head.get(..got).unwrap_or_default();
    let whole = std::io::Cursor::new(head.to_vec()).chain(reader);
    if head == ZSTD_MAGIC {
        let decoder = zstd::stream::read::Decoder::new(whole)
            .map_err(|source| McapError::Io { source, offset: 0 })?;
        Ok(Box::new(decoder))
    } else {
        Ok(Box::new(whole))
    }
}

/// The first four bytes of a zstd frame (RFC 8878: 0xFD2FB528, little endian).
pub(crate) const ZSTD_MAGIC: [u8; 4] = [0x28, 0xB5, 0x2F, 0xFD];
