//! The stored form of a calibration version: parameters, correction, covariance, diagnostics,
//! warnings and provenance, and the difference to the version in force.

use std::collections::BTreeMap;

use sha2::{Digest, Sha256};

use crate::calibration::flight::{Channel, FlightCalibration};
use crate::calibration::{Calibration, PARAMETER_NAMES, VectorCalibration};
use crate::geomag::igrf::Igrf14;
use crate::orbit::{EphemerisKind, Frame};
use crate::store::{
    AttitudeSpanUsed, CalibrationRecord, Difference, EarthOrientationUsed, EphemerisRecord,
    EphemerisSpanUsed, EphemerisUsed, IndexRecord, IndexUsed, JobModel, NamedParameter,
    ParameterDifference, StoredVersion, VersionModel, VersionVector, VersionWindow,
};
use crate::telemetry::TelemetrySample;
use crate::time::Epoch;

use super::attitude::AttitudeServed;
use super::ephemerides::Served;

/// What a version records besides the calibration itself.
pub struct VersionContext<'a> {
    /// The job's window (start inclusive, end exclusive).
    pub window: (Epoch, Epoch),
    /// First and last sample instants and the sample count.
    pub samples: (Epoch, Epoch, usize),
    /// The ephemerides used, in the order of first use (at least one).
    pub ephemerides: &'a [Served],
    /// The Earth-orientation table used, if any.
    pub earth_orientation: Option<&'a EarthOrientationUsed>,
    /// SHA-256 of the input samples.
    pub input_sha256: &'a str,
    /// The version in force before this one, if any.
    pub previous: Option<&'a CalibrationRecord>,
    /// The flight model of the job, when it has one.
    pub flight: Option<FlightContext<'a>>,
    /// The vector fit, for a job of method `vector`.
    pub vector: Option<VectorContext<'a>>,
}

/// What a vector version records besides the (b, D) calibration.
pub struct VectorContext<'a> {
    /// The vector calibration (its `calibration` is the one given to [`document`]).
    pub result: &'a VectorCalibration,
    /// The attitude histories that served the samples, in the order of first use.
    pub attitudes: &'a [AttitudeServed],
    /// Samples left out by the gap limit.
    pub excluded_gap: usize,
    /// The gap limit, s.
    pub max_gap_s: f64,
}

/// The vector member of a version.
pub fn version_vector(v: &VectorContext<'_>) -> VersionVector {
    let r = v.result;
    VersionVector {
        rotation: r.rotation,
        misalignment: r.misalignment.clone(),
        aux: r.aux.clone(),
        residual_rms_nt: r.residual_rms_nt,
        time_shift_s: r.time_shift_s,
        time_shift_sigma3_s: r.time_shift_sigma3_s,
        scalar_check: r.scalar_check.clone(),
        parameter_names: r.parameter_names.clone(),
        covariance_full: r.covariance_full.clone(),
        covariance_full_newey_west: r.covariance_full_newey_west.clone(),
        attitudes: v
            .attitudes
            .iter()
            .map(|a| AttitudeSpanUsed {
                id: a.record.id,
                kind: a.record.kind,
                frames: a.record.frames.clone(),
                object_name: a.record.object_name.clone(),
                sha256: a.record.sha256.clone(),
                first: a.first,
                last: a.last,
                samples: a.samples,
            })
            .collect(),
        excluded_attitude_gap: v.excluded_gap,
        max_attitude_gap_s: v.max_gap_s,
    }
}

/// What a flight-model version records besides the 9-parameter calibration.
pub struct FlightContext<'a> {
    /// The flight calibration (its `calibration` is the one given to [`document`]).
    pub result: &'a FlightCalibration,
    /// The job's options.
    pub options: &'a JobModel,
    /// The index series read for `external` `index:NAME`.
    pub index: Option<&'a IndexRecord>,
}

/// The flight-model member of a version.
pub fn version_model(f: &FlightContext<'_>) -> VersionModel {
    let r = f.result;
    let values = r.parameters_full();
    let parameters = r
        .parameter_names
        .iter()
        .enumerate()
        .skip(PARAMETER_NAMES.len())
        .map(|(i, name)| {
            let variance = r
                .covariance_full
                .get(i)
                .and_then(|row| row.get(i))
                .copied()
                .unwrap_or(0.0);
            let sigma = variance.max(0.0).sqrt();
            NamedParameter {
                name: name.clone(),
                value: values.get(i).copied().unwrap_or(f64::NAN),
                sigma,
                sigma3: 3.0 * sigma,
            }
        })
        .collect();
    VersionModel {
        options: f.options.clone(),
        index: f.index.map(|i| IndexUsed {
            name: i.name.clone(),
            value_column: i.value_column.clone(),
            sha256: i.sha256.clone(),
            start: i.start,
            end: i.end,
        }),
        aux: r.aux.clone(),
        aux_scale: r.aux_scale.clone(),
        external: r.external.clone(),
        selection: r.selection,
        parameters,
        parameter_names: r.parameter_names.clone(),
        covariance_full: r.covariance_full.clone(),
        covariance_full_newey_west: r.covariance_full_newey_west.clone(),
    }
}

/// SHA-256 (hex) of the input samples in time order: for each sample, the instant as i64
/// nanoseconds and bx, by, bz as f64 nT, all little-endian (32 bytes per sample).
pub fn samples_sha256(samples: &[TelemetrySample]) -> String {
    hex(hash_samples(samples))
}

/// The magic that opens the channel trailer of [`input_sha256`] (16 bytes).
const AUX_MAGIC: &[u8; 16] = b"magcal-aux-v1\0\0\0";

/// SHA-256 (hex) of the input samples and their auxiliary channels (`channels[c].values[k]`
/// belongs to `samples[k]`, `NAN` where sample `k` lacks channel `c`).
///
/// Without any channel value (no channel, or only `NAN`s) this is [`samples_sha256`], bit for
/// bit, so versions computed before channels existed keep their input SHA-256. Otherwise the
/// hashed bytes are those of [`samples_sha256`] followed by a trailer, all little-endian:
/// the 16 bytes `magcal-aux-v1\0\0\0`; the number of channels with a value (u32); for each of
/// them in byte order of their names: the name's length (u32), the name (UTF-8), and one f64 per
/// sample (absent: the NaN 0x7FF8000000000000); zero bytes up to a trailer length of 16 modulo
/// 32; and the trailer's length (u64, these 8 bytes included). Sample bytes come in multiples of
/// 32, so an input with channels never hashes the same bytes as one without, and the final
/// length separates the samples from the trailer.
///
/// A channel whose length is not the sample count is an error naming it.
pub fn input_sha256(samples: &[TelemetrySample], channels: &[Channel]) -> Result<String, String> {
    let mut present: Vec<&Channel> = Vec::with_capacity(channels.len());
    for c in channels {
        if c.values.len() != samples.len() {
            return Err(format!(
                "channel {:?} has {} values for {} samples",
                c.name,
                c.values.len(),
                samples.len()
            ));
        }
        if c.values.iter().any(|v| !v.is_nan()) {
            present.push(c);
        }
    }
    let mut hasher = hash_samples(samples);
    if present.is_empty() {
        return Ok(hex(hasher));
    }
    present.sort_by(|a, b| a.name.as_bytes().cmp(b.name.as_bytes()));
    let mut len: u64 = 0;
    let mut put = |hasher: &mut Sha256, bytes: &[u8]| {
        hasher.update(bytes);
        len += bytes.len() as u64;
        len
    };
    put(&mut hasher, AUX_MAGIC);
    let count = u32::try_from(present.len()).unwrap_or(u32::MAX);
    put(&mut hasher, &count.to_le_bytes());
    let mut written = 0;
    for c in present {
        let name = c.name.as_bytes();
        let name_len = u32::try_from(name.len()).unwrap_or(u32::MAX);
        put(&mut hasher, &name_len.to_le_bytes());
        written = put(&mut hasher, name);
        for &v in &c.values {
            let v = if v.is_nan() { f64::NAN } else { v };
            written = put(&mut hasher, &v.to_le_bytes());
        }
    }
    let pad = (16 + 64 - (written + 8) % 32) % 32;
    let len = put(&mut hasher, &vec![0u8; usize::try_from(pad).unwrap_or(0)]);
    let total = len + 8;
    hasher.update(total.to_le_bytes());
    Ok(hex(hasher))
}

fn hash_samples(samples: &[TelemetrySample]) -> Sha256 {
    let mut hasher = Sha256::new();
    for s in samples {
        hasher.update(s.time.unix_ns().to_le_bytes());
        for v in s.b_nt {
            hasher.update(v.to_le_bytes());
        }
    }
    hasher
}

fn hex(hasher: Sha256) -> String {
    hasher
        .finalize()
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// The stored document of a version: the calibration plus provenance and the difference to
/// the version in force.
pub fn document(c: &Calibration, ctx: &VersionContext<'_>) -> Result<StoredVersion, String> {
    let (first, last, count) = ctx.samples;
    let ephemerides: Vec<EphemerisSpanUsed> = ctx
        .ephemerides
        .iter()
        .map(|s| {
            Ok(EphemerisSpanUsed {
                ephemeris: ephemeris_used(&s.record)?,
                first: s.first,
                last: s.last,
                samples: s.samples,
            })
        })
        .collect::<Result<_, String>>()?;
    let ephemeris = ephemerides
        .first()
        .map(|e| e.ephemeris.clone())
        .ok_or("no ephemeris served the samples")?;
    Ok(StoredVersion {
        method: c.method,
        fit: c.fit,
        estimated: c.estimated.iter().map(|n| n.to_string()).collect(),
        bias: c.bias,
        d: c.d,
        correction: c.correction,
        covariance: c.covariance,
        sigma3: c.sigma3,
        iterations: c.iterations,
        eta_history: c.eta_history.clone(),
        converged: c.converged,
        condition_number: c.condition_number,
        noise: c.noise,
        residual_rms: c.residual_rms,
        chi_square: c.chi_square,
        samples: c.samples,
        rejected_indices: c.rejected_indices.clone(),
        centered_step: c.centered_step,
        direction_spread_deg: c.direction_spread_deg,
        observability: Some(c.observability.clone()),
        fit_selection: c.fit_selection.clone(),
        diagnostics: Some(c.diagnostics.clone()),
        warnings: c.warnings.clone(),
        window: VersionWindow {
            start: ctx.window.0,
            end: ctx.window.1,
            first_sample: first,
            last_sample: last,
            samples: count,
        },
        field_model: Igrf14::NAME.to_string(),
        ephemeris,
        ephemerides,
        earth_orientation: ctx.earth_orientation.cloned(),
        software_version: concat!("magcal ", env!("CARGO_PKG_VERSION")).to_string(),
        input_sha256: ctx.input_sha256.to_string(),
        difference_to_approved: ctx.previous.map(|p| difference(c, &p.body, p.version)),
        model: ctx.flight.as_ref().map(|f| version_model(f)),
        vector: ctx.vector.as_ref().map(version_vector),
    })
}

/// The record of a stored ephemeris as a version states it.
fn ephemeris_used(e: &EphemerisRecord) -> Result<EphemerisUsed, String> {
    let kind: EphemerisKind = serde_json::from_value(serde_json::Value::String(e.kind.clone()))
        .map_err(|err| format!("ephemeris {}: kind {:?}: {err}", e.id, e.kind))?;
    let frame = e
        .frame
        .as_deref()
        .map(|f| Frame::from_name(f).ok_or_else(|| format!("ephemeris {}: frame {f:?}", e.id)))
        .transpose()?;
    Ok(EphemerisUsed {
        id: e.id,
        kind,
        frame,
        object_name: e.object_name.clone(),
        sha256: e.sha256.clone(),
    })
}

/// Per-parameter difference to a previous version: Δ = new − old and Δ/σ with
/// σ = sqrt(σ_new² + σ_old²); the largest |Δ/σ| is over the parameters either estimated.
fn difference(c: &Calibration, previous: &StoredVersion, version: i64) -> Difference {
    let (new, old) = (c.parameters(), previous.parameters());
    let mut parameters = BTreeMap::new();
    let mut max_units = 0.0_f64;
    for (i, name) in PARAMETER_NAMES.iter().enumerate() {
        let (s_new, s_old) = (c.sigma3[i] / 3.0, previous.sigma3[i] / 3.0);
        let sigma = (s_new * s_new + s_old * s_old).sqrt();
        let delta = new[i] - old[i];
        let units = if sigma > 0.0 { delta / sigma } else { 0.0 };
        if sigma > 0.0 {
            max_units = max_units.max(units.abs());
        }
        parameters.insert(
            name.to_string(),
            ParameterDifference {
                delta,
                sigma_units: units,
            },
        );
    }
    Difference {
        version,
        parameters,
        max_abs_sigma_units: max_units,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn samples() -> Vec<TelemetrySample> {
        (0..3)
            .map(|k| TelemetrySample {
                time: Epoch::from_unix_ns(1_780_000_000_000_000_000 + k * 1_000_000_000),
                b_nt: [20000.0 + k as f64, -5000.5, 41000.25],
            })
            .collect()
    }

    fn channel(name: &str, values: &[f64]) -> Channel {
        Channel {
            name: name.into(),
            values: values.to_vec(),
        }
    }

    #[test]
    fn samples_without_channels_hash_as_before() {
        let s = samples();
        // The digest of the 96 bytes of these samples, as `samples_sha256` always gave it.
        let old = samples_sha256(&s);
        assert_eq!(input_sha256(&s, &[]).unwrap(), old);
        let absent = channel("temp_c", &[f64::NAN; 3]);
        assert_eq!(input_sha256(&s, &[absent]).unwrap(), old);
        let mut bytes = Vec::new();
        for x in &s {
            bytes.extend_from_slice(&x.time.unix_ns().to_le_bytes());
            for v in x.b_nt {
                bytes.extend_from_slice(&v.to_le_bytes());
            }
        }
        assert_eq!(old, hex(Sha256::new_with_prefix(&bytes)));
    }

    #[test]
    fn channels_are_covered_order_free_and_checked() {
        let s = samples();
        let old = samples_sha256(&s);
        let t = channel("temp_c", &[20.0, f64::NAN, 21.0]);
        let i = channel("i_a", &[0.5, 0.5, 0.5]);
        let with = input_sha256(&s, &[t.clone(), i.clone()]).unwrap();
        assert_ne!(with, old);
        assert_eq!(input_sha256(&s, &[i.clone(), t.clone()]).unwrap(), with);
        let t2 = channel("temp_c", &[20.0, f64::NAN, 21.000000000000004]);
        assert_ne!(input_sha256(&s, &[t2, i.clone()]).unwrap(), with);
        let t3 = channel("temp_c", &[20.0, 0.0, 21.0]);
        assert_ne!(input_sha256(&s, &[t3, i.clone()]).unwrap(), with);
        let renamed = channel("temp_k", &[20.0, f64::NAN, 21.0]);
        assert_ne!(input_sha256(&s, &[renamed, i]).unwrap(), with);
        let e = input_sha256(&s, &[channel("temp_c", &[1.0])]).unwrap_err();
        assert!(e.contains("temp_c") && e.contains("1 values for 3"), "{e}");
    }
}
