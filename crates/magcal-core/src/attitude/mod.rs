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

pub use body::{BodyOptions, BodyReference, reference_to_body};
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
