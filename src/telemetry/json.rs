//! Telemetry JSON: an array of `{"time": RFC 3339, "b_nt": [x, y, z]}` objects
//! (`application/json`), or one such object per line (`application/x-ndjson`). Other fields
//! of an object are ignored.

use serde::Deserialize;

use super::{TelemetryError, TelemetrySample};
use crate::time::Epoch;

#[derive(Deserialize)]
struct RawSample {
    time: String,
    b_nt: [f64; 3],
}

impl RawSample {
    fn into_sample(self, location: impl Fn() -> String) -> Result<TelemetrySample, TelemetryError> {
        let time = Epoch::parse_rfc3339(&self.time).map_err(|e| TelemetryError::Json {
            location: format!("{}, field \"time\"", location()),
            message: e.to_string(),
        })?;
        Ok(TelemetrySample {
            time,
            b_nt: self.b_nt,
        })
    }
}

/// Reads a JSON array of samples.
pub fn parse_array(text: &[u8]) -> Result<Vec<TelemetrySample>, TelemetryError> {
    let raw: Vec<RawSample> = serde_json::from_slice(text).map_err(|e| TelemetryError::Json {
        location: format!("line {}, column {}", e.line(), e.column()),
        message: e.to_string(),
    })?;
    raw.into_iter()
        .enumerate()
        .map(|(i, r)| r.into_sample(|| format!("element {i}")))
        .collect()
}

/// An incremental NDJSON reader: one object per line; blank lines are skipped.
#[derive(Debug, Default)]
pub struct NdjsonTelemetry;

impl NdjsonTelemetry {
    /// Reads one line (1-based number `line`).
    pub fn line(
        &mut self,
        line: usize,
        text: &str,
    ) -> Result<Option<TelemetrySample>, TelemetryError> {
        if text.trim().is_empty() {
            return Ok(None);
        }
        let raw: RawSample = serde_json::from_str(text).map_err(|e| TelemetryError::Json {
            location: format!("line {line}"),
            message: e.to_string(),
        })?;
        raw.into_sample(|| format!("line {line}")).map(Some)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn array_and_ndjson() {
        let a = parse_array(br#"[{"time":"2026-01-01T00:00:00Z","b_nt":[1,2,3],"x":1}]"#).unwrap();
        assert_eq!(a[0].b_nt, [1.0, 2.0, 3.0]);
        let e = parse_array(br#"[{"time":"2026-01-01T00:00:00Z","b_nt":[1,2]}]"#).unwrap_err();
        assert!(e.to_string().starts_with("line 1, column"), "{e}");
        let e = parse_array(
            br#"[{"time":"2026-01-01T00:00:00Z","b_nt":[1,2,3]},{"time":"x","b_nt":[1,2,3]}]"#,
        )
        .unwrap_err();
        assert!(
            e.to_string().starts_with("element 1, field \"time\""),
            "{e}"
        );
        let mut r = NdjsonTelemetry;
        assert!(r.line(1, "").unwrap().is_none());
        assert!(
            r.line(2, r#"{"time":"2026-01-01T00:00:00Z","b_nt":[1,2,3]}"#)
                .unwrap()
                .is_some()
        );
        let e = r.line(3, r#"{"time":"2026-01-01T00:00:00Z"}"#).unwrap_err();
        assert!(e.to_string().starts_with("line 3:"), "{e}");
    }
}
