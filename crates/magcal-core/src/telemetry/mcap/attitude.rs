//! Attitude from an MCAP recording: the messages of one named topic, either
//! `geometry_msgs/msg/QuaternionStamped` or the orientation of `sensor_msgs/msg/Imu` (CDR,
//! schema encoding `ros2msg` or `ros2idl`), read into an [`AttitudeHistory`].
//!
//! The file is read by the same record loop as the magnetometer import (every CRC checked,
//! the same memory and decompression bounds, per-message zstd inflated, a file compressed as a
//! whole read through a zstd decoder). The ROS orientation
//! is the reference → body quaternion as written ([`crate::telemetry::cdr_attitude`]); the
//! reference frame is not in the messages and is named by the caller. An Imu message whose
//! `orientation_covariance[0]` is −1 carries no orientation: it is skipped and counted. The
//! records (in time order after a stable sort; equal instants are an error) make one segment
//! spanning the first to the last record; the record "line" is the 0-based message index
//! within the topic. Unit norm is required as for the other inputs.
//!
//! All or nothing: a malformed file, or a message on the topic that does not decode, is an
//! [`McapError`] naming the channel and the message index.

use std::collections::HashMap;
use std::io::Read;

use ::mcap::records::op;

use super::reader::{RecordSink, drive, maybe_inflate};
use super::records::{self, Parsed};
use super::{McapError, MessageRef, TimeSource};
use crate::attitude::{
    AttitudeHistory, AttitudeRecord, AttitudeSegment, supported_frame, unit_quaternion,
};
use crate::orbit::Frame;
use crate::telemetry::cdr_attitude::{
    IMU, OrientationMsg, QUATERNION_STAMPED, decode_imu, decode_quaternion_stamped,
};
use crate::time::Epoch;
use crate::timescale::TaiInstant;

/// Options of [`read_mcap_attitude`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct AttitudeMcapOptions {
    /// The topic carrying the attitude, exactly (e.g. `/star_tracker/attitude`).
    pub topic: String,
    /// The reference frame the orientations are given in (EME2000, GCRF, ICRF or ITRF).
    pub frame: Frame,
    /// Which instant a record gets: the header stamp (default) or the MCAP log time.
    pub time_source: TimeSource,
    /// The largest record or (uncompressed) chunk accepted, bytes.
    pub max_record_bytes: usize,
    /// The most record bytes read in all, chunk contents counted decompressed.
    pub max_decompressed_bytes: u64,
}

impl AttitudeMcapOptions {
    /// Options for `topic` in `frame` with the default time source and limits (those of
    /// [`super::McapOptions::default`]).
    pub fn new(topic: &str, frame: Frame) -> Self {
        let d = super::McapOptions::default();
        Self {
            topic: topic.to_string(),
            frame,
            time_source: TimeSource::default(),
            max_record_bytes: d.max_record_bytes,
            max_decompressed_bytes: d.max_decompressed_bytes,
        }
    }
}

/// What [`read_mcap_attitude`] read.
#[derive(Debug, Clone, PartialEq)]
pub struct McapAttitude {
    /// The attitude records as one segment.
    pub history: AttitudeHistory,
    /// The message type of the topic (`geometry_msgs/msg/QuaternionStamped` or
    /// `sensor_msgs/msg/Imu`).
    pub schema: String,
    /// Messages on the topic.
    pub messages: u64,
    /// Imu messages without an orientation (`orientation_covariance[0] = −1`), skipped.
    pub no_orientation: u64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    Stamped,
    Imu,
}

struct Channel {
    topic: String,
    kind: Option<Kind>,
    messages: u64,
}

struct Sink<'o> {
    options: &'o AttitudeMcapOptions,
    offset: u64,
    schemas: HashMap<u16, (String, String)>,
    channels: HashMap<u16, Channel>,
    past_data_end: bool,
    /// Whether a channel of the topic was seen.
    found: bool,
    schema: String,
    /// (instant ns, quaternion, message index).
    records: Vec<(i64, crate::attitude::Quaternion, u64)>,
    frame_id: String,
    no_orientation: u64,
    messages: u64,
    last: Option<MessageRef>,
}

/// Reads the attitude on `options.topic` of a whole MCAP stream (module docs).
pub fn read_mcap_attitude<R: Read>(
    reader: R,
    options: &AttitudeMcapOptions,
) -> Result<McapAttitude, McapError> {
    if supported_frame(options.frame.name()).is_none() {
        return Err(McapError::Mapping(format!(
            "an attitude frame must be EME2000, GCRF, ICRF or ITRF, not {}",
            options.frame
        )));
    }
    let mut sink = Sink {
        options,
        offset: 0,
        schemas: HashMap::new(),
        channels: HashMap::new(),
        past_data_end: false,
        found: false,
        schema: String::new(),
        records: Vec::new(),
        frame_id: String::new(),
        no_orientation: 0,
        messages: 0,
        last: None,
    };
    drive(
        super::open_stream(reader)?,
        options.max_record_bytes,
        options.max_decompressed_bytes,
        &mut sink,
    )?;
    sink.finish()
}

impl RecordSink for Sink<'_> {
    fn set_offset(&mut self, offset: u64) {
        self.offset = offset;
    }

    fn last_message(&self) -> Option<MessageRef> {
        self.last.clone()
    }

    fn record(&mut self, opcode: u8, data: &[u8]) -> Result<(), McapError> {
        match opcode {
            op::MESSAGE => self.message(data),
            op::DATA_END => {
                self.past_data_end = true;
                Ok(())
            }
            op::SCHEMA | op::CHANNEL if !self.past_data_end => match records::parse(opcode, data) {
                Some(Ok(Parsed::Schema(s))) => {
                    self.schemas.insert(s.id, (s.name, s.encoding));
                    Ok(())
                }
                Some(Ok(Parsed::Channel(c))) => self.channel(c),
                Some(Err(detail)) => Err(McapError::Record {
                    record: records::name(opcode),
                    offset: self.offset,
                    detail,
                }),
                _ => Ok(()),
            },
            _ => Ok(()),
        }
    }
}

impl Sink<'_> {
    fn channel(&mut self, c: records::Channel) -> Result<(), McapError> {
        if self.channels.contains_key(&c.id) {
            return Ok(());
        }
        let schema = self.schemas.get(&c.schema_id);
        let kind = if c.topic == self.options.topic {
            let (name, encoding) = schema.cloned().unwrap_or_default();
            let ros = matches!(encoding.as_str(), "ros2msg" | "ros2idl");
            let kind = match (c.message_encoding.as_str(), name.as_str()) {
                ("cdr", QUATERNION_STAMPED) if ros => Kind::Stamped,
                ("cdr", IMU) if ros => Kind::Imu,
                _ => {
                    return Err(McapError::Channel {
                        topic: c.topic,
                        channel_id: c.id,
                        detail: format!(
                            "the attitude topic must carry cdr {QUATERNION_STAMPED} or {IMU} (ros2msg), not {} {name:?} ({encoding})",
                            c.message_encoding
                        ),
                    });
                }
            };
            if self.found && self.schema != name {
                return Err(McapError::Channel {
                    topic: c.topic,
                    channel_id: c.id,
                    detail: format!(
                        "a second channel of the topic carries {name}, the first {}",
                        self.schema
                    ),
                });
            }
            self.found = true;
            self.schema = name;
            Some(kind)
        } else {
            None
        };
        self.channels.insert(
            c.id,
            Channel {
                topic: c.topic,
                kind,
                messages: 0,
            },
        );
        Ok(())
    }

    fn message(&mut self, data: &[u8]) -> Result<(), McapError> {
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
        let Some(ch) = self.channels.get_mut(&channel_id) else {
            return Err(McapError::UnknownChannel {
                channel_id,
                offset: self.offset,
            });
        };
        ch.messages += 1;
        let Some(kind) = ch.kind else {
            return Ok(());
        };
        let at = MessageRef {
            topic: ch.topic.clone(),
            channel_id,
            index: self.messages,
        };
        self.messages += 1;
        let fail = |detail: String| McapError::Message {
            at: at.clone(),
            log_time,
            detail,
        };
        let payload = maybe_inflate(payload, self.options.max_record_bytes).map_err(fail)?;
        let msg: OrientationMsg = match kind {
            Kind::Stamped => decode_quaternion_stamped(&payload),
            Kind::Imu => decode_imu(&payload),
        }
        .map_err(|e| fail(e.to_string()))?;
        self.last = Some(at.clone());
        if msg.no_orientation {
            self.no_orientation += 1;
            return Ok(());
        }
        let q = unit_quaternion(msg.orientation).map_err(fail)?;
        let ns = match self.options.time_source {
            TimeSource::HeaderStamp => msg.stamp_unix_ns(),
            TimeSource::LogTime => i64::try_from(log_time)
                .map_err(|_| fail(format!("log time {log_time} ns is beyond the year 2262")))?,
        };
        if self.frame_id.is_empty() {
            self.frame_id = msg.frame_id;
        }
        self.records.push((ns, q, at.index));
        Ok(())
    }

    fn finish(mut self) -> Result<McapAttitude, McapError> {
        if !self.found {
            let mut available: Vec<String> = self
                .channels
                .values()
                .map(|c| format!("{:?}", c.topic))
                .collect();
            available.sort();
            available.dedup();
            return Err(McapError::TopicNotFound {
                topic: self.options.topic.clone(),
                available,
            });
        }
        self.records.sort_by_key(|r| r.0);
        let topic = &self.options.topic;
        let message_error = |index: u64, detail: String| McapError::Message {
            at: MessageRef {
                topic: topic.clone(),
                channel_id: 0,
                index,
            },
            log_time: 0,
            detail,
        };
        let mut out: Vec<AttitudeRecord> = Vec::with_capacity(self.records.len());
        for &(ns, q, index) in &self.records {
            let tai = TaiInstant::from_utc(Epoch::from_unix_ns(ns))
                .map_err(|e| message_error(index, e.to_string()))?;
            if let Some(prev) = out.last()
                && prev.tai == tai
            {
                return Err(message_error(
                    index,
                    format!("its instant repeats that of message {}", prev.line),
                ));
            }
            out.push(AttitudeRecord {
                tai,
                ref_to_body: q,
                line: usize::try_from(index).unwrap_or(usize::MAX),
            });
        }
        let (Some(first), Some(last)) = (out.first(), out.last()) else {
            return Err(McapError::Channel {
                topic: topic.clone(),
                channel_id: 0,
                detail: format!(
                    "no attitude records on the topic ({} messages, {} without orientation)",
                    self.messages, self.no_orientation
                ),
            });
        };
        let (usable_start, usable_stop) = (first.tai, last.tai);
        let frame = self.options.frame;
        let history = AttitudeHistory::new(vec![AttitudeSegment {
            frame,
            frame_name: frame.name().to_string(),
            body_name: self.frame_id,
            usable_start,
            usable_stop,
            records: out,
            line: 0,
        }])
        .map_err(|e| McapError::Channel {
            topic: topic.clone(),
            channel_id: 0,
            detail: e.to_string(),
        })?;
        Ok(McapAttitude {
            history,
            schema: self.schema,
            messages: self.messages,
            no_orientation: self.no_orientation,
        })
    }
}
