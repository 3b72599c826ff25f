//! Positions from a CSV of WGS84 geodetic coordinates: `time,lat_deg,lon_deg,alt_km`, as GPS
//! receivers and on-board logs (the Astro Pi file) give them.
//!
//! The time column is RFC 3339 UTC; `lat_deg` and `lon_deg` are WGS84 geodetic degrees
//! (latitude in [−90, 90], longitude any finite value), `alt_km` the height above the
//! ellipsoid in km; other columns are ignored. WGS84 coordinates are Earth-fixed, so the frame
//! is ITRF and needs no saying. Each row is converted to an ITRF (ECEF) position and the
//! positions are interpolated as a state-vector CSV without velocities is (Lagrange of degree
//! [`DEGREE`], 8 states): in Cartesian coordinates nothing wraps at ±180° of longitude or at
//! the poles. Times must increase strictly. Errors carry the line and the column
//! ([`crate::tabular`]).

#![warn(clippy::string_slice, clippy::indexing_slicing)]

use super::OrbitError;
use super::frames::Frame;
use super::interpolate::{Method, Segment, SegmentError, State};
use crate::geodesy::{GeodesyError, Geodetic};
use crate::tabular::{CsvError, Table, content_lines};
use crate::timescale::TaiInstant;

/// Interpolation degree of geodetic positions (as for state vectors without velocities).
pub const DEGREE: usize = super::statevectors::DEGREE;

/// The columns a geodetic CSV is recognised by.
pub const COLUMNS: [&str; 4] = ["time", "lat_deg", "lon_deg", "alt_km"];

/// Whether the header (first content line) of `text` names the four geodetic columns and no
/// Cartesian position (`x_km`): then the CSV is read as geodetic positions.
pub fn is_geodetic(text: &str) -> bool {
    let Some((_, header)) = content_lines(text).next() else {
        return false;
    };
    let names: Vec<&str> = header.split(',').map(str::trim).collect();
    COLUMNS.iter().all(|c| names.contains(c)) && !names.contains(&"x_km")
}

/// Reads the CSV into one ITRF segment of positions.
pub fn parse(text: &str) -> Result<Segment, OrbitError> {
    let table = Table::parse(text)?;
    let h = table.header();
    let [time, lat, lon, alt] = COLUMNS.map(|c| h.require(c));
    let (time, lat, lon, alt) = (time?, lat?, lon?, alt?);
    let mut states = Vec::with_capacity(table.len());
    let mut lines = Vec::with_capacity(table.len());
    for record in table.records() {
        let r = record?;
        let epoch = r.epoch(time)?;
        let tai = TaiInstant::from_utc(epoch)
            .map_err(|e| CsvError::at_cell(r.line(), "time", e.to_string()))?;
        let position =
            Geodetic::new(r.finite(lat)?, r.finite(lon)?, r.finite(alt)?).map_err(|e| {
                let column = match e {
                    GeodesyError::LatitudeOutOfRange { .. } => "lat_deg",
                    GeodesyError::NotFinite {
                        quantity: "longitude",
                        ..
                    } => "lon_deg",
                    GeodesyError::NotFinite {
                        quantity: "altitude",
                        ..
                    } => "alt_km",
                    _ => "lat_deg",
                };
                CsvError::at_cell(r.line(), column, e.to_string())
            })?;
        states.push(State {
            tai,
            position_km: position.to_ecef_km(),
            velocity_km_s: None,
        });
        lines.push(r.line());
    }
    Segment::new(
        Frame::Itrf,
        Method::Lagrange { degree: DEGREE },
        states,
        None,
    )
    .map_err(|e| {
        let line = match e {
            SegmentError::NotIncreasing { index } | SegmentError::MissingVelocity { index } => {
                lines.get(index).copied().unwrap_or(0)
            }
            _ => lines.last().copied().unwrap_or(0),
        };
        OrbitError::Csv(CsvError::at_cell(line, "time", e.to_string()))
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::time::Epoch;

    /// A circular orbit's ground track at 51.6° inclination, every 10 s, crossing ±180°.
    fn track(rows: usize) -> String {
        let mut text = String::from("time,lat_deg,lon_deg,alt_km,temp_c\n");
        for k in 0..rows {
            let u = (k as f64 * 10.0 / 5_550.0) * std::f64::consts::TAU;
            let lat = (51.6_f64.to_radians().sin() * u.sin()).asin().to_degrees();
            let mut lon = 170.0 + k as f64 * 0.5;
            if lon > 180.0 {
                lon -= 360.0;
            }
            let t = Epoch::from_unix_ns(1_767_225_600_000_000_000 + k as i64 * 10_000_000_000);
            text.push_str(&format!("{},{lat:.4},{lon:.4},420,33.1\n", t.to_rfc3339()));
        }
        text
    }

    #[test]
    fn reads_a_ground_track_across_the_antimeridian() {
        let text = track(60);
        assert!(is_geodetic(&text));
        let seg = parse(&text).unwrap();
        assert_eq!(seg.frame(), Frame::Itrf);
        assert_eq!(seg.method(), Method::Lagrange { degree: 7 });
        assert_eq!(seg.states().len(), 60);
        // Every node is the ECEF of its row; between nodes the position stays on the shell.
        let p = seg.states()[3].position_km;
        let r = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
        assert!((6_770.0..6_800.0).contains(&r), "{r}");
        let lons: Vec<f64> = text
            .lines()
            .skip(1)
            .map(|l| l.split(',').nth(2).unwrap().parse().unwrap())
            .collect();
        assert!(lons.iter().any(|&l| l > 170.0) && lons.iter().any(|&l| l < -170.0));
        let mut hint = 0;
        for k in 0..59 {
            let a = seg.states()[k].tai;
            let mid = TaiInstant::from_tai_ns(a.tai_ns() + 5_000_000_000);
            let q = seg.position_km(mid, &mut hint);
            let g = Geodetic::from_ecef_km(q).unwrap();
            assert!((g.alt_km - 420.0).abs() < 0.5, "node {k}: {}", g.alt_km);
        }
    }

    #[test]
    fn errors_name_line_and_column() {
        let good = "time,lat_deg,lon_deg,alt_km\n2026-01-01T00:00:00Z,10,20,420\n";
        let cases = [
            (
                "2026-01-01T00:00:10Z,91,20,420",
                "line 3, column \"lat_deg\"",
            ),
            (
                "2026-01-01T00:00:10Z,-90.5,20,420",
                "line 3, column \"lat_deg\"",
            ),
            (
                "2026-01-01T00:00:10Z,10,abc,420",
                "line 3, column \"lon_deg\"",
            ),
            (
                "2026-01-01T00:00:10Z,10,20,NaN",
                "line 3, column \"alt_km\"",
            ),
            ("2026-01-01T00:00:00Z,10,20,420", "line 3, column \"time\""),
            ("2025-12-31T23:59:59Z,10,20,420", "line 3, column \"time\""),
            ("2026-01-01 00:00:10,10,20,420", "line 3, column \"time\""),
            ("2026-01-01T00:00:10Z,10,20", "line 3: expected 4 fields"),
        ];
        for (row, want) in cases {
            let text = format!("{good}{row}\n");
            let e = parse(&text).unwrap_err().to_string();
            assert!(e.starts_with(want), "{row}: {e}");
        }
        let e = parse("time,lat_deg,lon_deg\n").unwrap_err().to_string();
        assert!(e.contains("alt_km"), "{e}");
        let e = parse(good).unwrap_err().to_string();
        assert!(e.contains("line 2"), "{e}");
    }

    #[test]
    fn only_geodetic_headers_are_recognised() {
        assert!(is_geodetic("# log\ntime , lat_deg,lon_deg,alt_km\n"));
        assert!(!is_geodetic("time,x_km,y_km,z_km,lat_deg,lon_deg,alt_km\n"));
        assert!(!is_geodetic("time,lat_deg,lon_deg\n"));
        assert!(!is_geodetic(""));
    }
}
