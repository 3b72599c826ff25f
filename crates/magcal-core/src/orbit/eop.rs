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

#![warn(clippy::string_slice, clippy::indexing_slicing)]

use std::sync::Arc;

use super::OrbitError;
use crate::time::{Epoch, NANOS_PER_SECOND, SECONDS_PER_DAY};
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
        Self::from_rows(&rows).map_err(|e| match e {
            // Report the file line, not the row index.
            OrbitError::Eop { line, message } => OrbitError::Eop {
                line: line
                    .checked_sub(1)
                    .and_then(|i| lines.get(i))
                    .copied()
                    .unwrap_or(0),
                message,
            },
            other => other,
        })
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

    fn noon() -> Epoch {
        Epoch::parse_rfc3339("2026-01-01T12:00:00Z").unwrap()
    }
}
