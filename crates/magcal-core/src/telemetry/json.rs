//! Telemetry JSON: an array of `{"time": RFC 3339, "b_nt": [x, y, z]}` objects
//! (`application/json`), or one such object per line (`application/x-ndjson`). Other fields
//! of an object are ignored.
//!
//! A sample may carry auxiliary channels: `"aux": {"temp_c": 21.5, "mtq_on": 1}`, an object of
//! finite numbers named by the channel (names as in [`super::aux`]). Channel sets may differ
//! between samples: a channel a sample does not list is absent for that sample (`NAN` in its
//! column, and no member in the read-back), and `"aux": null` or no `aux` means no channel.
//! A value that is not a number (`null`, a string, …) or a repeated name is an error naming the
//! element (array) or line (NDJSON) and the channel.

use std::fmt;

use serde::de::{Error as _, MapAccess, Visitor};
use serde::{Deserialize, Deserializer};

use super::aux::{AuxColumns, TelemetryBatch};
use super::{TelemetryError, TelemetrySample};
use crate::time::Epoch;

#[derive(Deserialize)]
struct RawSample {
    time: String,
    b_nt: [f64; 3],
    #[serde(default)]
    aux: Option<RawAux>,
}

/// The `aux` object as written: (name, value) in order, values not yet checked.
struct RawAux(Vec<(String, serde_json::Value)>);

impl<'de> Deserialize<'de> for RawAux {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = RawAux;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("an object of channel values")
            }
            fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<RawAux, A::Error> {
                let mut out = Vec::new();
                while let Some(name) = map.next_key::<String>()? {
                    // A value serde_json cannot read (`NaN`, 1e999) is named by its channel.
                    let value = map
                        .next_value::<serde_json::Value>()
                        .map_err(|e| A::Error::custom(format!("channel {name:?}: {e}")))?;
                    out.push((name, value));
                }
                Ok(RawAux(out))
            }
        }
        d.deserialize_map(V)
    }
}

impl RawSample {
    /// The sample, its channels appended to `aux` as a new row.
    fn into_sample(
        self,
        aux: &mut AuxColumns,
        location: impl Fn() -> String,
    ) -> Result<TelemetrySample, TelemetryError> {
        let time = Epoch::parse_rfc3339(&self.time).map_err(|e| TelemetryError::Json {
            location: format!("{}, field \"time\"", location()),
            message: e.to_string(),
        })?;
        let values = self.aux.map(|a| a.0).unwrap_or_default();
        let mut checked = Vec::with_capacity(values.len());
        for (i, (name, value)) in values.iter().enumerate() {
            let bad = |message: String| TelemetryError::Json {
                location: format!("{}, channel {name:?}", location()),
                message,
            };
            if values.iter().take(i).any(|(n, _)| n == name) {
                return Err(bad("the channel appears twice in \"aux\"".into()));
            }
            let v = value
                .as_f64()
                .ok_or_else(|| bad(format!("{value} is not a number")))?;
            if !v.is_finite() {
                return Err(bad(format!("{value} is not finite")));
            }
            checked.push((name.as_str(), v));
        }
        // Check every name before the row is added, so an error leaves `aux` as it was.
        for (name, _) in &checked {
            if !aux.channels().iter().any(|c| c.name == *name) {
                super::aux::check_channel_name(name).map_err(|message| TelemetryError::Json {
                    location: format!("{}, channel {name:?}", location()),
                    message,
                })?;
            }
        }
        let new = checked
            .iter()
            .filter(|(n, _)| !aux.channels().iter().any(|c| c.name == *n))
            .count();
        if aux.channels().len() + new > super::aux::MAX_CHANNELS {
            return Err(TelemetryError::Json {
                location: format!("{}, field \"aux\"", location()),
                message: format!(
                    "more than {} distinct channels in the input",
                    super::aux::MAX_CHANNELS
                ),
            });
        }
        aux.push_row();
        for (name, v) in checked {
            aux.set_last(name, v)
                .map_err(|message| TelemetryError::Json {
                    location: format!("{}, channel {name:?}", location()),
                    message,
                })?;
        }
        Ok(TelemetrySample {
            time,
            b_nt: self.b_nt,
        })
    }
}

/// Reads a JSON array of samples.
pub fn parse_array(text: &[u8]) -> Result<TelemetryBatch, TelemetryError> {
    let raw: Vec<RawSample> = serde_json::from_slice(text).map_err(|e| TelemetryError::Json {
        location: format!("line {}, column {}", e.line(), e.column()),
        message: e.to_string(),
    })?;
    let mut aux = AuxColumns::new();
    let samples = raw
        .into_iter()
        .enumerate()
        .map(|(i, r)| r.into_sample(&mut aux, || format!("element {i}")))
        .collect::<Result<_, _>>()?;
    Ok(TelemetryBatch { samples, aux })
}

/// An incremental NDJSON reader: one object per line; blank lines are skipped. Row `k` of
/// [`Self::aux`] belongs to the `k`-th sample returned.
#[derive(Debug, Default)]
pub struct NdjsonTelemetry {
    aux: AuxColumns,
}

impl NdjsonTelemetry {
    /// A reader with no samples read.
    pub fn new() -> Self {
        Self::default()
    }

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
        raw.into_sample(&mut self.aux, || format!("line {line}"))
            .map(Some)
    }

    /// The channels of the samples returned so far.
    pub fn aux(&self) -> &AuxColumns {
        &self.aux
    }

    /// The channels of the samples returned, ending the reader.
    pub fn into_aux(self) -> AuxColumns {
        self.aux
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn array_and_ndjson() {
        let a = parse_array(br#"[{"time":"2026-01-01T00:00:00Z","b_nt":[1,2,3],"x":1}]"#).unwrap();
        assert_eq!(a.samples[0].b_nt, [1.0, 2.0, 3.0]);
        assert!(a.aux.is_empty());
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
        let mut r = NdjsonTelemetry::new();
        assert!(r.line(1, "").unwrap().is_none());
        assert!(
            r.line(2, r#"{"time":"2026-01-01T00:00:00Z","b_nt":[1,2,3]}"#)
                .unwrap()
                .is_some()
        );
        let e = r.line(3, r#"{"time":"2026-01-01T00:00:00Z"}"#).unwrap_err();
        assert!(e.to_string().starts_with("line 3:"), "{e}");
    }

    #[test]
    fn aux_channels_may_differ_between_samples() {
        let a = parse_array(
            br#"[{"time":"2026-01-01T00:00:00Z","b_nt":[1,2,3],"aux":{"temp_c":21.5}},
                 {"time":"2026-01-01T00:00:01Z","b_nt":[1,2,3]},
                 {"time":"2026-01-01T00:00:02Z","b_nt":[1,2,3],"aux":{"mtq_on":1,"temp_c":-3}}]"#,
        )
        .unwrap();
        assert_eq!(a.aux.rows(), 3);
        assert_eq!(a.aux.row(0).collect::<Vec<_>>(), [("temp_c", 21.5)]);
        assert_eq!(a.aux.row(1).count(), 0);
        assert_eq!(
            a.aux.row(2).collect::<Vec<_>>(),
            [("temp_c", -3.0), ("mtq_on", 1.0)]
        );
        let mut r = NdjsonTelemetry::new();
        r.line(
            1,
            r#"{"time":"2026-01-01T00:00:00Z","b_nt":[1,2,3],"aux":null}"#,
        )
        .unwrap();
        r.line(
            2,
            r#"{"time":"2026-01-01T00:00:01Z","b_nt":[1,2,3],"aux":{"i_a":0.5}}"#,
        )
        .unwrap();
        let aux = r.into_aux();
        assert_eq!(aux.rows(), 2);
        assert!(aux.channels()[0].values[0].is_nan());
        assert_eq!(aux.channels()[0].values[1], 0.5);
    }

    #[test]
    fn a_bad_channel_value_names_the_element_or_line_and_the_channel() {
        let e = parse_array(
            br#"[{"time":"2026-01-01T00:00:00Z","b_nt":[1,2,3]},{"time":"2026-01-01T00:00:01Z","b_nt":[1,2,3],"aux":{"temp_c":"hot"}}]"#,
        )
        .unwrap_err();
        assert_eq!(
            e.to_string(),
            r#"element 1, channel "temp_c": "hot" is not a number"#
        );
        let mut r = NdjsonTelemetry::new();
        for (n, aux, want) in [
            (
                4,
                r#"{"temp_c":null}"#,
                r#"line 4, channel "temp_c": null is not a number"#,
            ),
            (
                5,
                r#"{"t":1,"t":2}"#,
                r#"line 5, channel "t": the channel appears twice"#,
            ),
            (
                6,
                r#"{"bad name":1}"#,
                r#"line 6, channel "bad name": channel name"#,
            ),
            (7, r#"[1]"#, "line 7: invalid type"),
        ] {
            let text = format!(r#"{{"time":"2026-01-01T00:00:00Z","b_nt":[1,2,3],"aux":{aux}}}"#);
            let e = r.line(n, &text).unwrap_err();
            assert!(e.to_string().starts_with(want), "{e}");
        }
        assert_eq!(r.aux().rows(), 0, "a rejected line adds no row");
        // JSON has no literal for a non-finite number: one too large for f64, or a NaN token,
        // is refused, naming the line and the channel.
        for (n, value) in [(8, "1e999"), (9, "NaN"), (10, "-Infinity")] {
            let text = format!(
                r#"{{"time":"2026-01-01T00:00:00Z","b_nt":[1,2,3],"aux":{{"t":{value}}}}}"#
            );
            let e = r.line(n, &text).unwrap_err();
            assert!(
                e.to_string()
                    .starts_with(&format!("line {n}: channel \"t\": ")),
                "{e}"
            );
        }
    }
}
