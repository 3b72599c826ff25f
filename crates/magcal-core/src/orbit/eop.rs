//! Earth-orientation parameters (EOP): UT1 − UTC, polar motion and celestial-pole offsets.
//!
//! The rotation from celestial frames to ITRF ([`super::frames`]) needs UT1 and the pole
//! position. Without EOP, magcal takes UT1 = UTC and a zero pole offset; the position error
//! that costs is below 0.5 km at LEO (`docs/architecture.md#earth-orientation`). With an IERS
//! `finals2000A.all` file (Bulletin A, the file satkit itself reads) the rotation is accurate
//! to the metre level. The table is a plain value owned by the ephemeris that uses it — there
//! is no process-wide state, and nothing is downloaded or looked up on disk.
//!
//! Between rows the values are interpolated linearly. UT1 − UTC jumps by one second at each
//! leap second, so it is interpolated as UT1 − TAI and converted back. Outside the table the
//! first or last row is held (the file carries about a year of predictions).
//!
//! Two IERS text formats are read: Bulletin A `finals2000A.*` ([`EarthOrientation::from_finals2000a`])
//! and the C04 series, EOP 14 C04 (IAU 2000A) and EOP 20 C04 ([`EarthOrientation::from_c04`]);
//! [`parse_iers`] tells them apart and parses either.

#![warn(clippy::string_slice, clippy::indexing_slicing)]

use std::sync::Arc;

use super::OrbitError;
use crate::time::{Epoch, NANOS_PER_SECOND, SECONDS_PER_DAY, days_from_civil, days_in_month};
use crate::timescale::{mjd_of_ns, tai_minus_utc_s};

/// One row of an EOP table, at 0h UTC of a day.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EopRow {
    /// Modified Julian Date (UTC) of the row.
    pub mjd_utc: f64,
    /// UT1 − UTC, seconds of time.
    pub ut1_minus_utc_s: f64,
    /// Polar motion x, arcseconds.
    pub xp_arcsec: f64,
    /// Polar motion y, arcseconds.
    pub yp_arcsec: f64,
    /// Celestial-pole offset dX with respect to IAU 2000A, milliarcseconds.
    pub dx_mas: f64,
    /// Celestial-pole offset dY with respect to IAU 2000A, milliarcseconds.
    pub dy_mas: f64,
}

/// Earth-orientation values at one instant (same units as [`EopRow`]).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct EopValues {
    /// UT1 − UTC, seconds of time.
    pub ut1_minus_utc_s: f64,
    /// Polar motion x, arcseconds.
    pub xp_arcsec: f64,
    /// Polar motion y, arcseconds.
    pub yp_arcsec: f64,
    /// Celestial-pole offset dX, milliarcseconds.
    pub dx_mas: f64,
    /// Celestial-pole offset dY, milliarcseconds.
    pub dy_mas: f64,
}

/// A row with UT1 − UTC re-referenced to TAI, so that it is continuous across leap seconds.
#[derive(Debug, Clone, Copy)]
struct Row {
    mjd_utc: f64,
    ut1_minus_tai_s: f64,
    xp_arcsec: f64,
    yp_arcsec: f64,
    dx_mas: f64,
    dy_mas: f64,
}

/// The Earth-orientation model used for frame rotations: none (UT1 = UTC, no polar motion,
/// no pole offsets), or a table. Cheap to clone (the table is shared).
#[derive(Debug, Clone, Default)]
pub struct EarthOrientation {
    table: Option<Arc<Vec<Row>>>,
}

impl EarthOrientation {
    /// No EOP: UT1 = UTC and all pole offsets zero (error below 0.5 km at LEO).
    pub fn none() -> Self {
        Self::default()
    }

    /// Whether a table is configured.
    pub fn has_table(&self) -> bool {
        self.table.is_some()
    }

    /// First and last MJD (UTC) of the table, if one is configured.
    pub fn table_mjd_range(&self) -> Option<(f64, f64)> {
        let t = self.table.as_deref()?;
        Some((t.first()?.mjd_utc, t.last()?.mjd_utc))
    }

    /// The UTC instants of the first and last rows of the table (0h UTC of their MJD for daily
    /// tables), if one is configured.
    pub fn table_span(&self) -> Option<(Epoch, Epoch)> {
        let (first, last) = self.table_mjd_range()?;
        Some((epoch_of_mjd(first), epoch_of_mjd(last)))
    }

    /// Number of rows in the table (0 without one).
    pub fn row_count(&self) -> usize {
        self.table.as_deref().map_or(0, Vec::len)
    }

    /// A table from rows in strictly increasing MJD order, all values finite, from 1972 on.
    pub fn from_rows(rows: &[EopRow]) -> Result<Self, OrbitError> {
        let bad = |i: usize, message: String| OrbitError::Eop {
            line: i + 1,
            message,
        };
        if rows.is_empty() {
            return Err(bad(0, "the EOP table has no rows".into()));
        }
        let mut table = Vec::with_capacity(rows.len());
        for (i, r) in rows.iter().enumerate() {
            let values = [
                r.mjd_utc,
                r.ut1_minus_utc_s,
                r.xp_arcsec,
                r.yp_arcsec,
                r.dx_mas,
                r.dy_mas,
            ];
            if values.iter().any(|v| !v.is_finite()) {
                return Err(bad(i, "row has a non-finite value".into()));
            }
            if let Some(prev) = table.last().map(|p: &Row| p.mjd_utc)
                && r.mjd_utc <= prev
            {
                return Err(bad(
                    i,
                    format!("MJD {} does not follow MJD {prev}", r.mjd_utc),
                ));
            }
            let day_ns = (r.mjd_utc - 40_587.0) * (SECONDS_PER_DAY * NANOS_PER_SECOND) as f64;
            if !(-9.2e18..9.2e18).contains(&day_ns) {
                return Err(bad(i, format!("MJD {} is out of range", r.mjd_utc)));
            }
            let offset = tai_minus_utc_s(Epoch::from_unix_ns(day_ns as i64))
                .map_err(|e| bad(i, e.to_string()))?;
            table.push(Row {
                mjd_utc: r.mjd_utc,
                ut1_minus_tai_s: r.ut1_minus_utc_s - offset as f64,
                xp_arcsec: r.xp_arcsec,
                yp_arcsec: r.yp_arcsec,
                dx_mas: r.dx_mas,
                dy_mas: r.dy_mas,
            });
        }
        Ok(Self {
            table: Some(Arc::new(table)),
        })
    }

    /// Parses an IERS `finals2000A.all` (or `finals.all`-style IAU 2000 `finals2000A.*`) file.
    ///
    /// Uses the Bulletin A columns: MJD (8–15), PM-x (19–27), PM-y (38–46), UT1 − UTC (59–68),
    /// dX (98–106) and dY (117–125). Rows whose polar motion or UT1 − UTC is blank (the end of
    /// the predictions) are skipped; a blank dX/dY is taken as zero (under 1 cm at LEO).
    pub fn from_finals2000a(text: &str) -> Result<Self, OrbitError> {
        let mut rows = Vec::new();
        let mut lines = Vec::new();
        for (index, raw) in text.split('\n').enumerate() {
            let line_no = index + 1;
            let line = raw.strip_suffix('\r').unwrap_or(raw);
            if line.trim().is_empty() {
                continue;
            }
            if !line.is_ascii() {
                return Err(OrbitError::Eop {
                    line: line_no,
                    message: "line is not ASCII".into(),
                });
            }
            let field = |from: usize, to: usize, name: &str| -> Result<Option<f64>, OrbitError> {
                let cell = line.get(from - 1..to.min(line.len())).unwrap_or("").trim();
                if cell.is_empty() {
                    return Ok(None);
                }
                cell.parse::<f64>()
                    .ok()
                    .filter(|v| v.is_finite())
                    .map(Some)
                    .ok_or_else(|| OrbitError::Eop {
                        line: line_no,
                        message: format!("{name} (columns {from}-{to}): {cell:?} is not a number"),
                    })
            };
            let Some(mjd) = field(8, 15, "MJD")? else {
                return Err(OrbitError::Eop {
                    line: line_no,
                    message: "MJD (columns 8-15) is blank".into(),
                });
            };
            let xp = field(19, 27, "PM-x")?;
            let yp = field(38, 46, "PM-y")?;
            let dut1 = field(59, 68, "UT1-UTC")?;
            let dx = field(98, 106, "dX")?.unwrap_or(0.0);
            let dy = field(117, 125, "dY")?.unwrap_or(0.0);
            let (Some(xp), Some(yp), Some(dut1)) = (xp, yp, dut1) else {
                continue;
            };
            rows.push(EopRow {
                mjd_utc: mjd,
                ut1_minus_utc_s: dut1,
                xp_arcsec: xp,
                yp_arcsec: yp,
                dx_mas: dx,
                dy_mas: dy,
            });
            lines.push(line_no);
        }
        Self::from_rows(&rows).map_err(|e| file_line(e, &lines))
    }

    /// Parses an IERS C04 series: EOP 14 C04 (IAU 2000A, `eopc04_14_IAU2000.62-now` and its
    /// yearly files) or EOP 20 C04 (`eopc04.1962-now`, also its 12h-sampled variant).
    ///
    /// Header lines (everything before the first row, and any line starting with `#`) are
    /// skipped, except that a header naming the IAU 1980 model (`dPsi`/`dEps` offsets instead
    /// of dX/dY) is refused. A row starts with the date, `YYYY MM DD`, then:
    ///
    /// * 14 C04: `MJD x(") y(") UT1-UTC(s) LOD(s) dX(") dY(")` and six errors (16 numbers);
    /// * 20 C04: `HH MJD x(") y(") UT1-UTC(s) dX(") dY(") xrt yrt LOD` and eight errors (21).
    ///
    /// The layout is taken from the first row and every row must follow it; each row's MJD must
    /// be its date (and hour). dX and dY are arcseconds in C04 and are converted to the
    /// milliarcseconds of [`EopRow`]. Rows before 1972-01-01 (where UTC had no whole-second
    /// offset from TAI) are skipped, so the full series from 1962 reads.
    pub fn from_c04(text: &str) -> Result<Self, OrbitError> {
        let mut rows = Vec::new();
        let mut lines = Vec::new();
        let mut layout: Option<C04Layout> = None;
        for (index, raw) in text.split('\n').enumerate() {
            let line_no = index + 1;
            let bad = |message: String| OrbitError::Eop {
                line: line_no,
                message,
            };
            let line = raw.strip_suffix('\r').unwrap_or(raw);
            if line.trim().is_empty() || line.trim_start().starts_with('#') {
                if layout.is_none() {
                    check_c04_header(line).map_err(bad)?;
                }
                continue;
            }
            if !line.is_ascii() {
                return Err(bad("line is not ASCII".into()));
            }
            let tokens: Vec<&str> = line.split_ascii_whitespace().collect();
            let kind = match layout {
                Some(kind) => kind,
                None if is_c04_row(line) => {
                    let kind = match tokens.get(3).and_then(|t| t.parse::<u32>().ok()) {
                        Some(hour) if hour <= 23 => C04Layout::Eop20,
                        _ => C04Layout::Eop14,
                    };
                    layout = Some(kind);
                    kind
                }
                None => {
                    check_c04_header(line).map_err(bad)?;
                    continue;
                }
            };
            let row = parse_c04_row(&tokens, kind).map_err(bad)?;
            if row.mjd_utc < MJD_1972 {
                continue;
            }
            rows.push(row);
            lines.push(line_no);
        }
        if layout.is_none() {
            return Err(OrbitError::Eop {
                line: text.split('\n').count(),
                message: "no C04 row (YYYY MM DD ...) found".into(),
            });
        }
        Self::from_rows(&rows).map_err(|e| file_line(e, &lines))
    }

    /// The values at the UTC instant `utc`, where TAI − UTC is `tai_minus_utc_s`.
    pub fn at(&self, utc: Epoch, tai_minus_utc_s: i64) -> EopValues {
        let Some(table) = self.table.as_deref() else {
            return EopValues::default();
        };
        let mjd = mjd_of_ns(utc.unix_ns());
        let after = table.partition_point(|r| r.mjd_utc <= mjd);
        let row = match (
            after.checked_sub(1).and_then(|i| table.get(i)),
            table.get(after),
        ) {
            (Some(prev), Some(next)) => {
                let w = (mjd - prev.mjd_utc) / (next.mjd_utc - prev.mjd_utc);
                let lerp = |a: f64, b: f64| a + (b - a) * w;
                Row {
                    mjd_utc: mjd,
                    ut1_minus_tai_s: lerp(prev.ut1_minus_tai_s, next.ut1_minus_tai_s),
                    xp_arcsec: lerp(prev.xp_arcsec, next.xp_arcsec),
                    yp_arcsec: lerp(prev.yp_arcsec, next.yp_arcsec),
                    dx_mas: lerp(prev.dx_mas, next.dx_mas),
                    dy_mas: lerp(prev.dy_mas, next.dy_mas),
                }
            }
            (Some(prev), None) => *prev,
            (None, Some(first)) => *first,
            (None, None) => return EopValues::default(),
        };
        EopValues {
            ut1_minus_utc_s: row.ut1_minus_tai_s + tai_minus_utc_s as f64,
            xp_arcsec: row.xp_arcsec,
            yp_arcsec: row.yp_arcsec,
            dx_mas: row.dx_mas,
            dy_mas: row.dy_mas,
        }
    }
}

/// MJD of 1972-01-01, where the leap-second table starts.
const MJD_1972: f64 = 41_317.0;

/// MJD of the Unix epoch, 1970-01-01.
const MJD_UNIX_EPOCH: f64 = 40_587.0;

/// The UTC instant of an MJD (UTC), to the nanosecond (saturating far outside ±292 years).
pub fn epoch_of_mjd(mjd_utc: f64) -> Epoch {
    let ns = ((mjd_utc - MJD_UNIX_EPOCH) * (SECONDS_PER_DAY * NANOS_PER_SECOND) as f64).round();
    // `as` saturates (and maps NaN to 0); `from_rows` keeps table MJDs well inside the range.
    Epoch::from_unix_ns(ns as i64)
}

/// Maps a [`EarthOrientation::from_rows`] error (which counts rows) to the file line of the row.
fn file_line(e: OrbitError, lines: &[usize]) -> OrbitError {
    match e {
        OrbitError::Eop { line, message } => OrbitError::Eop {
            line: line
                .checked_sub(1)
                .and_then(|i| lines.get(i))
                .copied()
                .unwrap_or(0),
            message,
        },
        other => other,
    }
}

/// The two layouts of the C04 series.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum C04Layout {
    /// EOP 14 C04: `YYYY MM DD MJD x y UT1-UTC LOD dX dY` + 6 errors (16 fields).
    Eop14,
    /// EOP 20 C04: `YYYY MM DD HH MJD x y UT1-UTC dX dY xrt yrt LOD` + 8 errors (21 fields).
    Eop20,
}

/// Refuses a C04 header that declares the IAU 1980 series (dPsi/dEps, not dX/dY).
fn check_c04_header(line: &str) -> Result<(), String> {
    let upper = line.to_ascii_uppercase();
    if upper.contains("IAU1980") || upper.contains("IAU 1980") || upper.contains("DPSI") {
        return Err(
            "the header names the IAU 1980 series (dPsi, dEps); magcal needs the IAU 2000A series (dX, dY)"
                .into(),
        );
    }
    Ok(())
}

/// Whether a line starts like a C04 row: a 4-digit year, then a month and a day of 1 or 2 digits.
fn is_c04_row(line: &str) -> bool {
    let mut tokens = line.split_ascii_whitespace();
    let digits = |t: Option<&str>, lengths: std::ops::RangeInclusive<usize>| {
        t.is_some_and(|t| lengths.contains(&t.len()) && t.bytes().all(|b| b.is_ascii_digit()))
    };
    digits(tokens.next(), 4..=4) && digits(tokens.next(), 1..=2) && digits(tokens.next(), 1..=2)
}

/// Whether a line is a finals2000A row: a number with a decimal point in columns 8–15 (the MJD).
fn is_finals_row(line: &str) -> bool {
    line.get(7..15.min(line.len())).is_some_and(|cell| {
        let cell = cell.trim();
        cell.contains('.') && cell.parse::<f64>().is_ok_and(f64::is_finite)
    })
}

/// One C04 row (tokens split on whitespace) in `layout`, checked against its date.
fn parse_c04_row(tokens: &[&str], layout: C04Layout) -> Result<EopRow, String> {
    let (expected, names): (usize, &[&str]) = match layout {
        C04Layout::Eop14 => (
            16,
            &[
                "year",
                "month",
                "day",
                "MJD",
                "x",
                "y",
                "UT1-UTC",
                "LOD",
                "dX",
                "dY",
                "x error",
                "y error",
                "UT1-UTC error",
                "LOD error",
                "dX error",
                "dY error",
            ],
        ),
        C04Layout::Eop20 => (
            21,
            &[
                "year",
                "month",
                "day",
                "hour",
                "MJD",
                "x",
                "y",
                "UT1-UTC",
                "dX",
                "dY",
                "xrt",
                "yrt",
                "LOD",
                "x error",
                "y error",
                "UT1-UTC error",
                "dX error",
                "dY error",
                "xrt error",
                "yrt error",
                "LOD error",
            ],
        ),
    };
    let format = match layout {
        C04Layout::Eop14 => "EOP 14 C04",
        C04Layout::Eop20 => "EOP 20 C04",
    };
    if tokens.len() != expected {
        return Err(format!(
            "{format} row has {} fields, expected {expected}",
            tokens.len()
        ));
    }
    let mut values = [0.0_f64; 21];
    for (i, (token, name)) in tokens.iter().zip(names).enumerate() {
        let v = token
            .parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .ok_or_else(|| format!("{name} (field {}): {token:?} is not a number", i + 1))?;
        if let Some(slot) = values.get_mut(i) {
            *slot = v;
        }
    }
    let integer = |i: usize, name: &str| -> Result<u32, String> {
        tokens
            .get(i)
            .and_then(|t| t.parse::<u32>().ok())
            .ok_or_else(|| format!("{name} (field {}) is not a whole number", i + 1))
    };
    let year = integer(0, "year")?;
    let month = integer(1, "month")?;
    let day = integer(2, "day")?;
    if !(1..=12).contains(&month) || day == 0 || day > days_in_month(i64::from(year), month) {
        return Err(format!("{year:04}-{month:02}-{day:02} is not a date"));
    }
    let hour = match layout {
        C04Layout::Eop14 => 0,
        C04Layout::Eop20 => integer(3, "hour")?,
    };
    if hour > 23 {
        return Err(format!("hour {hour} is not 0 to 23"));
    }
    let v = |i: usize| values.get(i).copied().unwrap_or(0.0);
    // (MJD, x, y, UT1-UTC, dX, dY) field indices.
    let (mjd, xp, yp, dut1, dx, dy) = match layout {
        C04Layout::Eop14 => (v(3), v(4), v(5), v(6), v(8), v(9)),
        C04Layout::Eop20 => (v(4), v(5), v(6), v(7), v(8), v(9)),
    };
    let date_mjd = (days_from_civil(i64::from(year), month, day) as f64)
        + MJD_UNIX_EPOCH
        + f64::from(hour) / 24.0;
    if (mjd - date_mjd).abs() > 1e-6 {
        return Err(format!(
            "MJD {mjd} is not that of {year:04}-{month:02}-{day:02} {hour:02}h ({date_mjd})"
        ));
    }
    Ok(EopRow {
        mjd_utc: mjd,
        ut1_minus_utc_s: dut1,
        xp_arcsec: xp,
        yp_arcsec: yp,
        dx_mas: dx * 1000.0,
        dy_mas: dy * 1000.0,
    })
}

/// The IERS text formats of Earth-orientation tables that magcal reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum EopFormat {
    /// Bulletin A `finals2000A.*` (IAU 2000A; fixed columns, dX/dY in milliarcseconds).
    Finals2000A,
    /// The C04 series: EOP 14 C04 (IAU 2000A) or EOP 20 C04 (dX/dY in arcseconds).
    C04,
}

impl EopFormat {
    /// The name used in storage and in the API: `finals2000a` or `c04`.
    pub fn as_str(self) -> &'static str {
        match self {
            EopFormat::Finals2000A => "finals2000a",
            EopFormat::C04 => "c04",
        }
    }
}

impl std::fmt::Display for EopFormat {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl std::str::FromStr for EopFormat {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "finals2000a" => Ok(EopFormat::Finals2000A),
            "c04" => Ok(EopFormat::C04),
            other => Err(format!(
                "unknown EOP format {other:?} (expected finals2000a or c04)"
            )),
        }
    }
}

/// Tells the format of an IERS Earth-orientation text and parses it in full.
///
/// The first line that is neither blank nor a header decides: a number with a decimal point in
/// columns 8–15 (the MJD) makes it `finals2000A`, a row starting `YYYY MM DD` makes it C04 (whose
/// header lines are skipped). Errors name the line ([`OrbitError::Eop`]); a text with neither
/// kind of row is refused at its last line.
pub fn parse_iers(text: &str) -> Result<(EopFormat, EarthOrientation), OrbitError> {
    for raw in text.split('\n') {
        let line = raw.strip_suffix('\r').unwrap_or(raw);
        if line.trim().is_empty() || line.trim_start().starts_with('#') {
            continue;
        }
        if is_finals_row(line) {
            return Ok((
                EopFormat::Finals2000A,
                EarthOrientation::from_finals2000a(text)?,
            ));
        }
        if is_c04_row(line) {
            return Ok((EopFormat::C04, EarthOrientation::from_c04(text)?));
        }
    }
    Err(OrbitError::Eop {
        line: text.split('\n').count(),
        message: "neither a finals2000A row (MJD with a decimal point in columns 8-15) nor a C04 row (YYYY MM DD MJD ...) found".into(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One line in the finals2000A layout (columns as in the IERS readme; values made up).
    fn finals_line(date: &str, mjd: f64, xp: f64, yp: f64, dut1: f64, dx: f64, dy: f64) -> String {
        let e = 0.0001;
        format!(
            "{date} {mjd:8.2} I {xp:9.6}{e:9.6} {yp:9.6}{e:9.6}  I{dut1:10.7}{e:10.7} {:7.4}{e:7.4}  I {dx:9.3}{e:9.3} {dy:9.3}{e:9.3}",
            1.0
        )
    }

    fn finals() -> String {
        [
            finals_line(
                "161231", 57_753.0, 0.017_591, 0.283_226, 0.593_543, 0.160, 0.201,
            ),
            finals_line(
                "17 1 1", 57_754.0, 0.017_026, 0.283_690, -0.407_468, 0.166, 0.220,
            ),
            // A prediction row without UT1 - UTC, as at the end of the file: skipped.
            format!(
                "17 1 2 {:8.2} P {:9.6}{:9.6} {:9.6}{:9.6}  P",
                57_755.0, 0.0165, 0.004, 0.2842, 0.004
            ),
        ]
        .join("\n")
    }

    #[test]
    fn parses_columns_and_interpolates_across_a_leap_second() {
        let eop = EarthOrientation::from_finals2000a(&finals()).unwrap();
        assert_eq!(eop.table_mjd_range(), Some((57_753.0, 57_754.0)));
        let start = Epoch::parse_rfc3339("2016-12-31T00:00:00Z").unwrap();
        let v = eop.at(start, 36);
        assert!((v.ut1_minus_utc_s - 0.593_543).abs() < 1e-12);
        assert!((v.xp_arcsec - 0.017_591).abs() < 1e-12);
        assert!((v.dy_mas - 0.201).abs() < 1e-12);
        // Halfway through the last day before the leap second: UT1 − TAI is continuous.
        let noon = Epoch::parse_rfc3339("2016-12-31T12:00:00Z").unwrap();
        let v = eop.at(noon, 36);
        let expected = 0.5 * ((0.593_543 - 36.0) + (-0.407_468 - 37.0)) + 36.0;
        assert!((v.ut1_minus_utc_s - expected).abs() < 1e-12);
        // Past the end, the last row is held.
        let later = Epoch::parse_rfc3339("2017-03-01T00:00:00Z").unwrap();
        assert!((eop.at(later, 37).yp_arcsec - 0.283_69).abs() < 1e-12);
    }

    #[test]
    fn malformed_files_name_the_line() {
        let bad = finals().replacen("0.283226", "0.28x226", 1);
        let e = EarthOrientation::from_finals2000a(&bad).unwrap_err();
        assert!(e.to_string().contains("line 1"), "{e}");
        assert!(e.to_string().contains("PM-y"), "{e}");
        let swapped: String = finals()
            .lines()
            .rev()
            .skip(1)
            .collect::<Vec<_>>()
            .join("\n");
        let e = EarthOrientation::from_finals2000a(&swapped).unwrap_err();
        assert!(e.to_string().contains("line 2"), "{e}");
        assert!(EarthOrientation::from_finals2000a("").is_err());
        assert_eq!(
            EarthOrientation::none().at(noon(), 37),
            EopValues::default()
        );
    }

    /// One EOP 14 C04 row (`3(I4),I7,2(F11.6),2(F12.7),2(F11.6),2(F11.6),2(F11.7),2(F12.6)`;
    /// values made up): date, MJD, x, y, UT1 − UTC, LOD, dX, dY (arcseconds), then errors.
    fn c04_14_line(
        date: (i64, u32, u32),
        mjd: i64,
        xp: f64,
        yp: f64,
        dut1: f64,
        dx: f64,
    ) -> String {
        let (y, m, d) = date;
        format!(
            "{y:4}{m:4}{d:4}{mjd:7}{xp:11.6}{yp:11.6}{dut1:12.7}{:12.7}{dx:11.6}{:11.6}{:11.6}{:11.6}{:11.7}{:11.7}{:12.6}{:12.6}",
            0.0012, -0.000_05, 0.00003, 0.00003, 0.000_01, 0.000_01, 0.00006, 0.00006
        )
    }

    const C04_14_HEADER: &str = " EOP (IERS) 14 C04 TIME SERIES  consistent with ITRF 2014 - sampled at 0h UTC\n\
 Reference Precession-Nutation Model: IAU 2000\n\
 Values made up for the tests\n\
\n\
      Date      MJD      x          y        UT1-UTC       LOD         dX        dY\n\
     (0 h UTC)           \"          \"           s           s          \"         \"\n\n";

    fn c04_14() -> String {
        let mut text = C04_14_HEADER.to_string();
        text.push_str(&c04_14_line(
            (2016, 12, 31),
            57_753,
            0.017_591,
            0.283_226,
            0.593_543,
            0.000_160,
        ));
        text.push('\n');
        text.push_str(&c04_14_line(
            (2017, 1, 1),
            57_754,
            0.017_026,
            0.283_690,
            -0.407_468,
            0.000_166,
        ));
        text.push('\n');
        text
    }

    /// One EOP 20 C04 row (`4(i4),f10.2,2(f12.6),f12.7,2(f12.6),2(f12.6),f12.7,2(f12.6),f12.7,
    /// 2(f12.6),2(f12.6),f12.7`; values made up).
    fn c04_20_line(date: (i64, u32, u32, u32), mjd: f64, xp: f64, dut1: f64, dy: f64) -> String {
        let (y, m, d, h) = date;
        let e = 0.000_03;
        format!(
            "{y:4}{m:4}{d:4}{h:4}{mjd:10.2}{xp:12.6}{:12.6}{dut1:12.7}{:12.6}{dy:12.6}{:12.6}{:12.6}{:12.7}{e:12.6}{e:12.6}{:12.7}{e:12.6}{e:12.6}{e:12.6}{e:12.6}{:12.7}",
            0.28, 0.000_1, 0.0, 0.0, 0.001, 0.000_01, 0.000_01
        )
    }

    fn c04_20() -> String {
        [
            "# EOP (IERS) 20 C04 TIME SERIES  consistent with ITRF 2020 - sampled at 0h UTC".to_string(),
            "# Reference Precession-Nutation Model: IAU 2000".to_string(),
            "# YR  MM  DD  HH       MJD        x(\")        y(\")  UT1-UTC(s)       dX(\")      dY(\")".to_string(),
            // Before 1972: skipped.
            c04_20_line((1962, 1, 1, 0), 37_665.0, -0.0127, 0.032_634, 0.0),
            c04_20_line((2020, 1, 1, 0), 58_849.0, 0.076_6, -0.177_1, 0.000_2),
            c04_20_line((2020, 1, 2, 0), 58_850.0, 0.075_1, -0.177_6, -0.000_3),
            c04_20_line((2020, 1, 3, 0), 58_851.0, 0.073_9, -0.178_0, 0.000_1),
        ]
        .join("\r\n")
    }

    #[test]
    fn reads_eop_14_c04_with_dx_dy_in_arcseconds() {
        let eop = EarthOrientation::from_c04(&c04_14()).unwrap();
        assert_eq!(eop.table_mjd_range(), Some((57_753.0, 57_754.0)));
        assert_eq!(eop.row_count(), 2);
        let (first, last) = eop.table_span().unwrap();
        assert_eq!(first.to_rfc3339(), "2016-12-31T00:00:00Z");
        assert_eq!(last.to_rfc3339(), "2017-01-01T00:00:00Z");
        let v = eop.at(first, 36);
        assert!((v.ut1_minus_utc_s - 0.593_543).abs() < 1e-12);
        assert!((v.xp_arcsec - 0.017_591).abs() < 1e-12);
        assert!((v.yp_arcsec - 0.283_226).abs() < 1e-12);
        // 0.000160" = 0.160 mas.
        assert!((v.dx_mas - 0.160).abs() < 1e-9, "{}", v.dx_mas);
        // The same table as the finals2000A rows of the same days.
        let finals = EarthOrientation::from_finals2000a(&finals()).unwrap();
        let noon = Epoch::parse_rfc3339("2016-12-31T12:00:00Z").unwrap();
        assert!(
            (eop.at(noon, 36).ut1_minus_utc_s - finals.at(noon, 36).ut1_minus_utc_s).abs() < 1e-12
        );
        let (format, parsed) = parse_iers(&c04_14()).unwrap();
        assert_eq!(format, EopFormat::C04);
        assert_eq!(parsed.row_count(), 2);
    }

    #[test]
    fn reads_eop_20_c04_and_skips_rows_before_1972() {
        let (format, eop) = parse_iers(&c04_20()).unwrap();
        assert_eq!(format, EopFormat::C04);
        assert_eq!(eop.row_count(), 3);
        assert_eq!(eop.table_mjd_range(), Some((58_849.0, 58_851.0)));
        let t = Epoch::parse_rfc3339("2020-01-02T00:00:00Z").unwrap();
        let v = eop.at(t, 37);
        assert!((v.xp_arcsec - 0.075_1).abs() < 1e-12);
        assert!((v.ut1_minus_utc_s + 0.177_6).abs() < 1e-12);
        assert!((v.dy_mas + 0.3).abs() < 1e-9, "{}", v.dy_mas);
    }

    #[test]
    fn detects_finals2000a() {
        let (format, eop) = parse_iers(&finals()).unwrap();
        assert_eq!(format, EopFormat::Finals2000A);
        assert_eq!(eop.row_count(), 2);
        assert_eq!("c04".parse::<EopFormat>(), Ok(EopFormat::C04));
        assert_eq!(EopFormat::Finals2000A.to_string(), "finals2000a");
        assert!("bulletin-b".parse::<EopFormat>().is_err());
    }

    fn eop_line(e: &OrbitError) -> usize {
        match e {
            OrbitError::Eop { line, .. } => *line,
            other => panic!("not an EOP error: {other}"),
        }
    }

    #[test]
    fn malformed_c04_names_the_line() {
        // A letter in a number: line 9 (7 header lines, then the rows).
        let bad = c04_14().replacen("0.283690", "0.28369x", 1);
        let e = parse_iers(&bad).unwrap_err();
        assert_eq!(eop_line(&e), 9, "{e}");
        assert!(e.to_string().contains("y (field 6)"), "{e}");
        // A missing field.
        let short: String = c04_14()
            .lines()
            .map(|l| {
                if l.starts_with("2017") {
                    l.get(..70).unwrap_or(l)
                } else {
                    l
                }
            })
            .collect::<Vec<_>>()
            .join("\n");
        let e = EarthOrientation::from_c04(&short).unwrap_err();
        assert_eq!(eop_line(&e), 9, "{e}");
        assert!(e.to_string().contains("fields"), "{e}");
        // An MJD that is not the date's.
        let wrong = c04_14().replacen("  57754", "  57755", 1);
        let e = EarthOrientation::from_c04(&wrong).unwrap_err();
        assert_eq!(eop_line(&e), 9, "{e}");
        assert!(e.to_string().contains("MJD 57755"), "{e}");
        // Rows out of order: the second row's line.
        let swapped = c04_20().replacen(
            "2020   1   2   0  58850.00",
            "2019  12  31   0  58848.00",
            1,
        );
        let e = EarthOrientation::from_c04(&swapped).unwrap_err();
        assert_eq!(eop_line(&e), 6, "{e}");
        // A 20 C04 row in a 14 C04 file.
        let mixed = format!(
            "{}{}\n",
            c04_14(),
            c04_20_line((2017, 1, 2, 0), 57_755.0, 0.1, -0.4, 0.0)
        );
        let e = EarthOrientation::from_c04(&mixed).unwrap_err();
        assert_eq!(eop_line(&e), 10, "{e}");
        // An impossible date.
        let e = EarthOrientation::from_c04(&c04_14().replacen("2016  12  31", "2016  13  31", 1))
            .unwrap_err();
        assert_eq!(eop_line(&e), 8, "{e}");
    }

    #[test]
    fn refuses_the_iau_1980_series_and_unknown_text() {
        let iau1980 = c04_14().replacen("IAU 2000", "IAU 1980", 1);
        let e = parse_iers(&iau1980).unwrap_err();
        assert_eq!(eop_line(&e), 2, "{e}");
        assert!(e.to_string().contains("IAU 1980"), "{e}");
        let e = parse_iers("hello\nworld\n").unwrap_err();
        assert!(e.to_string().contains("line 3"), "{e}");
        let e = parse_iers("").unwrap_err();
        assert!(e.to_string().contains("line 1"), "{e}");
        // Only header lines: no row.
        assert!(EarthOrientation::from_c04(C04_14_HEADER).is_err());
        // Only rows before 1972: no table.
        let old = c04_20_line((1962, 1, 1, 0), 37_665.0, -0.0127, 0.032_634, 0.0);
        assert!(parse_iers(&old).is_err());
    }

    fn noon() -> Epoch {
        Epoch::parse_rfc3339("2026-01-01T12:00:00Z").unwrap()
    }
}
