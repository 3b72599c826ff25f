//! The residual series a job stores with its version (for the console's plots, served by
//! `GET .../calibrations/{version}/residuals`): the dipole latitude of every sample from the
//! reference stage, then one pass over the samples after the calibration that bins
//! |B| − |R| and |(I+D)B − b| − |R| ([`crate::calibration::residuals`]).
//!
//! For a flight model the "after" residual is that of its (b, D) alone (b0, the bias at the
//! channels' reference values, and D0), without the channel terms and the external field:
//! the model does not expose its own per-sample residual.

use crate::calibration::flight::{dipole_axis_ecef, magnetic_latitude_deg};
use crate::calibration::model::Params;
use crate::calibration::residuals::{Accumulator, residual_pair};
use crate::calibration::{Calibration, Sample};
use crate::reference::track::TrackPoint;
use crate::time::Epoch;

/// The dipole latitude (deg, single precision: 4 bytes a sample) of every sample, for the
/// dipole axis of IGRF-14 at the first sample, filled from the reference stage.
pub(super) struct Latitudes {
    axis: [f64; 3],
    values: Vec<f32>,
}

impl Latitudes {
    /// Room for `samples` samples, the first at `first`.
    pub(super) fn new(first: Epoch, samples: usize) -> Result<Self, String> {
        let axis = dipole_axis_ecef(first).map_err(|e| format!("dipole axis at {first}: {e}"))?;
        Ok(Self {
            axis,
            values: vec![f32::NAN; samples],
        })
    }

    /// Sets sample `k`'s latitude from its reference point (position ITRF, i.e. ECEF), and
    /// returns it (deg, full precision, for the flight model's geometry).
    pub(super) fn set(&mut self, k: usize, point: &TrackPoint) -> f64 {
        let latitude = magnetic_latitude_deg(&point.position_itrf_km, &self.axis);
        if let Some(v) = self.values.get_mut(k) {
            *v = latitude as f32;
        }
        latitude
    }

    /// The unit dipole axis of IGRF-14 at the first sample, ECEF.
    pub(super) fn axis(&self) -> [f64; 3] {
        self.axis
    }

    /// The latitudes, deg, in sample order.
    pub(super) fn values(&self) -> &[f32] {
        &self.values
    }
}

/// The stored form of the residual series of `calibration` over the samples (instants,
/// measured B and |R| in nT, dipole latitude per sample, in time order); `None` (logged) when
/// the inputs do not line up, so the version is stored without a series rather than not at all.
pub(super) fn series(
    times: &[Epoch],
    samples: &[Sample],
    latitudes_deg: &[f32],
    calibration: &Calibration,
) -> Option<Vec<u8>> {
    let (Some(first), Some(last)) = (times.first(), times.last()) else {
        return None;
    };
    if samples.len() != times.len() || latitudes_deg.len() != times.len() {
        tracing::warn!(
            samples = samples.len(),
            times = times.len(),
            latitudes = latitudes_deg.len(),
            "residual series not computed: the inputs do not line up"
        );
        return None;
    }
    let p = Params::from_p(&calibration.parameters());
    let rms = calibration.residual_rms;
    let mut acc = Accumulator::new(first.unix_ns(), last.unix_ns(), rms.before, rms.after);
    for ((t, s), &lat) in times.iter().zip(samples).zip(latitudes_deg) {
        let (before, after) = residual_pair(&s.measured, s.reference_magnitude, &p);
        acc.push(t.unix_ns(), f64::from(lat), before, after);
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
