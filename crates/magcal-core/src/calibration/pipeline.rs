//! How the pieces combine into one calibration run.
//!
//! 1. Validate and scale (`problem`); in robust mode remove gross outliers (`robust`).
//! 2. Stage one: the centered sums and solution, then TWOSTEP unless the method is `centered`.
//!    With unknown noise, re-estimate s from the residuals and repeat until it settles.
//! 3. Robust mode: reject by normalised residual, repeat stage one, until the kept set settles.
//! 4. Final step: the stage-one estimate (`centered`, `twostep`) or the consistent iteration.
//! 5. Covariance in p (through J_p for θ'-space methods), diagnostics, warnings, and the
//!    scaling undone.

use super::centered::{self, CenteredSolution, CenteredStatus};
use super::consistent;
use super::diagnostics::{self, CovarianceSource, Diagnostics};
use super::flight::dense::Matrix;
use super::flight::model::chunks;
use super::linalg::{self, EquilibratedCholesky, Mat};
use super::model::{self, PARAMETER_NAMES, Params};
use super::problem::{Problem, ScaledNoise};
use super::quality::{self, ChiSquare, Warning};
use super::result::{Calibration, NoiseReport, ResidualRms, SampleCounts};
use super::robust;
use super::twostep::{self, TwoStepSolution};
use super::{CalibrationError, Method, Noise, Options, Sample};
use rayon::prelude::*;

/// The outcome of stage one on a fixed sample set.
struct StageOne<const N: usize> {
    centered: CenteredSolution<N>,
    f_tilde: Mat<N>,
    twostep: Option<TwoStepSolution<N>>,
    params: Params,
}

/// The final estimate in scaled units, before diagnostics.
struct Final<const N: usize> {
    params: Params,
    /// Fisher information of p.
    information_p: Mat<N>,
    /// Covariance of p.
    covariance_p: Mat<N>,
    iterations: usize,
    eta_history: Vec<f64>,
}

/// Runs a calibration with N estimated parameters (3, 6 or 9).
pub(crate) fn run<const N: usize>(
    samples: &[Sample],
    noise: Noise<'_>,
    options: &Options,
) -> Result<Calibration, CalibrationError> {
    let noise_unknown = matches!(noise, Noise::Unknown);
    let mut problem = Problem::new(samples, &noise)?;
    check_count(samples.len(), N, noise_unknown)?;
    let mut eligible = vec![true; samples.len()];
    if options.robust.is_some() {
        robust::prescreen(&problem, &mut eligible);
    }
    let mut included = eligible.clone();
    let mut stage = fit_stage_one::<N>(&mut problem, &included, options, noise_unknown)?;
    let mut unsettled = None;
    if let Some(robust) = options.robust {
        unsettled = Some(robust.max_rounds);
        for _ in 0..robust.max_rounds {
            let kept = robust::select(
                &problem,
                &stage.params,
                &eligible,
                &included,
                robust.threshold_sigma,
                !noise_unknown,
            );
            if kept == included {
                unsettled = None;
                break;
            }
            included = kept;
            stage = fit_stage_one::<N>(&mut problem, &included, options, noise_unknown)?;
        }
    }
    let final_estimate = final_step(&mut problem, &included, options, &stage, noise_unknown)?;
    Ok(assemble(
        &problem,
        &included,
        options,
        &stage,
        final_estimate,
        noise_unknown,
        unsettled,
    ))
}

fn check_count(
    samples: usize,
    parameters: usize,
    noise_unknown: bool,
) -> Result<(), CalibrationError> {
    let needed = if noise_unknown {
        parameters + 1
    } else {
        parameters
    };
    if samples < needed {
        return Err(CalibrationError::TooFewSamples {
            samples,
            parameters,
        });
    }
    Ok(())
}

/// Stage one on the included samples; with unknown noise, refits until s settles.
fn fit_stage_one<const N: usize>(
    problem: &mut Problem<'_>,
    included: &[bool],
    options: &Options,
    noise_unknown: bool,
) -> Result<StageOne<N>, CalibrationError> {
    check_count(included.iter().filter(|i| **i).count(), N, noise_unknown)?;
    let mut stage = stage_one::<N>(problem, included, options)?;
    if noise_unknown {
        for _ in 0..5 {
            let previous = problem.isotropic_s2().unwrap_or(0.0);
            let s2 = estimate_s2::<N>(problem, included, &stage.params, previous);
            *problem = problem.with_isotropic(s2);
            stage = stage_one::<N>(problem, included, options)?;
            if (s2.sqrt() / previous.sqrt() - 1.0).abs() < 1e-4 {
                break;
            }
        }
    }
    Ok(stage)
}

/// s² = Σ (d_k − s²/R_k)² / (N − n_p), d_k = |a_k| − R_k, by fixed-point iteration.
fn estimate_s2<const N: usize>(
    problem: &Problem<'_>,
    included: &[bool],
    params: &Params,
    previous: f64,
) -> f64 {
    let (mut d2, mut dq, mut q2, mut n) = (0.0, 0.0, 0.0, 0usize);
    problem.for_each_included(included, |_, b, r| {
        let d = linalg::norm3(&params.apply(&b)) - r;
        d2 += d * d;
        dq += d / r;
        q2 += 1.0 / (r * r);
        n += 1;
    });
    let dof = n.saturating_sub(N).max(1) as f64;
    let mut s2 = previous;
    for _ in 0..5 {
        s2 = (d2 - 2.0 * s2 * dq + s2 * s2 * q2) / dof;
    }
    s2.max(consistent::MIN_S2)
}

fn stage_one<const N: usize>(
    problem: &Problem<'_>,
    included: &[bool],
    options: &Options,
) -> Result<StageOne<N>, CalibrationError> {
    let mut sums = centered::accumulate::<N>(problem, included, &Params::ZERO, options.weighting);
    if matches!(problem.noise, ScaledNoise::PerSample { .. }) {
        // Per-sample weights need a_k: redo the sums once with a_k from a first estimate (`docs/estimators.md#noise-terms`).
        let first = centered::solve(&sums)?;
        if let Some(prior) = model::theta_to_params(&first.theta) {
            sums = centered::accumulate::<N>(problem, included, &prior, options.weighting);
        }
    }
    let centered = centered::solve(&sums)?;
    if options.method == Method::Centered {
        let params = centered_params(&centered)?;
        return Ok(StageOne {
            f_tilde: sums.f_tilde,
            centered,
            twostep: None,
            params,
        });
    }
    let mut outcome = Err(CalibrationError::NotPositiveDefinite {
        stage: "centered start and its scale-family projection",
    });
    for start in twostep::starting_points(&sums, &centered.theta) {
        outcome = twostep::iterate(&sums, start, options.tolerance, options.max_iterations);
        if outcome.is_ok() {
            break;
        }
    }
    let solution = outcome?;
    let params =
        model::theta_to_params(&solution.theta).ok_or(CalibrationError::NotPositiveDefinite {
            stage: "TWOSTEP solution",
        })?;
    Ok(StageOne {
        f_tilde: sums.f_tilde,
        centered,
        twostep: Some(solution),
        params,
    })
}

fn centered_params<const N: usize>(
    centered: &CenteredSolution<N>,
) -> Result<Params, CalibrationError> {
    match centered.status {
        CenteredStatus::Degenerate => Err(CalibrationError::Degenerate {
            reason: "|R| does not vary enough to fix the overall scale; use twostep or consistent"
                .into(),
        }),
        CenteredStatus::IllConditioned => Err(CalibrationError::SingularInformation {
            what: format!(
                "centered normal equations (equilibrated condition number {:.3e})",
                centered.condition_number
            ),
        }),
        CenteredStatus::Ok => {
            model::theta_to_params(&centered.theta).ok_or(CalibrationError::Degenerate {
                reason:
                    "the centered estimate has no physical (b, D): I+E is not positive definite"
                        .into(),
            })
        }
    }
}

fn final_step<const N: usize>(
    problem: &mut Problem<'_>,
    included: &[bool],
    options: &Options,
    stage: &StageOne<N>,
    noise_unknown: bool,
) -> Result<Final<N>, CalibrationError> {
    let theta_space = |information: &Mat<N>,
                       iterations,
                       eta_history: Vec<f64>|
     -> Result<Final<N>, CalibrationError> {
        let chol = EquilibratedCholesky::factor(information).ok_or_else(|| {
            CalibrationError::SingularInformation {
                what: "Fisher information at the estimate".into(),
            }
        })?;
        let jp = model::jacobian_p::<N>(&stage.params);
        let jp_inv = linalg::invert(&jp).ok_or(CalibrationError::NotPositiveDefinite {
            stage: "parameter Jacobian",
        })?;
        let mut covariance_p = linalg::mat_mul(
            &linalg::mat_mul(&jp_inv, &chol.inverse()),
            &linalg::transpose(&jp_inv),
        );
        linalg::symmetrize(&mut covariance_p);
        let information_p =
            linalg::mat_mul(&linalg::mat_mul(&linalg::transpose(&jp), information), &jp);
        Ok(Final {
            params: stage.params,
            information_p,
            covariance_p,
            iterations,
            eta_history,
        })
    };
    match (options.method, &stage.twostep) {
        (Method::Centered, _) => theta_space(&stage.f_tilde, 0, Vec::new()),
        (Method::TwoStep, Some(ts)) => {
            theta_space(&ts.information, ts.iterations, ts.eta_history.clone())
        }
        _ => {
            let cs = consistent::iterate::<N>(
                problem,
                included,
                stage.params,
                options.tolerance,
                options.max_iterations,
                noise_unknown,
            )?;
            if let Some(s2) = cs.s2.filter(|_| noise_unknown) {
                *problem = problem.with_isotropic(s2);
            }
            let chol = EquilibratedCholesky::factor(&cs.information).ok_or_else(|| {
                CalibrationError::SingularInformation {
                    what: "Fisher information at the estimate".into(),
                }
            })?;
            Ok(Final {
                params: cs.params,
                information_p: cs.information,
                covariance_p: chol.inverse(),
                iterations: cs.iterations,
                eta_history: cs.eta_history,
            })
        }
    }
}

fn assemble<const N: usize>(
    problem: &Problem<'_>,
    included: &[bool],
    options: &Options,
    stage: &StageOne<N>,
    fin: Final<N>,
    noise_unknown: bool,
    unsettled: Option<usize>,
) -> Calibration {
    let h0 = problem.h0;
    let used = included.iter().filter(|i| **i).count();
    let total = included.len();
    let summary = quality::summarize(problem, included, &fin.params);
    let (condition_number, _, vectors) = linalg::equilibrated_condition(&fin.information_p);
    let serial = serial_diagnostics::<N>(problem, included, &fin.params, &fin.covariance_p);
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
    let diagnostics = Diagnostics {
        residual_lag1: serial.lag1,
        effective_samples: diagnostics::effective_samples(used, serial.lag1),
        correlated_threshold: serial.threshold,
        newey_west_lags: serial.lags,
        covariance_reported: if correlated {
            CovarianceSource::NeweyWest
        } else {
            CovarianceSource::Fisher
        },
        covariance_fisher: unscale(&fin.covariance_p),
        covariance_newey_west: unscale(&serial.newey_west),
        correlations: Vec::new(),
    };
    let sigma3: [f64; 9] = std::array::from_fn(|i| 3.0 * covariance[i][i].max(0.0).sqrt());
    let params = Params {
        b: fin.params.b.map(|v| v * h0),
        d: fin.params.d,
    };
    let chi_square =
        (!noise_unknown).then(|| ChiSquare::new(summary.chi_square, used.saturating_sub(N)));
    let context = WarningContext {
        condition_number,
        used,
        total,
        unsettled,
    };
    let mut warnings = warnings::<N>(
        &params, &sigma3, &vectors, &context, stage, &summary, chi_square,
    );
    if correlated {
        warnings.push(diagnostics::correlated_warning(
            serial.lag1,
            used,
            serial.threshold,
        ));
    }
    Calibration {
        method: options.method,
        fit: options.fit,
        estimated: PARAMETER_NAMES[..N].to_vec(),
        bias: params.b,
        d: params.d,
        correction: params.correction(),
        covariance,
        sigma3,
        iterations: fin.iterations,
        eta_history: fin.eta_history,
        converged: true,
        condition_number,
        noise: NoiseReport {
            sigma: problem.isotropic_s2().map(|s2| s2.sqrt() * h0),
            estimated: noise_unknown,
        },
        residual_rms: ResidualRms {
            before: summary.before_rms * h0,
            after: summary.after_rms * h0,
        },
        chi_square,
        samples: SampleCounts {
            total,
            used,
            rejected: total - used,
        },
        rejected_indices: included
            .iter()
            .enumerate()
            .filter(|(_, i)| !**i)
            .map(|(k, _)| k)
            .collect(),
        centered_step: stage.centered.status,
        direction_spread_deg: summary.cone_deg,
        diagnostics,
        warnings,
    }
}

struct WarningContext {
    condition_number: f64,
    used: usize,
    total: usize,
    unsettled: Option<usize>,
}

fn warnings<const N: usize>(
    params: &Params,
    sigma3: &[f64; 9],
    weakest_vectors: &Mat<N>,
    ctx: &WarningContext,
    stage: &StageOne<N>,
    summary: &quality::ResidualSummary,
    chi_square: Option<ChiSquare>,
) -> Vec<Warning> {
    let mut out = Vec::new();
    if ctx.condition_number > quality::ILL_CONDITIONED {
        out.push(Warning::ill_conditioned(
            ctx.condition_number,
            &quality::weakest_direction(weakest_vectors),
        ));
    }
    let values = params.to_p9();
    for i in 0..N {
        if sigma3[i] > values[i].abs() {
            out.push(Warning::not_significant(
                PARAMETER_NAMES[i],
                values[i],
                sigma3[i],
            ));
        }
    }
    if ctx.used < 10 * N {
        out.push(Warning::few_samples(ctx.used, N));
    }
    let (eig, _) = linalg::symmetric_eigen(&params.correction());
    if eig[0] < 0.1 {
        out.push(Warning::nearly_singular_correction(eig[0]));
    }
    if stage.centered.status == CenteredStatus::Degenerate && stage.twostep.is_some() {
        out.push(Warning::centered_degenerate());
    }
    if let Some(c) = chi_square.filter(|c| !c.consistent) {
        out.push(Warning::poor_fit(&c));
    }
    let constant_magnitude = summary.magnitude_spread < quality::CONSTANT_MAGNITUDE;
    if summary.cone_deg < 30.0 || (constant_magnitude && summary.cone_deg < 60.0) {
        out.push(Warning::narrow_coverage(
            summary.cone_deg,
            constant_magnitude,
        ));
    }
    let rejected = ctx.total - ctx.used;
    if rejected * 20 > ctx.total {
        out.push(Warning::many_rejected(rejected, ctx.total));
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
fn long_run_covariance<const N: usize>(
    included: &[bool],
    lags: usize,
    psi: impl Fn(usize) -> [f64; N] + Sync,
) -> Matrix {
    diagnostics::chunked_newey_west(included, N, lags, || (), |_, k, f| f(&psi(k)))
}

/// Lag-1 autocorrelation of the normalised residuals and the Newey–West covariance of p,
/// from the per-sample terms ψ_k = J_k r_k / v_k − c_k of the corrected score.
///
/// Two passes in parallel chunks (the residuals, then the long-run covariance): each chunk of
/// the second pass primes its window with the L included samples before it, so the windows
/// are those of one pass in time order, and the raw sums are added in chunk order.
fn serial_diagnostics<const N: usize>(
    problem: &Problem<'_>,
    included: &[bool],
    params: &Params,
    covariance_p: &Mat<N>,
) -> Serial<N> {
    let corr = params.correction();
    let g = linalg::invert(&corr).unwrap_or(linalg::IDENTITY3);
    let terms = |k: usize| {
        let (b, r) = problem.sample(k);
        let a = params.apply(&b);
        let rho = linalg::norm3(&a).max(f64::MIN_POSITIVE);
        let u = a.map(|v| v / rho);
        let (v, trace) = problem.radial_moments(k, &u);
        let resid = rho - r - (trace - v) / (2.0 * r);
        (b, u, v, resid)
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
