//! A strict reader for CCSDS Orbit Ephemeris Messages in KVN form (CCSDS 502.0-B-2/-B-3,
//! message versions 2.0 and 3.0); [`parse`] hands XML to [`super::oem_xml`].
//!
//! Structure: a header (`CCSDS_OEM_VERS`, `CREATION_DATE`, `ORIGINATOR`, optional
//! `MESSAGE_ID`), then one or more segments, each a metadata block between `META_START` and
//! `META_STOP` followed by data lines `epoch X Y Z X_DOT Y_DOT Z_DOT [X_DDOT Y_DDOT Z_DDOT]`
//! (km, km/s, km/s²) and optional `COVARIANCE_START` … `COVARIANCE_STOP` blocks, which are
//! skipped. `COMMENT` lines may appear anywhere.
//!
//! What is accepted (anything else is an error naming the line and the key):
//! `CENTER_NAME = EARTH`; `REF_FRAME` EME2000, GCRF, ICRF, TEME, ITRF or an ITRF realization;
//! `TIME_SYSTEM` UTC, TAI, TT or GPS; `INTERPOLATION` LAGRANGE, HERMITE or LINEAR with
//! `INTERPOLATION_DEGREE` (required for LAGRANGE and HERMITE). Without `INTERPOLATION`,
//! Lagrange of `INTERPOLATION_DEGREE` (default 7) is used. `REF_FRAME_EPOCH` is accepted and
//! ignored (it matters only for frames of date, which are rejected). Epochs must increase
//! strictly within a segment and lie between `START_TIME` and `STOP_TIME`.

#![warn(clippy::string_slice, clippy::indexing_slicing)]

use super::OrbitError;
use super::frames::Frame;
use super::interpolate::{Method, Segment, State};
use crate::time::Epoch;
use crate::timescale::{TaiInstant, TimeScale};

/// A parsed OEM.
#[derive(Debug, Clone, PartialEq)]
pub struct Oem {
    /// `CCSDS_OEM_VERS`: `"2.0"` or `"3.0"`.
    pub version: String,
    /// `CREATION_DATE`, as written.
    pub creation_date: String,
    /// `ORIGINATOR`.
    pub originator: String,
    /// `MESSAGE_ID` (version 3.0), if present.
    pub message_id: Option<String>,
    /// The segments in file order.
    pub segments: Vec<OemSegment>,
}

/// One segment: its metadata and states.
#[derive(Debug, Clone, PartialEq)]
pub struct OemSegment {
    /// Line number of the segment's `META_START`.
    pub meta_line: usize,
    /// The metadata block.
    pub metadata: OemMetadata,
    /// The data lines, in order.
    pub states: Vec<OemState>,
}

/// The metadata of a segment, with times converted to TAI.
#[derive(Debug, Clone, PartialEq)]
pub struct OemMetadata {
    /// `OBJECT_NAME`.
    pub object_name: String,
    /// `OBJECT_ID` (international designator).
    pub object_id: String,
    /// `CENTER_NAME` (always EARTH).
    pub center_name: String,
    /// `REF_FRAME`, parsed.
    pub ref_frame: Frame,
    /// `REF_FRAME` as written (keeps the ITRF realization).
    pub ref_frame_name: String,
    /// `TIME_SYSTEM`.
    pub time_system: TimeScale,
    /// `START_TIME`.
    pub start_time: TaiInstant,
    /// `STOP_TIME`.
    pub stop_time: TaiInstant,
    /// `USEABLE_START_TIME`, if present.
    pub useable_start_time: Option<TaiInstant>,
    /// `USEABLE_STOP_TIME`, if present.
    pub useable_stop_time: Option<TaiInstant>,
    /// The interpolation method from `INTERPOLATION` and `INTERPOLATION_DEGREE`.
    pub method: Method,
}

/// One data line.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OemState {
    /// Line number in the file.
    pub line: usize,
    /// The epoch.
    pub tai: TaiInstant,
    /// Position, km, in the segment's frame.
    pub position_km: [f64; 3],
    /// Velocity, km/s.
    pub velocity_km_s: [f64; 3],
    /// Acceleration, km/s², when the line has nine numbers.
    pub acceleration_km_s2: Option<[f64; 3]>,
}

impl OemSegment {
    /// The interpolable segment (usable span from `USEABLE_*`, else `START/STOP_TIME`).
    pub fn to_segment(&self) -> Result<Segment, OrbitError> {
        let m = &self.metadata;
        let states = self
            .states
            .iter()
            .map(|s| State {
                tai: s.tai,
                position_km: s.position_km,
                velocity_km_s: Some(s.velocity_km_s),
            })
            .collect();
        let usable = (
            m.useable_start_time.unwrap_or(m.start_time),
            m.useable_stop_time.unwrap_or(m.stop_time),
        );
        Segment::new(m.ref_frame, m.method, states, Some(usable)).map_err(|e| {
            OrbitError::parse(
                self.meta_line,
                Some("META_START"),
                format!("segment starting here: {e}"),
            )
        })
    }
}

const HEADER_KEYS: [&str; 4] = [
    "CCSDS_OEM_VERS",
    "CREATION_DATE",
    "ORIGINATOR",
    "MESSAGE_ID",
];
const META_KEYS: [&str; 13] = [
    "OBJECT_NAME",
    "OBJECT_ID",
    "CENTER_NAME",
    "REF_FRAME",
    "REF_FRAME_EPOCH",
    "TIME_SYSTEM",
    "START_TIME",
    "USEABLE_START_TIME",
    "USEABLE_STOP_TIME",
    "STOP_TIME",
    "INTERPOLATION",
    "INTERPOLATION_DEGREE",
    "COMMENT",
];
const DATA_COLUMNS: [&str; 9] = [
    "X", "Y", "Z", "X_DOT", "Y_DOT", "Z_DOT", "X_DDOT", "Y_DDOT", "Z_DDOT",
];

/// A `KEY = value` line.
pub(crate) fn key_value(line: &str) -> Option<(&str, &str)> {
    let (k, v) = line.split_once('=')?;
    Some((k.trim(), v.trim()))
}

/// Whether a KVN line is a `COMMENT` line.
pub(crate) fn is_comment(line: &str) -> bool {
    line == "COMMENT" || line.starts_with("COMMENT ") || line.starts_with("COMMENT\t")
}

/// Metadata entries as read: key → (line, value).
#[derive(Default)]
pub(super) struct RawMeta {
    entries: Vec<(String, usize, String)>,
}

impl RawMeta {
    /// Adds an entry (after [`check_meta_entry`]).
    pub(super) fn push(&mut self, key: &str, line: usize, value: &str) {
        self.entries
            .push((key.to_string(), line, value.to_string()));
    }

    fn get(&self, key: &str) -> Option<(usize, &str)> {
        self.entries
            .iter()
            .find(|(k, ..)| k == key)
            .map(|(_, l, v)| (*l, v.as_str()))
    }

    fn require(&self, key: &str, stop_line: usize) -> Result<(usize, &str), OrbitError> {
        self.get(key).ok_or_else(|| {
            OrbitError::parse(
                stop_line,
                Some(key),
                format!("required metadata key {key} is missing before META_STOP"),
            )
        })
    }
}

/// Parses an OEM in KVN form, or in NDM/XML form ([`super::oem_xml`]) when the text starts
/// with `<`.
pub fn parse(text: &str) -> Result<Oem, OrbitError> {
    if super::oem_xml::looks_like_xml(text) {
        return super::oem_xml::parse(text);
    }
    let mut header: Vec<(String, usize, String)> = Vec::new();
    let mut segments: Vec<OemSegment> = Vec::new();
    let mut state = Block::Header;
    let mut last_line = 0;

    for (index, raw) in text.split('\n').enumerate() {
        let n = index + 1;
        let line = raw.strip_suffix('\r').unwrap_or(raw).trim();
        if line.is_empty() {
            continue;
        }
        last_line = n;
        if is_comment(line) {
            continue;
        }
        state = match state {
            Block::Header => header_line(line, n, &mut header)?,
            Block::Meta { start, mut raw } => {
                if line == "META_STOP" {
                    let metadata = build_metadata(&raw, n)?;
                    segments.push(OemSegment {
                        meta_line: start,
                        metadata,
                        states: Vec::new(),
                    });
                    Block::Data
                } else {
                    meta_line(line, n, start, &mut raw)?;
                    Block::Meta { start, raw }
                }
            }
            Block::Data => match line {
                "META_START" => {
                    finish_segment(segments.last(), n)?;
                    Block::Meta {
                        start: n,
                        raw: RawMeta::default(),
                    }
                }
                "COVARIANCE_START" => Block::Covariance { start: n },
                _ => {
                    let Some(segment) = segments.last_mut() else {
                        return Err(OrbitError::parse(n, None, "data line outside a segment"));
                    };
                    data_line(line, n, segment)?;
                    Block::Data
                }
            },
            Block::Covariance { start } => match line {
                "COVARIANCE_STOP" => Block::Data,
                "META_START" => {
                    return Err(OrbitError::parse(
                        n,
                        Some("COVARIANCE_STOP"),
                        format!("COVARIANCE_START at line {start} has no COVARIANCE_STOP"),
                    ));
                }
                _ => Block::Covariance { start },
            },
        };
    }

    match state {
        Block::Header if header.is_empty() => {
            return Err(OrbitError::parse(
                0,
                Some("CCSDS_OEM_VERS"),
                "empty input: expected an OEM header",
            ));
        }
        Block::Header => {
            return Err(OrbitError::parse(
                last_line,
                Some("META_START"),
                "the OEM has a header but no segment",
            ));
        }
        Block::Meta { start, .. } => {
            return Err(OrbitError::parse(
                last_line,
                Some("META_STOP"),
                format!("META_START at line {start} has no META_STOP"),
            ));
        }
        Block::Covariance { start } => {
            return Err(OrbitError::parse(
                last_line,
                Some("COVARIANCE_STOP"),
                format!("COVARIANCE_START at line {start} has no COVARIANCE_STOP"),
            ));
        }
        Block::Data => finish_segment(segments.last(), last_line)?,
    }

    let head = |key: &str| {
        header
            .iter()
            .find(|(k, ..)| k == key)
            .map(|(_, _, v)| v.clone())
    };
    let required = |key: &str| {
        head(key).ok_or_else(|| {
            OrbitError::parse(
                segments.first().map_or(1, |s| s.meta_line),
                Some(key),
                format!("required header key {key} is missing"),
            )
        })
    };
    Ok(Oem {
        version: required("CCSDS_OEM_VERS")?,
        creation_date: required("CREATION_DATE")?,
        originator: required("ORIGINATOR")?,
        message_id: head("MESSAGE_ID"),
        segments,
    })
}

/// Where the reader is.
enum Block {
    Header,
    Meta { start: usize, raw: RawMeta },
    Data,
    Covariance { start: usize },
}

fn header_line(
    line: &str,
    n: usize,
    header: &mut Vec<(String, usize, String)>,
) -> Result<Block, OrbitError> {
    if line == "META_START" {
        if header.is_empty() {
            return Err(OrbitError::parse(
                n,
                Some("CCSDS_OEM_VERS"),
                "the OEM must start with CCSDS_OEM_VERS",
            ));
        }
        return Ok(Block::Meta {
            start: n,
            raw: RawMeta::default(),
        });
    }
    let Some((key, value)) = key_value(line) else {
        return Err(OrbitError::parse(
            n,
            None,
            format!("expected KEY = value in the header or META_START, found {line:?}"),
        ));
    };
    if header.is_empty() && key != "CCSDS_OEM_VERS" {
        return Err(OrbitError::parse(
            n,
            Some("CCSDS_OEM_VERS"),
            format!("the OEM must start with CCSDS_OEM_VERS, found {key}"),
        ));
    }
    if !HEADER_KEYS.contains(&key) {
        return Err(OrbitError::parse(n, Some(key), "unknown header key"));
    }
    if header.iter().any(|(k, ..)| k == key) {
        return Err(OrbitError::parse(
            n,
            Some(key),
            "key appears twice in the header",
        ));
    }
    if value.is_empty() {
        return Err(OrbitError::parse(n, Some(key), "value is empty"));
    }
    if key == "CCSDS_OEM_VERS" && value != "2.0" && value != "3.0" {
        return Err(OrbitError::parse(
            n,
            Some(key),
            format!("unsupported OEM version {value:?} (2.0 and 3.0 are read)"),
        ));
    }
    header.push((key.to_string(), n, value.to_string()));
    Ok(Block::Header)
}

fn meta_line(line: &str, n: usize, start: usize, raw: &mut RawMeta) -> Result<(), OrbitError> {
    if line == "META_START" || key_value(line).is_none() {
        return Err(OrbitError::parse(
            n,
            Some("META_STOP"),
            format!("META_START at line {start} has no META_STOP before {line:?}"),
        ));
    }
    let (key, value) = key_value(line).unwrap_or_default();
    check_meta_entry(raw, key, n)?;
    if value.is_empty() {
        return Err(OrbitError::parse(n, Some(key), "value is empty"));
    }
    raw.push(key, n, value);
    Ok(())
}

/// Refuses an unknown metadata key, or one already in `raw`, at line `n`.
pub(super) fn check_meta_entry(raw: &RawMeta, key: &str, n: usize) -> Result<(), OrbitError> {
    if !META_KEYS.contains(&key) {
        return Err(OrbitError::parse(n, Some(key), "unknown metadata key"));
    }
    if raw.get(key).is_some() {
        return Err(OrbitError::parse(
            n,
            Some(key),
            "key appears twice in the metadata",
        ));
    }
    Ok(())
}

pub(super) fn build_metadata(raw: &RawMeta, stop: usize) -> Result<OemMetadata, OrbitError> {
    let (center_line, center) = raw.require("CENTER_NAME", stop)?;
    if !center.eq_ignore_ascii_case("EARTH") {
        return Err(OrbitError::parse(
            center_line,
            Some("CENTER_NAME"),
            format!("only Earth-centred ephemerides are supported, found {center:?}"),
        ));
    }
    let (frame_line, frame_name) = raw.require("REF_FRAME", stop)?;
    let ref_frame = Frame::from_name(frame_name).ok_or_else(|| {
        OrbitError::parse(
            frame_line,
            Some("REF_FRAME"),
            format!(
                "unknown or unsupported frame {frame_name:?} (expected EME2000, GCRF, ICRF, TEME, ITRF or ITRF-xxxx)"
            ),
        )
    })?;
    let (ts_line, ts_name) = raw.require("TIME_SYSTEM", stop)?;
    let time_system = TimeScale::from_name(ts_name).ok_or_else(|| {
        OrbitError::parse(
            ts_line,
            Some("TIME_SYSTEM"),
            format!("unsupported time system {ts_name:?} (expected UTC, TAI, TT or GPS)"),
        )
    })?;
    let time = |key: &str| -> Result<Option<TaiInstant>, OrbitError> {
        raw.get(key)
            .map(|(line, value)| epoch(value, line, key, time_system))
            .transpose()
    };
    let required_time = |key: &str| -> Result<TaiInstant, OrbitError> {
        let (line, value) = raw.require(key, stop)?;
        epoch(value, line, key, time_system)
    };
    let start_time = required_time("START_TIME")?;
    let stop_time = required_time("STOP_TIME")?;
    let useable_start_time = time("USEABLE_START_TIME")?;
    let useable_stop_time = time("USEABLE_STOP_TIME")?;
    let line_of = |key: &str| raw.get(key).map_or(stop, |(l, _)| l);
    if stop_time < start_time {
        return Err(OrbitError::parse(
            line_of("STOP_TIME"),
            Some("STOP_TIME"),
            "STOP_TIME is before START_TIME",
        ));
    }
    let lo = useable_start_time.unwrap_or(start_time);
    let hi = useable_stop_time.unwrap_or(stop_time);
    for (key, t) in [("USEABLE_START_TIME", lo), ("USEABLE_STOP_TIME", hi)] {
        if t < start_time || t > stop_time {
            return Err(OrbitError::parse(
                line_of(key),
                Some(key),
                format!("{key} is outside START_TIME to STOP_TIME"),
            ));
        }
    }
    if hi < lo {
        return Err(OrbitError::parse(
            line_of("USEABLE_STOP_TIME"),
            Some("USEABLE_STOP_TIME"),
            "USEABLE_STOP_TIME is before USEABLE_START_TIME",
        ));
    }
    Ok(OemMetadata {
        object_name: raw.require("OBJECT_NAME", stop)?.1.to_string(),
        object_id: raw.require("OBJECT_ID", stop)?.1.to_string(),
        center_name: center.to_string(),
        ref_frame,
        ref_frame_name: frame_name.to_string(),
        time_system,
        start_time,
        stop_time,
        useable_start_time,
        useable_stop_time,
        method: method(raw)?,
    })
}

/// The interpolation method from `INTERPOLATION` and `INTERPOLATION_DEGREE`.
fn method(raw: &RawMeta) -> Result<Method, OrbitError> {
    let degree = match raw.get("INTERPOLATION_DEGREE") {
        None => None,
        Some((line, v)) => match v.parse::<usize>() {
            Ok(d) if (1..=32).contains(&d) => Some(d),
            _ => {
                return Err(OrbitError::parse(
                    line,
                    Some("INTERPOLATION_DEGREE"),
                    format!("{v:?} is not a degree from 1 to 32"),
                ));
            }
        },
    };
    let Some((line, name)) = raw.get("INTERPOLATION") else {
        return Ok(Method::Lagrange {
            degree: degree.unwrap_or(7),
        });
    };
    let need_degree = || {
        degree.ok_or_else(|| {
            OrbitError::parse(
                line,
                Some("INTERPOLATION_DEGREE"),
                format!("INTERPOLATION = {name} needs INTERPOLATION_DEGREE"),
            )
        })
    };
    match name.to_ascii_uppercase().as_str() {
        "LAGRANGE" => Ok(Method::Lagrange {
            degree: need_degree()?,
        }),
        "HERMITE" => Ok(Method::Hermite {
            degree: need_degree()?,
        }),
        "LINEAR" => Ok(Method::Linear),
        _ => Err(OrbitError::parse(
            line,
            Some("INTERPOLATION"),
            format!("unsupported interpolation {name:?} (expected LAGRANGE, HERMITE or LINEAR)"),
        )),
    }
}

/// An epoch in the segment's time system, placed on the TAI scale.
pub(crate) fn epoch(
    text: &str,
    line: usize,
    key: &str,
    scale: TimeScale,
) -> Result<TaiInstant, OrbitError> {
    let reading =
        Epoch::parse_ccsds(text).map_err(|e| OrbitError::parse(line, Some(key), e.to_string()))?;
    TaiInstant::from_reading(scale, reading)
        .map_err(|e| OrbitError::parse(line, Some(key), format!("{text} {}: {e}", scale.name())))
}

pub(super) fn data_line(line: &str, n: usize, segment: &mut OemSegment) -> Result<(), OrbitError> {
    if let Some((key, _)) = key_value(line) {
        return Err(OrbitError::parse(
            n,
            Some(key),
            "keyword line among the data lines (expected META_START, COVARIANCE_START or a state)",
        ));
    }
    let mut tokens = line.split_whitespace();
    let epoch_text = tokens.next().unwrap_or_default();
    let numbers: Vec<&str> = tokens.collect();
    if numbers.len() != 6 && numbers.len() != 9 {
        return Err(OrbitError::parse(
            n,
            None,
            format!(
                "a data line has an epoch and 6 numbers (position, velocity) or 9 (with accelerations), found {}",
                numbers.len()
            ),
        ));
    }
    let m = &segment.metadata;
    let tai = epoch(epoch_text, n, "EPOCH", m.time_system)?;
    let mut values = [0.0; 9];
    // `numbers` has 6 or 9 entries (checked above), as many as `values` and `DATA_COLUMNS`.
    for ((text, slot), column) in numbers.iter().zip(&mut values).zip(DATA_COLUMNS) {
        let v: f64 = text
            .parse()
            .map_err(|_| OrbitError::parse(n, Some(column), format!("{text:?} is not a number")))?;
        if !v.is_finite() {
            return Err(OrbitError::parse(
                n,
                Some(column),
                format!("{text:?} is not finite"),
            ));
        }
        *slot = v;
    }
    if tai < m.start_time || tai > m.stop_time {
        return Err(OrbitError::parse(
            n,
            Some("EPOCH"),
            format!("{epoch_text} is outside the segment's START_TIME to STOP_TIME"),
        ));
    }
    if let Some(prev) = segment.states.last()
        && tai <= prev.tai
    {
        return Err(OrbitError::parse(
            n,
            Some("EPOCH"),
            format!(
                "{epoch_text} is not later than the state at line {}",
                prev.line
            ),
        ));
    }
    segment.states.push(OemState {
        line: n,
        tai,
        position_km: [values[0], values[1], values[2]],
        velocity_km_s: [values[3], values[4], values[5]],
        acceleration_km_s2: (numbers.len() == 9).then_some([values[6], values[7], values[8]]),
    });
    Ok(())
}

fn finish_segment(segment: Option<&OemSegment>, n: usize) -> Result<(), OrbitError> {
    match segment {
        Some(s) if s.states.is_empty() => Err(OrbitError::parse(
            n,
            None,
            format!(
                "the segment starting at line {} has no data lines",
                s.meta_line
            ),
        )),
        _ => Ok(()),
    }
}
