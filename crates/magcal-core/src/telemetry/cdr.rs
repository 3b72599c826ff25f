//! The CDR encoding of the ROS 2 message `sensor_msgs/msg/MagneticField`, as MCAP `cdr`
//! channels carry it (`docs/formats.md#cdr`).
//!
//! A message is a 4-byte encapsulation header followed by the serialised fields:
//! `header.stamp.sec` (int32), `header.stamp.nanosec` (uint32), `header.frame_id` (uint32
//! length including the NUL, the bytes, the NUL), `magnetic_field` (3 × float64, **tesla**)
//! and `magnetic_field_covariance` (9 × float64, no length prefix). Alignment is counted from
//! the end of the encapsulation header. Accepted encapsulations:
//!
//! | bytes 0–1 | kind | byte order | float64 alignment |
//! |---|---|---|---|
//! | `00 00` | CDR_BE (XCDR1) | big endian | 8 |
//! | `00 01` | CDR_LE (XCDR1) | little endian | 8 |
//! | `00 06` | PLAIN_CDR2_BE | big endian | 4 |
//! | `00 07` | PLAIN_CDR2_LE | little endian | 4 |
//!
//! Any other encapsulation (parameter lists, delimited CDR2, XML) is rejected. Bytes 2–3 (the
//! options) are ignored, and so are bytes after the covariance (trailing padding). Every length
//! is checked against the message: nothing here panics on malformed input. Pure: no I/O.

/// The fields of a `sensor_msgs/msg/MagneticField` message this crate uses.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MagneticFieldMsg {
    /// `header.stamp.sec`: seconds since the Unix epoch (the ROS clock, normally UTC).
    pub stamp_sec: i32,
    /// `header.stamp.nanosec`, below 10⁹.
    pub stamp_nanosec: u32,
    /// `magnetic_field` x, y, z in the sensor frame named by `header.frame_id`, tesla.
    pub field_t: [f64; 3],
}

impl MagneticFieldMsg {
    /// The header stamp as nanoseconds since the Unix epoch (exact; cannot overflow `i64`).
    pub fn stamp_unix_ns(&self) -> i64 {
        i64::from(self.stamp_sec) * 1_000_000_000 + i64::from(self.stamp_nanosec)
    }
}

/// Why a CDR message was rejected. Byte offsets count from the start of the message data
/// (the encapsulation header is bytes 0–3).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum CdrError {
    /// The message is shorter than its 4-byte encapsulation header.
    #[error("CDR message of {len} bytes is shorter than the 4-byte encapsulation header")]
    NoEncapsulation {
        /// Message length, bytes.
        len: usize,
    },
    /// The encapsulation kind is not one this reader decodes.
    #[error(
        "unknown CDR encapsulation 0x{id:04x} (accepted: 0x0000/0x0001 CDR, 0x0006/0x0007 PLAIN_CDR2)"
    )]
    UnknownEncapsulation {
        /// Bytes 0–1 as a big-endian number.
        id: u16,
    },
    /// A field runs past the end of the message.
    #[error(
        "CDR field {field} at byte {offset} ({size} bytes) runs past the end of the {len}-byte message"
    )]
    Truncated {
        /// The field being read.
        field: &'static str,
        /// Where it starts.
        offset: usize,
        /// How many bytes it needs.
        size: usize,
        /// Message length.
        len: usize,
    },
    /// The `frame_id` string length runs past the end of the message.
    #[error(
        "CDR string header.frame_id at byte {offset}: length {length} runs past the end of the {len}-byte message"
    )]
    StringPastEnd {
        /// Where the string bytes start.
        offset: usize,
        /// The declared length (including the NUL).
        length: u32,
        /// Message length.
        len: usize,
    },
    /// The `frame_id` string does not end with a NUL byte.
    #[error("CDR string header.frame_id at byte {offset} is not NUL-terminated")]
    StringNotTerminated {
        /// Where the string bytes start.
        offset: usize,
    },
    /// `header.stamp.nanosec` is not below 10⁹.
    #[error("header.stamp.nanosec {nanosec} is not below 1000000000")]
    Nanosec {
        /// The value read.
        nanosec: u32,
    },
}

/// Byte order and alignment of one message, from its encapsulation header.
#[derive(Debug, Clone, Copy)]
pub(super) struct Cursor<'a> {
    /// The whole message.
    data: &'a [u8],
    /// Next byte to read (absolute, in `data`).
    at: usize,
    big_endian: bool,
    /// Alignment of 8-byte primitives (8 for XCDR1, 4 for XCDR2).
    pub(super) align8: usize,
}

/// Where serialised data starts: alignment is relative to this offset.
pub(super) const ORIGIN: usize = 4;

impl<'a> Cursor<'a> {
    pub(super) fn new(data: &'a [u8]) -> Result<Self, CdrError> {
        let (big_endian, align8) = match data {
            [0x00, 0x00, _, _, ..] => (true, 8),
            [0x00, 0x01, _, _, ..] => (false, 8),
            [0x00, 0x06, _, _, ..] => (true, 4),
            [0x00, 0x07, _, _, ..] => (false, 4),
            [a, b, _, _, ..] => {
                return Err(CdrError::UnknownEncapsulation {
                    id: u16::from_be_bytes([*a, *b]),
                });
            }
            _ => return Err(CdrError::NoEncapsulation { len: data.len() }),
        };
        Ok(Self {
            data,
            at: ORIGIN,
            big_endian,
            align8,
        })
    }

    /// Takes `N` bytes aligned to `align` (relative to [`ORIGIN`]).
    pub(super) fn take<const N: usize>(
        &mut self,
        align: usize,
        field: &'static str,
    ) -> Result<[u8; N], CdrError> {
        let rel = self.at - ORIGIN;
        let start = self.at + (align - rel % align) % align;
        let bytes = start
            .checked_add(N)
            .and_then(|end| self.data.get(start..end))
            .ok_or(CdrError::Truncated {
                field,
                offset: start,
                size: N,
                len: self.data.len(),
            })?;
        let mut out = [0u8; N];
        out.copy_from_slice(bytes);
        self.at = start + N;
        Ok(out)
    }

    pub(super) fn u32(&mut self, field: &'static str) -> Result<u32, CdrError> {
        let b = self.take::<4>(4, field)?;
        Ok(if self.big_endian {
            u32::from_be_bytes(b)
        } else {
            u32::from_le_bytes(b)
        })
    }

    pub(super) fn f64(&mut self, field: &'static str) -> Result<f64, CdrError> {
        let b = self.take::<8>(self.align8, field)?;
        Ok(if self.big_endian {
            f64::from_be_bytes(b)
        } else {
            f64::from_le_bytes(b)
        })
    }

    /// Skips a string (uint32 length including the NUL, then the bytes).
    fn skip_string(&mut self) -> Result<(), CdrError> {
        self.string().map(|_| ())
    }

    /// Reads the string `header.frame_id` (uint32 length including the NUL, the bytes, the
    /// NUL), without the NUL; invalid UTF-8 is replaced.
    pub(super) fn string(&mut self) -> Result<String, CdrError> {
        let length = self.u32("header.frame_id length")?;
        let offset = self.at;
        let end = usize::try_from(length)
            .ok()
            .and_then(|n| offset.checked_add(n))
            .filter(|&end| end <= self.data.len())
            .ok_or(CdrError::StringPastEnd {
                offset,
                length,
                len: self.data.len(),
            })?;
        // Length 0 (no NUL at all) is read as an empty string, as some encoders write it.
        if length > 0 && self.data.get(end - 1) != Some(&0) {
            return Err(CdrError::StringNotTerminated { offset });
        }
        self.at = end;
        let text = self
            .data
            .get(offset..end.saturating_sub(1).max(offset))
            .unwrap_or_default();
        Ok(String::from_utf8_lossy(text).into_owned())
    }

    /// Reads a ROS `std_msgs/Header`: stamp seconds, nanoseconds (checked below 10⁹) and
    /// `frame_id`.
    pub(super) fn header(&mut self) -> Result<(i32, u32, String), CdrError> {
        let stamp_sec = self.u32("header.stamp.sec")? as i32;
        let stamp_nanosec = self.u32("header.stamp.nanosec")?;
        if stamp_nanosec >= 1_000_000_000 {
            return Err(CdrError::Nanosec {
                nanosec: stamp_nanosec,
            });
        }
        let frame_id = self.string()?;
        Ok((stamp_sec, stamp_nanosec, frame_id))
    }
}

/// Decodes one `sensor_msgs/msg/MagneticField` CDR message.
pub fn decode_magnetic_field(data: &[u8]) -> Result<MagneticFieldMsg, CdrError> {
    let mut c = Cursor::new(data)?;
    let stamp_sec = c.u32("header.stamp.sec")? as i32;
    let stamp_nanosec = c.u32("header.stamp.nanosec")?;
    if stamp_nanosec >= 1_000_000_000 {
        return Err(CdrError::Nanosec {
            nanosec: stamp_nanosec,
        });
    }
    c.skip_string()?;
    let field_t = [
        c.f64("magnetic_field.x")?,
        c.f64("magnetic_field.y")?,
        c.f64("magnetic_field.z")?,
    ];
    // The covariance is not used, but a message without it is incomplete.
    c.take::<72>(c.align8, "magnetic_field_covariance")?;
    Ok(MagneticFieldMsg {
        stamp_sec,
        stamp_nanosec,
        field_t,
    })
}

/// The fields of a `sensor_msgs/msg/Temperature` message: `header` (as in MagneticField),
/// `temperature` (float64, °C) and `variance` (float64, °C²).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TemperatureMsg {
    /// `header.stamp.sec`: seconds since the Unix epoch.
    pub stamp_sec: i32,
    /// `header.stamp.nanosec`, below 10⁹.
    pub stamp_nanosec: u32,
    /// `temperature`, °C.
    pub temperature_c: f64,
    /// `variance`, °C² (0: unknown).
    pub variance: f64,
}

impl TemperatureMsg {
    /// The header stamp as nanoseconds since the Unix epoch.
    pub fn stamp_unix_ns(&self) -> i64 {
        i64::from(self.stamp_sec) * 1_000_000_000 + i64::from(self.stamp_nanosec)
    }
}

/// Decodes one `sensor_msgs/msg/Temperature` CDR message (the encapsulations of the module
/// doc).
pub fn decode_temperature(data: &[u8]) -> Result<TemperatureMsg, CdrError> {
    let mut c = Cursor::new(data)?;
    let stamp_sec = c.u32("header.stamp.sec")? as i32;
    let stamp_nanosec = c.u32("header.stamp.nanosec")?;
    if stamp_nanosec >= 1_000_000_000 {
        return Err(CdrError::Nanosec {
            nanosec: stamp_nanosec,
        });
    }
    c.skip_string()?;
    let temperature_c = c.f64("temperature")?;
    let variance = c.f64("variance")?;
    Ok(TemperatureMsg {
        stamp_sec,
        stamp_nanosec,
        temperature_c,
        variance,
    })
}

/// Encodes a `sensor_msgs/msg/Temperature` message as XCDR1 little endian (`00 01`), for test
/// fixtures.
pub fn encode_temperature(msg: &TemperatureMsg, frame_id: &str) -> Vec<u8> {
    let mut out = vec![0, 1, 0, 0];
    out.extend_from_slice(&(msg.stamp_sec as u32).to_le_bytes());
    out.extend_from_slice(&msg.stamp_nanosec.to_le_bytes());
    out.extend_from_slice(&(frame_id.len() as u32 + 1).to_le_bytes());
    out.extend_from_slice(frame_id.as_bytes());
    out.push(0);
    while !(out.len() - ORIGIN).is_multiple_of(8) {
        out.push(0);
    }
    out.extend_from_slice(&msg.temperature_c.to_le_bytes());
    out.extend_from_slice(&msg.variance.to_le_bytes());
    out
}

/// Encodes a `sensor_msgs/msg/MagneticField` message as CDR (XCDR1, `00 01` little endian
/// or `00 00` big endian). Used by tests and benchmarks to write fixtures; `field_t` is in
/// tesla, `covariance` row-major in T².
pub fn encode_magnetic_field(
    msg: &MagneticFieldMsg,
    frame_id: &str,
    covariance: &[f64; 9],
    big_endian: bool,
) -> Vec<u8> {
    let mut out = Vec::with_capacity(4 + 12 + frame_id.len() + 8 + 96);
    out.extend_from_slice(if big_endian {
        &[0, 0, 0, 0]
    } else {
        &[0, 1, 0, 0]
    });
    let u32b = |v: u32| {
        if big_endian {
            v.to_be_bytes()
        } else {
            v.to_le_bytes()
        }
    };
    let f64b = |v: f64| {
        if big_endian {
            v.to_be_bytes()
        } else {
            v.to_le_bytes()
        }
    };
    out.extend_from_slice(&u32b(msg.stamp_sec as u32));
    out.extend_from_slice(&u32b(msg.stamp_nanosec));
    out.extend_from_slice(&u32b(frame_id.len() as u32 + 1));
    out.extend_from_slice(frame_id.as_bytes());
    out.push(0);
    while !(out.len() - ORIGIN).is_multiple_of(8) {
        out.push(0);
    }
    for v in msg.field_t.iter().chain(covariance) {
        out.extend_from_slice(&f64b(*v));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn msg() -> MagneticFieldMsg {
        MagneticFieldMsg {
            stamp_sec: 1_700_000_000,
            stamp_nanosec: 5,
            field_t: [2e-5, -1e-5, 4.5e-5],
        }
    }

    #[test]
    fn temperature_round_trips_and_truncation_is_named() {
        let t = TemperatureMsg {
            stamp_sec: 1_780_000_000,
            stamp_nanosec: 250_000_000,
            temperature_c: -12.75,
            variance: 0.01,
        };
        let bytes = encode_temperature(&t, "hk");
        assert_eq!(decode_temperature(&bytes), Ok(t));
        assert_eq!(t.stamp_unix_ns(), 1_780_000_000_250_000_000);
        let cut = bytes.get(..bytes.len() - 4).unwrap();
        match decode_temperature(cut) {
            Err(CdrError::Truncated { field, .. }) => assert_eq!(field, "variance"),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn round_trip_both_byte_orders() {
        for big_endian in [false, true] {
            for frame in ["", "m", "mag_body", "abcdefghijk"] {
                let bytes = encode_magnetic_field(&msg(), frame, &[1e-18; 9], big_endian);
                assert_eq!(bytes.len(), 4 + (12 + frame.len() + 1).div_ceil(8) * 8 + 96);
                assert_eq!(decode_magnetic_field(&bytes).unwrap(), msg());
            }
        }
    }

    #[test]
    fn plain_cdr2_aligns_doubles_to_four() {
        // "magn" + NUL ends at relative offset 17: CDR2 puts x at 20, XCDR1 at 24.
        let mut bytes = vec![0x00, 0x07, 0, 0];
        bytes.extend_from_slice(&7i32.to_le_bytes());
        bytes.extend_from_slice(&9u32.to_le_bytes());
        bytes.extend_from_slice(&5u32.to_le_bytes());
        bytes.extend_from_slice(b"magn\0\0\0\0");
        for v in [1.0f64, 2.0, 3.0].iter().chain(&[0.0; 9]) {
            bytes.extend_from_slice(&v.to_le_bytes());
        }
        let m = decode_magnetic_field(&bytes).unwrap();
        assert_eq!((m.stamp_sec, m.stamp_nanosec), (7, 9));
        assert_eq!(m.field_t, [1.0, 2.0, 3.0]);
        bytes[1] = 0x01;
        assert!(matches!(
            decode_magnetic_field(&bytes),
            Err(CdrError::Truncated { offset: 52, .. })
        ));
    }

    #[test]
    fn malformed_messages_are_rejected_with_offsets() {
        let good = encode_magnetic_field(&msg(), "mag_body", &[0.0; 9], false);
        assert_eq!(
            decode_magnetic_field(&good[..3]),
            Err(CdrError::NoEncapsulation { len: 3 })
        );
        let mut bad = good.clone();
        bad[1] = 0x03;
        assert_eq!(
            decode_magnetic_field(&bad),
            Err(CdrError::UnknownEncapsulation { id: 3 })
        );
        let mut long = good.clone();
        long[12..16].copy_from_slice(&1000u32.to_le_bytes());
        assert_eq!(
            decode_magnetic_field(&long),
            Err(CdrError::StringPastEnd {
                offset: 16,
                length: 1000,
                len: 124
            })
        );
        long[12..16].copy_from_slice(&u32::MAX.to_le_bytes());
        assert!(matches!(
            decode_magnetic_field(&long),
            Err(CdrError::StringPastEnd { .. })
        ));
        let mut unterminated = good.clone();
        unterminated[24] = b'x';
        assert_eq!(
            decode_magnetic_field(&unterminated),
            Err(CdrError::StringNotTerminated { offset: 16 })
        );
        assert_eq!(
            decode_magnetic_field(&good[..123]),
            Err(CdrError::Truncated {
                field: "magnetic_field_covariance",
                offset: 52,
                size: 72,
                len: 123
            })
        );
        let mut nanos = good;
        nanos[8..12].copy_from_slice(&1_000_000_000u32.to_le_bytes());
        assert_eq!(
            decode_magnetic_field(&nanos),
            Err(CdrError::Nanosec {
                nanosec: 1_000_000_000
            })
        );
    }
}
