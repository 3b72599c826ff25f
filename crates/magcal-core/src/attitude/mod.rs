//! Spacecraft attitude for the vector calibration: reading it, interpolating it, and rotating
//! the reference field into the body frame.
//!
//! The vector model compares the calibrated sensor output with the reference field in the
//! **body** frame, `R_body = A(t) · (ITRF → attitude frame)(t) · R_itrf`: the reference field
//! comes out of [`crate::reference`] in ITRF (ECEF) axes, the attitude `A(t)` maps an inertial
//! (EME2000, GCRF, ICRF) or Earth-fixed (ITRF) frame to the body.
//!
//! | piece | what |
//! |---|---|
//! | [`quaternion`] | the [`Quaternion`] convention (scalar first, `v_B = A(q) v_A`, Shuster's attitude matrix) and SLERP |
//! | [`aem`] | CCSDS Attitude Ephemeris Messages in KVN, versions 1.0 and 2.0, quaternion types |
//! | [`csv`] | the attitude CSV `time,qw,qx,qy,qz` in a frame the caller names |
//! | [`history`] | [`AttitudeHistory`]: segments of records, SLERP between records, the gap rule |
//! | [`body`] | [`reference_to_body`]: reference field vectors (ITRF) at instants → body frame |
//!
//! Every parser reads its whole input before it returns anything, and rejects a malformed one
//! with an [`AttitudeError`] that names the line (and the keyword or column). Attitude from
//! MCAP recordings (`geometry_msgs/msg/QuaternionStamped`, `sensor_msgs/msg/Imu`) is read by
//! [`crate::telemetry::mcap::attitude`] into the same [`AttitudeHistory`].
//!
//! Pure: parsing works on text the caller has read; no I/O.

pub mod aem;
pub mod body;
pub mod csv;
pub mod history;
pub mod quaternion;

pub use body::{BodyOptions, BodyReference, reference_samples_to_body, reference_to_body};
pub use history::{AttitudeHistory, AttitudeRecord, AttitudeSegment, Exclusion};
pub use quaternion::{Quaternion, SlerpArc};

use crate::orbit::Frame;
use crate::tabular::CsvError;

/// How far the norm of a quaternion read from a file may be from 1 (`| |q| − 1 | ≤ this`)
/// before the record is refused as not a unit quaternion. Files print 5 to 17 digits; five
/// digits leave norms within 1e-4 of 1, while a wrong column (an angle, a rate) is far off.
/// Accepted quaternions are normalised.
pub const UNIT_NORM_TOLERANCE: f64 = 1e-3;

/// The reference frames an attitude may be given in (`REF_FRAME_A`/`REF_FRAME_B` of an AEM,
/// the frame named with a CSV or MCAP attitude): EME2000, GCRF, ICRF and ITRF (any
/// realization). TEME is refused (a frame of date, not used for attitude).
pub fn supported_frame(name: &str) -> Option<Frame> {
    Frame::from_name(name).filter(|f| *f != Frame::Teme)
}

/// Why an attitude input cannot be read or used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AttitudeError {
    /// A line of an AEM (or of another line-oriented attitude input) is malformed.
    #[error("line {line}{}: {message}", key.as_ref().map(|k| format!(", {k}")).unwrap_or_default())]
    Parse {
        /// 1-based line number (0: the input is empty).
        line: usize,
        /// The keyword or field concerned, e.g. `ATTITUDE_DIR` or `EPOCH`.
        key: Option<String>,
        /// What is wrong.
        message: String,
    },
    /// An attitude CSV is malformed (line and column inside).
    #[error("{0}")]
    Csv(#[from] CsvError),
    /// The reference field vectors and their instants do not pair up.
    #[error("{times} instants but {fields} field vectors")]
    LengthMismatch {
        /// Number of instants.
        times: usize,
        /// Number of field vectors.
        fields: usize,
    },
    /// An option is out of its range.
    #[error("{0}")]
    Option(String),
}

impl AttitudeError {
    /// A parse error at `line` about `key`.
    pub fn parse(line: usize, key: Option<&str>, message: impl Into<String>) -> Self {
        Self::Parse {
            line,
            key: key.map(str::to_string),
            message: message.into(),
        }
    }

    /// The 1-based line the error is about, when it is about one.
    pub fn line(&self) -> Option<usize> {
        match self {
            Self::Parse { line, .. } => Some(*line),
            Self::Csv(e) => Some(e.line),
            Self::LengthMismatch { .. } | Self::Option(_) => None,
        }
    }
}

/// The two text forms of an attitude input.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum AttitudeKind {
    /// A CCSDS AEM in KVN form ([`aem`]).
    Aem,
    /// An attitude CSV ([`csv`]).
    Csv,
}

impl AttitudeKind {
    /// The form of `text` from its first content line (blank, `COMMENT` and `#` lines
    /// skipped): `CCSDS_AEM_VERS` means AEM, a header naming `qw` means CSV.
    pub fn detect(text: &str) -> Option<Self> {
        let first = text
            .lines()
            .map(str::trim)
            .find(|l| !l.is_empty() && !l.starts_with("COMMENT") && !l.starts_with('#'))?;
        if first.starts_with("CCSDS_AEM_VERS") {
            Some(Self::Aem)
        } else if first.split(',').any(|c| c.trim() == "qw") {
            Some(Self::Csv)
        } else {
            None
        }
    }
}

/// Reads an attitude input of either text form ([`AttitudeKind::detect`]): an AEM states its
/// frames, a CSV takes `csv_frame` (required for a CSV, refused for an AEM, so a frame is never
/// silently ignored).
pub fn parse_attitude(
    text: &str,
    csv_frame: Option<Frame>,
) -> Result<AttitudeHistory, AttitudeError> {
    match (AttitudeKind::detect(text), csv_frame) {
        (Some(AttitudeKind::Aem), None) => Ok(aem::parse(text)?.history),
        (Some(AttitudeKind::Aem), Some(f)) => Err(AttitudeError::Option(format!(
            "an AEM names its own frames; the frame {f} applies to attitude CSVs only"
        ))),
        (Some(AttitudeKind::Csv), Some(f)) => csv::parse(text, f),
        (Some(AttitudeKind::Csv), None) => Err(AttitudeError::Option(
            "an attitude CSV needs its reference frame (EME2000, GCRF, ICRF or ITRF)".into(),
        )),
        (None, _) => Err(AttitudeError::parse(
            text.lines()
                .position(|l| !l.trim().is_empty())
                .map_or(0, |i| i + 1),
            None,
            "neither an AEM (CCSDS_AEM_VERS first) nor an attitude CSV (a header with time,qw,qx,qy,qz)",
        )),
    }
}

/// The unit quaternion of components read from a file, or why it is refused (its norm is not
/// within [`UNIT_NORM_TOLERANCE`] of 1, or a component is not finite).
pub fn unit_quaternion(q: Quaternion) -> Result<Quaternion, String> {
    let n = q.norm();
    if !n.is_finite() {
        return Err(format!("quaternion {q:?} has a non-finite component"));
    }
    if (n - 1.0).abs() > UNIT_NORM_TOLERANCE {
        return Err(format!(
            "quaternion ({}, {}, {}, {}) (scalar first) has norm {n}, not 1 (tolerance {UNIT_NORM_TOLERANCE})",
            q.w, q.x, q.y, q.z
        ));
    }
    q.normalized()
        .ok_or_else(|| format!("quaternion {q:?} cannot be normalised"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn either_form_is_detected_and_the_frame_rule_holds() {
        let csv_text = "# star tracker\ntime,qw,qx,qy,qz\n2026-06-01T00:00:00Z,1,0,0,0\n";
        let aem_text = "COMMENT x\nCCSDS_AEM_VERS = 2.0\nCREATION_DATE = 2026-06-01T00:00:00\n\
            ORIGINATOR = M\nMETA_START\nOBJECT_NAME = S\nOBJECT_ID = X\nREF_FRAME_A = GCRF\n\
            REF_FRAME_B = SC_BODY_1\nTIME_SYSTEM = UTC\nSTART_TIME = 2026-06-01T00:00:00\n\
            STOP_TIME = 2026-06-01T00:00:00\nATTITUDE_TYPE = QUATERNION\nMETA_STOP\n\
            DATA_START\n2026-06-01T00:00:00 0 0 0 1\nDATA_STOP\n";
        assert_eq!(AttitudeKind::detect(csv_text), Some(AttitudeKind::Csv));
        assert_eq!(AttitudeKind::detect(aem_text), Some(AttitudeKind::Aem));
        assert_eq!(AttitudeKind::detect("time,x_km\n"), None);
        let h = parse_attitude(csv_text, Some(Frame::Itrf)).unwrap();
        assert_eq!(h.segments()[0].frame, Frame::Itrf);
        let h = parse_attitude(aem_text, None).unwrap();
        assert_eq!(h.segments()[0].frame, Frame::Gcrf);
        assert!(matches!(
            parse_attitude(csv_text, None),
            Err(AttitudeError::Option(_))
        ));
        assert!(matches!(
            parse_attitude(aem_text, Some(Frame::Gcrf)),
            Err(AttitudeError::Option(_))
        ));
        assert_eq!(
            parse_attitude("\nhello\n", None).unwrap_err().line(),
            Some(2)
        );
    }
}
