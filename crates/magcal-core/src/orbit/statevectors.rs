//! State vectors from a CSV: `time,x_km,y_km,z_km` with optional `vx_km_s,vy_km_s,vz_km_s`.
//!
//! The time column is RFC 3339 UTC (`Z` or an offset); other columns are ignored. The frame is
//! not in the file and is never guessed: the caller passes it. With velocities (all three
//! columns or none) the states are interpolated with Hermite of degree 7 (4 states), without
//! them with Lagrange of degree 7 (8 states); times must increase strictly. Errors carry the
//! line and the column ([`crate::tabular`]).

#![warn(clippy::string_slice, clippy::indexing_slicing)]

use super::OrbitError;
use super::frames::Frame;
use super::interpolate::{Method, Segment, SegmentError, State};
use crate::tabular::{CsvError, Table};
use crate::timescale::TaiInstant;

/// Degree used for CSV state vectors, with or without velocities.
pub const DEGREE: usize = 7;

/// Reads the CSV into one segment in `frame`.
pub fn parse(text: &str, frame: Frame) -> Result<Segment, OrbitError> {
    let table = Table::parse(text)?;
    let h = table.header();
    let time = h.require("time")?;
    let pos = [h.require("x_km")?, h.require("y_km")?, h.require("z_km")?];
    let vel_names = ["vx_km_s", "vy_km_s", "vz_km_s"];
    let vel_cols: Vec<Option<usize>> = vel_names.iter().map(|n| h.position(n)).collect();
    let vel = match vel_cols.as_slice() {
        [Some(x), Some(y), Some(z)] => Some([*x, *y, *z]),
        [None, None, None] => None,
        _ => {
            // Some velocity columns but not all: name the first missing one.
            let missing = vel_names
                .iter()
                .zip(&vel_cols)
                .find(|(_, c)| c.is_none())
                .map_or("vx_km_s", |(n, _)| *n);
            h.require(missing)?;
            None
        }
    };
    let mut states = Vec::with_capacity(table.len());
    let mut lines = Vec::with_capacity(table.len());
    for record in table.records() {
        let r = record?;
        let epoch = r.epoch(time)?;
        let tai = TaiInstant::from_utc(epoch)
            .map_err(|e| CsvError::at_cell(r.line(), "time", e.to_string()))?;
        let position_km = [r.finite(pos[0])?, r.finite(pos[1])?, r.finite(pos[2])?];
        let velocity_km_s = match &vel {
            Some(v) => Some([r.finite(v[0])?, r.finite(v[1])?, r.finite(v[2])?]),
            None => None,
        };
        states.push(State {
            tai,
            position_km,
            velocity_km_s,
        });
        lines.push(r.line());
    }
    let method = if vel.is_some() {
        Method::Hermite { degree: DEGREE }
    } else {
        Method::Lagrange { degree: DEGREE }
    };
    Segment::new(frame, method, states, None).map_err(|e| {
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

    #[test]
    fn reads_positions_and_optional_velocities() {
        let text =
            "time,x_km,y_km,z_km\n2026-01-01T00:00:00Z,7000,0,0\n2026-01-01T00:01:00Z,6990,400,0\n";
        let seg = parse(text, Frame::Itrf).unwrap();
        assert_eq!(seg.method(), Method::Lagrange { degree: 7 });
        assert_eq!(seg.states()[1].position_km, [6990.0, 400.0, 0.0]);
        let with_v = "time,x_km,y_km,z_km,vx_km_s,vy_km_s,vz_km_s\n\
            2026-01-01T00:00:00Z,7000,0,0,0,7.5,0\n2026-01-01T00:01:00Z,6990,400,0,-0.3,7.5,0\n";
        let seg = parse(with_v, Frame::Gcrf).unwrap();
        assert_eq!(seg.method(), Method::Hermite { degree: 7 });
        assert_eq!(seg.states()[0].velocity_km_s, Some([0.0, 7.5, 0.0]));
    }

    #[test]
    fn errors_name_line_and_column() {
        let partial = "time,x_km,y_km,z_km,vx_km_s\n2026-01-01T00:00:00Z,7000,0,0,1\n";
        let e = parse(partial, Frame::Gcrf).unwrap_err().to_string();
        assert!(e.contains("vy_km_s"), "{e}");
        let bad =
            "time,x_km,y_km,z_km\n2026-01-01T00:00:00Z,7000,0,0\n2026-01-01T00:00:00Z,1,2,3\n";
        let e = parse(bad, Frame::Gcrf).unwrap_err().to_string();
        assert!(e.starts_with("line 3, column \"time\""), "{e}");
        let nan = "time,x_km,y_km,z_km\n2026-01-01T00:00:00Z,7000,x,0\n";
        let e = parse(nan, Frame::Gcrf).unwrap_err().to_string();
        assert!(e.starts_with("line 2, column \"y_km\""), "{e}");
    }
}
