//! The flight result: covariance (Fisher or Newey–West), residual diagnostics, correlations
//! with unmodelled quantities, and warnings.

use crate::calibration::diagnostics::{
    self as serial, CorrelationTarget, CovarianceSource, Diagnostics, ResidualCorrelation,
};
use crate::calibration::linalg::Vec3;
use crate::calibration::model::PARAMETER_NAMES;
use crate::calibration::noise::Levels;
use crate::calibration::quality::{self, ChiSquare, Warning, WarningCode};
use crate::calibration::result::{NoiseMethod, NoiseReport, ResidualRms, SampleCounts};
use crate::calibration::{Calibration, Method, Options, linalg};

use super::dense::{self, Matrix};
use rayon::prelude::*;

use super::model::{Fit, Prepared, Terms, chunks, for_each_residual};
use super::prepare::channel;
use super::types::{
    AuxEstimate, AuxScaleEstimate, ExternalEstimate, ExternalModel, ExternalSigma3,
    FlightCalibration, FlightData, ModelOptions, Selection,
};

/// The |correlation| above which residuals count as correlated with a quantity: 0.1, or
/// 5/√N for small N (white residuals give correlations ~ N(0, 1/N)).
pub fn correlation_threshold(samples: usize) -> f64 {
    f64::max(0.1, 5.0 / (samples.max(1) as f64).sqrt())
}

/// Names of the full parameter vector.
pub(crate) fn names(base: usize, model: &ModelOptions) -> Vec<String> {
    let mut out: Vec<String> = PARAMETER_NAMES[..base]
        .iter()
        .map(|s| s.to_string())
        .collect();
    for a in &model.aux {
        out.extend((1..=3).map(|i| format!("c_{}_{i}", a.name)));
    }
    for s in &model.aux_scale {
        out.extend((1..=3).map(|i| format!("s_{s}_{i}")));
    }
    match model.external {
        ExternalModel::None => {}
        ExternalModel::Constant => out.extend((1..=3).map(|i| format!("e_{i}"))),
        ExternalModel::Index => out.push("q".into()),
    }
    out
}

fn to_rows(m: &Matrix) -> Vec<Vec<f64>> {
    (0..m.n)
        .map(|i| (0..m.n).map(|j| m.at(i, j)).collect())
        .collect()
}

fn block9(m: &Matrix, base: usize) -> [[f64; 9]; 9] {
    let mut out = [[0.0; 9]; 9];
    for i in 0..base {
        for j in 0..base {
            out[i][j] = m.at(i, j);
        }
    }
    out
}

/// The time-ordered normalised residuals e_k of the included samples at the final fit, the
/// directions u_k (kept only when asked: the correlations with channels need them) and the
/// original index of each.
#[derive(Debug, Default)]
pub(crate) struct Series {
    e: Vec<f64>,
    dirs: Vec<Vec3>,
    index: Vec<usize>,
    with_directions: bool,
}

impl Series {
    /// An empty series with room for `room` samples.
    pub fn with_capacity(room: usize, with_directions: bool) -> Self {
        Self {
            e: Vec::with_capacity(room),
            dirs: Vec::with_capacity(if with_directions { room } else { 0 }),
            index: Vec::with_capacity(room),
            with_directions,
        }
    }

    /// Appends sample `original` with its residual `e` and direction `u`.
    pub fn push(&mut self, e: f64, u: Vec3, original: usize) {
        self.e.push(e);
        if self.with_directions {
            self.dirs.push(u);
        }
        self.index.push(original);
    }

    /// Appends the samples of `other`, which follow this series' in time.
    pub fn append(&mut self, other: Series) {
        self.e.extend(other.e);
        self.dirs.extend(other.dirs);
        self.index.extend(other.index);
    }
}

/// The series of the included samples at `fit`, computed in parallel chunks.
fn residual_series(
    prep: &Prepared,
    included: &[bool],
    fit: &Fit,
    used: usize,
    with_directions: bool,
) -> Series {
    let parts: Vec<Series> = chunks(prep.len())
        .map(|range| {
            let mut part = Series::with_capacity(range.len(), with_directions);
            for_each_residual(prep, included, &fit.theta, fit.levels, range, |k, ek, u| {
                part.push(ek, u, prep.original[k]);
            });
            part
        })
        .collect();
    let mut series = Series::with_capacity(used, with_directions);
    for part in parts {
        series.append(part);
    }
    series
}

/// The converged fit the result is built from: the prepared problem, the samples it
/// includes, the fit, and its residual series when a pass already computed it.
pub(crate) struct Converged<'p> {
    pub prep: &'p Prepared,
    pub included: &'p [bool],
    /// Whether each selected sample repeats the vector of the one before it (left out of
    /// every pass, not counted as rejected).
    pub repeated: &'p [bool],
    pub fit: Fit,
    pub series: Option<Series>,
}

/// The Newey–West long-run covariance S of the score terms with bandwidth `lags`
/// ([`serial::chunked_newey_west`], each chunk with its own [`Terms`] buffers).
pub(crate) fn newey_west(
    prep: &Prepared,
    included: &[bool],
    theta: &[f64],
    levels: Levels,
    lags: usize,
) -> Matrix {
    serial::chunked_newey_west(
        included,
        prep.dim(),
        lags,
        || Terms::new(prep, theta, levels),
        |terms, k, f| {
            if let Some((_, psi, _)) = terms.at(k) {
                f(psi);
            }
        },
    )
}

/// Builds the result from the converged fit.
#[allow(clippy::too_many_arguments)]
pub(crate) fn assemble(
    data: &FlightData,
    model: &ModelOptions,
    options: &Options,
    converged: Converged<'_>,
    noise_unknown: bool,
    selection: Selection,
    base: &Calibration,
    mut warnings: Vec<Warning>,
) -> FlightCalibration {
    let Converged {
        prep,
        included,
        repeated,
        fit,
        series,
    } = converged;
    let repeats = repeated.iter().filter(|r| **r).count();
    let n = prep.dim();
    let used = included.iter().filter(|i| **i).count();
    // Residual series and Newey–West in scaled units.
    let Series { e, dirs, index, .. } = series
        .unwrap_or_else(|| residual_series(prep, included, &fit, used, !data.channels.is_empty()));
    let lag1 = serial::lag1_autocorrelation(&e);
    let lags = serial::newey_west_lags(e.len(), lag1);
    let long_run = newey_west(prep, included, &fit.theta, fit.levels, lags);
    let sandwich = serial::sandwich(&fit.covariance, &long_run);
    let threshold = serial::correlated_threshold(e.len());
    let correlated = lag1 > threshold;
    let unit = |i: usize| prep.unit(i);
    let fisher = fit.covariance.scaled(unit);
    let newey_west = sandwich.scaled(unit);
    let reported = if correlated {
        serial::conservative(&fisher, &newey_west)
    } else {
        fisher.clone()
    };
    let values: Vec<f64> = fit
        .theta
        .iter()
        .enumerate()
        .map(|(i, v)| v * unit(i))
        .collect();
    let sigma3_full: Vec<f64> = (0..n)
        .map(|i| 3.0 * reported.at(i, i).max(0.0).sqrt())
        .collect();
    // (b, D)
    let mut p9 = [0.0; 9];
    p9[..prep.base].copy_from_slice(&values[..prep.base]);
    let params = crate::calibration::Params::from_p::<9>(&p9);
    let mut sigma3 = [0.0; 9];
    sigma3[..prep.base].copy_from_slice(&sigma3_full[..prep.base]);
    let three = |at: usize| -> ([f64; 3], [f64; 3]) {
        (
            [values[at], values[at + 1], values[at + 2]],
            [sigma3_full[at], sigma3_full[at + 1], sigma3_full[at + 2]],
        )
    };
    let mut at = prep.base;
    let aux = model
        .aux
        .iter()
        .map(|a| {
            let (v, s) = three(at);
            at += 3;
            AuxEstimate {
                name: a.name.clone(),
                reference: a.reference,
                bias_nt_per_unit: v,
                sigma3: s,
            }
        })
        .collect();
    let aux_scale = model
        .aux_scale
        .iter()
        .map(|name| {
            let (v, s) = three(at);
            at += 3;
            AuxScaleEstimate {
                name: name.clone(),
                reference: model
                    .aux
                    .iter()
                    .find(|a| &a.name == name)
                    .map_or(0.0, |a| a.reference),
                scale_per_unit: v,
                sigma3: s,
            }
        })
        .collect();
    let external = match model.external {
        ExternalModel::None => ExternalEstimate {
            model: ExternalModel::None,
            scale: None,
            vector_nt: None,
            sigma3: None,
        },
        ExternalModel::Constant => {
            let (v, s) = three(at);
            ExternalEstimate {
                model: ExternalModel::Constant,
                scale: None,
                vector_nt: Some(v),
                sigma3: Some(ExternalSigma3::Vector(s)),
            }
        }
        ExternalModel::Index => ExternalEstimate {
            model: ExternalModel::Index,
            scale: Some(values[at]),
            vector_nt: None,
            sigma3: Some(ExternalSigma3::Scale(sigma3_full[at])),
        },
    };
    // Residual sums in caller units.
    let h0 = prep.h0;
    let (mut before, mut after) = (0.0, 0.0);
    let s = fit.levels.total.sqrt();
    for (&ek, &k) in e.iter().zip(&index) {
        let smp = &data.samples[k];
        before += (linalg::norm3(&smp.measured) - smp.reference_magnitude).powi(2);
        // e_k = (d − s_w²/R')/s_t; d ≈ e s_t + s_w²/R' with R' ≈ R.
        let d = ek * s + fit.levels.white * h0 / smp.reference_magnitude;
        after += (d * h0).powi(2);
    }
    let count = used.max(1) as f64;
    let chi_value: f64 = e.iter().map(|v| v * v).sum();
    let chi_square = (!noise_unknown).then(|| ChiSquare::new(chi_value, used.saturating_sub(n)));
    // Correlations with what the model does not contain.
    let correlations = correlations(data, model, &e, &dirs, SampleIndex::Of(&index));
    let (condition_number, vectors) = dense::equilibrated_condition(&fit.information);
    let param_names = names(prep.base, model);
    if condition_number > quality::ILL_CONDITIONED {
        let weakest: Vec<&str> = (0..n)
            .filter(|&i| vectors.at(i, 0).abs() >= 0.3)
            .map(|i| param_names[i].as_str())
            .collect();
        warnings.push(Warning::ill_conditioned(condition_number, &weakest));
    }
    let p9v = params.to_p9();
    for i in 0..prep.base {
        if sigma3[i] > p9v[i].abs() {
            warnings.push(Warning::not_significant(
                PARAMETER_NAMES[i],
                p9v[i],
                sigma3[i],
            ));
        }
    }
    if used < 10 * n {
        warnings.push(Warning::few_samples(used, n));
    }
    let (eig, _) = linalg::symmetric_eigen(&params.correction());
    if eig[0] < 0.1 {
        warnings.push(Warning::nearly_singular_correction(eig[0]));
    }
    if let Some(c) = chi_square.filter(|c| !c.consistent) {
        warnings.push(Warning::poor_fit(&c));
    }
    let rejected = selection.used - used - repeats;
    if rejected * 20 > selection.used {
        warnings.push(Warning::many_rejected(rejected, selection.used));
    }
    if repeats * 10 > data.samples.len() {
        warnings.push(Warning::repeated_samples(repeats, data.samples.len()));
    }
    if correlated {
        warnings.push(serial::correlated_warning(lag1, used, threshold));
    }
    // The geometry is the 9-parameter start's: a planar field is said here too.
    let narrow = base
        .warnings
        .iter()
        .any(|w| w.code == WarningCode::NarrowCoverage);
    if let Some(w) =
        crate::calibration::observability::planar_warning(&base.observability).filter(|_| !narrow)
    {
        warnings.push(w);
    }
    if !fit.converged {
        warnings.push(Warning::not_converged(
            options.max_iterations,
            fit.eta_history.last().copied().unwrap_or(f64::NAN),
        ));
    }
    let white_nt = fit.levels.white.sqrt() * h0;
    let total_rms_nt = (after / used.max(1) as f64).sqrt();
    if noise_unknown && total_rms_nt > 3.0 * white_nt {
        warnings.push(Warning::misfit_dominates(white_nt, total_rms_nt));
    }
    for c in &correlations {
        let strongest = c.coefficient.abs().max(c.bias_signature.unwrap_or(0.0));
        if strongest > c.threshold {
            warnings.push(correlate_warning(c));
        }
    }
    let diagnostics = Diagnostics {
        residual_lag1: lag1,
        effective_samples: serial::effective_samples(used, lag1),
        correlated_threshold: threshold,
        newey_west_lags: lags,
        covariance_reported: if correlated {
            CovarianceSource::NeweyWest
        } else {
            CovarianceSource::Fisher
        },
        covariance_fisher: block9(&fisher, prep.base),
        covariance_newey_west: block9(&newey_west, prep.base),
        correlations,
        newey_west_rule: serial::BandwidthRule::AndrewsAr1Bartlett,
        repeated_samples: repeats,
        halves: None,
    };
    let mut rejected_indices: Vec<usize> = prep
        .original
        .iter()
        .zip(included.iter().zip(repeated))
        .filter(|(_, (inc, repeat))| !**inc && !**repeat)
        .map(|(k, _)| *k)
        .collect();
    rejected_indices.sort_unstable();
    // The field's spread is the start's (a property of the geometry, seen as well on its
    // subsample); the weakest bias direction is that of the reported covariance of all samples.
    let mut observability = base.observability.clone();
    let bias_block: [[f64; 3]; 3] =
        std::array::from_fn(|i| std::array::from_fn(|j| reported.at(i, j)));
    (
        observability.weakest_bias_direction,
        observability.weakest_bias_sigma3,
    ) = crate::calibration::observability::weakest_bias(&bias_block);
    let calibration = Calibration {
        method: Method::Consistent,
        fit: options.fit,
        estimated: PARAMETER_NAMES[..prep.base].to_vec(),
        bias: params.b,
        d: params.d,
        correction: params.correction(),
        covariance: block9(&reported, prep.base),
        sigma3,
        iterations: fit.iterations,
        eta_history: fit.eta_history.clone(),
        converged: fit.converged,
        condition_number,
        noise: NoiseReport {
            sigma: Some(fit.levels.white.sqrt() * h0),
            estimated: noise_unknown,
            method: Some(if noise_unknown {
                NoiseMethod::FirstDifferences
            } else {
                NoiseMethod::Given
            }),
            total_rms: Some((after / count).sqrt()),
        },
        residual_rms: ResidualRms {
            before: (before / count).sqrt(),
            after: (after / count).sqrt(),
        },
        chi_square,
        samples: SampleCounts {
            total: data.samples.len(),
            used,
            rejected,
        },
        rejected_indices,
        centered_step: base.centered_step,
        direction_spread_deg: base.direction_spread_deg,
        observability,
        fit_selection: None,
        diagnostics,
        warnings,
    };
    FlightCalibration {
        calibration,
        aux,
        aux_scale,
        external,
        selection,
        parameter_names: param_names,
        covariance_full: to_rows(&reported),
        covariance_full_newey_west: to_rows(&newey_west),
    }
}

/// Which sample each residual of a series is: every sample in order, or the listed ones.
#[derive(Clone, Copy)]
pub(crate) enum SampleIndex<'a> {
    /// Residual i is sample i.
    Every,
    /// Residual i is sample `of[i]`.
    Of(&'a [usize]),
}

impl SampleIndex<'_> {
    /// The sample of residual `i`.
    fn at(self, i: usize) -> usize {
        match self {
            Self::Every => i,
            Self::Of(of) => of[i],
        }
    }
}

pub(crate) fn correlations(
    data: &FlightData,
    model: &ModelOptions,
    e: &[f64],
    dirs: &[Vec3],
    index: SampleIndex<'_>,
) -> Vec<ResidualCorrelation> {
    let threshold = correlation_threshold(e.len());
    let mut out = Vec::new();
    for c in &data.channels {
        let modelled = model.aux.iter().any(|a| a.name == c.name)
            || model.mask_channel.as_deref() == Some(c.name.as_str());
        if modelled {
            continue;
        }
        let Some(values) = channel(data, &c.name) else {
            continue;
        };
        let x: Vec<f64> = (0..e.len()).map(|i| values[index.at(i)]).collect();
        let mean = x.iter().sum::<f64>() / x.len().max(1) as f64;
        let signature = (0..3)
            .map(|i| {
                let ux: Vec<f64> = dirs
                    .iter()
                    .zip(&x)
                    .map(|(u, v)| u[i] * (v - mean))
                    .collect();
                serial::correlation(e, &ux).abs()
            })
            .fold(0.0, f64::max);
        out.push(ResidualCorrelation {
            with: c.name.clone(),
            target: CorrelationTarget::Channel,
            coefficient: serial::correlation(e, &x),
            bias_signature: Some(signature),
            threshold,
        });
    }
    // The series correlated with are read in place (not copied: at 10⁶ samples each copy
    // is 8 MB of fresh memory written on one thread).
    if let Some(lat) = &data.magnetic_latitude_deg {
        out.push(ResidualCorrelation {
            with: "magnetic_latitude".into(),
            target: CorrelationTarget::MagneticLatitude,
            coefficient: serial::correlation_by(e, e.len(), |i| lat[index.at(i)].abs()),
            bias_signature: None,
            threshold,
        });
    }
    let time = |i: usize| {
        let k = index.at(i);
        data.time_s.get(k).copied().unwrap_or(k as f64)
    };
    out.push(ResidualCorrelation {
        with: "time".into(),
        target: CorrelationTarget::Time,
        coefficient: serial::correlation_by(e, e.len(), time),
        bias_signature: None,
        threshold,
    });
    out
}

pub(crate) fn correlate_warning(c: &ResidualCorrelation) -> Warning {
    let strength = match c.bias_signature {
        Some(sig) => format!("correlation {:.3}, bias signature {sig:.3}", c.coefficient),
        None => format!("correlation {:.3}", c.coefficient),
    };
    let message = match c.target {
        CorrelationTarget::Channel => format!(
            "residuals correlate with channel {:?} ({strength}, threshold {:.3}): model it with the aux option (--aux {}[=REF])",
            c.with, c.threshold, c.with
        ),
        CorrelationTarget::MagneticLatitude => format!(
            "residuals correlate with |magnetic latitude| ({strength}, threshold {:.3}): model the external field (external index or constant) or cut high latitudes with max_magnetic_latitude_deg",
            c.threshold
        ),
        CorrelationTarget::Time => format!(
            "residuals correlate with time ({strength}, threshold {:.3}): a drifting bias or a time-varying external field; model it with external index (or constant) or an aux channel that follows the drift",
            c.threshold
        ),
    };
    Warning::new(WarningCode::ResidualsCorrelateWith, message)
}
