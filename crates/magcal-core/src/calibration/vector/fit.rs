//! The corrected-score objective of the vector fit and its fitting steps.
//!
//! Noise in E_k also sits in the D columns of the Jacobian: at the truth
//! E[Σ J̃_kᵀ r̃_k] = N s_w² κ with κ = [G11, G22, G33, 2G12, 2G13, 2G23] on the D entries
//! (G = (I + D)⁻¹) and zero elsewhere, which the estimating function subtracts (the corrected
//! score). The white level s_w² comes from the first differences of the residuals,
//! tr(M P Mᵀ)/(6 N_pairs), the total level from the residuals themselves.

use crate::calibration::flight::dense::{Cholesky, Matrix};
use crate::calibration::flight::model::chunks;
use crate::calibration::flight::{
    AuxTerm, FlightCalibration, FlightData, ModelOptions, calibrate_flight,
};
use crate::calibration::linalg;
use crate::calibration::noise::{Levels, MIN_S2};
use crate::calibration::pipeline;
use crate::calibration::solver::{self, Evaluation};
use crate::calibration::{Calibration, CalibrationError, Method, Noise, Options, Sample, halves};

use rayon::prelude::*;

use super::assemble;
use super::checks;
use super::rotation;
use super::types::{VectorCalibration, VectorData, VectorError, VectorOptions};

pub(crate) use super::model::{Layout, Model, Rows, model, params_of, product, residual, trace};
use super::model::{dot, mat_vec, zero_rows};
use super::samples::prepare;
pub(crate) use super::samples::{Prepared, Sums, accumulate};

/// The levels at `model` from the sums.
fn estimate_levels(sums: &Sums, model: &Model, n: usize) -> Levels {
    let dof = (3 * sums.count).saturating_sub(n).max(1) as f64;
    let total = (trace(&model.m, &sums.s, &model.m) / dof).max(MIN_S2);
    let white = if sums.pairs > 0 {
        trace(&model.m, &sums.p, &model.m) / (6.0 * sums.pairs as f64)
    } else {
        total
    }
    .max(MIN_S2);
    Levels {
        white: white.min(total),
        total,
    }
}

/// The objective as the shared iteration sees it.
struct Objective<'a> {
    layout: Layout,
    sums: &'a Sums,
    levels: Levels,
    estimate_noise: bool,
}

impl solver::Objective for Objective<'_> {
    type Sums = Model;

    fn dim(&self) -> usize {
        self.layout.dim()
    }

    fn pass(&mut self, theta: &[f64]) -> Result<Option<Model>, CalibrationError> {
        let n = self.layout.dim();
        if 3 * self.sums.count < n + usize::from(self.estimate_noise) {
            return Err(CalibrationError::TooFewSamples {
                samples: self.sums.count,
                parameters: n,
            });
        }
        Ok(theta
            .iter()
            .all(|v| v.is_finite())
            .then(|| model(&self.layout, theta)))
    }

    fn reweight(&mut self, model: &Model) {
        if self.estimate_noise {
            self.levels = estimate_levels(self.sums, model, self.layout.dim());
        }
    }

    fn evaluate(&self, model: &Model) -> Evaluation {
        let n = self.layout.dim();
        let Levels { white, total } = self.levels;
        let s = &self.sums.s;
        let ms: Vec<Vec<f64>> = (0..3).map(|i| mat_vec(s, &model.m[i])).collect();
        let raw = (0..3).map(|i| dot(&model.m[i], &ms[i])).sum::<f64>();
        let ratio = white / total;
        let count = self.sums.count as f64;
        let correction: Vec<f64> = model.kappa.iter().map(|k| k * ratio * count).collect();
        let score: Vec<f64> = (0..n)
            .map(|a| {
                (0..3).map(|i| dot(&model.dm[a][i], &ms[i])).sum::<f64>() / total - correction[a]
            })
            .collect();
        let mut information = Matrix::zeros(n);
        let t: Vec<Vec<Vec<f64>>> = (0..n)
            .map(|a| (0..3).map(|i| mat_vec(s, &model.dm[a][i])).collect())
            .collect();
        for a in 0..n {
            for b in a..n {
                let v = (0..3).map(|i| dot(&model.dm[b][i], &t[a][i])).sum::<f64>() / total;
                *information.at_mut(a, b) = v;
                *information.at_mut(b, a) = v;
            }
        }
        let dof = (3 * self.sums.count).saturating_sub(n).max(1) as f64;
        Evaluation {
            information,
            score,
            cost: 0.5 * raw / total,
            correction,
            misfit: raw / total / dof,
        }
    }
}

/// The end of the iteration on one sample set.
pub(crate) struct Fit {
    pub theta: Vec<f64>,
    pub information: Matrix,
    pub covariance: Matrix,
    pub levels: Levels,
    pub iterations: usize,
    pub eta_history: Vec<f64>,
    pub converged: bool,
}

/// The corrected-score iteration from `start` on the samples summed in `sums`.
fn iterate(
    layout: Layout,
    sums: &Sums,
    start: &[f64],
    levels: Levels,
    estimate_noise: bool,
    options: &Options,
) -> Result<Fit, CalibrationError> {
    let mut objective = Objective {
        layout,
        sums,
        levels,
        estimate_noise,
    };
    let out = solver::run(&mut objective, start, pipeline::settings(options), |t| {
        params_of(&layout, t).is_admissible()
    })?;
    if estimate_noise {
        // The levels at the final iterate (the iteration leaves those of the one before).
        objective.levels = estimate_levels(sums, &model(&layout, &out.theta), layout.dim());
    }
    let information = objective.evaluate(&model(&layout, &out.theta)).information;
    let chol =
        Cholesky::factor(&information).ok_or_else(|| CalibrationError::SingularInformation {
            what: "information of the vector fit (the attitude does not vary enough?)".into(),
        })?;
    Ok(Fit {
        theta: out.theta,
        covariance: chol.inverse(),
        information,
        levels: objective.levels,
        iterations: out.iterations,
        eta_history: out.eta_history,
        converged: out.converged,
    })
}

use solver::Objective as _;

/// Whether each sample's residual components are all within `threshold` σ (robust rounds).
fn within(prep: &Prepared, theta: &[f64], levels: Levels, threshold: f64) -> Vec<bool> {
    let model = model(&prep.layout, theta);
    let limit = threshold * levels.total.sqrt();
    let nf = prep.layout.features();
    let parts: Vec<Vec<bool>> = chunks(prep.len())
        .map(|range| {
            let mut f = vec![0.0; nf];
            range
                .map(|k| {
                    prep.features(k, &mut f);
                    residual(&model.m, &f).iter().all(|v| v.abs() <= limit)
                })
                .collect()
        })
        .collect();
    parts.concat()
}

/// How the noise enters.
#[derive(Debug, Clone, Copy)]
pub(crate) enum NoiseMode {
    /// Known variance (scaled).
    Known(f64),
    /// Estimated, starting from these levels.
    Unknown(Levels),
}

/// What the result needs besides the fit.
pub(crate) struct Context<'a> {
    pub options: &'a Options,
    pub noise: NoiseMode,
    pub aux: &'a [AuxTerm],
    /// The scalar fit (centered step, direction spread, field-direction axes, repeated
    /// samples, fit selection).
    pub scalar: &'a Calibration,
}

/// The vector fit of one sample set from `start`, with outlier rounds, and its result
/// without the scalar and split-window checks.
pub(crate) fn fit_window(
    prep: &Prepared,
    start: &[f64],
    all: Option<Sums>,
    ctx: &Context<'_>,
) -> Result<VectorCalibration, CalibrationError> {
    let (levels, estimate) = match ctx.noise {
        NoiseMode::Known(s2) => (Levels::known(s2), false),
        NoiseMode::Unknown(l) => (l, true),
    };
    let n = prep.layout.dim();
    let mut included = vec![true; prep.len()];
    let mut sums = all.unwrap_or_else(|| accumulate(prep, &included));
    let mut fit = iterate(prep.layout, &sums, start, levels, estimate, ctx.options)?;
    let mut unsettled = None;
    if let Some(robust) = ctx.options.robust {
        unsettled = Some(robust.max_rounds);
        for _ in 0..robust.max_rounds {
            // In σ of the residuals themselves when they exceed the given noise (a misfit is
            // not an outlier).
            let empirical = estimate_levels(&sums, &model(&prep.layout, &fit.theta), n).total;
            let scale = Levels {
                total: fit.levels.total.max(empirical),
                ..fit.levels
            };
            let kept = within(prep, &fit.theta, scale, robust.threshold_sigma);
            if kept == included {
                unsettled = None;
                break;
            }
            included = kept;
            sums = accumulate(prep, &included);
            fit = iterate(
                prep.layout,
                &sums,
                &fit.theta,
                fit.levels,
                estimate,
                ctx.options,
            )?;
        }
    }
    Ok(assemble::assemble(
        prep, &included, &sums, fit, unsettled, ctx,
    ))
}

/// The start: (b, D, c_j) of the scalar fit, the rotation that best maps its calibrated
/// vectors onto the references, δt = 0.
fn start_from_scalar(
    prep: &Prepared,
    sums: &Sums,
    scalar: &FlightCalibration,
) -> Result<Vec<f64>, VectorError> {
    let layout = prep.layout;
    let h0 = prep.h0;
    let mut theta = vec![0.0; layout.dim()];
    let p9 = scalar.calibration.parameters();
    for i in 0..layout.base {
        theta[i] = if i < 3 { p9[i] / h0 } else { p9[i] };
    }
    for (j, a) in scalar.aux.iter().enumerate().take(layout.aux) {
        for i in 0..3 {
            theta[layout.c_at(j) + i] = a.bias_nt_per_unit[i] / h0;
        }
    }
    let m = model(&layout, &theta).m;
    // M's sensor part (θ = 0 leaves −I in the R block): a_k = M_a f_k.
    let nf = layout.features();
    let mut ma = m.clone();
    let mut mr = zero_rows(nf);
    for i in 0..3 {
        for jj in 0..3 {
            ma[i][layout.r_col() + jj] = 0.0;
        }
        if layout.time_shift {
            for jj in 0..3 {
                ma[i][layout.rdot_col() + jj] = 0.0;
            }
        }
        mr[i][layout.r_col() + i] = 1.0;
    }
    let b = product(&mr, &sums.s, &ma);
    let q = rotation::nearest_rotation(&b).ok_or(VectorError::NoRotation {
        determinant: rotation::determinant(&b),
    })?;
    let rot = rotation::log(&q);
    theta[layout.theta_at()..layout.theta_at() + 3].copy_from_slice(&rot);
    Ok(theta)
}

/// Calibrates a magnetometer against the body-frame reference (see the module doc).
///
/// Runs the consistent scalar fit of the same samples with the same auxiliary channels
/// (`options.fit`, `auto` resolved by it; its split-window check off), starts the vector fit
/// from it, iterates with outlier rounds when `options.robust` is set, adds the diagnostics
/// and, with `options.split_window`, the split-window check of the vector fit, and compares
/// (b, D) with the scalar fit (`scalar_check`, warning `vector_scalar_disagree` above 4σ).
/// `options.method` is ignored. `Noise::PerSample` is not supported (an error).
pub fn calibrate_vector(
    data: &VectorData,
    noise: Noise<'_>,
    options: &Options,
    vector: &VectorOptions,
) -> Result<VectorCalibration, VectorError> {
    if matches!(noise, Noise::PerSample(_)) {
        return Err(CalibrationError::InvalidNoise(
            "per-sample covariances are not supported by the vector fit".into(),
        )
        .into());
    }
    let flight = FlightData {
        samples: data
            .samples
            .iter()
            .map(|s| Sample {
                measured: s.measured,
                reference_magnitude: linalg::norm3(&s.reference_body),
            })
            .collect(),
        time_s: data.time_s.clone(),
        channels: data
            .channels
            .iter()
            .filter(|c| vector.aux.iter().any(|a| a.name == c.name))
            .cloned()
            .collect(),
        ..FlightData::default()
    };
    let scalar_options = Options {
        method: Method::Consistent,
        split_window: false,
        ..*options
    };
    let model_options = ModelOptions {
        aux: vector.aux.clone(),
        ..ModelOptions::default()
    };
    let scalar = calibrate_flight(&flight, noise, &scalar_options, &model_options)?;
    let fit = scalar.calibration.fit;
    let prep = prepare(data, vector, fit.parameter_count())?;
    let all = accumulate(&prep, &vec![true; prep.len()]);
    let start = start_from_scalar(&prep, &all, &scalar)?;
    let h0 = prep.h0;
    let mode = match noise {
        Noise::Isotropic { sigma } if sigma > 0.0 && sigma.is_finite() => {
            NoiseMode::Known((sigma / h0).powi(2))
        }
        Noise::Isotropic { sigma } => {
            return Err(CalibrationError::InvalidNoise(format!(
                "noise sigma must be positive and finite, got {sigma}"
            ))
            .into());
        }
        _ => {
            let s2 = scalar
                .calibration
                .noise
                .sigma
                .map_or(1e-6, |s| (s / h0).powi(2));
            NoiseMode::Unknown(Levels::known(s2))
        }
    };
    let window_options = Options { fit, ..*options };
    let ctx = Context {
        options: &window_options,
        noise: mode,
        aux: &vector.aux,
        scalar: &scalar.calibration,
    };
    let mut result = fit_window(&prep, &start, Some(all), &ctx)?;
    result.calibration.fit_selection = scalar.calibration.fit_selection.clone();
    let check = checks::scalar_check(&result, &scalar.calibration, fit.parameter_count());
    if let Some(check) = &check
        && check.max_abs_z > halves::UNSTABLE_Z
    {
        result
            .calibration
            .warnings
            .push(crate::calibration::Warning::vector_scalar_disagree(
                &check.parameter,
                check.max_abs_z,
            ));
    }
    result.scalar_check = check;
    if options.split_window {
        let theta = checks::scaled_theta(&result, &prep);
        checks::attach_halves(&mut result, &prep, &theta, &ctx);
    }
    Ok(result)
}
