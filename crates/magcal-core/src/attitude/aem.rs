//! A strict reader for CCSDS Attitude Ephemeris Messages in KVN form (CCSDS 504.0-B-1, message
//! version 1.0, and 504.0-B-2, version 2.0), quaternion attitude types.
//!
//! Structure: a header (`CCSDS_AEM_VERS`, `CREATION_DATE`, `ORIGINATOR`, `MESSAGE_ID` in 2.0),
//! then one or more segments, each a metadata block between `META_START` and `META_STOP` and a
//! data block between `DATA_START` and `DATA_STOP` of lines `epoch` followed by numbers.
//! `COMMENT` lines and blank lines may appear anywhere.
//!
//! What is read (anything else is an error naming the line and the keyword):
//!
//! * `ATTITUDE_TYPE`: `QUATERNION`, `QUATERNION/DERIVATIVE` (1.0 and 2.0), `QUATERNION/RATE`
//!   (1.0) or `QUATERNION/ANGVEL` (2.0). Derivatives, rates and angular velocities are parsed
//!   (they must be finite numbers) and not used. Euler angles and spin types are refused.
//! * Quaternion order: in 1.0 `QUATERNION_TYPE = FIRST` (`QC Q1 Q2 Q3`) or `LAST`
//!   (`Q1 Q2 Q3 QC`), required; 2.0 fixes `Q1 Q2 Q3 QC` (`QUATERNION_TYPE = LAST` is tolerated
//!   there, `FIRST` refused).
//! * `REF_FRAME_A` / `REF_FRAME_B`: one of them EME2000, GCRF, ICRF or ITRF (any realization),
//!   the other the spacecraft frame (any other name, e.g. `SC_BODY_1`).
//! * `ATTITUDE_DIR`: `A2B` (the quaternion gives B relative to A: `v_B = A(q) v_A`) or `B2A`
//!   (`v_A = A(q) v_B`); required in 1.0, optional in 2.0 (default `A2B`). Either way the
//!   records hold the reference → body quaternion ([`super::history`]).
//! * `TIME_SYSTEM` UTC, TAI, TT or GPS (the same in every segment); epochs in calendar or
//!   day-of-year form. Epochs increase strictly within a segment and lie within
//!   `START_TIME`–`STOP_TIME`; `USEABLE_START_TIME`/`USEABLE_STOP_TIME` (within those) bound
//!   where the segment is used. Records outside the usable span are kept for interpolation.
//! * Quaternions must have unit norm within [`super::UNIT_NORM_TOLERANCE`].
//! * `OBJECT_NAME` and `OBJECT_ID` are required; `CENTER_NAME`, `EULER_ROT_SEQ`, `RATE_FRAME`,
//!   `ANGVEL_FRAME`, `INTERPOLATION_METHOD` and `INTERPOLATION_DEGREE` are accepted and not
//!   used (interpolation is always SLERP).

#![warn(clippy::string_slice, clippy::indexing_slicing)]

use super::history::{AttitudeHistory, AttitudeRecord, AttitudeSegment};
use super::quaternion::Quaternion;
use super::{AttitudeError, supported_frame};
use crate::orbit::OrbitError;
use crate::orbit::oem::{epoch as oem_epoch, is_comment, key_value};
use crate::timescale::{TaiInstant, TimeScale};

/// The message version (`CCSDS_AEM_VERS`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum AemVersion {
    /// 1.0 (CCSDS 504.0-B-1).
    V1,
    /// 2.0 (CCSDS 504.0-B-2).
    V2,
}

/// `ATTITUDE_DIR`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum AttitudeDirection {
    /// The quaternion gives frame B relative to frame A: `v_B = A(q) v_A`.
    A2B,
    /// The quaternion gives frame A relative to frame B: `v_A = A(q) v_B`.
    B2A,
}

/// The quaternion attitude types read (`ATTITUDE_TYPE`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum AemAttitudeType {
    /// `QUATERNION`: four numbers.
    Quaternion,
    /// `QUATERNION/DERIVATIVE`: the quaternion and its derivative, eight numbers.
    QuaternionDerivative,
    /// `QUATERNION/RATE` (1.0): the quaternion and three rotation rates.
    QuaternionRate,
    /// `QUATERNION/ANGVEL` (2.0): the quaternion and the angular velocity.
    QuaternionAngvel,
}

impl AemAttitudeType {
    /// Numbers on a data line after the epoch.
    fn numbers(self) -> usize {
        match self {
            Self::Quaternion => 4,
            Self::QuaternionDerivative => 8,
            Self::QuaternionRate | Self::QuaternionAngvel => 7,
        }
    }

    /// The names of the columns after the quaternion, for error messages.
    fn extra_columns(self, scalar_first: bool) -> &'static [&'static str] {
        match (self, scalar_first) {
            (Self::Quaternion, _) => &[],
            (Self::QuaternionDerivative, true) => &["QC_DOT", "Q1_DOT", "Q2_DOT", "Q3_DOT"],
            (Self::QuaternionDerivative, false) => &["Q1_DOT", "Q2_DOT", "Q3_DOT", "QC_DOT"],
            (Self::QuaternionRate, _) => &["X_RATE", "Y_RATE", "Z_RATE"],
            (Self::QuaternionAngvel, _) => &["ANGVEL_X", "ANGVEL_Y", "ANGVEL_Z"],
        }
    }
}

/// The metadata of one segment as read.
#[derive(Debug, Clone, PartialEq)]
pub struct AemMetadata {
    /// Line of the segment's `META_START`.
    pub meta_line: usize,
    /// `OBJECT_NAME`.
    pub object_name: String,
    /// `OBJECT_ID`.
    pub object_id: String,
    /// `REF_FRAME_A` as written.
    pub ref_frame_a: String,
    /// `REF_FRAME_B` as written.
    pub ref_frame_b: String,
    /// `ATTITUDE_DIR` (A2B when a 2.0 message omits it).
    pub direction: AttitudeDirection,
    /// Whether the spacecraft frame is `REF_FRAME_B` (else it is `REF_FRAME_A`).
    pub body_is_b: bool,
    /// `TIME_SYSTEM`.
    pub time_system: TimeScale,
    /// `ATTITUDE_TYPE`.
    pub attitude_type: AemAttitudeType,
    /// Whether the scalar `QC` comes first on the data lines.
    pub scalar_first: bool,
    /// `START_TIME`.
    pub start_time: TaiInstant,
    /// `STOP_TIME`.
    pub stop_time: TaiInstant,
}

/// A parsed AEM: the header, each segment's metadata, and the attitude history.
#[derive(Debug, Clone, PartialEq)]
pub struct Aem {
    /// `CCSDS_AEM_VERS`.
    pub version: AemVersion,
    /// `CREATION_DATE`, as written.
    pub creation_date: String,
    /// `ORIGINATOR`.
    pub originator: String,
    /// `MESSAGE_ID` (2.0), if present.
    pub message_id: Option<String>,
    /// The metadata of each segment, in file order (the same order as the history's segments).
    pub metadata: Vec<AemMetadata>,
    /// The records, as reference → body quaternions.
    pub history: AttitudeHistory,
}

const HEADER_KEYS: [&str; 4] = [
    "CCSDS_AEM_VERS",
    "CREATION_DATE",
    "ORIGINATOR",
    "MESSAGE_ID",
];
const META_KEYS: [&str; 18] = [
    "OBJECT_NAME",
    "OBJECT_ID",
    "CENTER_NAME",
    "REF_FRAME_A",
    "REF_FRAME_B",
    "ATTITUDE_DIR",
    "TIME_SYSTEM",
    "START_TIME",
    "USEABLE_START_TIME",
    "USEABLE_STOP_TIME",
    "STOP_TIME",
    "ATTITUDE_TYPE",
    "QUATERNION_TYPE",
    "EULER_ROT_SEQ",
    "RATE_FRAME",
    "ANGVEL_FRAME",
    "INTERPOLATION_METHOD",
    "INTERPOLATION_DEGREE",
];

/// Where the reader is.
enum Block {
    Header,
    Meta {
        start: usize,
        raw: Vec<(String, usize, String)>,
    },
    /// After `META_STOP`, waiting for `DATA_START`.
    BeforeData,
    Data,
    /// After `DATA_STOP`, waiting for `META_START` or the end.
    BetweenSegments,
}

/// A segment being read.
struct Building {
    meta: AemMetadata,
    segment: AttitudeSegment,
}

/// Parses an AEM in KVN form (module docs). The whole text is read before anything is
/// returned; the first problem is the error, with its line.
pub fn parse(text: &str) -> Result<Aem, AttitudeError> {
    let mut header: Vec<(String, usize, String)> = Vec::new();
    let mut version = None;
    let mut done: Vec<Building> = Vec::new();
    let mut block = Block::Header;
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
        block = match block {
            Block::Header => {
                if line == "META_START" {
                    if version.is_none() {
                        return Err(AttitudeError::parse(
                            n,
                            Some("CCSDS_AEM_VERS"),
                            "the AEM must start with CCSDS_AEM_VERS",
                        ));
                    }
                    Block::Meta {
                        start: n,
                        raw: Vec::new(),
                    }
                } else {
                    header_line(line, n, &mut header, &mut version)?;
                    Block::Header
                }
            }
            Block::Meta { start, mut raw } => {
                if line == "META_STOP" {
                    let v = version.unwrap_or(AemVersion::V2);
                    let b = build_metadata(&raw, start, n, v)?;
                    if let Some(first) = done.first()
                        && first.meta.time_system != b.meta.time_system
                    {
                        let ts_line = raw
                            .iter()
                            .find(|(k, ..)| k == "TIME_SYSTEM")
                            .map_or(n, |(_, l, _)| *l);
                        return Err(AttitudeError::parse(
                            ts_line,
                            Some("TIME_SYSTEM"),
                            format!(
                                "TIME_SYSTEM must be the same in every segment ({} in the segment at line {})",
                                first.meta.time_system.name(),
                                first.meta.meta_line
                            ),
                        ));
                    }
                    done.push(b);
                    Block::BeforeData
                } else {
                    meta_line(line, n, start, &mut raw)?;
                    Block::Meta { start, raw }
                }
            }
            Block::BeforeData => {
                if line != "DATA_START" {
                    return Err(AttitudeError::parse(
                        n,
                        Some("DATA_START"),
                        format!("expected DATA_START after META_STOP, found {line:?}"),
                    ));
                }
                Block::Data
            }
            Block::Data => {
                if line == "DATA_STOP" {
                    if let Some(b) = done.last()
                        && b.segment.records.is_empty()
                    {
                        return Err(AttitudeError::parse(
                            n,
                            Some("DATA_STOP"),
                            format!(
                                "the segment starting at line {} has no data lines",
                                b.meta.meta_line
                            ),
                        ));
                    }
                    Block::BetweenSegments
                } else {
                    let Some(b) = done.last_mut() else {
                        return Err(AttitudeError::parse(n, None, "data line outside a segment"));
                    };
                    data_line(line, n, b)?;
                    Block::Data
                }
            }
            Block::BetweenSegments => {
                if line != "META_START" {
                    return Err(AttitudeError::parse(
                        n,
                        Some("META_START"),
                        format!("expected META_START or the end after DATA_STOP, found {line:?}"),
                    ));
                }
                Block::Meta {
                    start: n,
                    raw: Vec::new(),
                }
            }
        };
    }
    let end_error =
        |key: &str, message: String| AttitudeError::parse(last_line, Some(key), message);
    match block {
        Block::Header if header.is_empty() => {
            return Err(AttitudeError::parse(
                0,
                Some("CCSDS_AEM_VERS"),
                "empty input: expected an AEM header",
            ));
        }
        Block::Header => {
            return Err(end_error(
                "META_START",
                "the AEM has a header but no segment".into(),
            ));
        }
        Block::Meta { start, .. } => {
            return Err(end_error(
                "META_STOP",
                format!("META_START at line {start} has no META_STOP"),
            ));
        }
        Block::BeforeData => {
            return Err(end_error(
                "DATA_START",
                "META_STOP is not followed by DATA_START".into(),
            ));
        }
        Block::Data => {
            return Err(end_error(
                "DATA_STOP",
                "the last data block has no DATA_STOP".into(),
            ));
        }
        Block::BetweenSegments => {}
    }
    let head = |key: &str| {
        header
            .iter()
            .find(|(k, ..)| k == key)
            .map(|(_, _, v)| v.clone())
    };
    let first_meta = done.first().map_or(1, |b| b.meta.meta_line);
    let required = |key: &str| {
        head(key).ok_or_else(|| {
            AttitudeError::parse(
                first_meta,
                Some(key),
                format!("required header key {key} is missing before META_START"),
            )
        })
    };
    let creation_date = required("CREATION_DATE")?;
    let originator = required("ORIGINATOR")?;
    let (metadata, segments): (Vec<_>, Vec<_>) =
        done.into_iter().map(|b| (b.meta, b.segment)).unzip();
    Ok(Aem {
        version: version.unwrap_or(AemVersion::V2),
        creation_date,
        originator,
        message_id: head("MESSAGE_ID"),
        metadata,
        history: AttitudeHistory::new(segments)?,
    })
}

fn header_line(
    line: &str,
    n: usize,
    header: &mut Vec<(String, usize, String)>,
    version: &mut Option<AemVersion>,
) -> Result<(), AttitudeError> {
    let Some((key, value)) = key_value(line) else {
        return Err(AttitudeError::parse(
            n,
            None,
            format!("expected KEY = value in the header or META_START, found {line:?}"),
        ));
    };
    if header.is_empty() && key != "CCSDS_AEM_VERS" {
        return Err(AttitudeError::parse(
            n,
            Some("CCSDS_AEM_VERS"),
            format!("the AEM must start with CCSDS_AEM_VERS, found {key}"),
        ));
    }
    if !HEADER_KEYS.contains(&key) {
        return Err(AttitudeError::parse(n, Some(key), "unknown header key"));
    }
    if header.iter().any(|(k, ..)| k == key) {
        return Err(AttitudeError::parse(
            n,
            Some(key),
            "key appears twice in the header",
        ));
    }
    if value.is_empty() {
        return Err(AttitudeError::parse(n, Some(key), "value is empty"));
    }
    match key {
        "CCSDS_AEM_VERS" => {
            *version = Some(match value {
                "1.0" => AemVersion::V1,
                "2.0" => AemVersion::V2,
                _ => {
                    return Err(AttitudeError::parse(
                        n,
                        Some(key),
                        format!("unsupported AEM version {value:?} (1.0 and 2.0 are read)"),
                    ));
                }
            });
        }
        "MESSAGE_ID" if *version == Some(AemVersion::V1) => {
            return Err(AttitudeError::parse(
                n,
                Some(key),
                "MESSAGE_ID is a keyword of AEM 2.0, not 1.0",
            ));
        }
        _ => {}
    }
    header.push((key.to_string(), n, value.to_string()));
    Ok(())
}

fn meta_line(
    line: &str,
    n: usize,
    start: usize,
    raw: &mut Vec<(String, usize, String)>,
) -> Result<(), AttitudeError> {
    let Some((key, value)) = key_value(line).filter(|_| line != "META_START") else {
        return Err(AttitudeError::parse(
            n,
            Some("META_STOP"),
            format!("META_START at line {start} has no META_STOP before {line:?}"),
        ));
    };
    if !META_KEYS.contains(&key) {
        return Err(AttitudeError::parse(n, Some(key), "unknown metadata key"));
    }
    if raw.iter().any(|(k, ..)| k == key) {
        return Err(AttitudeError::parse(
            n,
            Some(key),
            "key appears twice in the metadata",
        ));
    }
    if value.is_empty() {
        return Err(AttitudeError::parse(n, Some(key), "value is empty"));
    }
    raw.push((key.to_string(), n, value.to_string()));
    Ok(())
}

/// An [`OrbitError`] of the shared OEM epoch reader, as an attitude error.
fn from_orbit(e: OrbitError) -> AttitudeError {
    match e {
        OrbitError::Parse { line, key, message } => AttitudeError::Parse { line, key, message },
        other => AttitudeError::parse(0, None, other.to_string()),
    }
}

fn build_metadata(
    raw: &[(String, usize, String)],
    start: usize,
    stop: usize,
    version: AemVersion,
) -> Result<Building, AttitudeError> {
    let get = |key: &str| {
        raw.iter()
            .find(|(k, ..)| k == key)
            .map(|(_, l, v)| (*l, v.as_str()))
    };
    let missing = |key: &str| {
        AttitudeError::parse(
            stop,
            Some(key),
            format!("required metadata key {key} is missing before META_STOP"),
        )
    };
    let require = |key: &str| get(key).ok_or_else(|| missing(key));
    let object_name = require("OBJECT_NAME")?.1.to_string();
    let object_id = require("OBJECT_ID")?.1.to_string();
    let (a_line, frame_a) = require("REF_FRAME_A")?;
    let (b_line, frame_b) = require("REF_FRAME_B")?;
    let (frame, frame_name, body_name, body_is_b) = match (
        supported_frame(frame_a),
        supported_frame(frame_b),
    ) {
        (Some(f), None) => (f, frame_a, frame_b, true),
        (None, Some(f)) => (f, frame_b, frame_a, false),
        (Some(_), Some(_)) => {
            return Err(AttitudeError::parse(
                b_line,
                Some("REF_FRAME_B"),
                format!(
                    "both frames ({frame_a}, {frame_b}) are reference frames: one must be the spacecraft frame"
                ),
            ));
        }
        (None, None) => {
            return Err(AttitudeError::parse(
                a_line,
                Some("REF_FRAME_A"),
                format!(
                    "neither {frame_a:?} nor {frame_b:?} is a supported reference frame (EME2000, GCRF, ICRF, ITRF or ITRF-xxxx)"
                ),
            ));
        }
    };
    let direction = match get("ATTITUDE_DIR") {
        None if version == AemVersion::V2 => AttitudeDirection::A2B,
        None => return Err(missing("ATTITUDE_DIR")),
        Some((l, v)) => match v.to_ascii_uppercase().as_str() {
            "A2B" => AttitudeDirection::A2B,
            "B2A" => AttitudeDirection::B2A,
            _ => {
                return Err(AttitudeError::parse(
                    l,
                    Some("ATTITUDE_DIR"),
                    format!("{v:?} is not A2B or B2A"),
                ));
            }
        },
    };
    let (ts_line, ts_name) = require("TIME_SYSTEM")?;
    let time_system = TimeScale::from_name(ts_name).ok_or_else(|| {
        AttitudeError::parse(
            ts_line,
            Some("TIME_SYSTEM"),
            format!("unsupported time system {ts_name:?} (expected UTC, TAI, TT or GPS)"),
        )
    })?;
    let (type_line, type_name) = require("ATTITUDE_TYPE")?;
    let attitude_type = match (type_name.to_ascii_uppercase().as_str(), version) {
        ("QUATERNION", _) => AemAttitudeType::Quaternion,
        ("QUATERNION/DERIVATIVE", _) => AemAttitudeType::QuaternionDerivative,
        ("QUATERNION/RATE", AemVersion::V1) => AemAttitudeType::QuaternionRate,
        ("QUATERNION/ANGVEL", AemVersion::V2) => AemAttitudeType::QuaternionAngvel,
        (other, _) => {
            return Err(AttitudeError::parse(
                type_line,
                Some("ATTITUDE_TYPE"),
                format!(
                    "attitude type {other:?} is not read (AEM {}: {})",
                    if version == AemVersion::V1 {
                        "1.0"
                    } else {
                        "2.0"
                    },
                    if version == AemVersion::V1 {
                        "QUATERNION, QUATERNION/DERIVATIVE, QUATERNION/RATE"
                    } else {
                        "QUATERNION, QUATERNION/DERIVATIVE, QUATERNION/ANGVEL"
                    }
                ),
            ));
        }
    };
    let scalar_first = match (get("QUATERNION_TYPE"), version) {
        (None, AemVersion::V1) => return Err(missing("QUATERNION_TYPE")),
        (None, AemVersion::V2) => false,
        (Some((l, v)), _) => match (v.to_ascii_uppercase().as_str(), version) {
            ("FIRST", AemVersion::V1) => true,
            ("LAST", _) => false,
            ("FIRST", AemVersion::V2) => {
                return Err(AttitudeError::parse(
                    l,
                    Some("QUATERNION_TYPE"),
                    "AEM 2.0 puts the scalar last (Q1 Q2 Q3 QC); QUATERNION_TYPE = FIRST is a 1.0 keyword",
                ));
            }
            _ => {
                return Err(AttitudeError::parse(
                    l,
                    Some("QUATERNION_TYPE"),
                    format!("{v:?} is not FIRST or LAST"),
                ));
            }
        },
    };
    let time = |key: &str| -> Result<Option<(usize, TaiInstant)>, AttitudeError> {
        get(key)
            .map(|(l, v)| oem_epoch(v, l, key, time_system).map(|t| (l, t)))
            .transpose()
            .map_err(from_orbit)
    };
    let (_, start_time) = time("START_TIME")?.ok_or_else(|| missing("START_TIME"))?;
    let (stop_line, stop_time) = time("STOP_TIME")?.ok_or_else(|| missing("STOP_TIME"))?;
    if stop_time < start_time {
        return Err(AttitudeError::parse(
            stop_line,
            Some("STOP_TIME"),
            "STOP_TIME is before START_TIME",
        ));
    }
    let useable_start = time("USEABLE_START_TIME")?;
    let useable_stop = time("USEABLE_STOP_TIME")?;
    for (key, t) in [
        ("USEABLE_START_TIME", useable_start),
        ("USEABLE_STOP_TIME", useable_stop),
    ] {
        if let Some((l, t)) = t
            && (t < start_time || t > stop_time)
        {
            return Err(AttitudeError::parse(
                l,
                Some(key),
                format!("{key} is outside START_TIME to STOP_TIME"),
            ));
        }
    }
    let usable_start = useable_start.map_or(start_time, |(_, t)| t);
    let usable_stop = useable_stop.map_or(stop_time, |(_, t)| t);
    if usable_stop < usable_start {
        let l = useable_stop.map_or(stop, |(l, _)| l);
        return Err(AttitudeError::parse(
            l,
            Some("USEABLE_STOP_TIME"),
            "USEABLE_STOP_TIME is before USEABLE_START_TIME",
        ));
    }
    Ok(Building {
        meta: AemMetadata {
            meta_line: start,
            object_name,
            object_id,
            ref_frame_a: frame_a.to_string(),
            ref_frame_b: frame_b.to_string(),
            direction,
            body_is_b,
            time_system,
            attitude_type,
            scalar_first,
            start_time,
            stop_time,
        },
        segment: AttitudeSegment {
            frame,
            frame_name: frame_name.to_string(),
            body_name: body_name.to_string(),
            usable_start,
            usable_stop,
            records: Vec::new(),
            line: start,
        },
    })
}

/// The reference → body quaternion of a quaternion read as written: A2B with the body as B
/// (and B2A with the body as A) is it; the other two cases are its inverse.
fn to_ref_to_body(q: Quaternion, direction: AttitudeDirection, body_is_b: bool) -> Quaternion {
    match (direction, body_is_b) {
        (AttitudeDirection::A2B, true) | (AttitudeDirection::B2A, false) => q,
        (AttitudeDirection::A2B, false) | (AttitudeDirection::B2A, true) => q.conjugate(),
    }
}

fn data_line(line: &str, n: usize, b: &mut Building) -> Result<(), AttitudeError> {
    if let Some((key, _)) = key_value(line) {
        return Err(AttitudeError::parse(
            n,
            Some(key),
            "keyword line among the data lines (expected a record or DATA_STOP)",
        ));
    }
    let m = &b.meta;
    let mut tokens = line.split_whitespace();
    let epoch_text = tokens.next().unwrap_or_default();
    let numbers: Vec<&str> = tokens.collect();
    let want = m.attitude_type.numbers();
    if numbers.len() != want {
        return Err(AttitudeError::parse(
            n,
            None,
            format!(
                "a {:?} data line has an epoch and {want} numbers, found {}",
                m.attitude_type,
                numbers.len()
            ),
        ));
    }
    let tai = oem_epoch(epoch_text, n, "EPOCH", m.time_system).map_err(from_orbit)?;
    let q_columns: [&str; 4] = if m.scalar_first {
        ["QC", "Q1", "Q2", "Q3"]
    } else {
        ["Q1", "Q2", "Q3", "QC"]
    };
    let columns = q_columns
        .iter()
        .chain(m.attitude_type.extra_columns(m.scalar_first));
    let mut values = [0.0f64; 8];
    for ((text, slot), column) in numbers.iter().zip(&mut values).zip(columns) {
        let v: f64 = text.parse().map_err(|_| {
            AttitudeError::parse(n, Some(column), format!("{text:?} is not a number"))
        })?;
        if !v.is_finite() {
            return Err(AttitudeError::parse(
                n,
                Some(column),
                format!("{text:?} is not finite"),
            ));
        }
        *slot = v;
    }
    let [a, b1, c, d, ..] = values;
    let q = if m.scalar_first {
        Quaternion::new(a, b1, c, d)
    } else {
        Quaternion::new(d, a, b1, c)
    };
    let q = super::unit_quaternion(q)
        .map_err(|msg| AttitudeError::parse(n, Some("QUATERNION"), msg))?;
    if tai < m.start_time || tai > m.stop_time {
        return Err(AttitudeError::parse(
            n,
            Some("EPOCH"),
            format!("{epoch_text} is outside the segment's START_TIME to STOP_TIME"),
        ));
    }
    if let Some(prev) = b.segment.records.last()
        && tai <= prev.tai
    {
        return Err(AttitudeError::parse(
            n,
            Some("EPOCH"),
            format!(
                "{epoch_text} is not later than the record at line {}",
                prev.line
            ),
        ));
    }
    b.segment.records.push(AttitudeRecord {
        tai,
        ref_to_body: to_ref_to_body(q, m.direction, m.body_is_b),
        line: n,
    });
    Ok(())
}

#[cfg(test)]
#[path = "aem_tests.rs"]
mod tests;
