//! The flight result of a model with nothing beyond the 9 parameters (no channel terms, no
//! external field, no selection): the plain pipeline's calibration
//! ([`crate::calibration::calibrate`], what a job without a flight model runs), with the
//! flight diagnostics added from its residuals: the correlations with the unmodelled
//! channels, the |magnetic latitude| and time, and their warnings.
//!
//! So the same data give the same numbers through the command line's flight model and
//! through a job, and the plain pipeline's treatment of repeated samples, outliers and noise
//! holds for flight data too.

use rayon::prelude::*;

use crate::calibration::linalg::{self, Vec3};
use crate::calibration::{self as cal, Method, Noise, Options};

use super::diagnostics::{SampleIndex, correlate_warning, correlations, names};
use super::types::{
    ExternalEstimate, ExternalModel, FlightCalibration, FlightData, FlightError, ModelOptions,
    Selection,
};

/// Samples per parallel task of the residual pass.
const CHUNK: usize = 1 << 15;

/// Calibrates `data` (validated) with the plain pipeline, as the consistent method, and
/// wraps the result with the flight diagnostics (see the module documentation).
pub(crate) fn calibrate(
    data: &FlightData,
    noise: Noise<'_>,
    options: &Options,
    model: &ModelOptions,
) -> Result<FlightCalibration, FlightError> {
    let options = Options {
        method: Method::Consistent,
        ..*options
    };
    let mut calibration = cal::calibrate(&data.samples, noise, &options)?;
    let (e, dirs, index) = residual_series(data, &calibration);
    let index = index.as_deref().map_or(SampleIndex::Every, SampleIndex::Of);
    let found = correlations(data, model, &e, &dirs, index);
    for c in &found {
        let strongest = c.coefficient.abs().max(c.bias_signature.unwrap_or(0.0));
        if strongest > c.threshold {
            calibration.warnings.push(correlate_warning(c));
        }
    }
    calibration.diagnostics.correlations = found;
    let base = calibration.estimated.len();
    let block = |m: &[[f64; 9]; 9]| -> Vec<Vec<f64>> {
        m[..base].iter().map(|row| row[..base].to_vec()).collect()
    };
    let covariance_full = block(&calibration.covariance);
    let covariance_full_newey_west = block(&calibration.diagnostics.covariance_newey_west);
    Ok(FlightCalibration {
        parameter_names: names(base, model),
        covariance_full,
        covariance_full_newey_west,
        aux: Vec::new(),
        aux_scale: Vec::new(),
        external: ExternalEstimate {
            model: ExternalModel::None,
            scale: None,
            vector_nt: None,
            sigma3: None,
        },
        selection: Selection {
            used: data.samples.len(),
            excluded_latitude: 0,
            excluded_mask: 0,
        },
        calibration,
    })
}

/// The residuals |(I+D)B_k − b| − |R_k| of the samples the fit kept (every sample not in
/// `rejected_indices`), in time order, with the calibrated directions (only when there are
/// channels to correlate with) and, when some samples were rejected, each residual's sample
/// index. Correlations need neither the noise scale nor the level shift, which are the same
/// for every sample. Every sample's residual is written in place, in parallel chunks; the
/// rejected ones (rarely any) are dropped after.
fn residual_series(
    data: &FlightData,
    calibration: &cal::Calibration,
) -> (Vec<f64>, Vec<Vec3>, Option<Vec<usize>>) {
    let n = data.samples.len();
    let with_directions = !data.channels.is_empty();
    let (m, b) = (calibration.correction, calibration.bias);
    // The calibrated vector of sample k and its length.
    let calibrated = |k: usize| -> (Vec3, f64) {
        let a: Vec3 = std::array::from_fn(|i| linalg::dot(&m[i], &data.samples[k].measured) - b[i]);
        (a, linalg::norm3(&a))
    };
    let residual = |k: usize, rho: f64| rho - data.samples[k].reference_magnitude;
    let mut e = vec![0.0; n];
    let mut dirs = vec![[0.0; 3]; if with_directions { n } else { 0 }];
    if with_directions {
        let chunks = e.par_chunks_mut(CHUNK).zip(dirs.par_chunks_mut(CHUNK));
        chunks.enumerate().for_each(|(c, (e, dirs))| {
            for (i, (v, u)) in e.iter_mut().zip(dirs).enumerate() {
                let k = c * CHUNK + i;
                let (a, rho) = calibrated(k);
                (*v, *u) = (residual(k, rho), a.map(|x| x / rho.max(f64::MIN_POSITIVE)));
            }
        });
    } else {
        e.par_chunks_mut(CHUNK).enumerate().for_each(|(c, e)| {
            for (i, v) in e.iter_mut().enumerate() {
                let k = c * CHUNK + i;
                *v = residual(k, calibrated(k).1);
            }
        });
    }
    if calibration.rejected_indices.is_empty() {
        return (e, dirs, None);
    }
    let mut rejected = vec![false; n];
    for &k in &calibration.rejected_indices {
        if let Some(r) = rejected.get_mut(k) {
            *r = true;
        }
    }
    let index: Vec<usize> = (0..n).filter(|&k| !rejected[k]).collect();
    let e = index.iter().map(|&k| e[k]).collect();
    let dirs = if with_directions {
        index.iter().map(|&k| dirs[k]).collect()
    } else {
        dirs
    };
    (e, dirs, Some(index))
}
