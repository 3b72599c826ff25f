//! The iteration shared by the iterative estimators (`docs/estimators.md#the-iteration`):
//! Gauss–Newton (Fisher-scoring) steps, falling back to Levenberg–Marquardt damping when a
//! full step leaves the region where the model is defined or does not lower the merit
//! function, with convergence judged in units of the statistical σ.
//!
//! An estimator supplies, at a parameter vector θ, the Fisher information H, the estimating
//! function g (a step solves H Δ = −g), the cost ½ Σ w_k r_k² with the current weights, the
//! linear correction κ that makes g differ from the cost's gradient (the corrected score; zero
//! for a plain least-squares cost) and the misfit ratio χ²/dof. The merit of a step from θ_i is
//! `cost(θ) − κ_iᵀ(θ − θ_i)`, whose gradient at θ_i is g: a step is accepted when the merit
//! falls (or, undamped, when it is shorter than one σ, where the quadratic model holds and the
//! change is at rounding level), else the damping μ in `(H + μ diag H) Δ = −g` grows.
//!
//! When the full Gauss–Newton step is accepted in every iteration (well-posed data), the
//! iterates are exactly those of plain Fisher scoring. The step length in σ units is
//! `η = ΔᵀHΔ`; with a misfit larger than the assumed noise (χ²/dof > 1) the parameters' actual
//! σ is larger by √(χ²/dof), and convergence is judged on `η / max(1, χ²/dof)`.

use super::CalibrationError;
use super::flight::dense::{Cholesky, Matrix};

/// What an estimator reports at one parameter vector, with its current noise weights.
#[derive(Debug, Clone)]
pub(crate) struct Evaluation {
    /// Fisher information H (n×n, symmetric).
    pub information: Matrix,
    /// The estimating function g: the step solves H Δ = −g.
    pub score: Vec<f64>,
    /// ½ Σ w_k r_k² with the current weights.
    pub cost: f64,
    /// ∇cost − g (the corrected-score term; zeros for a least-squares cost).
    pub correction: Vec<f64>,
    /// χ²/dof of the residuals with the current weights (1 when the noise model fits).
    pub misfit: f64,
}

/// An estimator as the iteration sees it.
pub(crate) trait Objective {
    /// Sums of one pass over the samples, independent of the noise weights.
    type Sums;
    /// Number of parameters.
    fn dim(&self) -> usize;
    /// One pass at θ; `None` when the model is not defined at θ (outside the admissible region).
    fn pass(&mut self, theta: &[f64]) -> Result<Option<Self::Sums>, CalibrationError>;
    /// Re-estimates the noise weights from the sums of an accepted iterate (no-op when the
    /// noise is known).
    fn reweight(&mut self, sums: &Self::Sums);
    /// H, g, the cost and the correction from `sums` with the current weights.
    fn evaluate(&self, sums: &Self::Sums) -> Evaluation;
}

/// Stopping rules.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Settings {
    /// Converged when η / max(1, χ²/dof) falls below this (default 1e-10: 10⁻⁵ σ).
    pub tolerance: f64,
    /// Iteration cap.
    pub max_iterations: usize,
}

/// The end of an iteration.
#[derive(Debug, Clone)]
pub(crate) struct Outcome {
    /// The last iterate.
    pub theta: Vec<f64>,
    /// The evaluation at the iterate before the last step (within the tolerance of `theta`
    /// when converged).
    pub last: Evaluation,
    /// Steps taken, including the last one.
    pub iterations: usize,
    /// η of every step.
    pub eta_history: Vec<f64>,
    /// Whether a stopping rule was met within the cap.
    pub converged: bool,
}

/// Damping tries per iteration before the iteration gives up (μ then exceeds 10¹⁰·diag H).
const MAX_TRIES: usize = 60;

/// Runs the iteration from `start`. Errors only when the start itself cannot be evaluated or
/// H is not positive definite there; a cap reached returns `converged: false`.
pub(crate) fn run<O: Objective>(
    objective: &mut O,
    start: &[f64],
    settings: Settings,
    admissible: impl Fn(&[f64]) -> bool,
) -> Result<Outcome, CalibrationError> {
    let n = objective.dim();
    let first = objective.pass(start)?.filter(|_| admissible(start)).ok_or(
        CalibrationError::NotPositiveDefinite {
            stage: "start of the iteration",
        },
    )?;
    objective.reweight(&first);
    let mut current = objective.evaluate(&first);
    let mut theta = start.to_vec();
    let mut eta_history = Vec::new();
    let mut mu = 0.0_f64;
    let mut nu = 2.0;
    for iteration in 1..=settings.max_iterations {
        let mut accepted = None;
        for _ in 0..MAX_TRIES {
            let Some(step) = damped_step(&current, mu) else {
                (mu, nu) = grow(mu, nu);
                continue;
            };
            let eta = current.information.quad_form(&step);
            if !eta.is_finite() {
                (mu, nu) = grow(mu, nu);
                continue;
            }
            let candidate: Vec<f64> = theta.iter().zip(&step).map(|(t, s)| t + s).collect();
            if !admissible(&candidate) {
                (mu, nu) = grow(mu, nu);
                continue;
            }
            let scaled_eta = eta / current.misfit.max(1.0);
            if mu == 0.0 && scaled_eta < 1.0 {
                // Within one σ of the quadratic model's optimum: the merit change is at rounding
                // level and is not tested (the iterates of plain Fisher scoring).
                accepted = Some((candidate, step, eta, None));
                break;
            }
            let Some(sums) = objective.pass(&candidate)? else {
                (mu, nu) = grow(mu, nu);
                continue;
            };
            let trial = objective.evaluate(&sums);
            let actual = trial.cost
                - current.cost
                - current
                    .correction
                    .iter()
                    .zip(&step)
                    .map(|(c, s)| c * s)
                    .sum::<f64>();
            let predicted = current
                .score
                .iter()
                .zip(&step)
                .map(|(g, s)| g * s)
                .sum::<f64>()
                + 0.5 * eta;
            let rounding = 1e-12 * current.cost.abs().max(1.0);
            if actual <= rounding.max(0.0) || (predicted.abs() <= rounding && actual <= rounding) {
                if mu > 0.0 {
                    let rho = if predicted < 0.0 {
                        actual / predicted
                    } else {
                        1.0
                    };
                    mu *= f64::max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0).powi(3));
                    nu = 2.0;
                    if mu < 1e-12 {
                        mu = 0.0;
                    }
                }
                accepted = Some((candidate, step, eta, Some(sums)));
                break;
            }
            (mu, nu) = grow(mu, nu);
        }
        let Some((candidate, step, eta, sums)) = accepted else {
            // No step lowers the merit: θ is a (constrained) minimum to working precision.
            return Ok(Outcome {
                theta,
                last: current,
                iterations: iteration - 1,
                converged: eta_history.last().is_some_and(|e| *e < 1.0),
                eta_history,
            });
        };
        eta_history.push(eta);
        let scaled_eta = eta / current.misfit.max(1.0);
        let converged = scaled_eta < settings.tolerance
            || at_working_precision(&step, &candidate)
            || statistically_converged(&eta_history, current.misfit);
        theta = candidate;
        if converged {
            return Ok(Outcome {
                theta,
                last: current,
                iterations: iteration,
                eta_history,
                converged: true,
            });
        }
        let sums = match sums {
            Some(s) => s,
            None => objective
                .pass(&theta)?
                .ok_or(CalibrationError::NotPositiveDefinite {
                    stage: "iterate of the iteration",
                })?,
        };
        objective.reweight(&sums);
        current = objective.evaluate(&sums);
        debug_assert_eq!(current.score.len(), n);
    }
    Ok(Outcome {
        theta,
        last: current,
        iterations: settings.max_iterations,
        eta_history,
        converged: false,
    })
}

/// Step length below which a linearly converging iteration counts as converged: the
/// remaining distance to the optimum, estimated from the last two steps, under 10⁻³ σ.
const STATISTICAL_ETA: f64 = 1e-6;

/// Whether an iteration that converges linearly (Gauss–Newton on a cost whose misfit is large:
/// each step a fixed fraction r of the one before) is within 10⁻³ σ of its limit: the
/// remaining distance is about step · r / (1 − r), so the rule is
/// `η (r / (1 − r))² < 10⁻⁶` with `r = √(η_i / η_{i−1})` in [0.1, 1), for steps already below
/// 10⁻³ σ.
fn statistically_converged(eta_history: &[f64], misfit: f64) -> bool {
    let [.., before, last] = eta_history else {
        return false;
    };
    let scale = misfit.max(1.0);
    let (before, last) = (before / scale, last / scale);
    if !(last < STATISTICAL_ETA && before > 0.0) {
        return false;
    }
    let r = (last / before).sqrt();
    // r ≥ 0.1 keeps the rule to linear convergence: a quadratically converging iteration
    // runs to the tolerance as plain Fisher scoring does.
    (0.1..1.0).contains(&r) && last * (r / (1.0 - r)).powi(2) < STATISTICAL_ETA
}

/// Solves (H + μ diag H) Δ = −g; `None` when the damped matrix is not positive definite.
fn damped_step(current: &Evaluation, mu: f64) -> Option<Vec<f64>> {
    let mut m = current.information.clone();
    if mu > 0.0 {
        for i in 0..m.n {
            let d = m.at(i, i).abs().max(f64::MIN_POSITIVE);
            *m.at_mut(i, i) += mu * d;
        }
    }
    let chol = Cholesky::factor(&m)?;
    let step: Vec<f64> = chol.solve(&current.score).iter().map(|v| -v).collect();
    step.iter().all(|v| v.is_finite()).then_some(step)
}

/// The next damping after a rejected step (Nielsen's rule).
fn grow(mu: f64, nu: f64) -> (f64, f64) {
    if mu == 0.0 {
        (1e-3, 2.0)
    } else {
        (mu * nu, nu * 2.0)
    }
}

/// Whether a step no longer changes any parameter beyond rounding.
pub(crate) fn at_working_precision(step: &[f64], x: &[f64]) -> bool {
    step.iter()
        .zip(x)
        .all(|(d, v)| d.abs() <= 1e-13 * v.abs().max(1e-3))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Rosenbrock-like least squares r = [10 (y − x²), 1 − x]: plain Gauss–Newton from far away
    /// overshoots; the damped iteration reaches (1, 1).
    struct Banana;

    impl Objective for Banana {
        type Sums = Vec<f64>;
        fn dim(&self) -> usize {
            2
        }
        fn pass(&mut self, theta: &[f64]) -> Result<Option<Vec<f64>>, CalibrationError> {
            Ok(Some(theta.to_vec()))
        }
        fn reweight(&mut self, _: &Vec<f64>) {}
        fn evaluate(&self, t: &Vec<f64>) -> Evaluation {
            let (x, y) = (t[0], t[1]);
            let r = [10.0 * (y - x * x), 1.0 - x];
            let j = [[-20.0 * x, 10.0], [-1.0, 0.0]];
            let mut h = Matrix::zeros(2);
            for a in 0..2 {
                for b in 0..2 {
                    *h.at_mut(a, b) = (0..2).map(|k| j[k][a] * j[k][b]).sum();
                }
            }
            let g = (0..2)
                .map(|a| (0..2).map(|k| j[k][a] * r[k]).sum())
                .collect();
            Evaluation {
                information: h,
                score: g,
                cost: 0.5 * (r[0] * r[0] + r[1] * r[1]),
                correction: vec![0.0; 2],
                misfit: 1.0,
            }
        }
    }

    #[test]
    fn damped_iteration_reaches_the_minimum() {
        let settings = Settings {
            tolerance: 1e-20,
            max_iterations: 200,
        };
        let out = run(&mut Banana, &[-1.2, 1.0], settings, |_| true).unwrap();
        assert!(out.converged, "{out:?}");
        // Converged means within 10⁻³ σ (the statistical rule); σ of x here is about 0.1.
        assert!((out.theta[0] - 1.0).abs() < 1e-3 && (out.theta[1] - 1.0).abs() < 1e-3);
    }

    #[test]
    fn an_inadmissible_region_is_stepped_around() {
        let settings = Settings {
            tolerance: 1e-20,
            max_iterations: 200,
        };
        // The minimum (1, 1) is admissible; every step that would leave x > −1.3 is refused.
        let out = run(&mut Banana, &[-1.2, 1.0], settings, |t| t[0] > -1.3).unwrap();
        assert!(out.converged);
        assert!((out.theta[0] - 1.0).abs() < 1e-3);
    }

    #[test]
    fn an_inadmissible_start_is_an_error() {
        let settings = Settings {
            tolerance: 1e-10,
            max_iterations: 10,
        };
        assert!(run(&mut Banana, &[0.0, 0.0], settings, |t| t[0] > 0.5).is_err());
    }
}
