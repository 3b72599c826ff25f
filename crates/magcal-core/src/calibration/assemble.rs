//! From a final estimate to the reported [`Calibration`]: the covariance (Fisher or
//! Newey–West), the noise report, observability, the diagnostics on the time-ordered residuals
//! and the warnings, with the scaling undone.

use super::centered::{CenteredSolution, CenteredStatus};
use super::consistent;
use super::diagnostics::{self, CovarianceSource, Diagnostics};
use super::flight::dense::Matrix;
use super::flight::model::chunks;
use super::linalg::{self, Mat};
use super::model::{PARAMETER_NAMES, Params};
use super::noise::Levels;
use super::observability;
use super::problem::Problem;
use super::quality::{self, ChiSquare, Warning};
use super::result::{Calibration, NoiseMethod, NoiseReport, ResidualRms, SampleCounts};
use super::twostep::TwoStepSolution;
use super::{Options, significance};
use rayon::prelude::*;

/// The outcome of stage one on a fixed sample set.
pub(crate) struct StageOne<const N: usize> {
    pub centered: CenteredSolution<N>,
    pub f_tilde: Mat<N>,
    pub twostep: Option<TwoStepSolution<N>>,
    pub params: Params,
    /// The estimated noise levels the stage ended with (unknown noise only).
    pub levels: Option<Levels>,
}

/// The final estimate in scaled units, before diagnostics.
pub(crate) struct Final<const N: usize> {
    pub params: Params,
    /// Fisher information of p.
    pub information_p: Mat<N>,
    /// Covariance of p.
    pub covariance_p: Mat<N>,
    pub iterations: usize,
    pub eta_history: Vec<f64>,
    pub converged: bool,
    /// The estimated noise levels at the estimate (unknown noise only).
    pub levels: Option<Levels>,
}

/// What the run knows besides the estimate.
pub(crate) struct Context<'a> {
    pub options: &'a Options,
    pub noise_unknown: bool,
    /// Rounds of an unsettled outlier rejection.
    pub unsettled: Option<usize>,
    /// Whether each sample repeats the vector of the one before it (`repeated::mark`).
    pub repeats: &'a [bool],
}

/// Builds the result.
pub(crate) fn assemble<const N: usize>(
    problem: &Problem<'_>,
    included: &[bool],
    stage: &StageOne<N>,
    fin: Final<N>,
    ctx: &Context<'_>,
) -> Calibration {
    let h0 = problem.h0;
    let used = included.iter().filter(|i| **i).count();
    let total = included.len();
    let summary = quality::summarize(problem, included, &fin.params);
    let (condition_number, _, vectors) = linalg::equilibrated_condition(&fin.information_p);
    let serial = serial_diagnostics::<N>(
        problem,
        included,
        &fin.params,
        &fin.covariance_p,
        fin.levels,
    );
    let unscale = |m: &Mat<N>| {
        let mut out = [[0.0; 9]; 9];
        for i in 0..N {
            for j in 0..N {
                let unit = |k: usize| if k < 3 { h0 } else { 1.0 };
                out[i][j] = m[i][j] * unit(i) * unit(j);
            }
        }
        out
    };
    let correlated = serial.lag1 > serial.threshold;
    let reported = if correlated {
        serial.conservative
    } else {
        fin.covariance_p
    };
    let covariance = unscale(&reported);
    let sigma3: [f64; 9] = std::array::from_fn(|i| 3.0 * covariance[i][i].max(0.0).sqrt());
    let params = Params {
        b: fin.params.b.map(|v| v * h0),
        d: fin.params.d,
    };
    let chi_square =
        (!ctx.noise_unknown).then(|| ChiSquare::new(summary.chi_square, used.saturating_sub(N)));
    let observability = observability::analyse(problem, included, &fin.params, &covariance);
    let noise = noise_report(problem, &fin, ctx.noise_unknown, summary.after_rms * h0);
    let repeated = ctx.repeats.iter().filter(|r| **r).count();
    let rejected_indices: Vec<usize> = included
        .iter()
        .zip(ctx.repeats)
        .enumerate()
        .filter(|(_, (inc, repeat))| !**inc && !**repeat)
        .map(|(k, _)| k)
        .collect();
    let diagnostics = Diagnostics {
        residual_lag1: serial.lag1,
        effective_samples: diagnostics::effective_samples(used, serial.lag1),
        correlated_threshold: serial.threshold,
        newey_west_lags: serial.lags,
        newey_west_rule: diagnostics::BandwidthRule::AndrewsAr1Bartlett,
        covariance_reported: if correlated {
            CovarianceSource::NeweyWest
        } else {
            CovarianceSource::Fisher
        },
        covariance_fisher: unscale(&fin.covariance_p),
        covariance_newey_west: unscale(&serial.newey_west),
        correlations: Vec::new(),
        repeated_samples: repeated,
        halves: None,
    };
    let mut calibration = Calibration {
        method: ctx.options.method,
        fit: fit_of::<N>(),
        estimated: PARAMETER_NAMES[..N].to_vec(),
        bias: params.b,
        d: params.d,
        correction: params.correction(),
        covariance,
        sigma3,
        iterations: fin.iterations,
        eta_history: fin.eta_history,
        converged: fin.converged,
        condition_number,
        noise,
        residual_rms: ResidualRms {
            before: summary.before_rms * h0,
            after: summary.after_rms * h0,
        },
        chi_square,
        samples: SampleCounts {
            total,
            used,
            rejected: rejected_indices.len(),
        },
        rejected_indices,
        centered_step: stage.centered.status,
        direction_spread_deg: summary.cone_deg,
        observability,
        fit_selection: None,
        diagnostics,
        warnings: Vec::new(),
    };
    let context = WarningContext {
        condition_number,
        used,
        total,
        unsettled: ctx.unsettled,
        repeated,
        max_iterations: ctx.options.max_iterations,
    };
    calibration.warnings = warnings::<N>(
        &calibration,
        &vectors,
        &context,
        stage,
        &summary,
        chi_square,
    );
    if correlated {
        calibration.warnings.push(diagnostics::correlated_warning(
            serial.lag1,
            used,
            serial.threshold,
        ));
    }
    calibration
}

fn fit_of<const N: usize>() -> super::Fit {
    match N {
        3 => super::Fit::Bias,
        6 => super::Fit::Diagonal,
        _ => super::Fit::Symmetric,
    }
}

/// The noise report: σ used for the noise terms, how it was obtained, and the total rms.
fn noise_report<const N: usize>(
    problem: &Problem<'_>,
    fin: &Final<N>,
    noise_unknown: bool,
    total_rms: f64,
) -> NoiseReport {
    let h0 = problem.h0;
    let sigma = match (fin.levels.filter(|_| noise_unknown), problem.isotropic_s2()) {
        (Some(levels), _) => Some(levels.white.sqrt() * h0),
        (None, Some(s2)) => Some(s2.sqrt() * h0),
        (None, None) => None,
    };
    NoiseReport {
        sigma,
        estimated: noise_unknown,
        method: Some(if noise_unknown {
            NoiseMethod::FirstDifferences
        } else if sigma.is_some() {
            NoiseMethod::Given
        } else {
            NoiseMethod::PerSample
        }),
        total_rms: Some(total_rms),
    }
}

struct WarningContext {
    condition_number: f64,
    used: usize,
    total: usize,
    unsettled: Option<usize>,
    repeated: usize,
    max_iterations: usize,
}

/// Ratio of the total residual rms to the white noise σ above which the misfit dominates.
const MISFIT_RATIO: f64 = 3.0;

fn warnings<const N: usize>(
    c: &Calibration,
    weakest_vectors: &Mat<N>,
    ctx: &WarningContext,
    stage: &StageOne<N>,
    summary: &quality::ResidualSummary,
    chi_square: Option<ChiSquare>,
) -> Vec<Warning> {
    let mut out = Vec::new();
    if !c.converged {
        out.push(Warning::not_converged(
            ctx.max_iterations,
            c.eta_history.last().copied().unwrap_or(f64::NAN),
        ));
    }
    if ctx.condition_number > quality::ILL_CONDITIONED {
        out.push(Warning::ill_conditioned(
            ctx.condition_number,
            &quality::weakest_direction(weakest_vectors),
        ));
    }
    let values = c.parameters();
    for i in 0..N {
        if c.sigma3[i] > values[i].abs() {
            out.push(Warning::not_significant(
                PARAMETER_NAMES[i],
                values[i],
                c.sigma3[i],
            ));
        }
    }
    if N == 9 {
        let wald = significance::wald(&values, &c.covariance, 6..9);
        if !wald.significant() {
            out.push(Warning::overparameterized(&wald));
        }
    }
    if ctx.used < 10 * N {
        out.push(Warning::few_samples(ctx.used, N));
    }
    let (eig, _) = linalg::symmetric_eigen(&c.correction);
    if eig[0] < 0.1 {
        out.push(Warning::nearly_singular_correction(eig[0]));
    }
    if stage.centered.status == CenteredStatus::Degenerate && stage.twostep.is_some() {
        out.push(Warning::centered_degenerate());
    }
    if let Some(cs) = chi_square.filter(|cs| !cs.consistent) {
        out.push(Warning::poor_fit(&cs));
    }
    if let Some(sigma) = c.noise.sigma.filter(|_| c.noise.estimated) {
        let total_rms = c.noise.total_rms.unwrap_or(0.0);
        if total_rms > MISFIT_RATIO * sigma {
            out.push(Warning::misfit_dominates(sigma, total_rms));
        }
    }
    let constant_magnitude = summary.magnitude_spread < quality::CONSTANT_MAGNITUDE;
    if summary.cone_deg < 30.0 || (constant_magnitude && summary.cone_deg < 60.0) {
        out.push(Warning::narrow_coverage(
            summary.cone_deg,
            constant_magnitude,
        ));
    } else if let Some(w) = observability::planar_warning(&c.observability) {
        out.push(w);
    }
    let rejected = c.samples.rejected;
    if rejected * 20 > ctx.total {
        out.push(Warning::many_rejected(rejected, ctx.total));
    }
    if ctx.repeated * 10 > ctx.total {
        out.push(Warning::repeated_samples(ctx.repeated, ctx.total));
    }
    if let Some(rounds) = ctx.unsettled {
        out.push(Warning::rejection_unsettled(rounds));
    }
    out
}

/// Serial statistics of the time-ordered residuals of a final estimate.
struct Serial<const N: usize> {
    lag1: f64,
    threshold: f64,
    lags: usize,
    newey_west: Mat<N>,
    conservative: Mat<N>,
}

/// The Newey–West long-run covariance S (bandwidth `lags`) of the scores `psi(k)` of the
/// included samples, in time order ([`diagnostics::chunked_newey_west`]).
pub(crate) fn long_run_covariance<const N: usize>(
    included: &[bool],
    lags: usize,
    psi: impl Fn(usize) -> [f64; N] + Sync,
) -> Matrix {
    diagnostics::chunked_newey_west(included, N, lags, || (), |_, k, f| f(&psi(k)))
}

/// Lag-1 autocorrelation of the normalised residuals and the Newey–West covariance of p,
/// from the per-sample terms ψ_k = J_k r_k / v_k − c_k of the corrected score. With estimated
/// `levels`, the shift and c_k use the white level and the weight v_k the total level, as the
/// information the covariance came from.
///
/// Two passes in parallel chunks (the residuals, then the long-run covariance): each chunk of
/// the second pass primes its window with the L included samples before it, so the windows
/// are those of one pass in time order, and the raw sums are added in chunk order.
fn serial_diagnostics<const N: usize>(
    problem: &Problem<'_>,
    included: &[bool],
    params: &Params,
    covariance_p: &Mat<N>,
    levels: Option<Levels>,
) -> Serial<N> {
    let corr = params.correction();
    let g = linalg::invert(&corr).unwrap_or(linalg::IDENTITY3);
    // v_k of the weights over v_k of the noise terms (1 unless the levels were estimated).
    let weight_ratio = levels.map_or(1.0, |l| l.total / l.white);
    let terms = |k: usize| {
        let (b, r) = problem.sample(k);
        let a = params.apply(&b);
        let rho = linalg::norm3(&a).max(f64::MIN_POSITIVE);
        let u = a.map(|v| v / rho);
        let (v, trace) = problem.radial_moments(k, &u);
        let resid = rho - r - (trace - v) / (2.0 * r);
        (b, u, v * weight_ratio, resid)
    };
    let psi = |k: usize| -> [f64; N] {
        let (b, u, v, resid) = terms(k);
        let j = consistent::jacobian_row::<N>(&u, &b);
        let w = linalg::mat_vec(&g, &linalg::mat_vec(&problem.covariance(k), &u));
        let m = |i: usize, l: usize| u[i] * w[l];
        let c = [
            0.0,
            0.0,
            0.0,
            m(0, 0),
            m(1, 1),
            m(2, 2),
            m(0, 1) + m(1, 0),
            m(0, 2) + m(2, 0),
            m(1, 2) + m(2, 1),
        ];
        std::array::from_fn(|i| (j[i] * resid - c[i]) / v)
    };
    let included = &included[..problem.samples.len().min(included.len())];
    let e: Vec<f64> = chunks(included.len())
        .flat_map_iter(|range| {
            range.filter(|&k| included[k]).map(|k| {
                let (_, _, v, resid) = terms(k);
                resid / v.sqrt()
            })
        })
        .collect();
    let lag1 = diagnostics::lag1_autocorrelation(&e);
    let lags = diagnostics::newey_west_lags(e.len(), lag1);
    let s = long_run_covariance::<N>(included, lags, psi);
    let mut p = Matrix::zeros(N);
    for i in 0..N {
        for jj in 0..N {
            *p.at_mut(i, jj) = covariance_p[i][jj];
        }
    }
    let sandwich = diagnostics::sandwich(&p, &s);
    let conservative = diagnostics::conservative(&p, &sandwich);
    let to_mat =
        |m: &Matrix| -> Mat<N> { std::array::from_fn(|i| std::array::from_fn(|jj| m.at(i, jj))) };
    Serial {
        lag1,
        threshold: diagnostics::correlated_threshold(e.len()),
        lags,
        newey_west: to_mat(&sandwich),
        conservative: to_mat(&conservative),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::calibration::diagnostics::NeweyWest;
    use crate::calibration::flight::model::CHUNK;

    /// The chunked long-run covariance is the serial one: chunk boundaries, excluded samples
    /// on both sides of a boundary and the trailing windows included.
    #[test]
    fn chunked_newey_west_equals_one_serial_pass() {
        let len = 2 * CHUNK + 1234;
        let boundary = CHUNK;
        let included: Vec<bool> = (0..len)
            .map(|k| k % 5 != 2 && !(boundary - 7..boundary + 3).contains(&k))
            .collect();
        let psi = |k: usize| -> [f64; 3] {
            let x = k as f64;
            [
                (x * 0.37).sin(),
                (x * 0.011).cos() + 0.2,
                ((k * 7919) % 101) as f64 / 50.0 - 1.0,
            ]
        };
        let lags = 13;
        let mut serial = NeweyWest::new(3, lags);
        for k in (0..len).filter(|&k| included[k]) {
            serial.push(&psi(k));
        }
        let serial = serial.finish();
        let chunked = long_run_covariance::<3>(&included, lags, psi);
        for (a, b) in serial.data.iter().zip(&chunked.data) {
            assert!((a - b).abs() <= 1e-9 * a.abs().max(1e-12), "{a} vs {b}");
        }
    }
}
