//! The CDR encodings of the two ROS 2 messages attitude is read from
//! (`docs/formats.md#mcap-attitude`), with the encapsulations of [`super::cdr`]:
//!
//! * `geometry_msgs/msg/QuaternionStamped`: `header` (stamp sec int32, nanosec uint32,
//!   `frame_id` string), `quaternion` (x, y, z, w: 4 × float64).
//! * `sensor_msgs/msg/Imu`: `header`, `orientation` (x, y, z, w), `orientation_covariance`
//!   (9 × float64; element 0 = −1 means "no orientation estimate"), `angular_velocity` (3),
//!   `angular_velocity_covariance` (9), `linear_acceleration` (3),
//!   `linear_acceleration_covariance` (9).
//!
//! ROS gives the orientation of the message's frame (`header.frame_id`, the body) in a fixed
//! frame, as the Hamilton quaternion that turns body axes into the fixed ones
//! (`v_fixed = R(q) v_body`); that is `v_body = A(q) v_fixed`, the reference → body quaternion
//! of [`crate::attitude::quaternion`] as written. Every length is checked; nothing here panics
//! on malformed input. Pure: no I/O.

use super::cdr::{CdrError, Cursor, ORIGIN};
use crate::attitude::Quaternion;

/// The ROS 2 message type of a stamped quaternion.
pub const QUATERNION_STAMPED: &str = "geometry_msgs/msg/QuaternionStamped";
/// The ROS 2 message type of an IMU sample.
pub const IMU: &str = "sensor_msgs/msg/Imu";

/// The fields of an attitude message this crate uses.
#[derive(Debug, Clone, PartialEq)]
pub struct OrientationMsg {
    /// `header.stamp.sec`: seconds since the Unix epoch.
    pub stamp_sec: i32,
    /// `header.stamp.nanosec`, below 10⁹.
    pub stamp_nanosec: u32,
    /// `header.frame_id`: the body frame.
    pub frame_id: String,
    /// The orientation, scalar first (`w` of ROS first), as written (not normalised).
    pub orientation: Quaternion,
    /// For an Imu: whether `orientation_covariance[0]` is −1 (the sensor gives no orientation).
    /// Always `false` for a QuaternionStamped.
    pub no_orientation: bool,
}

impl OrientationMsg {
    /// The header stamp as nanoseconds since the Unix epoch.
    pub fn stamp_unix_ns(&self) -> i64 {
        i64::from(self.stamp_sec) * 1_000_000_000 + i64::from(self.stamp_nanosec)
    }
}

fn quaternion(c: &mut Cursor<'_>) -> Result<Quaternion, CdrError> {
    let x = c.f64("quaternion.x")?;
    let y = c.f64("quaternion.y")?;
    let z = c.f64("quaternion.z")?;
    let w = c.f64("quaternion.w")?;
    Ok(Quaternion::new(w, x, y, z))
}

/// Decodes one `geometry_msgs/msg/QuaternionStamped` CDR message.
pub fn decode_quaternion_stamped(data: &[u8]) -> Result<OrientationMsg, CdrError> {
    let mut c = Cursor::new(data)?;
    let (stamp_sec, stamp_nanosec, frame_id) = c.header()?;
    let orientation = quaternion(&mut c)?;
    Ok(OrientationMsg {
        stamp_sec,
        stamp_nanosec,
        frame_id,
        orientation,
        no_orientation: false,
    })
}

/// Decodes one `sensor_msgs/msg/Imu` CDR message (the orientation; the rest is checked to be
/// present and not used).
pub fn decode_imu(data: &[u8]) -> Result<OrientationMsg, CdrError> {
    let mut c = Cursor::new(data)?;
    let (stamp_sec, stamp_nanosec, frame_id) = c.header()?;
    let orientation = quaternion(&mut c)?;
    let first_covariance = c.f64("orientation_covariance")?;
    // The rest: 8 covariance elements, then 3 + 9 + 3 + 9 float64.
    c.take::<64>(c.align8, "orientation_covariance")?;
    c.take::<96>(c.align8, "angular_velocity")?;
    c.take::<96>(c.align8, "linear_acceleration")?;
    Ok(OrientationMsg {
        stamp_sec,
        stamp_nanosec,
        frame_id,
        orientation,
        no_orientation: first_covariance == -1.0,
    })
}

/// Encodes the header and the quaternion (x, y, z, w) of either message as XCDR1 little
/// endian; for an Imu also the covariances, angular velocity and acceleration (all zero, the
/// first orientation covariance `covariance0`). For test fixtures.
pub fn encode_orientation(msg: &OrientationMsg, imu: Option<f64>) -> Vec<u8> {
    let mut out = vec![0, 1, 0, 0];
    out.extend_from_slice(&(msg.stamp_sec as u32).to_le_bytes());
    out.extend_from_slice(&msg.stamp_nanosec.to_le_bytes());
    out.extend_from_slice(&(msg.frame_id.len() as u32 + 1).to_le_bytes());
    out.extend_from_slice(msg.frame_id.as_bytes());
    out.push(0);
    while !(out.len() - ORIGIN).is_multiple_of(8) {
        out.push(0);
    }
    let q = msg.orientation;
    for v in [q.x, q.y, q.z, q.w] {
        out.extend_from_slice(&v.to_le_bytes());
    }
    if let Some(covariance0) = imu {
        out.extend_from_slice(&covariance0.to_le_bytes());
        for _ in 0..(8 + 3 + 9 + 3 + 9) {
            out.extend_from_slice(&0f64.to_le_bytes());
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn msg() -> OrientationMsg {
        OrientationMsg {
            stamp_sec: 1_780_000_000,
            stamp_nanosec: 125_000_000,
            frame_id: "st_body".into(),
            orientation: Quaternion::new(0.5, -0.5, 0.5, 0.5),
            no_orientation: false,
        }
    }

    #[test]
    fn both_messages_round_trip() {
        let q = encode_orientation(&msg(), None);
        assert_eq!(q.len(), 4 + 24 + 32);
        assert_eq!(decode_quaternion_stamped(&q), Ok(msg()));
        assert_eq!(msg().stamp_unix_ns(), 1_780_000_000_125_000_000);
        let imu = encode_orientation(&msg(), Some(0.01));
        assert_eq!(imu.len(), 4 + 24 + 37 * 8);
        assert_eq!(decode_imu(&imu), Ok(msg()));
        let none = encode_orientation(&msg(), Some(-1.0));
        assert!(decode_imu(&none).unwrap().no_orientation);
    }

    #[test]
    fn truncation_and_bad_headers_are_named() {
        let q = encode_orientation(&msg(), None);
        match decode_quaternion_stamped(q.get(..q.len() - 1).unwrap()) {
            Err(CdrError::Truncated { field, .. }) => assert_eq!(field, "quaternion.w"),
            other => panic!("{other:?}"),
        }
        let imu = encode_orientation(&msg(), Some(0.0));
        match decode_imu(imu.get(..imu.len() - 8).unwrap()) {
            Err(CdrError::Truncated { field, .. }) => assert_eq!(field, "linear_acceleration"),
            other => panic!("{other:?}"),
        }
        let mut bad = q.clone();
        bad[8..12].copy_from_slice(&2_000_000_000u32.to_le_bytes());
        assert!(matches!(
            decode_quaternion_stamped(&bad),
            Err(CdrError::Nanosec { .. })
        ));
        let mut long = q;
        long[12..16].copy_from_slice(&u32::MAX.to_le_bytes());
        assert!(matches!(
            decode_quaternion_stamped(&long),
            Err(CdrError::StringPastEnd { .. })
        ));
    }
}
