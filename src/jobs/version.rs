//! The stored form of a calibration version: parameters, correction, covariance, diagnostics,
//! warnings and provenance, and the difference to the version in force.

use sha2::{Digest, Sha256};

use crate::calibration::{Calibration, PARAMETER_NAMES};
use crate::geomag::igrf::Igrf14;
use crate::store::{CalibrationRecord, EphemerisRecord};
use crate::telemetry::TelemetrySample;
use crate::time::Epoch;

/// What a version records besides the calibration itself.
pub(crate) struct VersionContext<'a> {
    /// The job's window (start inclusive, end exclusive).
    pub window: (Epoch, Epoch),
    /// First and last sample instants and the sample count.
    pub samples: (Epoch, Epoch, usize),
    /// The ephemeris used.
    pub ephemeris: &'a EphemerisRecord,
    /// SHA-256 of the input samples.
    pub input_sha256: &'a str,
    /// The version in force before this one, if any.
    pub previous: Option<&'a CalibrationRecord>,
}

/// SHA-256 (hex) of the input samples in time order: for each sample, the instant as i64
/// nanoseconds and bx, by, bz as f64 nT, all little-endian (32 bytes per sample).
pub(crate) fn samples_sha256(samples: &[TelemetrySample]) -> String {
    let mut hasher = Sha256::new();
    for s in samples {
        hasher.update(s.time.unix_ns().to_le_bytes());
        for v in s.b_nt {
            hasher.update(v.to_le_bytes());
        }
    }
    hasher
        .finalize()
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// The JSON body of a version: the calibration's own JSON plus provenance and the difference
/// to the version in force.
pub(crate) fn body(c: &Calibration, ctx: &VersionContext<'_>) -> serde_json::Value {
    let mut body = serde_json::to_value(c)
        .unwrap_or_else(|e| serde_json::json!({ "serialization_error": e.to_string() }));
    let (first, last, count) = ctx.samples;
    let e = ctx.ephemeris;
    let extra = serde_json::json!({
        "window": { "start": ctx.window.0.to_rfc3339(), "end": ctx.window.1.to_rfc3339(),
                    "first_sample": first.to_rfc3339(), "last_sample": last.to_rfc3339(), "samples": count },
        "field_model": Igrf14::NAME,
        "ephemeris": { "id": e.id, "kind": e.kind, "frame": e.frame, "object_name": e.object_name, "sha256": e.sha256 },
        "software_version": concat!("magcal ", env!("CARGO_PKG_VERSION")),
        "input_sha256": ctx.input_sha256,
        "difference_to_approved": ctx.previous.map(|p| difference(c, p)),
    });
    if let (Some(map), serde_json::Value::Object(extra)) = (body.as_object_mut(), extra) {
        map.extend(extra);
    }
    body
}

/// Per-parameter difference to a previous version: Δ = new − old and Δ/σ with
/// σ = sqrt(σ_new² + σ_old²) (over the parameters both estimated).
fn difference(c: &Calibration, previous: &CalibrationRecord) -> serde_json::Value {
    let numbers = |key: &str| -> Vec<f64> {
        previous
            .body
            .get(key)
            .and_then(|v| v.as_array())
            .map(|a| a.iter().filter_map(|x| x.as_f64()).collect())
            .unwrap_or_default()
    };
    let old_sigma3 = numbers("sigma3");
    let old_bias = numbers("bias");
    let old_d: Vec<Vec<f64>> = previous
        .body
        .get("d")
        .and_then(|v| v.as_array())
        .map(|rows| {
            rows.iter()
                .map(|r| {
                    r.as_array()
                        .map(|a| a.iter().filter_map(|x| x.as_f64()).collect())
                        .unwrap_or_default()
                })
                .collect()
        })
        .unwrap_or_default();
    let get = |m: &Vec<Vec<f64>>, i: usize, j: usize| {
        m.get(i).and_then(|r| r.get(j)).copied().unwrap_or(0.0)
    };
    let old: [f64; 9] = [
        old_bias.first().copied().unwrap_or(0.0),
        old_bias.get(1).copied().unwrap_or(0.0),
        old_bias.get(2).copied().unwrap_or(0.0),
        get(&old_d, 0, 0),
        get(&old_d, 1, 1),
        get(&old_d, 2, 2),
        get(&old_d, 0, 1),
        get(&old_d, 0, 2),
        get(&old_d, 1, 2),
    ];
    let new = c.parameters();
    let mut entries = serde_json::Map::new();
    let mut max_units = 0.0_f64;
    for i in 0..9 {
        let s_new = c.sigma3[i] / 3.0;
        let s_old = old_sigma3.get(i).copied().unwrap_or(0.0) / 3.0;
        let sigma = (s_new * s_new + s_old * s_old).sqrt();
        let delta = new[i] - old[i];
        let units = if sigma > 0.0 { delta / sigma } else { 0.0 };
        if sigma > 0.0 {
            max_units = max_units.max(units.abs());
        }
        entries.insert(
            PARAMETER_NAMES[i].into(),
            serde_json::json!({ "delta": delta, "sigma_units": units }),
        );
    }
    serde_json::json!({ "version": previous.version, "parameters": entries, "max_abs_sigma_units": max_units })
}
