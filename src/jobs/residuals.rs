//! The residual series a job stores with its version (for the console's plots, served by
//! `GET .../calibrations/{version}/residuals`): the dipole latitude of every sample from the
//! reference stage, then one pass over the samples after the calibration that bins
//! |B| − |R| and |(I+D)B − b| − |R| ([`crate::calibration::residuals`]).
//!
//! For a flight model the "after" residual is that of its (b, D) alone (b0, the bias at the
//! channels' reference values, and D0), without the channel terms and the external field:
//! the model does not expose its own per-sample residual.

use crate::calibration::Calibration;
use crate::calibration::flight::{dipole_axis_ecef, magnetic_latitude_deg};
use crate::calibration::model::Params;
use crate::calibration::residuals::{Accumulator, residual_pair};
use crate::reference::ReferenceSample;
use crate::telemetry::TelemetrySample;
use crate::time::Epoch;

/// The dipole latitude (deg, single precision: 4 bytes a sample) at every sample of the
/// reference field, for the dipole axis of IGRF-14 at `first`.
pub(super) fn latitudes(field: &[ReferenceSample], first: Epoch) -> Result<Vec<f32>, String> {
    let axis = dipole_axis_ecef(first).map_err(|e| format!("dipole axis at {first}: {e}"))?;
    Ok(field
        .iter()
        .map(|r| magnetic_latitude_deg(&r.position_itrf_km, &axis) as f32)
        .collect())
}

/// The stored form of the residual series of `calibration` over the samples (telemetry,
/// |R| in nT and dipole latitude per sample, in time order); `None` (logged) when the inputs
/// do not line up, so the version is stored without a series rather than not at all.
pub(super) fn series(
    telemetry: &[TelemetrySample],
    reference_nt: &[f64],
    latitudes_deg: &[f32],
    calibration: &Calibration,
) -> Option<Vec<u8>> {
    let (Some(first), Some(last)) = (telemetry.first(), telemetry.last()) else {
        return None;
    };
    if reference_nt.len() != telemetry.len() || latitudes_deg.len() != telemetry.len() {
        tracing::warn!(
            samples = telemetry.len(),
            reference = reference_nt.len(),
            latitudes = latitudes_deg.len(),
            "residual series not computed: the inputs do not line up"
        );
        return None;
    }
    let p = Params::from_p(&calibration.parameters());
    let rms = calibration.residual_rms;
    let mut acc = Accumulator::new(
        first.time.unix_ns(),
        last.time.unix_ns(),
        rms.before,
        rms.after,
    );
    for ((s, &r), &lat) in telemetry.iter().zip(reference_nt).zip(latitudes_deg) {
        let (before, after) = residual_pair(&s.b_nt, r, &p);
        acc.push(s.time.unix_ns(), f64::from(lat), before, after);
    }
    let series = acc.finish();
    if series.skipped > 0 {
        tracing::warn!(
            skipped = series.skipped,
            "residual series: samples with a value that is not finite left out"
        );
    }
    Some(series.to_bytes())
}
