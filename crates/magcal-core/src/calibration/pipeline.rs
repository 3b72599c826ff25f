//! How the pieces combine into one calibration run.
//!
//! 1. Validate and scale (`problem`); mark repeated consecutive vectors (`repeated`: not
//!    independent information); in robust mode remove gross outliers (`robust`).
//! 2. Stage one: the centered sums and solution, then TWOSTEP unless the method is `centered`.
//!    TWOSTEP is tried from its published starts, then from the next smaller consistent fit
//!    (`chain`). With unknown noise, re-estimate the white and total levels and repeat until
//!    they settle.
//! 3. Robust mode: reject by normalised residual, repeat stage one, until the kept set settles.
//! 4. Final step: the stage-one estimate (`centered`, `twostep`) or the consistent iteration,
//!    from TWOSTEP and, if that does not converge, from the smaller fits.
//! 5. Covariance in p, diagnostics and warnings (`assemble`).

use super::assemble::{self, Final, StageOne};
use super::centered::{self, CenteredSolution, CenteredStatus};
use super::consistent::{self, ConsistentSolution};
use super::linalg::{self, EquilibratedCholesky, Mat};
use super::model::{self, Params};
use super::noise::{self, Levels, ResidualSums};
use super::problem::{Problem, ScaledNoise};
use super::solver::Settings;
use super::twostep::{self, TwoStepSolution};
use super::{Calibration, Fit};
use super::{CalibrationError, Method, Noise, Options, Sample, repeated, robust};

/// Runs a calibration with N estimated parameters (3, 6 or 9).
pub(crate) fn run<const N: usize>(
    samples: &[Sample],
    noise: Noise<'_>,
    options: &Options,
) -> Result<Calibration, CalibrationError> {
    let noise_unknown = matches!(noise, Noise::Unknown);
    let mut problem = Problem::new(samples, &noise)?;
    check_count(samples.len(), N, noise_unknown)?;
    let repeats = repeated::mark(samples);
    let mut eligible: Vec<bool> = repeats.iter().map(|r| !r).collect();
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
    let fin = final_step(&mut problem, &included, options, &stage, noise_unknown)?;
    check_physical::<N>(&fin, options.fit)?;
    let context = assemble::Context {
        options,
        noise_unknown,
        unsettled,
        repeats: &repeats,
    };
    Ok(assemble::assemble(
        &problem, &included, &stage, fin, &context,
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

/// Smallest eigenvalue of I + D at which a fit with D still counts as physical: below it the
/// iteration has run into the boundary of the admissible region, i.e. the best fit of the model
/// lies outside it.
const PHYSICAL_EIGENVALUE: f64 = 1e-3;

/// Smallest eigenvalue of I + D below which a fit with D that did not converge counts as
/// running into the boundary (the `nearly_singular_correction` level).
const STALLED_EIGENVALUE: f64 = 0.1;

/// Refuses a fit with D whose estimate sits on (or, unconverged, runs toward) the boundary of
/// positive definiteness: a property of the data (`NotPhysical`), naming the smaller fit they
/// support.
fn check_physical<const N: usize>(fin: &Final<N>, fit: Fit) -> Result<(), CalibrationError> {
    if N < 6 {
        return Ok(());
    }
    let (eig, vectors) = linalg::symmetric_eigen(&fin.params.correction());
    let limit = if fin.converged {
        PHYSICAL_EIGENVALUE
    } else {
        STALLED_EIGENVALUE
    };
    if eig[0] >= limit {
        return Ok(());
    }
    Err(CalibrationError::NotPhysical {
        fit,
        min_eigenvalue: eig[0],
        axis: [vectors[0][0], vectors[1][0], vectors[2][0]],
        supported: if N == 9 { Fit::Diagonal } else { Fit::Bias },
    })
}

/// Stage one on the included samples; with unknown noise, refits until the levels settle.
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
            let levels = estimate_levels::<N>(problem, included, &stage.params);
            *problem = problem.with_isotropic(levels.white);
            stage = stage_one::<N>(problem, included, options)?;
            stage.levels = Some(levels);
            if (levels.white.sqrt() / previous.sqrt() - 1.0).abs() < 1e-4 {
                break;
            }
        }
    }
    Ok(stage)
}

/// The white and total noise levels of the residuals d_k = |a_k| − R_k at `params`.
fn estimate_levels<const N: usize>(
    problem: &Problem<'_>,
    included: &[bool],
    params: &Params,
) -> Levels {
    let mut sums = ResidualSums::default();
    let mut previous = None;
    problem.for_each_included(included, |_, b, r| {
        let d = linalg::norm3(&params.apply(&b)) - r;
        sums.push(d, r, previous);
        previous = Some(d);
    });
    noise::estimate(&sums, N)
}

/// The solver's settings from the options (tolerance, iteration cap): every iterative
/// estimator's.
pub(crate) fn settings(options: &Options) -> Settings {
    Settings {
        tolerance: options.tolerance,
        max_iterations: options.max_iterations,
    }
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
            levels: None,
        });
    }
    let solution = twostep_from_best_start(problem, included, options, &sums, &centered)?;
    let params =
        model::theta_to_params(&solution.theta).ok_or(CalibrationError::NotPositiveDefinite {
            stage: "TWOSTEP solution",
        })?;
    Ok(StageOne {
        f_tilde: sums.f_tilde,
        centered,
        twostep: Some(solution),
        params,
        levels: None,
    })
}

/// TWOSTEP from the published starts (`twostep::starting_points`), then from the next
/// smaller consistent fit mapped to θ'; the first that converges, else the one with the lowest
/// cost (`converged: false`).
fn twostep_from_best_start<const N: usize>(
    problem: &Problem<'_>,
    included: &[bool],
    options: &Options,
    sums: &centered::CenteredSums<N>,
    centered: &CenteredSolution<N>,
) -> Result<TwoStepSolution<N>, CalibrationError> {
    let settings = settings(options);
    let mut best: Option<TwoStepSolution<N>> = None;
    // The outcome with the lowest cost J among those tried; the tries stop at the first that
    // converges.
    let mut keep = |candidate: TwoStepSolution<N>| -> bool {
        let converged = candidate.converged;
        if best.as_ref().is_none_or(|b| candidate.cost < b.cost) {
            best = Some(candidate);
        }
        converged
    };
    let mut converged = false;
    for start in twostep::starting_points(sums, &centered.theta) {
        if let Ok(solution) = twostep::iterate(sums, start, settings)
            && keep(solution)
        {
            converged = true;
            break;
        }
    }
    if !converged {
        let levels = problem.isotropic_s2().map(Levels::known);
        if let Ok(start) = chain::<N>(problem, included, options, levels, false) {
            let theta = model::params_to_theta::<N>(&start.params);
            if let Ok(solution) = twostep::iterate(sums, theta, settings) {
                keep(solution);
            }
        }
    }
    best.ok_or(CalibrationError::NotPositiveDefinite {
        stage: "TWOSTEP (no admissible start)",
    })
}

/// The consistent fit with N parameters started from the next smaller one: bias from the
/// centered bias-only solution (or b = 0), diagonal from the bias fit, symmetric from the
/// diagonal fit. `estimate` re-estimates the isotropic levels on the way.
fn chain<const N: usize>(
    problem: &Problem<'_>,
    included: &[bool],
    options: &Options,
    levels: Option<Levels>,
    estimate: bool,
) -> Result<ConsistentSolution<N>, CalibrationError> {
    let settings = settings(options);
    let bias_start = bias_only_start(problem, included, options);
    let (start, levels) = match N {
        3 => (bias_start, levels),
        6 => {
            let bias = consistent::iterate::<3>(
                problem, included, bias_start, settings, levels, estimate,
            )?;
            (bias.params, bias.levels)
        }
        _ => {
            let bias = consistent::iterate::<3>(
                problem, included, bias_start, settings, levels, estimate,
            )?;
            let diagonal = consistent::iterate::<6>(
                problem,
                included,
                bias.params,
                settings,
                bias.levels,
                estimate,
            )?;
            (diagonal.params, diagonal.levels)
        }
    };
    consistent::iterate::<N>(problem, included, start, settings, levels, estimate)
}

/// The centered bias-only solution (b = θ̃*) when it exists, else b = 0.
fn bias_only_start(problem: &Problem<'_>, included: &[bool], options: &Options) -> Params {
    let sums = centered::accumulate::<3>(problem, included, &Params::ZERO, options.weighting);
    centered::solve(&sums)
        .ok()
        .filter(|c| c.theta.iter().all(|v| v.is_finite()))
        .map_or(Params::ZERO, |c| Params::from_p::<3>(&c.theta))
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
    match (options.method, &stage.twostep) {
        (Method::Centered, _) => theta_space(stage, &stage.f_tilde, 0, Vec::new(), true),
        (Method::TwoStep, Some(ts)) => {
            // The weights of stage one are at the white level; the information is reported
            // at the total level (`docs/estimators.md#unknown-noise`).
            let ratio = stage.levels.map_or(1.0, |l| l.white / l.total);
            let information = ts.information.map(|row| row.map(|v| v * ratio));
            let mut fin = theta_space(
                stage,
                &information,
                ts.iterations,
                ts.eta_history.clone(),
                ts.converged,
            )?;
            fin.levels = stage.levels;
            Ok(fin)
        }
        _ => {
            let levels = match problem.noise {
                ScaledNoise::Isotropic { s2 } => Some(stage.levels.unwrap_or(Levels::known(s2))),
                ScaledNoise::PerSample { .. } => None,
            };
            let settings = settings(options);
            let primary = consistent::iterate::<N>(
                problem,
                included,
                stage.params,
                settings,
                levels,
                noise_unknown,
            );
            let cs = match primary {
                Ok(cs) if cs.converged => cs,
                other => {
                    let fallback = chain::<N>(problem, included, options, levels, noise_unknown);
                    better(other, fallback)?
                }
            };
            if let Some(l) = cs.levels.filter(|_| noise_unknown) {
                *problem = problem.with_isotropic(l.white);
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
                converged: cs.converged,
                levels: cs.levels,
            })
        }
    }
}

/// The better of two consistent outcomes: a converged one, else the one with the smaller
/// total residual level; an error only when both are errors (the first one's).
fn better<const N: usize>(
    a: Result<ConsistentSolution<N>, CalibrationError>,
    b: Result<ConsistentSolution<N>, CalibrationError>,
) -> Result<ConsistentSolution<N>, CalibrationError> {
    match (a, b) {
        (Ok(a), Ok(b)) => {
            let total = |s: &ConsistentSolution<N>| s.levels.map_or(0.0, |l| l.total);
            if b.converged && !a.converged || (b.converged == a.converged && total(&b) < total(&a))
            {
                Ok(b)
            } else {
                Ok(a)
            }
        }
        (Ok(a), Err(_)) => Ok(a),
        (Err(_), Ok(b)) => Ok(b),
        (Err(e), Err(_)) => Err(e),
    }
}

/// The final estimate of a θ'-space method: covariance J_p⁻¹ F⁻¹ J_p⁻ᵀ at the stage-one
/// parameters.
fn theta_space<const N: usize>(
    stage: &StageOne<N>,
    information: &Mat<N>,
    iterations: usize,
    eta_history: Vec<f64>,
    converged: bool,
) -> Result<Final<N>, CalibrationError> {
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
        converged,
        levels: None,
    })
}
