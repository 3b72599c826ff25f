//! Auxiliary channels from MCAP topics: a `sensor_msgs/msg/Temperature` topic (CDR) or a
//! numeric field of a JSON topic, mapped to a channel name ([`AuxMapping`]), and joined to the
//! magnetometer samples nearest in time.
//!
//! The join: for every imported magnetometer sample, the value of the source's message whose
//! instant (the same [`TimeSource`] as the samples) is nearest to the sample's, if it is within
//! [`super::McapOptions::aux_tolerance_ns`] (default [`DEFAULT_AUX_TOLERANCE_NS`], 1 s); of two
//! messages equally near, the earlier. A sample without a message that near lacks the channel
//! (`NAN` in its column) and is counted in [`AuxJoinCounts::unmatched`]. Every mapping joins
//! every imported magnetometer channel of the file.

use std::str::FromStr;

use serde::Serialize;

use super::{McapError, TimeSource};
use crate::calibration::flight::Channel;
use crate::telemetry::TelemetrySample;
use crate::telemetry::aux::{AuxColumns, MAX_CHANNELS, check_channel_name};
use crate::telemetry::cdr::decode_temperature;

/// The default join tolerance, ns (1 s: a 1 Hz housekeeping topic matches every sample even
/// with one message missing).
pub const DEFAULT_AUX_TOLERANCE_NS: u64 = 1_000_000_000;

/// The ROS 2 temperature message type.
pub const TEMPERATURE: &str = "sensor_msgs/msg/Temperature";

/// One auxiliary source: `TOPIC=CHANNEL` (a CDR `sensor_msgs/msg/Temperature` topic; its
/// `temperature`, °C) or `TOPIC:FIELD=CHANNEL` (the numeric member `FIELD` of every message of
/// a JSON topic; `a.b` reaches a nested member when the message has no member named `a.b`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct AuxMapping {
    /// The MCAP topic, exactly.
    pub topic: String,
    /// The JSON member; `None` for a Temperature topic.
    pub field: Option<String>,
    /// The channel name the values are stored under.
    pub channel: String,
}

impl FromStr for AuxMapping {
    type Err = String;

    /// Parses `TOPIC=CHANNEL` or `TOPIC:FIELD=CHANNEL` (the channel after the last `=`, the
    /// field after the last `:` before it; a topic with a `:` therefore needs a field).
    fn from_str(text: &str) -> Result<Self, String> {
        let (source, channel) = text
            .rsplit_once('=')
            .ok_or_else(|| format!("{text:?}: expected TOPIC=CHANNEL or TOPIC:FIELD=CHANNEL"))?;
        check_channel_name(channel).map_err(|e| format!("{text:?}: {e}"))?;
        let (topic, field) = match source.rsplit_once(':') {
            Some((_, "")) => return Err(format!("{text:?}: empty field")),
            Some((t, f)) => (t, Some(f.to_string())),
            None => (source, None),
        };
        if topic.is_empty() {
            return Err(format!("{text:?}: empty topic"));
        }
        Ok(Self {
            topic: topic.to_string(),
            field,
            channel: channel.to_string(),
        })
    }
}

/// The largest join tolerance accepted, s (one day).
pub const MAX_AUX_TOLERANCE_S: f64 = 86_400.0;

/// Parses a join tolerance given in seconds (a decimal number, 0 to
/// [`MAX_AUX_TOLERANCE_S`]) into ns, rounded to the nearest ns.
pub fn parse_tolerance_s(text: &str) -> Result<u64, String> {
    let s: f64 = text
        .trim()
        .parse()
        .map_err(|_| format!("{text:?} is not a number of seconds"))?;
    if !(0.0..=MAX_AUX_TOLERANCE_S).contains(&s) {
        return Err(format!(
            "{text:?} is not between 0 and {MAX_AUX_TOLERANCE_S} s"
        ));
    }
    // In range, so the product is at most 8.64e13 and the cast exact to the ns.
    Ok((s * 1e9).round() as u64)
}

/// How one mapping joined one magnetometer channel.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct AuxJoinCounts {
    /// The channel name.
    pub channel: String,
    /// Samples that got a value.
    pub matched: usize,
    /// Samples with no message of the source within the tolerance (they lack the channel).
    pub unmatched: usize,
}

/// One auxiliary source of the file, as read.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct AuxSourceReport {
    /// The channel name.
    pub channel: String,
    /// The topic.
    pub topic: String,
    /// The JSON member (`null` for a Temperature topic).
    pub field: Option<String>,
    /// Messages read from the source.
    pub messages: u64,
}

/// Checks the mappings: valid, at most [`MAX_CHANNELS`], one per channel name and per source.
pub(super) fn check_mappings(mappings: &[AuxMapping]) -> Result<(), McapError> {
    if mappings.len() > MAX_CHANNELS {
        return Err(McapError::Mapping(format!(
            "{} auxiliary channels, more than {MAX_CHANNELS}",
            mappings.len()
        )));
    }
    for (i, m) in mappings.iter().enumerate() {
        check_channel_name(&m.channel)
            .map_err(|e| McapError::Mapping(format!("auxiliary channel: {e}")))?;
        if mappings.iter().take(i).any(|o| o.channel == m.channel) {
            return Err(McapError::Mapping(format!(
                "auxiliary channel {:?} is mapped twice",
                m.channel
            )));
        }
        if mappings
            .iter()
            .take(i)
            .any(|o| o.topic == m.topic && o.field == m.field)
        {
            return Err(McapError::Mapping(format!(
                "topic {:?}{} is mapped to two channels",
                m.topic,
                m.field
                    .as_deref()
                    .map(|f| format!(", field {f:?},"))
                    .unwrap_or_default()
            )));
        }
    }
    Ok(())
}

/// The values read so far, per mapping.
#[derive(Debug)]
pub(super) struct AuxState {
    /// Per mapping: (instant ns, value) in file order.
    series: Vec<Vec<(i64, f64)>>,
    /// Per mapping: messages read.
    messages: Vec<u64>,
    /// Per mapping: whether a channel record of its topic was seen.
    seen: Vec<bool>,
}

impl AuxState {
    pub(super) fn new(mappings: &[AuxMapping]) -> Self {
        Self {
            series: vec![Vec::new(); mappings.len()],
            messages: vec![0; mappings.len()],
            seen: vec![false; mappings.len()],
        }
    }

    /// The mappings that read a channel of `topic` (encoding `message_encoding`, schema
    /// `schema` as (name, encoding)); an error when a mapping does not fit the channel.
    pub(super) fn sources_for(
        &mut self,
        mappings: &[AuxMapping],
        channel_id: u16,
        topic: &str,
        message_encoding: &str,
        schema: Option<(&str, &str)>,
    ) -> Result<Vec<usize>, McapError> {
        let mut out = Vec::new();
        for (i, m) in mappings.iter().enumerate() {
            if m.topic != topic {
                continue;
            }
            let fits = match (&m.field, message_encoding, schema) {
                (None, "cdr", Some((name, enc))) => {
                    name == TEMPERATURE && matches!(enc, "ros2msg" | "ros2idl")
                }
                (Some(_), "json", _) => true,
                _ => false,
            };
            if !fits {
                let want = match m.field {
                    None => format!("a cdr {TEMPERATURE} topic (ros2msg)"),
                    Some(_) => "a json topic".to_string(),
                };
                return Err(McapError::Channel {
                    topic: topic.to_string(),
                    channel_id,
                    detail: format!(
                        "auxiliary channel {:?} needs {want}; this one is {message_encoding}{}",
                        m.channel,
                        schema
                            .map(|(n, _)| format!(" with schema {n:?}"))
                            .unwrap_or_default()
                    ),
                });
            }
            if let Some(seen) = self.seen.get_mut(i) {
                *seen = true;
            }
            out.push(i);
        }
        Ok(out)
    }

    /// Reads the values of one message of a channel that `sources` (mapping indices) read.
    pub(super) fn message(
        &mut self,
        mappings: &[AuxMapping],
        sources: &[usize],
        payload: &[u8],
        log_time: u64,
        time_source: TimeSource,
    ) -> Result<(), String> {
        let log_ns = || {
            i64::try_from(log_time)
                .map_err(|_| format!("log time {log_time} ns is beyond the year 2262"))
        };
        let mut json: Option<serde_json::Value> = None;
        for &i in sources {
            let Some(m) = mappings.get(i) else { continue };
            let (own_time, value) = match &m.field {
                None => {
                    let t = decode_temperature(payload).map_err(|e| e.to_string())?;
                    (Some(t.stamp_unix_ns()), t.temperature_c)
                }
                Some(field) => {
                    if json.is_none() {
                        json = Some(
                            serde_json::from_slice(payload).map_err(|e| format!("JSON: {e}"))?,
                        );
                    }
                    let v = json.as_ref().ok_or("JSON: not read")?;
                    let x = member(v, field).ok_or_else(|| {
                        format!("no member {field:?} (auxiliary channel {:?})", m.channel)
                    })?;
                    let x = x.as_f64().ok_or_else(|| {
                        format!(
                            "member {field:?} is {x}, not a number (auxiliary channel {:?})",
                            m.channel
                        )
                    })?;
                    (super::json::time_of(v)?, x)
                }
            };
            if !value.is_finite() {
                return Err(format!(
                    "auxiliary channel {:?}: value {value} is not finite",
                    m.channel
                ));
            }
            let t = match time_source {
                TimeSource::HeaderStamp => own_time.ok_or(
                    "no time in the message (header.stamp, t_ns or time); use the log time instead",
                )?,
                TimeSource::LogTime => log_ns()?,
            };
            if let Some(s) = self.series.get_mut(i) {
                s.push((t, value));
            }
            if let Some(n) = self.messages.get_mut(i) {
                *n += 1;
            }
        }
        Ok(())
    }

    /// Checks that every mapped topic was in the file, and sorts the series for the join.
    pub(super) fn finish(
        mut self,
        mappings: &[AuxMapping],
        topics: &[&str],
    ) -> Result<AuxJoin, McapError> {
        for (m, seen) in mappings.iter().zip(&self.seen) {
            if !seen {
                let mut available: Vec<String> = topics.iter().map(|t| format!("{t:?}")).collect();
                available.dedup();
                return Err(McapError::TopicNotFound {
                    topic: m.topic.clone(),
                    available,
                });
            }
        }
        for s in &mut self.series {
            s.sort_by_key(|(t, _)| *t);
        }
        let sources = mappings
            .iter()
            .zip(&self.messages)
            .map(|(m, &messages)| AuxSourceReport {
                channel: m.channel.clone(),
                topic: m.topic.clone(),
                field: m.field.clone(),
                messages,
            })
            .collect();
        Ok(AuxJoin {
            names: mappings.iter().map(|m| m.channel.clone()).collect(),
            series: self.series,
            sources,
        })
    }
}

/// The member `field` of a JSON object: the member of that exact name, else the dotted path.
fn member<'v>(v: &'v serde_json::Value, field: &str) -> Option<&'v serde_json::Value> {
    if let Some(x) = v.get(field) {
        return Some(x);
    }
    field.split('.').try_fold(v, |v, key| v.get(key))
}

/// The sorted series, ready to join.
#[derive(Debug)]
pub(super) struct AuxJoin {
    names: Vec<String>,
    series: Vec<Vec<(i64, f64)>>,
    /// The report of every source.
    pub(super) sources: Vec<AuxSourceReport>,
}

impl AuxJoin {
    /// The channels of `samples` (nearest message within `tolerance_ns`) and the counts per
    /// mapping. Without mappings: no channels, no counts.
    pub(super) fn join(
        &self,
        samples: &[TelemetrySample],
        tolerance_ns: u64,
    ) -> (AuxColumns, Vec<AuxJoinCounts>) {
        let mut channels = Vec::with_capacity(self.names.len());
        let mut counts = Vec::with_capacity(self.names.len());
        for (name, series) in self.names.iter().zip(&self.series) {
            let values: Vec<f64> = samples
                .iter()
                .map(|s| nearest(series, s.time.unix_ns(), tolerance_ns).unwrap_or(f64::NAN))
                .collect();
            let matched = values.iter().filter(|v| !v.is_nan()).count();
            counts.push(AuxJoinCounts {
                channel: name.clone(),
                matched,
                unmatched: samples.len() - matched,
            });
            if matched > 0 {
                channels.push(Channel {
                    name: name.clone(),
                    values,
                });
            }
        }
        // Names were checked and values are finite or NaN, so this cannot fail.
        let aux = AuxColumns::from_channels(samples.len(), channels).unwrap_or_default();
        (aux, counts)
    }
}

/// The value of the entry of `series` (sorted by time) nearest to `t`, if within `tolerance`;
/// of two equally near, the earlier.
fn nearest(series: &[(i64, f64)], t: i64, tolerance: u64) -> Option<f64> {
    let i = series.partition_point(|(x, _)| *x < t);
    let after = series.get(i);
    let before = i.checked_sub(1).and_then(|j| series.get(j));
    let distance = |x: i64| t.abs_diff(x);
    let best = match (before, after) {
        (Some(b), Some(a)) if distance(a.0) < distance(b.0) => a,
        (Some(b), _) => b,
        (None, Some(a)) => a,
        (None, None) => return None,
    };
    (distance(best.0) <= tolerance).then_some(best.1)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mappings_parse() {
        let m: AuxMapping = "/hk/temp=temp_c".parse().unwrap();
        assert_eq!(
            (m.topic.as_str(), m.field, m.channel.as_str()),
            ("/hk/temp", None, "temp_c")
        );
        let m: AuxMapping = "/hk:coil.x=coil_x".parse().unwrap();
        assert_eq!(m.field.as_deref(), Some("coil.x"));
        assert_eq!(m.topic, "/hk");
        for bad in ["/t", "/t=", "=c", "/t:=c", "/t=bad name", "/t=time"] {
            assert!(bad.parse::<AuxMapping>().is_err(), "{bad}");
        }
        let twice = ["/a=t".parse().unwrap(), "/b=t".parse().unwrap()];
        assert!(check_mappings(&twice).is_err());
        let same = ["/a=t".parse().unwrap(), "/a=u".parse().unwrap()];
        assert!(check_mappings(&same).is_err());
    }

    #[test]
    fn tolerances_parse_in_seconds() {
        assert_eq!(parse_tolerance_s("1"), Ok(1_000_000_000));
        assert_eq!(parse_tolerance_s("0.0025"), Ok(2_500_000));
        assert_eq!(parse_tolerance_s("0"), Ok(0));
        for bad in ["-1", "NaN", "inf", "1e9", "x", ""] {
            assert!(parse_tolerance_s(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn nearest_within_tolerance_prefers_the_earlier_tie() {
        let s = [(0, 1.0), (10, 2.0), (20, 3.0)];
        assert_eq!(nearest(&s, 4, 5), Some(1.0));
        assert_eq!(nearest(&s, 5, 5), Some(1.0), "tie: the earlier");
        assert_eq!(nearest(&s, 6, 5), Some(2.0));
        assert_eq!(nearest(&s, 26, 5), None);
        assert_eq!(nearest(&s, 25, 5), Some(3.0));
        assert_eq!(nearest(&s, -5, 5), Some(1.0));
        assert_eq!(nearest(&[], 0, u64::MAX), None);
        assert_eq!(nearest(&[(i64::MIN, 7.0)], i64::MAX, u64::MAX), Some(7.0));
    }

    #[test]
    fn json_members_by_name_then_path() {
        let v: serde_json::Value =
            serde_json::from_str(r#"{"a.b": 1, "a": {"b": 2, "c": {"d": 3}}}"#).unwrap();
        assert_eq!(member(&v, "a.b").and_then(|x| x.as_f64()), Some(1.0));
        assert_eq!(member(&v, "a.c.d").and_then(|x| x.as_f64()), Some(3.0));
        assert!(member(&v, "a.x").is_none());
    }
}
