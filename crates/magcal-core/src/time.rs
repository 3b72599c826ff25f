//! Instants and their text forms.
//!
//! An [`Epoch`] is an instant in UTC stored as `i64` nanoseconds since 1970-01-01T00:00:00Z,
//! leap seconds not counted (the Unix and MCAP convention; `docs/architecture.md#conventions`). Interfaces read and
//! write RFC 3339 UTC strings. The IGRF decimal year (`docs/architecture.md#igrf-time`) is derived here too,
//! because it is a property of the UTC calendar, not of the field model.
//!
//! Pure: no I/O, no clock. The current time is the caller's business.

#![warn(clippy::string_slice, clippy::indexing_slicing)]

use std::fmt;

/// Nanoseconds per second.
pub const NANOS_PER_SECOND: i64 = 1_000_000_000;
/// Seconds per day (UTC days as counted by Unix time: 86 400 s each).
pub const SECONDS_PER_DAY: i64 = 86_400;

/// An instant in UTC: nanoseconds since 1970-01-01T00:00:00Z, leap seconds not counted.
///
/// Range: about 1677 to 2262 (the range of `i64` nanoseconds).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Epoch {
    unix_ns: i64,
}

/// Why a time string or value was rejected.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum TimeError {
    /// The text is not of the expected form.
    #[error("malformed time {text:?}: {reason}")]
    Malformed {
        /// The offending text.
        text: String,
        /// What is wrong with it.
        reason: &'static str,
    },
    /// The instant is outside the range an `Epoch` can hold.
    #[error("time {text:?} is outside the supported range (years 1678 to 2261)")]
    OutOfRange {
        /// The offending text.
        text: String,
    },
}

impl Epoch {
    /// The instant `unix_ns` nanoseconds after 1970-01-01T00:00:00Z (UTC, no leap seconds).
    pub const fn from_unix_ns(unix_ns: i64) -> Self {
        Self { unix_ns }
    }

    /// Nanoseconds since 1970-01-01T00:00:00Z (UTC, no leap seconds).
    pub const fn unix_ns(self) -> i64 {
        self.unix_ns
    }

    /// Seconds since 1970-01-01T00:00:00Z as `f64` (UTC, no leap seconds).
    pub fn unix_seconds(self) -> f64 {
        let secs = self.unix_ns.div_euclid(NANOS_PER_SECOND);
        let nanos = self.unix_ns.rem_euclid(NANOS_PER_SECOND);
        secs as f64 + nanos as f64 * 1e-9
    }

    /// The instant of a UTC calendar date and time of day. `second` may carry a fraction.
    ///
    /// Fields are validated (month 1..=12, day within the month, hour < 24, minute < 60,
    /// 0 <= second < 60); a leap second (`:60`) is rejected because Unix time cannot name it.
    pub fn from_utc(
        year: i64,
        month: u32,
        day: u32,
        hour: u32,
        minute: u32,
        second: f64,
    ) -> Result<Self, TimeError> {
        let text = || format!("{year:04}-{month:02}-{day:02}T{hour:02}:{minute:02}:{second}");
        if !(1..=12).contains(&month) || day == 0 || day > days_in_month(year, month) {
            return Err(TimeError::Malformed {
                text: text(),
                reason: "no such calendar date",
            });
        }
        if hour > 23 || minute > 59 || !(0.0..60.0).contains(&second) {
            return Err(TimeError::Malformed {
                text: text(),
                reason: "no such time of day",
            });
        }
        let whole = second.floor();
        let nanos = ((second - whole) * 1e9).round() as i64;
        let secs = days_from_civil(year, month, day) * SECONDS_PER_DAY
            + i64::from(hour) * 3600
            + i64::from(minute) * 60
            + whole as i64;
        secs.checked_mul(NANOS_PER_SECOND)
            .and_then(|ns| ns.checked_add(nanos))
            .map(Self::from_unix_ns)
            .ok_or(TimeError::OutOfRange { text: text() })
    }

    /// Parses an RFC 3339 instant: `YYYY-MM-DDTHH:MM:SS[.f...](Z|±HH:MM)`.
    ///
    /// `t` or a space may separate date and time; `z` is accepted for `Z`. Up to nine fractional
    /// digits are exact; further digits are truncated. An offset is applied, so the result is UTC.
    pub fn parse_rfc3339(text: &str) -> Result<Self, TimeError> {
        let bad = |reason| TimeError::Malformed {
            text: text.to_string(),
            reason,
        };
        let s = text.trim();
        let (body, offset_seconds) = split_offset(s)
            .ok_or_else(|| bad("expected a UTC offset: Z or ±HH:MM (e.g. 2026-06-01T03:00:00Z)"))?;
        let civil = parse_civil(body).map_err(bad)?;
        let epoch = civil
            .to_epoch()
            .map_err(|_| TimeError::OutOfRange { text: text.into() })?;
        epoch
            .unix_ns
            .checked_sub(offset_seconds * NANOS_PER_SECOND)
            .map(Self::from_unix_ns)
            .ok_or(TimeError::OutOfRange { text: text.into() })
    }

    /// The fast path of [`Self::parse_rfc3339`] for the layout telemetry uses,
    /// `YYYY-MM-DDTHH:MM:SS[.f]Z` with 1 to 9 fractional digits, given as ASCII bytes with no
    /// surrounding whitespace. `None` for any other text, for an invalid date or time, or out
    /// of range: the general parser then decides (and names the problem). Whenever it returns
    /// an instant, it is the one [`Self::parse_rfc3339`] returns.
    pub fn parse_rfc3339_fixed(text: &[u8]) -> Option<Self> {
        let (&[y0, y1, y2, y3, b'-', m0, m1, b'-', d0, d1], rest) = text.split_first_chunk()?
        else {
            return None;
        };
        let digits = |a, b| two_digits(a, b).and_then(|v| u32::try_from(v).ok());
        let year = two_digits(y0, y1)? * 100 + two_digits(y2, y3)?;
        let (month, day) = (digits(m0, m1)?, digits(d0, d1)?);
        let time = FixedTime::parse(rest)?;
        let civil = Civil {
            year,
            month,
            day,
            hour: time.hour,
            minute: time.minute,
            second: time.second,
            nanos: time.nanos,
        };
        civil.check().ok()?;
        civil.to_epoch().ok()
    }

    /// [`Self::parse_rfc3339_fixed`] for a run of instants, most of them on the day of the one
    /// before: when `text` has the date of the last instant read through `day`, only its time
    /// of day is read (and checked); otherwise the whole text, and `day` then remembers its
    /// date. The instant is always the one [`Self::parse_rfc3339_fixed`] returns.
    pub fn parse_rfc3339_fixed_on(text: &[u8], day: &mut LastDay) -> Option<Self> {
        if let (Some(midnight_s), Some((date, rest))) = (day.midnight_s, text.split_first_chunk())
            && *date == day.date
        {
            let time = FixedTime::parse(rest)?;
            let of_day =
                i64::from(time.hour) * 3600 + i64::from(time.minute) * 60 + i64::from(time.second);
            return (midnight_s + of_day)
                .checked_mul(NANOS_PER_SECOND)
                .and_then(|ns| ns.checked_add(time.nanos))
                .map(Self::from_unix_ns);
        }
        let epoch = Self::parse_rfc3339_fixed(text)?;
        let (date, _) = text.split_first_chunk()?;
        day.date = *date;
        let seconds = epoch.unix_ns.div_euclid(NANOS_PER_SECOND);
        day.midnight_s = Some(seconds.div_euclid(SECONDS_PER_DAY) * SECONDS_PER_DAY);
        Some(epoch)
    }

    /// Parses a calendar date-time without a zone designator, `YYYY-MM-DDTHH:MM:SS[.f...]`, or
    /// the day-of-year form `YYYY-DDDTHH:MM:SS[.f...]` (CCSDS ASCII time code A and B), with
    /// an optional trailing `Z`. The caller states the time scale; the value is read as given.
    pub fn parse_ccsds(text: &str) -> Result<Self, TimeError> {
        let bad = |reason| TimeError::Malformed {
            text: text.to_string(),
            reason,
        };
        let s = text.trim();
        let s = s.strip_suffix(['Z', 'z']).unwrap_or(s);
        let civil = parse_civil(s).map_err(bad)?;
        civil
            .to_epoch()
            .map_err(|_| TimeError::OutOfRange { text: text.into() })
    }

    /// The RFC 3339 form in UTC with a `Z` suffix; fractional seconds only when non-zero
    /// (3, 6 or 9 digits, as few as represent the value exactly).
    pub fn to_rfc3339(self) -> String {
        self.to_string()
    }

    /// The UTC calendar fields: (year, month, day, hour, minute, second, nanosecond).
    pub fn to_utc_fields(self) -> (i64, u32, u32, u32, u32, u32, u32) {
        let secs = self.unix_ns.div_euclid(NANOS_PER_SECOND);
        let nanos = self.unix_ns.rem_euclid(NANOS_PER_SECOND) as u32;
        let days = secs.div_euclid(SECONDS_PER_DAY);
        let tod = secs.rem_euclid(SECONDS_PER_DAY);
        let (y, m, d) = civil_from_days(days);
        let (h, mi, s) = (
            (tod / 3600) as u32,
            ((tod % 3600) / 60) as u32,
            (tod % 60) as u32,
        );
        (y, m, d, h, mi, s, nanos)
    }

    /// The IGRF decimal year: `year + (t − Jan 1 00:00 UTC) / (365 or 366 days)`, leap seconds
    /// ignored (`docs/architecture.md#igrf-time`).
    pub fn decimal_year(self) -> f64 {
        let (year, ..) = self.to_utc_fields();
        let start = days_from_civil(year, 1, 1) * SECONDS_PER_DAY * NANOS_PER_SECOND;
        let length_days = if is_leap_year(year) { 366 } else { 365 };
        let into_ns = (self.unix_ns - start) as f64;
        year as f64 + into_ns / (length_days as f64 * SECONDS_PER_DAY as f64 * 1e9)
    }

    /// This instant shifted by `ns` nanoseconds, or `None` on overflow.
    pub fn checked_add_ns(self, ns: i64) -> Option<Self> {
        self.unix_ns.checked_add(ns).map(Self::from_unix_ns)
    }

    /// Seconds from `earlier` to `self` (negative when `self` is earlier).
    pub fn seconds_since(self, earlier: Epoch) -> f64 {
        (self.unix_ns as i128 - earlier.unix_ns as i128) as f64 * 1e-9
    }
}

impl fmt::Display for Epoch {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let (y, mo, d, h, mi, s, ns) = self.to_utc_fields();
        write!(f, "{y:04}-{mo:02}-{d:02}T{h:02}:{mi:02}:{s:02}")?;
        if ns != 0 {
            if ns % 1_000_000 == 0 {
                write!(f, ".{:03}", ns / 1_000_000)?;
            } else if ns % 1_000 == 0 {
                write!(f, ".{:06}", ns / 1_000)?;
            } else {
                write!(f, ".{ns:09}")?;
            }
        }
        f.write_str("Z")
    }
}

/// Serialised as its RFC 3339 text (`2026-06-01T00:00:00Z`, UTC, only the fractional digits
/// needed), as every document of the service writes instants.
impl serde::Serialize for Epoch {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

/// Read from RFC 3339 text; a malformed instant is an error naming what is wrong.
impl<'de> serde::Deserialize<'de> for Epoch {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let text = <std::borrow::Cow<'de, str>>::deserialize(d)?;
        Epoch::parse_rfc3339(&text).map_err(serde::de::Error::custom)
    }
}

/// The day of the last instant [`Epoch::parse_rfc3339_fixed_on`] read: its `YYYY-MM-DD`
/// text and its midnight (Unix seconds); nothing before the first.
#[derive(Debug, Clone, Copy, Default)]
pub struct LastDay {
    date: [u8; 10],
    midnight_s: Option<i64>,
}

/// The `THH:MM:SS[.f]Z` end of the fixed layout (1 to 9 fractional digits), a UTC time of
/// day (hours below 24, minutes and seconds below 60, as [`Civil`] checks them).
struct FixedTime {
    hour: u32,
    minute: u32,
    second: u32,
    nanos: i64,
}

impl FixedTime {
    fn parse(text: &[u8]) -> Option<Self> {
        let &[b'T', h0, h1, b':', i0, i1, b':', s0, s1, ref rest @ ..] = text else {
            return None;
        };
        let digits = |a, b| two_digits(a, b).and_then(|v| u32::try_from(v).ok());
        let (hour, minute, second) = (digits(h0, h1)?, digits(i0, i1)?, digits(s0, s1)?);
        if hour > 23 || minute > 59 || second > 59 {
            return None;
        }
        let nanos = match rest {
            [b'Z'] => 0,
            [b'.', frac @ .., b'Z'] if (1..=9).contains(&frac.len()) => {
                let mut value = 0_i64;
                for &b in frac {
                    let d = b.wrapping_sub(b'0');
                    if d > 9 {
                        return None;
                    }
                    value = value * 10 + i64::from(d);
                }
                value * 10_i64.pow(9 - frac.len() as u32)
            }
            _ => return None,
        };
        Some(Self {
            hour,
            minute,
            second,
            nanos,
        })
    }
}

/// A parsed calendar date-time, before conversion to an instant.
struct Civil {
    year: i64,
    month: u32,
    day: u32,
    hour: u32,
    minute: u32,
    second: u32,
    nanos: i64,
}

impl Civil {
    /// Whether the fields name a real calendar date and a UTC time of day.
    fn check(&self) -> Result<(), &'static str> {
        let (year, month, day) = (self.year, self.month, self.day);
        if !(1..=12).contains(&month) || day == 0 || day > days_in_month(year, month) {
            return Err("no such calendar date");
        }
        if self.hour > 23 || self.minute > 59 {
            return Err("no such time of day");
        }
        if self.second > 59 {
            return Err(
                "seconds must be below 60 (leap seconds cannot be represented in UTC instants)",
            );
        }
        Ok(())
    }

    fn to_epoch(&self) -> Result<Epoch, ()> {
        let secs = days_from_civil(self.year, self.month, self.day) * SECONDS_PER_DAY
            + i64::from(self.hour) * 3600
            + i64::from(self.minute) * 60
            + i64::from(self.second);
        secs.checked_mul(NANOS_PER_SECOND)
            .and_then(|ns| ns.checked_add(self.nanos))
            .map(Epoch::from_unix_ns)
            .ok_or(())
    }
}

/// Splits a trailing `Z` or `±HH:MM` offset; returns the body and the offset in seconds.
///
/// Works on bytes and slices only at a position known to be a char boundary (the offset is six
/// ASCII bytes), so text with multi-byte characters anywhere is rejected, never a panic.
fn split_offset(s: &str) -> Option<(&str, i64)> {
    if let Some(body) = s.strip_suffix(['Z', 'z']) {
        return Some((body, 0));
    }
    let split = s.len().checked_sub(6)?;
    let (body, tail) = (s.get(..split)?, s.get(split..)?);
    let [sign, h1, h2, b':', m1, m2] = *tail.as_bytes() else {
        return None;
    };
    let sign = match sign {
        b'+' => 1,
        b'-' => -1,
        _ => return None,
    };
    let hh = two_digits(h1, h2)?;
    let mm = two_digits(m1, m2)?;
    if hh > 23 || mm > 59 {
        return None;
    }
    Some((body, sign * (hh * 3600 + mm * 60)))
}

/// The value of two ASCII decimal digits, or `None` when either is not a digit.
fn two_digits(tens: u8, ones: u8) -> Option<i64> {
    (tens.is_ascii_digit() && ones.is_ascii_digit())
        .then(|| i64::from(tens - b'0') * 10 + i64::from(ones - b'0'))
}

/// Parses `YYYY-MM-DDTHH:MM:SS[.f]` or `YYYY-DDDTHH:MM:SS[.f]`.
fn parse_civil(s: &str) -> Result<Civil, &'static str> {
    let (date, time) = s
        .split_once(['T', 't', ' '])
        .ok_or("expected a date and a time separated by T")?;
    let (year, month, day) = parse_date(date)?;
    let (hour, minute, second, nanos) = parse_time_of_day(time)?;
    let civil = Civil {
        year,
        month,
        day,
        hour,
        minute,
        second,
        nanos,
    };
    civil.check()?;
    Ok(civil)
}

fn parse_date(date: &str) -> Result<(i64, u32, u32), &'static str> {
    let parts: Vec<&str> = date.split('-').collect();
    match parts.as_slice() {
        [y, m, d] if y.len() == 4 && m.len() == 2 && d.len() == 2 => {
            let year: i64 = digits(y).ok_or("year must be four digits")?;
            let month: u32 = digits(m).ok_or("month must be two digits")?;
            let day: u32 = digits(d).ok_or("day must be two digits")?;
            Ok((year, month, day))
        }
        [y, doy] if y.len() == 4 && doy.len() == 3 => {
            let year: i64 = digits(y).ok_or("year must be four digits")?;
            let doy: i64 = digits(doy).ok_or("day of year must be three digits")?;
            let length = if is_leap_year(year) { 366 } else { 365 };
            if doy < 1 || doy > length {
                return Err("no such day of year");
            }
            let (_, month, day) = civil_from_days(days_from_civil(year, 1, 1) + doy - 1);
            Ok((year, month, day))
        }
        _ => Err("expected a date YYYY-MM-DD or YYYY-DDD"),
    }
}

fn parse_time_of_day(time: &str) -> Result<(u32, u32, u32, i64), &'static str> {
    let (hms, frac) = match time.split_once('.') {
        Some((hms, frac)) => (hms, Some(frac)),
        None => (time, None),
    };
    let parts: Vec<&str> = hms.split(':').collect();
    let [h, m, s] = parts.as_slice() else {
        return Err("expected a time of day HH:MM:SS");
    };
    if h.len() != 2 || m.len() != 2 || s.len() != 2 {
        return Err("expected a time of day HH:MM:SS");
    }
    let hour: u32 = digits(h).ok_or("hour must be two digits")?;
    let minute: u32 = digits(m).ok_or("minute must be two digits")?;
    let second: u32 = digits(s).ok_or("second must be two digits")?;
    let nanos = match frac {
        None => 0,
        Some(f) if f.is_empty() || !f.bytes().all(|b| b.is_ascii_digit()) => {
            return Err("fractional seconds must be digits");
        }
        Some(f) => {
            // `f` is all ASCII digits (checked above), so every byte index is a char boundary.
            let kept = f.get(..f.len().min(9)).unwrap_or(f);
            let value: i64 = kept
                .parse()
                .map_err(|_| "fractional seconds must be digits")?;
            value * 10_i64.pow(9 - kept.len() as u32)
        }
    };
    Ok((hour, minute, second, nanos))
}

fn digits<T: std::str::FromStr>(s: &str) -> Option<T> {
    if s.is_empty() || !s.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    s.parse().ok()
}

/// Whether `year` is a leap year of the proleptic Gregorian calendar.
pub fn is_leap_year(year: i64) -> bool {
    (year % 4 == 0 && year % 100 != 0) || year % 400 == 0
}

/// Number of days of `month` (1..=12) in `year`.
pub fn days_in_month(year: i64, month: u32) -> u32 {
    match month {
        1 | 3 | 5 | 7 | 8 | 10 | 12 => 31,
        4 | 6 | 9 | 11 => 30,
        2 if is_leap_year(year) => 29,
        2 => 28,
        _ => 0,
    }
}

/// Days since 1970-01-01 of a proleptic Gregorian date (H. Hinnant's algorithm).
pub fn days_from_civil(year: i64, month: u32, day: u32) -> i64 {
    let y = if month <= 2 { year - 1 } else { year };
    let era = y.div_euclid(400);
    let yoe = y - era * 400;
    let m = i64::from(month);
    let doy = (153 * (if m > 2 { m - 3 } else { m + 9 }) + 2) / 5 + i64::from(day) - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    era * 146_097 + doe - 719_468
}

/// The proleptic Gregorian date of a day count since 1970-01-01.
pub fn civil_from_days(days: i64) -> (i64, u32, u32) {
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let month = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    let year = yoe + era * 400 + i64::from(month <= 2);
    (year, month, day)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rfc3339_round_trip_and_offsets() {
        let e = Epoch::parse_rfc3339("2028-02-29T23:59:59.500Z").unwrap();
        assert_eq!(e.to_rfc3339(), "2028-02-29T23:59:59.500Z");
        let shifted = Epoch::parse_rfc3339("2028-03-01T01:59:59.5+02:00").unwrap();
        assert_eq!(shifted, e);
        assert_eq!(
            Epoch::parse_rfc3339("1970-01-01T00:00:00Z")
                .unwrap()
                .unix_ns(),
            0
        );
        let mcap = Epoch::from_unix_ns(1_700_000_000_000_000_001);
        assert_eq!(Epoch::parse_rfc3339(&mcap.to_rfc3339()).unwrap(), mcap);
    }

    #[test]
    fn decimal_year_matches_the_igrf_notes() {
        let cases = [
            ("2026-06-15T00:00:00Z", 2_026.452_054_794_521),
            ("2028-02-29T23:59:59.500Z", 2_028.163_934_410_418),
            ("1999-12-31T23:59:59Z", 1_999.999_999_968_29),
        ];
        for (text, expected) in cases {
            let y = Epoch::parse_rfc3339(text).unwrap().decimal_year();
            assert!((y - expected).abs() < 1e-9, "{text}: {y} vs {expected}");
        }
    }

    #[test]
    fn malformed_times_are_rejected() {
        for bad in [
            "",
            "2026-06-15",
            "2026-06-15T00:00:00",
            "2026-13-01T00:00:00Z",
            "2026-02-29T00:00:00Z",
            "2026-06-15T24:00:00Z",
            "2026-06-15T23:59:60Z",
            "2026-06-15T00:00:00.Z",
            "26-06-15T00:00:00Z",
            "2026-06-15T00:00:00+2:00",
        ] {
            assert!(Epoch::parse_rfc3339(bad).is_err(), "{bad:?} accepted");
        }
    }

    #[test]
    fn ccsds_forms() {
        let a = Epoch::parse_ccsds("2026-01-01T00:01:00.000").unwrap();
        let b = Epoch::parse_ccsds("2026-001T00:01:00").unwrap();
        assert_eq!(a, b);
        assert_eq!(a.to_rfc3339(), "2026-01-01T00:01:00Z");
        assert_eq!(
            Epoch::parse_ccsds("2024-366T12:00:00")
                .unwrap()
                .to_rfc3339(),
            "2024-12-31T12:00:00Z"
        );
        assert!(Epoch::parse_ccsds("2025-366T12:00:00").is_err());
    }

    proptest::proptest! {
        /// The fast path agrees with the general parser on every text of the fixed layout
        /// (valid or not: it declines what the general parser rejects) and declines every
        /// other layout.
        #[test]
        fn the_fixed_layout_fast_path_agrees_with_the_general_parser(
            year in 0_u32..10_000,
            month in 0_u32..14,
            day in 0_u32..33,
            hour in 0_u32..26,
            minute in 0_u32..62,
            second in 0_u32..62,
            frac in "[0-9]{0,11}",
            dot in proptest::bool::ANY,
            sep in proptest::sample::select(vec!["T", "t", " "]),
            zone in proptest::sample::select(vec!["Z", "z", "+00:00", "-01:30", ""]),
        ) {
            let frac = if dot { format!(".{frac}") } else { String::new() };
            let text = format!(
                "{year:04}-{month:02}-{day:02}{sep}{hour:02}:{minute:02}:{second:02}{frac}{zone}"
            );
            let fast = Epoch::parse_rfc3339_fixed(text.as_bytes());
            let general = Epoch::parse_rfc3339(&text).ok();
            // Read after an instant of the same day, and of another day, through a LastDay.
            for before in [format!("{year:04}-{month:02}-{day:02}T00:00:00Z"), "2026-06-01T12:00:00Z".to_string()] {
                let mut last = LastDay::default();
                let first = Epoch::parse_rfc3339_fixed_on(before.as_bytes(), &mut last);
                proptest::prop_assert_eq!(first, Epoch::parse_rfc3339_fixed(before.as_bytes()));
                let cached = Epoch::parse_rfc3339_fixed_on(text.as_bytes(), &mut last);
                proptest::prop_assert_eq!(cached, fast, "{} after {}", text, before);
            }
            let fixed = sep == "T" && zone == "Z" && (!dot || (1..=9).contains(&(frac.len() - 1)));
            if fixed {
                proptest::prop_assert_eq!(fast, general, "{}", text);
            } else {
                proptest::prop_assert_eq!(fast, None, "{}", text);
            }
        }
    }

    #[test]
    fn civil_days_round_trip() {
        for days in [-719_468, -1, 0, 1, 10_957, 20_000, 100_000] {
            let (y, m, d) = civil_from_days(days);
            assert_eq!(days_from_civil(y, m, d), days);
        }
    }
}
