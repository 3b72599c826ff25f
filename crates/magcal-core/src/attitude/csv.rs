//! The attitude CSV: `time,qw,qx,qy,qz`, one record a line.
//!
//! * `time`: RFC 3339 UTC (`Z` or an offset), strictly increasing.
//! * `qw,qx,qy,qz`: the reference → body quaternion, **scalar first**, in the convention of
//!   [`super::quaternion`]: `v_body = A(q) · v_ref`, i.e. the attitude of the body frame
//!   relative to the reference frame (what an AEM with `REF_FRAME_A` = the reference,
//!   `REF_FRAME_B` = the body and `ATTITUDE_DIR = A2B` holds). Unit norm within
//!   [`super::UNIT_NORM_TOLERANCE`] (then normalised).
//! * The reference frame is not in the file and never guessed: the caller names it (EME2000,
//!   GCRF, ICRF or ITRF). Other columns are ignored.
//!
//! The records make one segment whose usable span is the first to the last record. Errors
//! carry the line and the column ([`crate::tabular`]).

use super::history::{AttitudeHistory, AttitudeRecord, AttitudeSegment};
use super::quaternion::Quaternion;
use super::{AttitudeError, unit_quaternion};
use crate::orbit::Frame;
use crate::tabular::{CsvError, Table};
use crate::timescale::TaiInstant;

/// The columns the reader needs, in the order a writer should put them.
pub const COLUMNS: [&str; 5] = ["time", "qw", "qx", "qy", "qz"];

/// The body frame name given to CSV segments (the file does not name it).
pub const BODY_NAME: &str = "body";

/// Reads an attitude CSV whose quaternions map from `frame` (see the module docs).
pub fn parse(text: &str, frame: Frame) -> Result<AttitudeHistory, AttitudeError> {
    if frame == Frame::Teme {
        return Err(AttitudeError::Option(
            "an attitude frame must be EME2000, GCRF, ICRF or ITRF, not TEME".into(),
        ));
    }
    let table = Table::parse(text)?;
    let h = table.header();
    let [time, qw, qx, qy, qz] = [
        h.require(COLUMNS[0])?,
        h.require(COLUMNS[1])?,
        h.require(COLUMNS[2])?,
        h.require(COLUMNS[3])?,
        h.require(COLUMNS[4])?,
    ];
    let mut records: Vec<AttitudeRecord> = Vec::with_capacity(table.len());
    for record in table.records() {
        let r = record?;
        let epoch = r.epoch(time)?;
        let tai = TaiInstant::from_utc(epoch)
            .map_err(|e| CsvError::at_cell(r.line(), "time", e.to_string()))?;
        let q = Quaternion::new(r.finite(qw)?, r.finite(qx)?, r.finite(qy)?, r.finite(qz)?);
        let q = unit_quaternion(q).map_err(|m| CsvError::at_cell(r.line(), "qw", m))?;
        if let Some(prev) = records.last()
            && tai <= prev.tai
        {
            return Err(CsvError::at_cell(
                r.line(),
                "time",
                format!("not later than the record at line {}", prev.line),
            )
            .into());
        }
        records.push(AttitudeRecord {
            tai,
            ref_to_body: q,
            line: r.line(),
        });
    }
    let (Some(first), Some(last)) = (records.first(), records.last()) else {
        return Err(CsvError::at_line(1, "the attitude CSV has no records").into());
    };
    let (usable_start, usable_stop) = (first.tai, last.tai);
    AttitudeHistory::new(vec![AttitudeSegment {
        frame,
        frame_name: frame.name().to_string(),
        body_name: BODY_NAME.to_string(),
        usable_start,
        usable_stop,
        records,
        line: 1,
    }])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::time::Epoch;

    #[test]
    fn reads_records_in_the_named_frame() {
        let text = "time,qw,qx,qy,qz,quality\n\
                    2026-06-01T00:00:00Z,1,0,0,0,ok\n\
                    # a comment line\n\
                    2026-06-01T00:00:01.5Z,0.70710678,0,0,0.70710678,ok\n";
        let h = parse(text, Frame::Eme2000).unwrap();
        let s = &h.segments()[0];
        assert_eq!(s.frame, Frame::Eme2000);
        assert_eq!(s.records.len(), 2);
        assert_eq!(s.records[1].line, 4);
        let t =
            TaiInstant::from_utc(Epoch::parse_rfc3339("2026-06-01T00:00:01.5Z").unwrap()).unwrap();
        assert_eq!((s.records[1].tai, s.usable_stop), (t, t));
        let q = s.records[1].ref_to_body;
        assert!((q.norm() - 1.0).abs() < 1e-15);
        assert!(
            q.angle_to(Quaternion::from_axis_angle([0.0, 0.0, 1.0], 90f64.to_radians()).unwrap())
                < 1e-8
        );
    }

    #[test]
    fn bad_input_names_line_and_column() {
        let cases = [
            ("time,qw,qx,qy\n2026-06-01T00:00:00Z,1,0,0\n", 1, Some("qz")),
            (
                "time,qw,qx,qy,qz\n2026-06-01T00:00:00Z,1,0,0,0\n2026-06-01T00:00:00Z,1,0,0,0\n",
                3,
                Some("time"),
            ),
            (
                "time,qw,qx,qy,qz\n2026-06-01T00:00:00Z,1,0,0,0\n2026-06-01T00:00:01Z,2,0,0,0\n",
                3,
                Some("qw"),
            ),
            (
                "time,qw,qx,qy,qz\n2026-06-01T00:00:00Z,1,0,nan,0\n",
                2,
                Some("qy"),
            ),
            ("time,qw,qx,qy,qz\nyesterday,1,0,0,0\n", 2, Some("time")),
            ("time,qw,qx,qy,qz\n", 1, None),
        ];
        for (text, line, column) in cases {
            match parse(text, Frame::Gcrf) {
                Err(AttitudeError::Csv(e)) => {
                    assert_eq!((e.line, e.column.as_deref()), (line, column), "{text}: {e}");
                }
                other => panic!("{text}: {other:?}"),
            }
        }
        assert!(matches!(
            parse(
                "time,qw,qx,qy,qz\n2026-06-01T00:00:00Z,1,0,0,0\n",
                Frame::Teme
            ),
            Err(AttitudeError::Option(_))
        ));
    }
}
