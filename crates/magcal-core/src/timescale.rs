//! Atomic time scales (TAI, TT, GPS) and their relation to UTC through the leap-second table.
//!
//! magcal stores instants as UTC [`Epoch`]s (`docs/architecture.md#conventions`), but ephemerides may be written in
//! TAI, TT or GPS time, and elapsed times (interpolation abscissae, propagation intervals) must
//! be counted in SI seconds, which UTC labels do not do across a leap second. This module
//! provides [`TaiInstant`], an instant on the TAI scale, and the conversions between a calendar
//! reading in any supported [`TimeScale`] and UTC.
//!
//! The leap-second table covers 1972-01-01 (TAI − UTC = 10 s) to the last announced leap
//! second, 2017-01-01 (37 s). Before 1972 UTC had fractional, drifting offsets that this table
//! does not model: such instants are an error, never a guess. A leap second announced after
//! this table was written must be added to [`LEAP_SECONDS`].
//!
//! Pure: no I/O.

#![warn(clippy::string_slice, clippy::indexing_slicing)]

use crate::time::{Epoch, NANOS_PER_SECOND, SECONDS_PER_DAY};

/// TT − TAI, exactly 32.184 s, in nanoseconds.
pub const TT_MINUS_TAI_NS: i64 = 32_184_000_000;
/// TAI − GPS time, exactly 19 s, in nanoseconds.
pub const TAI_MINUS_GPS_NS: i64 = 19 * NANOS_PER_SECOND;

/// The leap-second table: (UTC date from which the offset applies, TAI − UTC in seconds).
///
/// Source: IERS Bulletin C (the table in `Leap_Second.dat`); 28 entries, 1972-01-01 to
/// 2017-01-01.
pub const LEAP_SECONDS: [((i64, u32, u32), i64); 28] = [
    ((1972, 1, 1), 10),
    ((1972, 7, 1), 11),
    ((1973, 1, 1), 12),
    ((1974, 1, 1), 13),
    ((1975, 1, 1), 14),
    ((1976, 1, 1), 15),
    ((1977, 1, 1), 16),
    ((1978, 1, 1), 17),
    ((1979, 1, 1), 18),
    ((1980, 1, 1), 19),
    ((1981, 7, 1), 20),
    ((1982, 7, 1), 21),
    ((1983, 7, 1), 22),
    ((1985, 7, 1), 23),
    ((1988, 1, 1), 24),
    ((1990, 1, 1), 25),
    ((1991, 1, 1), 26),
    ((1992, 7, 1), 27),
    ((1993, 7, 1), 28),
    ((1994, 7, 1), 29),
    ((1996, 1, 1), 30),
    ((1997, 7, 1), 31),
    ((1999, 1, 1), 32),
    ((2006, 1, 1), 33),
    ((2009, 1, 1), 34),
    ((2012, 7, 1), 35),
    ((2015, 7, 1), 36),
    ((2017, 1, 1), 37),
];

/// A time scale in which an ephemeris may state its epochs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum TimeScale {
    /// Coordinated Universal Time (leap seconds inserted).
    Utc,
    /// International Atomic Time.
    Tai,
    /// Terrestrial Time, TAI + 32.184 s.
    Tt,
    /// GPS time, TAI − 19 s.
    Gps,
}

impl TimeScale {
    /// The scale named `name` as written in a CCSDS `TIME_SYSTEM` (case-insensitive).
    pub fn from_name(name: &str) -> Option<Self> {
        match name.trim().to_ascii_uppercase().as_str() {
            "UTC" => Some(Self::Utc),
            "TAI" => Some(Self::Tai),
            "TT" => Some(Self::Tt),
            "GPS" => Some(Self::Gps),
            _ => None,
        }
    }

    /// The CCSDS name of the scale (`"UTC"`, `"TAI"`, `"TT"`, `"GPS"`).
    pub fn name(self) -> &'static str {
        match self {
            Self::Utc => "UTC",
            Self::Tai => "TAI",
            Self::Tt => "TT",
            Self::Gps => "GPS",
        }
    }
}

/// Why an instant cannot be moved between time scales.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum TimeScaleError {
    /// The instant is before 1972-01-01 UTC, where TAI − UTC was not a whole number of seconds.
    #[error(
        "{instant} is before 1972-01-01T00:00:00Z: the leap-second table (TAI - UTC) starts there"
    )]
    BeforeLeapSecondTable {
        /// The instant, as a UTC-labelled reading.
        instant: Epoch,
    },
    /// The conversion overflows the range of an `i64` nanosecond count.
    #[error("{instant} cannot be converted between time scales: out of range")]
    OutOfRange {
        /// The instant, as a UTC-labelled reading.
        instant: Epoch,
    },
}

/// Days since 1970-01-01 of a Gregorian date, usable in constants (same algorithm as
/// [`crate::time::days_from_civil`], which the tests compare it with).
const fn const_days_from_civil(year: i64, month: u32, day: u32) -> i64 {
    let y = if month <= 2 { year - 1 } else { year };
    let era = y.div_euclid(400);
    let yoe = y - era * 400;
    let m = month as i64;
    let doy = (153 * (if m > 2 { m - 3 } else { m + 9 }) + 2) / 5 + day as i64 - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    era * 146_097 + doe - 719_468
}

/// The UTC instant from which each leap-second offset applies, as Unix nanoseconds.
// Evaluated at compile time with `i < 28`, the length of both arrays: an index out of bounds
// would be a build error, never a run-time panic.
#[allow(clippy::indexing_slicing)]
const LEAP_STARTS_NS: [i64; 28] = {
    let mut out = [0i64; 28];
    let mut i = 0;
    while i < 28 {
        let ((y, m, d), _) = LEAP_SECONDS[i];
        out[i] = const_days_from_civil(y, m, d) * SECONDS_PER_DAY * NANOS_PER_SECOND;
        i += 1;
    }
    out
};

/// TAI − UTC in whole seconds at the UTC instant `utc`.
///
/// During a leap second (which a UTC [`Epoch`] cannot name) the offset after it applies.
pub fn tai_minus_utc_s(utc: Epoch) -> Result<i64, TimeScaleError> {
    let ns = utc.unix_ns();
    // Most instants are after the last leap second: check it first.
    if ns >= LEAP_STARTS_NS[27] {
        return Ok(LEAP_SECONDS[27].1);
    }
    let count = LEAP_STARTS_NS.partition_point(|&start| start <= ns);
    match count.checked_sub(1).and_then(|i| LEAP_SECONDS.get(i)) {
        Some(&(_, offset)) => Ok(offset),
        None => Err(TimeScaleError::BeforeLeapSecondTable { instant: utc }),
    }
}

/// An instant on the TAI scale: nanoseconds of TAI since 1970-01-01T00:00:00 TAI.
///
/// Differences of `TaiInstant`s are true elapsed SI time, leap seconds included.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct TaiInstant {
    ns: i64,
}

impl TaiInstant {
    /// The instant whose TAI calendar reading is `ns` nanoseconds after 1970-01-01T00:00:00.
    pub const fn from_tai_ns(ns: i64) -> Self {
        Self { ns }
    }

    /// Nanoseconds of TAI since 1970-01-01T00:00:00 TAI.
    pub const fn tai_ns(self) -> i64 {
        self.ns
    }

    /// The TAI instant of the UTC instant `utc`.
    pub fn from_utc(utc: Epoch) -> Result<Self, TimeScaleError> {
        let offset = tai_minus_utc_s(utc)?;
        utc.unix_ns()
            .checked_add(offset * NANOS_PER_SECOND)
            .map(Self::from_tai_ns)
            .ok_or(TimeScaleError::OutOfRange { instant: utc })
    }

    /// The instant of a calendar reading in `scale`.
    ///
    /// `reading` holds the calendar fields as written (for example an OEM epoch parsed with
    /// [`Epoch::parse_ccsds`]); only for [`TimeScale::Utc`] is it a UTC instant.
    pub fn from_reading(scale: TimeScale, reading: Epoch) -> Result<Self, TimeScaleError> {
        let ns = reading.unix_ns();
        let shifted = match scale {
            TimeScale::Utc => return Self::from_utc(reading),
            TimeScale::Tai => Some(ns),
            TimeScale::Tt => ns.checked_sub(TT_MINUS_TAI_NS),
            TimeScale::Gps => ns.checked_add(TAI_MINUS_GPS_NS),
        };
        let tai = shifted
            .map(Self::from_tai_ns)
            .ok_or(TimeScaleError::OutOfRange { instant: reading })?;
        // Readings before 1972 cannot be related to UTC; reject them here so every
        // `TaiInstant` built from a reading converts back.
        tai.to_utc().map(|_| tai).map_err(|e| match e {
            TimeScaleError::BeforeLeapSecondTable { .. } => {
                TimeScaleError::BeforeLeapSecondTable { instant: reading }
            }
            other => other,
        })
    }

    /// The UTC instant of this TAI instant.
    ///
    /// An instant inside a leap second maps to the first instant after it (Unix time has no
    /// name for `23:59:60`), so two TAI instants one second apart can share a UTC label there.
    pub fn to_utc(self) -> Result<Epoch, TimeScaleError> {
        // The offset in force is the last one whose start, expressed in TAI, is not after us.
        let in_force = LEAP_STARTS_NS
            .iter()
            .zip(LEAP_SECONDS.iter().map(|&(_, offset)| offset))
            .take_while(|&(&start, offset)| start + offset * NANOS_PER_SECOND <= self.ns)
            .enumerate()
            .last();
        let Some((i, (_, offset))) = in_force else {
            return Err(TimeScaleError::BeforeLeapSecondTable {
                instant: Epoch::from_unix_ns(self.ns),
            });
        };
        let utc_ns = self.ns - offset * NANOS_PER_SECOND;
        // Inside an inserted second the subtraction lands before the next table start; those
        // readings belong to the leap second itself and are clamped to its end.
        let next_start = LEAP_STARTS_NS.get(i + 1).copied().unwrap_or(i64::MAX);
        Ok(Epoch::from_unix_ns(utc_ns.min(next_start)))
    }

    /// The calendar reading of this instant in `scale`, as an [`Epoch`]-shaped value (only for
    /// [`TimeScale::Utc`] is it a UTC instant).
    pub fn to_reading(self, scale: TimeScale) -> Result<Epoch, TimeScaleError> {
        let instant = Epoch::from_unix_ns(self.ns);
        let ns = match scale {
            TimeScale::Utc => return self.to_utc(),
            TimeScale::Tai => Some(self.ns),
            TimeScale::Tt => self.ns.checked_add(TT_MINUS_TAI_NS),
            TimeScale::Gps => self.ns.checked_sub(TAI_MINUS_GPS_NS),
        };
        ns.map(Epoch::from_unix_ns)
            .ok_or(TimeScaleError::OutOfRange { instant })
    }

    /// SI seconds from `earlier` to `self` (negative when `self` is earlier).
    pub fn seconds_since(self, earlier: TaiInstant) -> f64 {
        // i64 arithmetic (an i128 → f64 conversion is a slow library call); instants 292
        // years apart saturate, far beyond any ephemeris.
        self.ns.saturating_sub(earlier.ns) as f64 * 1e-9
    }

    /// Modified Julian Date of this instant on the TAI scale.
    pub fn mjd_tai(self) -> f64 {
        mjd_of_ns(self.ns)
    }

    /// Modified Julian Date of this instant on the TT scale.
    pub fn mjd_tt(self) -> f64 {
        mjd_of_ns(self.ns.saturating_add(TT_MINUS_TAI_NS))
    }
}

/// MJD 40587 is 1970-01-01.
const MJD_OF_UNIX_EPOCH: f64 = 40_587.0;

/// The Modified Julian Date of a calendar reading held as nanoseconds since 1970-01-01T00:00:00
/// of its own scale. Whole days and the fraction are converted separately to keep precision.
pub fn mjd_of_ns(ns: i64) -> f64 {
    let day_ns = SECONDS_PER_DAY * NANOS_PER_SECOND;
    let days = ns.div_euclid(day_ns);
    let rest = ns.rem_euclid(day_ns);
    days as f64 + MJD_OF_UNIX_EPOCH + rest as f64 / day_ns as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    fn utc(text: &str) -> Epoch {
        Epoch::parse_rfc3339(text).unwrap()
    }

    #[test]
    fn offsets_at_and_around_leap_seconds() {
        assert_eq!(tai_minus_utc_s(utc("1972-01-01T00:00:00Z")), Ok(10));
        assert_eq!(tai_minus_utc_s(utc("2016-12-31T23:59:59.999Z")), Ok(36));
        assert_eq!(tai_minus_utc_s(utc("2017-01-01T00:00:00Z")), Ok(37));
        assert_eq!(tai_minus_utc_s(utc("2026-06-01T00:00:00Z")), Ok(37));
        assert!(matches!(
            tai_minus_utc_s(utc("1971-12-31T23:59:59Z")),
            Err(TimeScaleError::BeforeLeapSecondTable { .. })
        ));
    }

    #[test]
    fn elapsed_time_across_a_leap_second_counts_it() {
        let before = TaiInstant::from_utc(utc("2016-12-31T23:59:59Z")).unwrap();
        let after = TaiInstant::from_utc(utc("2017-01-01T00:00:00Z")).unwrap();
        assert_eq!(after.seconds_since(before), 2.0);
        // Inside the leap second, TAI readings map to the first UTC instant after it.
        let inside = TaiInstant::from_tai_ns(before.tai_ns() + NANOS_PER_SECOND + 500_000_000);
        assert_eq!(inside.to_utc().unwrap(), utc("2017-01-01T00:00:00Z"));
    }

    #[test]
    fn readings_in_each_scale_round_trip() {
        let reading = Epoch::parse_ccsds("2026-01-01T00:00:37.000").unwrap();
        let tai = TaiInstant::from_reading(TimeScale::Tai, reading).unwrap();
        assert_eq!(tai.to_utc().unwrap(), utc("2026-01-01T00:00:00Z"));
        let tt = TaiInstant::from_reading(TimeScale::Tt, reading).unwrap();
        assert_eq!(tt.to_utc().unwrap(), utc("2025-12-31T23:59:27.816Z"));
        let gps = TaiInstant::from_reading(TimeScale::Gps, reading).unwrap();
        assert_eq!(gps.to_utc().unwrap(), utc("2026-01-01T00:00:19Z"));
        for scale in [
            TimeScale::Utc,
            TimeScale::Tai,
            TimeScale::Tt,
            TimeScale::Gps,
        ] {
            let t = TaiInstant::from_reading(scale, reading).unwrap();
            assert_eq!(t.to_reading(scale).unwrap(), reading, "{scale:?}");
            assert_eq!(TimeScale::from_name(scale.name()), Some(scale));
        }
        let early = Epoch::parse_ccsds("1971-06-01T00:00:00").unwrap();
        assert!(TaiInstant::from_reading(TimeScale::Tai, early).is_err());
    }

    #[test]
    fn table_starts_are_the_calendar_dates() {
        for (i, ((y, m, d), _)) in LEAP_SECONDS.iter().enumerate() {
            let want =
                crate::time::days_from_civil(*y, *m, *d) * SECONDS_PER_DAY * NANOS_PER_SECOND;
            assert_eq!(LEAP_STARTS_NS[i], want);
        }
        assert!(LEAP_STARTS_NS.windows(2).all(|w| w[0] < w[1]));
    }

    #[test]
    fn mjd_of_known_dates() {
        assert_eq!(mjd_of_ns(0), 40_587.0);
        let j2000_tt = Epoch::parse_ccsds("2000-01-01T12:00:00").unwrap();
        assert_eq!(mjd_of_ns(j2000_tt.unix_ns()), 51_544.5);
    }
}
