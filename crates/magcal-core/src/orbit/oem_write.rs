//! The CCSDS OEM writer: one single-segment OEM 2.0 in KVN form, `TIME_SYSTEM = UTC`, as
//! the reader in [`super::oem`] accepts it. The simulation's `orbit.oem`, the tests and the
//! benchmarks all write their ephemerides with it.

use std::fmt::Write as _;

use super::frames::Frame;
use super::interpolate::Method;
use crate::time::Epoch;

/// One state of an OEM data line: the instant (UTC) and the position (km) and velocity
/// (km/s) in the message's `REF_FRAME`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OemRecord {
    /// The instant, UTC.
    pub epoch: Epoch,
    /// Position, km, in the message's frame.
    pub position_km: [f64; 3],
    /// Velocity, km/s, in the message's frame.
    pub velocity_km_s: [f64; 3],
}

/// What [`write_kvn`] writes: header, one metadata block and the data lines.
#[derive(Debug, Clone, Copy)]
pub struct OemWriter<'a> {
    /// `COMMENT` lines of the header (one per entry, without the keyword).
    pub comments: &'a [&'a str],
    /// `CREATION_DATE`, UTC.
    pub creation_date: Epoch,
    /// `ORIGINATOR`.
    pub originator: &'a str,
    /// `OBJECT_NAME`.
    pub object_name: &'a str,
    /// `OBJECT_ID` (international designator, e.g. `2026-001A`).
    pub object_id: &'a str,
    /// `REF_FRAME` (written with [`Frame::name`]); `CENTER_NAME` is always `EARTH`.
    pub frame: Frame,
    /// `INTERPOLATION` and `INTERPOLATION_DEGREE` (1 for linear).
    pub interpolation: Method,
    /// The data lines, in strictly increasing time; `START_TIME` and `STOP_TIME` are the
    /// first and last epochs.
    pub states: &'a [OemRecord],
    /// Fractional-second digits of every time written (0 to 9; finer parts are dropped).
    pub time_decimals: usize,
    /// Decimal places of the positions (km).
    pub position_decimals: usize,
    /// Decimal places of the velocities (km/s).
    pub velocity_decimals: usize,
}

/// Why [`write_kvn`] refused to write a message (the reader would reject it).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum OemWriteError {
    /// No states: an OEM segment needs at least one data line.
    #[error("an OEM needs at least one state")]
    NoStates,
    /// The epoch of state `index` (0-based) is not after the previous one.
    #[error("state {index} at {epoch} is not after the previous state")]
    NotIncreasing {
        /// 0-based index of the state.
        index: usize,
        /// Its epoch.
        epoch: Epoch,
    },
    /// A coordinate of state `index` (0-based) is NaN or infinite.
    #[error("state {index} has a non-finite coordinate")]
    NotFinite {
        /// 0-based index of the state.
        index: usize,
    },
}

/// `epoch` as a CCSDS ASCII time code A without zone, `YYYY-MM-DDTHH:MM:SS[.f…]`, with
/// `decimals` fractional-second digits (truncated).
fn ccsds_time(epoch: Epoch, decimals: usize) -> String {
    let (y, mo, d, h, mi, s, ns) = epoch.to_utc_fields();
    let mut out = format!("{y:04}-{mo:02}-{d:02}T{h:02}:{mi:02}:{s:02}");
    let decimals = decimals.min(9);
    if decimals > 0 {
        let digits = format!("{ns:09}");
        out.push('.');
        out.push_str(digits.get(..decimals).unwrap_or(&digits));
    }
    out
}

/// The OEM 2.0 KVN text of `w`: `CCSDS_OEM_VERS`, the header comments, `CREATION_DATE`,
/// `ORIGINATOR`, a blank line, the metadata block (`CENTER_NAME = EARTH`, `TIME_SYSTEM =
/// UTC`), a blank line, then one line per state `epoch X Y Z X_DOT Y_DOT Z_DOT`.
pub fn write_kvn(w: &OemWriter<'_>) -> Result<String, OemWriteError> {
    let (Some(first), Some(last)) = (w.states.first(), w.states.last()) else {
        return Err(OemWriteError::NoStates);
    };
    for (index, pair) in w.states.windows(2).enumerate() {
        if let [a, b] = pair
            && b.epoch <= a.epoch
        {
            return Err(OemWriteError::NotIncreasing {
                index: index + 1,
                epoch: b.epoch,
            });
        }
    }
    if let Some(index) = w.states.iter().position(|s| {
        !s.position_km
            .iter()
            .chain(&s.velocity_km_s)
            .all(|v| v.is_finite())
    }) {
        return Err(OemWriteError::NotFinite { index });
    }
    let time = |e: Epoch| ccsds_time(e, w.time_decimals);
    let (method, degree) = match w.interpolation {
        Method::Lagrange { degree } => ("LAGRANGE", degree),
        Method::Hermite { degree } => ("HERMITE", degree),
        Method::Linear => ("LINEAR", 1),
    };
    let mut out = String::new();
    // Writing to a String cannot fail.
    let _ = writeln!(out, "CCSDS_OEM_VERS = 2.0");
    for comment in w.comments {
        let _ = writeln!(out, "COMMENT {comment}");
    }
    let _ = writeln!(out, "CREATION_DATE = {}", time(w.creation_date));
    let _ = writeln!(out, "ORIGINATOR = {}", w.originator);
    out.push('\n');
    let _ = writeln!(out, "META_START");
    let _ = writeln!(out, "OBJECT_NAME = {}", w.object_name);
    let _ = writeln!(out, "OBJECT_ID = {}", w.object_id);
    let _ = writeln!(out, "CENTER_NAME = EARTH");
    let _ = writeln!(out, "REF_FRAME = {}", w.frame.name());
    let _ = writeln!(out, "TIME_SYSTEM = UTC");
    let _ = writeln!(out, "START_TIME = {}", time(first.epoch));
    let _ = writeln!(out, "STOP_TIME = {}", time(last.epoch));
    let _ = writeln!(out, "INTERPOLATION = {method}");
    let _ = writeln!(out, "INTERPOLATION_DEGREE = {degree}");
    let _ = writeln!(out, "META_STOP");
    out.push('\n');
    let (p, v) = (w.position_decimals, w.velocity_decimals);
    for s in w.states {
        let [x, y, z] = s.position_km;
        let [vx, vy, vz] = s.velocity_km_s;
        let _ = writeln!(
            out,
            "{} {x:.p$} {y:.p$} {z:.p$} {vx:.v$} {vy:.v$} {vz:.v$}",
            time(s.epoch)
        );
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::super::Ephemeris;
    use super::super::oem;
    use super::*;
    use crate::timescale::TaiInstant;

    fn states(start: Epoch, count: i64) -> Vec<OemRecord> {
        (0..count)
            .map(|k| {
                let t = 60.0 * k as f64;
                let (s, c) = (0.001_1 * t).sin_cos();
                OemRecord {
                    epoch: start
                        .checked_add_ns(k * 60_000_000_000 + 250_000_000)
                        .unwrap(),
                    position_km: [7000.0 * c, 7000.0 * s, 12.345_678_9],
                    velocity_km_s: [-7.7 * s, 7.7 * c, -0.000_123_456_7],
                }
            })
            .collect()
    }

    fn writer(states: &[OemRecord]) -> OemWriter<'_> {
        OemWriter {
            comments: &["written by the oem_write tests", "second comment"],
            creation_date: Epoch::parse_rfc3339("2026-02-03T04:05:06.789Z").unwrap(),
            originator: "MAGCAL-TESTS",
            object_name: "ROUNDTRIP",
            object_id: "2026-123B",
            frame: Frame::Eme2000,
            interpolation: Method::Hermite { degree: 5 },
            states,
            time_decimals: 3,
            position_decimals: 6,
            velocity_decimals: 9,
        }
    }

    #[test]
    fn round_trip_through_the_reader() {
        let start = Epoch::parse_rfc3339("2026-02-03T00:00:00Z").unwrap();
        let records = states(start, 12);
        let text = write_kvn(&writer(&records)).unwrap();
        let parsed = oem::parse(&text).unwrap();
        assert_eq!(parsed.version, "2.0");
        assert_eq!(parsed.creation_date, "2026-02-03T04:05:06.789");
        assert_eq!(parsed.originator, "MAGCAL-TESTS");
        let [segment] = parsed.segments.as_slice() else {
            panic!("one segment expected, got {}", parsed.segments.len());
        };
        let m = &segment.metadata;
        assert_eq!(
            (m.object_name.as_str(), m.object_id.as_str()),
            ("ROUNDTRIP", "2026-123B")
        );
        assert_eq!(
            (m.ref_frame, m.center_name.as_str()),
            (Frame::Eme2000, "EARTH")
        );
        assert_eq!(m.method, Method::Hermite { degree: 5 });
        let tai = |e: Epoch| TaiInstant::from_utc(e).unwrap();
        assert_eq!(m.start_time, tai(records[0].epoch));
        assert_eq!(m.stop_time, tai(records[11].epoch));
        assert_eq!(segment.states.len(), records.len());
        for (got, want) in segment.states.iter().zip(&records) {
            assert_eq!(got.tai, tai(want.epoch));
            for (a, b) in got.position_km.iter().zip(&want.position_km) {
                assert!((a - b).abs() <= 5e-7, "{a} vs {b}");
            }
            for (a, b) in got.velocity_km_s.iter().zip(&want.velocity_km_s) {
                assert!((a - b).abs() <= 5e-10, "{a} vs {b}");
            }
            assert_eq!(got.acceleration_km_s2, None);
        }
        // And the ephemeris reader takes it as it is.
        let eph = Ephemeris::from_oem(&text).unwrap();
        assert_eq!(eph.object(), Some("ROUNDTRIP"));
        assert_eq!(eph.source_frames(), vec![Frame::Eme2000]);
    }

    #[test]
    fn linear_and_lagrange_and_the_time_digits() {
        let start = Epoch::parse_rfc3339("2026-02-03T00:00:00Z").unwrap();
        let records = states(start, 3);
        for (method, degree_line) in [
            (
                Method::Linear,
                "INTERPOLATION = LINEAR\nINTERPOLATION_DEGREE = 1\n",
            ),
            (
                Method::Lagrange { degree: 2 },
                "INTERPOLATION = LAGRANGE\nINTERPOLATION_DEGREE = 2\n",
            ),
        ] {
            let w = OemWriter {
                interpolation: method,
                time_decimals: 0,
                ..writer(&records)
            };
            let text = write_kvn(&w).unwrap();
            assert!(text.contains(degree_line), "{text}");
            // 0 digits: the .25 s are dropped, as documented.
            assert!(text.contains("\n2026-02-03T00:01:00 "), "{text}");
            assert_eq!(
                oem::parse(&text).unwrap().segments[0].metadata.method,
                method
            );
        }
        let nine = OemWriter {
            time_decimals: 9,
            ..writer(&records)
        };
        assert!(
            write_kvn(&nine)
                .unwrap()
                .contains("\n2026-02-03T00:01:00.250000000 ")
        );
    }

    #[test]
    fn refuses_what_the_reader_would_reject() {
        let start = Epoch::parse_rfc3339("2026-02-03T00:00:00Z").unwrap();
        assert_eq!(write_kvn(&writer(&[])), Err(OemWriteError::NoStates));
        let mut records = states(start, 4);
        records[2].epoch = records[1].epoch;
        assert_eq!(
            write_kvn(&writer(&records)),
            Err(OemWriteError::NotIncreasing {
                index: 2,
                epoch: records[1].epoch
            })
        );
        let mut records = states(start, 4);
        records[3].velocity_km_s[1] = f64::NAN;
        assert_eq!(
            write_kvn(&writer(&records)),
            Err(OemWriteError::NotFinite { index: 3 })
        );
    }
}
