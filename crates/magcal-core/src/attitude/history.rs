//! An attitude history: segments of time-tagged reference → body quaternions, interpolated by
//! SLERP between consecutive records of a segment.
//!
//! Rules (`docs/formats.md#attitude`):
//!
//! * Between two records the attitude is the SLERP of their quaternions (the shorter arc, so a
//!   record written as `−q` changes nothing), at the fraction of the TAI time elapsed; at a
//!   record it is that record.
//! * A sample instant farther than the gap limit from the nearest record is **excluded**
//!   ([`Exclusion::Gap`]): with records `t_i ≤ t ≤ t_{i+1}`, the sample is used only when
//!   `min(t − t_i, t_{i+1} − t) ≤ max_gap`, so records up to `2·max_gap` apart interpolate.
//! * A sample outside every segment's usable span, or before the first / after the last record
//!   of the segment whose span holds it, is excluded too ([`Exclusion::OutsideSpan`]): there is
//!   no extrapolation. There is no interpolation across segments (CCSDS: a new segment marks a
//!   discontinuity); at an instant where one segment's span ends and the next begins, the later
//!   segment serves it.

use super::quaternion::{Quaternion, SlerpArc};
use super::{AttitudeError, unit_quaternion};
use crate::orbit::Frame;
use crate::timescale::TaiInstant;

/// One record: an instant and the attitude there.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AttitudeRecord {
    /// The instant (TAI scale; read from the file's time system).
    pub tai: TaiInstant,
    /// The reference → body quaternion: `v_body = A(q) · v_ref` (unit, scalar first).
    pub ref_to_body: Quaternion,
    /// 1-based line (or message index for MCAP) of the record in its source.
    pub line: usize,
}

/// A run of records in one reference frame, interpolated within itself only.
#[derive(Debug, Clone, PartialEq)]
pub struct AttitudeSegment {
    /// The reference frame the quaternions map from (EME2000, GCRF, ICRF or ITRF).
    pub frame: Frame,
    /// The frame's name as written (keeps an ITRF realization such as `ITRF2014`).
    pub frame_name: String,
    /// The body frame's name as written (`SC_BODY_1`, a ROS `frame_id`, …).
    pub body_name: String,
    /// Start of the span where the segment may be used (inclusive).
    pub usable_start: TaiInstant,
    /// End of the span where the segment may be used (inclusive).
    pub usable_stop: TaiInstant,
    /// The records, instants strictly increasing.
    pub records: Vec<AttitudeRecord>,
    /// 1-based line where the segment starts in its source (an AEM's `META_START`).
    pub line: usize,
}

/// Why a sample instant gets no attitude.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Exclusion {
    /// Outside every usable span, or beyond the records of its segment (no extrapolation).
    OutsideSpan,
    /// Farther than the gap limit from the nearest record.
    Gap,
}

/// A whole attitude input: its segments in time order, usable spans not overlapping.
#[derive(Debug, Clone, PartialEq)]
pub struct AttitudeHistory {
    segments: Vec<AttitudeSegment>,
}

impl AttitudeHistory {
    /// A history from segments, checked: at least one segment; each with at least one record,
    /// instants strictly increasing, unit quaternions (renormalised), a usable span with start
    /// not after stop; and each segment's usable span starting at or after the previous one's
    /// end. Errors name the record's line, or the segment's.
    pub fn new(mut segments: Vec<AttitudeSegment>) -> Result<Self, AttitudeError> {
        if segments.is_empty() {
            return Err(AttitudeError::parse(0, None, "no attitude segment"));
        }
        let mut previous_stop: Option<(TaiInstant, usize)> = None;
        for s in &mut segments {
            if s.records.is_empty() {
                return Err(AttitudeError::parse(
                    s.line,
                    None,
                    "the segment starting here has no attitude records",
                ));
            }
            if s.usable_stop < s.usable_start {
                return Err(AttitudeError::parse(
                    s.line,
                    Some("USEABLE_STOP_TIME"),
                    "the usable span of the segment starting here ends before it starts",
                ));
            }
            let mut last: Option<&AttitudeRecord> = None;
            for r in &mut s.records {
                r.ref_to_body = unit_quaternion(r.ref_to_body)
                    .map_err(|m| AttitudeError::parse(r.line, Some("QUATERNION"), m))?;
                if let Some(p) = last
                    && r.tai <= p.tai
                {
                    return Err(AttitudeError::parse(
                        r.line,
                        Some("EPOCH"),
                        format!("the epoch is not later than the record at line {}", p.line),
                    ));
                }
                last = Some(r);
            }
            if let Some((stop, line)) = previous_stop
                && s.usable_start < stop
            {
                return Err(AttitudeError::parse(
                    s.line,
                    Some("START_TIME"),
                    format!(
                        "the segment starting here begins before the segment at line {line} ends (segments must be in time order and not overlap)"
                    ),
                ));
            }
            previous_stop = Some((s.usable_stop, s.line));
        }
        Ok(Self { segments })
    }

    /// The segments, in time order.
    pub fn segments(&self) -> &[AttitudeSegment] {
        &self.segments
    }

    /// Number of records in all segments.
    pub fn record_count(&self) -> usize {
        self.segments.iter().map(|s| s.records.len()).sum()
    }

    /// The first usable instant and the last.
    pub fn span(&self) -> (TaiInstant, TaiInstant) {
        let first = self
            .segments
            .first()
            .map_or(TaiInstant::from_tai_ns(0), |s| s.usable_start);
        let last = self.segments.last().map_or(first, |s| s.usable_stop);
        (first, last)
    }

    /// A cursor for many look-ups (fastest on instants in time order).
    pub fn cursor(&self) -> AttitudeCursor<'_> {
        AttitudeCursor {
            history: self,
            segment: 0,
            index: usize::MAX,
            arc: SlerpArc::new(Quaternion::IDENTITY, Quaternion::IDENTITY),
        }
    }

    /// The reference frame and the reference → body quaternion at `tai`, or why there is none
    /// (module docs; `max_gap_ns` is the gap limit). One look-up; for many use [`Self::cursor`].
    pub fn attitude_at(
        &self,
        tai: TaiInstant,
        max_gap_ns: i64,
    ) -> Result<(Frame, Quaternion), Exclusion> {
        self.cursor().at(tai, max_gap_ns)
    }
}

/// Look-ups in an [`AttitudeHistory`] that remember the last segment and record interval (and
/// its prepared SLERP arc), so instants in time order cost no search.
#[derive(Debug, Clone)]
pub struct AttitudeCursor<'a> {
    history: &'a AttitudeHistory,
    segment: usize,
    /// Index of the interval's first record; `usize::MAX` before the first look-up.
    index: usize,
    arc: SlerpArc,
}

impl AttitudeCursor<'_> {
    /// As [`AttitudeHistory::attitude_at`].
    #[inline]
    pub fn at(
        &mut self,
        tai: TaiInstant,
        max_gap_ns: i64,
    ) -> Result<(Frame, Quaternion), Exclusion> {
        let segments = &self.history.segments;
        let seg = match segments.get(self.segment) {
            Some(s)
                if s.usable_start <= tai
                    && tai <= s.usable_stop
                    && segments
                        .get(self.segment + 1)
                        .is_none_or(|n| tai < n.usable_start) =>
            {
                s
            }
            _ => {
                let k = segments
                    .partition_point(|s| s.usable_start <= tai)
                    .checked_sub(1)
                    .ok_or(Exclusion::OutsideSpan)?;
                let s = segments.get(k).ok_or(Exclusion::OutsideSpan)?;
                if tai > s.usable_stop {
                    return Err(Exclusion::OutsideSpan);
                }
                if k != self.segment {
                    self.segment = k;
                    self.index = usize::MAX;
                }
                s
            }
        };
        let records = &seg.records;
        let (first, last) = match (records.first(), records.last()) {
            (Some(f), Some(l)) => (f, l),
            _ => return Err(Exclusion::OutsideSpan),
        };
        if tai < first.tai || tai > last.tai {
            return Err(Exclusion::OutsideSpan);
        }
        if tai == last.tai {
            return Ok((seg.frame, last.ref_to_body));
        }
        // Now first.tai <= tai < last.tai: the interval i with r_i <= tai < r_{i+1} exists.
        let cached = match (
            records.get(self.index),
            records.get(self.index.wrapping_add(1)),
        ) {
            (Some(a), Some(b)) => a.tai <= tai && tai < b.tai,
            _ => false,
        };
        if !cached {
            let i = records.partition_point(|r| r.tai <= tai).saturating_sub(1);
            let (Some(a), Some(b)) = (records.get(i), records.get(i + 1)) else {
                return Err(Exclusion::OutsideSpan);
            };
            self.index = i;
            self.arc = SlerpArc::new(a.ref_to_body, b.ref_to_body);
        }
        let (Some(a), Some(b)) = (records.get(self.index), records.get(self.index + 1)) else {
            return Err(Exclusion::OutsideSpan);
        };
        let after = tai.tai_ns() - a.tai.tai_ns();
        let before = b.tai.tai_ns() - tai.tai_ns();
        if after.min(before) > max_gap_ns {
            return Err(Exclusion::Gap);
        }
        if after == 0 {
            return Ok((seg.frame, a.ref_to_body));
        }
        let u = after as f64 / (after + before) as f64;
        Ok((seg.frame, self.arc.at(u)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const S: i64 = 1_000_000_000;

    fn record(t_s: i64, q: Quaternion, line: usize) -> AttitudeRecord {
        AttitudeRecord {
            tai: TaiInstant::from_tai_ns(1_800_000_000 * S + t_s * S),
            ref_to_body: q,
            line,
        }
    }

    fn at(t_s: f64) -> TaiInstant {
        TaiInstant::from_tai_ns(1_800_000_000 * S + (t_s * 1e9) as i64)
    }

    fn segment(records: Vec<AttitudeRecord>, line: usize) -> AttitudeSegment {
        let start = records.first().unwrap().tai;
        let stop = records.last().unwrap().tai;
        AttitudeSegment {
            frame: Frame::Gcrf,
            frame_name: "GCRF".into(),
            body_name: "SC_BODY_1".into(),
            usable_start: start,
            usable_stop: stop,
            records,
            line,
        }
    }

    fn about_z(deg: f64) -> Quaternion {
        Quaternion::from_axis_angle([0.0, 0.0, 1.0], deg.to_radians()).unwrap()
    }

    #[test]
    fn slerp_exact_at_records_half_way_and_across_sign_flips() {
        // 0°, 90°, 180° about z at 0, 10, 20 s; the third written as −q (same attitude).
        let h = AttitudeHistory::new(vec![segment(
            vec![
                record(0, about_z(0.0), 1),
                record(10, about_z(90.0), 2),
                record(20, -about_z(180.0), 3),
            ],
            1,
        )])
        .unwrap();
        let gap = 60 * S;
        for (t, deg) in [(0.0, 0.0), (10.0, 90.0), (20.0, 180.0)] {
            let (_, q) = h.attitude_at(at(t), gap).unwrap();
            assert!(q.angle_to(about_z(deg)) < 1e-15, "at {t}: {q:?}");
        }
        let (frame, half) = h.attitude_at(at(5.0), gap).unwrap();
        assert_eq!(frame, Frame::Gcrf);
        assert!(half.angle_to(about_z(45.0)) < 1e-15);
        // Across the flip the shorter arc is 90° → 180°, not the long way round.
        let (_, q) = h.attitude_at(at(15.0), gap).unwrap();
        assert!(q.angle_to(about_z(135.0)) < 1e-14, "{q:?}");
        let (_, q) = h.attitude_at(at(12.5), gap).unwrap();
        assert!(q.angle_to(about_z(112.5)) < 1e-14);
    }

    #[test]
    fn gap_and_span_exclusions() {
        let h = AttitudeHistory::new(vec![segment(
            vec![
                record(0, about_z(0.0), 1),
                record(100, about_z(10.0), 2),
                record(101, about_z(11.0), 3),
            ],
            1,
        )])
        .unwrap();
        let gap = 5 * S;
        assert!(h.attitude_at(at(5.0), gap).is_ok());
        assert_eq!(h.attitude_at(at(5.5), gap), Err(Exclusion::Gap));
        assert_eq!(h.attitude_at(at(50.0), gap), Err(Exclusion::Gap));
        assert!(h.attitude_at(at(95.0), gap).is_ok());
        assert!(h.attitude_at(at(100.5), gap).is_ok());
        assert_eq!(h.attitude_at(at(-0.001), gap), Err(Exclusion::OutsideSpan));
        assert_eq!(h.attitude_at(at(101.001), gap), Err(Exclusion::OutsideSpan));
        // A cursor walking in order gives what single look-ups give.
        let mut c = h.cursor();
        for k in 0..=1010 {
            let t = at(f64::from(k) * 0.1);
            assert_eq!(c.at(t, gap), h.attitude_at(t, gap), "at {k}");
        }
    }

    #[test]
    fn no_interpolation_across_segments_and_the_later_serves_the_boundary() {
        let first = segment(
            vec![record(0, about_z(0.0), 2), record(10, about_z(10.0), 3)],
            1,
        );
        let mut second = segment(
            vec![record(10, about_z(50.0), 6), record(20, about_z(60.0), 7)],
            5,
        );
        second.frame = Frame::Itrf;
        let h = AttitudeHistory::new(vec![first.clone(), second.clone()]).unwrap();
        let gap = 60 * S;
        let (f, q) = h.attitude_at(at(10.0), gap).unwrap();
        assert_eq!(f, Frame::Itrf);
        assert!(q.angle_to(about_z(50.0)) < 1e-15);
        let (f, q) = h.attitude_at(at(9.0), gap).unwrap();
        assert_eq!(f, Frame::Gcrf);
        assert!(q.angle_to(about_z(9.0)) < 1e-14);
        // Overlapping spans are refused, naming the later segment's line.
        let mut early = second;
        early.usable_start = at(5.0);
        early.records.insert(0, record(5, about_z(45.0), 6));
        let e = AttitudeHistory::new(vec![first, early]).unwrap_err();
        assert_eq!(e.line(), Some(5), "{e}");
    }

    #[test]
    fn bad_records_are_refused_with_their_line() {
        let e = AttitudeHistory::new(vec![segment(
            vec![record(0, about_z(0.0), 4), record(0, about_z(1.0), 5)],
            1,
        )])
        .unwrap_err();
        assert_eq!(e.line(), Some(5));
        let e = AttitudeHistory::new(vec![segment(
            vec![record(0, Quaternion::new(1.0, 0.1, 0.0, 0.0), 4)],
            1,
        )])
        .unwrap_err();
        assert_eq!(e.line(), Some(4));
        assert!(e.to_string().contains("norm"), "{e}");
    }
}
