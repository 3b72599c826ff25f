//! An index series I(t) (Dst, a ring-current index; nT) and its linear interpolation.

use crate::tabular::{CsvError, Table};
use crate::time::Epoch;

use super::types::FlightError;

/// A time series of an index in nT, strictly increasing in time.
#[derive(Debug, Clone, PartialEq)]
pub struct IndexSeries {
    /// The name of the value column (e.g. `dst_nt`).
    pub name: String,
    /// (instant, value in nT), strictly increasing instants, finite values.
    pub points: Vec<(Epoch, f64)>,
}

/// Parses the index CSV form `time,<one value column in nT>` (RFC 3339 UTC instants, strictly
/// increasing). Errors name the line and column.
pub fn parse_index_csv(text: &str) -> Result<IndexSeries, CsvError> {
    let table = Table::parse(text)?;
    let header = table.header();
    let time = header.require("time")?;
    let names = header.names();
    if names.len() != 2 {
        return Err(CsvError::at_line(
            1,
            format!(
                "an index CSV has exactly two columns, time and one value column in nT; found {}",
                names.len()
            ),
        ));
    }
    let value = 1 - time;
    let name = names[value].clone();
    let mut points: Vec<(Epoch, f64)> = Vec::with_capacity(table.len());
    for record in table.records() {
        let record = record?;
        let t = record.epoch(time)?;
        let v = record.finite(value)?;
        if let Some((last, _)) = points.last()
            && t <= *last
        {
            return Err(CsvError::at_cell(
                record.line(),
                "time",
                "instants must be strictly increasing",
            ));
        }
        points.push((t, v));
    }
    if points.is_empty() {
        return Err(CsvError::at_line(1, "the index has no values"));
    }
    Ok(IndexSeries { name, points })
}

impl IndexSeries {
    /// The index at each instant, interpolated linearly; an instant outside the series' span
    /// is an error naming it and the span.
    pub fn values_at(&self, times: &[Epoch]) -> Result<Vec<f64>, FlightError> {
        let (Some(first), Some(last)) = (self.points.first(), self.points.last()) else {
            return Err(FlightError::IndexNotCovering {
                index: self.name.clone(),
                time: times.first().map(|t| t.to_rfc3339()).unwrap_or_default(),
                span: "empty".into(),
            });
        };
        let span = format!("{} to {}", first.0.to_rfc3339(), last.0.to_rfc3339());
        let mut out = Vec::with_capacity(times.len());
        let mut seg = 0usize;
        for &t in times {
            if t < first.0 || t > last.0 {
                return Err(FlightError::IndexNotCovering {
                    index: self.name.clone(),
                    time: t.to_rfc3339(),
                    span,
                });
            }
            // Times are usually ascending: move forward from the last segment, restart if not.
            if self.points.get(seg).is_none_or(|p| p.0 > t) {
                seg = 0;
            }
            while seg + 1 < self.points.len() && self.points[seg + 1].0 < t {
                seg += 1;
            }
            let (t0, v0) = self.points[seg];
            let value = match self.points.get(seg + 1) {
                Some(&(t1, v1)) if t1 > t0 => {
                    let f = t.seconds_since(t0) / t1.seconds_since(t0);
                    v0 + f.clamp(0.0, 1.0) * (v1 - v0)
                }
                _ => v0,
            };
            out.push(value);
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_and_interpolates() {
        let s = parse_index_csv(
            "time,dst_nt\n2026-06-01T00:00:00Z,-10\n2026-06-01T01:00:00Z,-20\n2026-06-01T03:00:00Z,-40\n",
        )
        .unwrap();
        assert_eq!(s.name, "dst_nt");
        let t = |x: &str| Epoch::parse_rfc3339(x).unwrap();
        let v = s
            .values_at(&[
                t("2026-06-01T00:30:00Z"),
                t("2026-06-01T02:00:00Z"),
                t("2026-06-01T03:00:00Z"),
                t("2026-06-01T00:00:00Z"),
            ])
            .unwrap();
        assert_eq!(v, vec![-15.0, -30.0, -40.0, -10.0]);
        let e = s.values_at(&[t("2026-06-01T03:00:01Z")]).unwrap_err();
        assert!(e.to_string().contains("2026-06-01T03:00:01Z"), "{e}");
        assert!(parse_index_csv("time,a,b\n2026-06-01T00:00:00Z,1,2\n").is_err());
        let e = parse_index_csv("time,dst_nt\n2026-06-01T00:00:00Z,NaN\n").unwrap_err();
        assert_eq!(e.line, 2);
        assert!(
            parse_index_csv("time,dst_nt\n2026-06-01T01:00:00Z,1\n2026-06-01T00:00:00Z,2\n")
                .is_err()
        );
    }
}
