//! Step 2 of TWOSTEP: Fisher scoring on the complete cost (`docs/estimators.md#twostep`).
//!
//! By the exact cost split (`docs/estimators.md#centered-estimator`) the complete cost is the centered quadratic plus one
//! nonlinear "centre" pseudo-measurement, so gradient and Fisher information come from the
//! centered sums alone: `∇J = F̃θ' − g̃ − W r̄ h̄` and `F = F̃ + W h̄h̄ᵀ` (W = 1/σ̄²). Each
//! iteration costs a 9×9 solve, whatever the number of samples.

use super::CalibrationError;
use super::centered::CenteredSums;
use super::flight::dense::Matrix;
use super::linalg::{self, IDENTITY3, Mat, Mat3};
use super::model::{self, center_term};
use super::solver::{self, Evaluation, Settings};

/// The converged TWOSTEP estimate in θ' space.
#[derive(Debug, Clone)]
pub(crate) struct TwoStepSolution<const N: usize> {
    /// θ'* (scaled units).
    pub theta: [f64; N],
    /// Fisher information F at θ'*.
    pub information: Mat<N>,
    /// Number of Fisher-scoring steps taken, including the last one.
    pub iterations: usize,
    /// η = Δᵀ F Δ of every step.
    pub eta_history: Vec<f64>,
    /// Whether the iteration met its stopping rule within the cap.
    pub converged: bool,
    /// The complete cost J at θ'*.
    pub cost: f64,
}

/// The centre quantities at θ': residual r̄, the 9-vector h̄ and the cost (up to a constant).
struct Centre<const N: usize> {
    r_bar: f64,
    h_bar: [f64; N],
    cost: f64,
}

fn centre<const N: usize>(sums: &CenteredSums<N>, theta: &[f64; N]) -> Option<Centre<N>> {
    let (beta, grad_beta) = center_term(theta)?;
    let r_bar = sums.y_bar - linalg::dot(&sums.l_bar, theta) + beta;
    let h_bar = std::array::from_fn(|i| sums.l_bar[i] - grad_beta[i]);
    let quadratic =
        0.5 * linalg::quad_form(&sums.f_tilde, theta) - linalg::dot(theta, &sums.g_tilde);
    Some(Centre {
        r_bar,
        h_bar,
        cost: quadratic + 0.5 * sums.w_sum * r_bar * r_bar,
    })
}

fn fisher<const N: usize>(sums: &CenteredSums<N>, h_bar: &[f64; N]) -> Mat<N> {
    std::array::from_fn(|i| {
        std::array::from_fn(|j| sums.f_tilde[i][j] + sums.w_sum * h_bar[i] * h_bar[j])
    })
}

/// Starting points for the iteration, in the order to try them: θ̃* itself when I + E is
/// positive definite there (the paper's start, and the golden-data convention), then its
/// projection on the overall-scale family (`docs/estimators.md#scale-family`), which rescues the degenerate constant-|R|
/// case when θ̃* is inadmissible or the iteration from it fails, then θ' = 0.
pub(crate) fn starting_points<const N: usize>(
    sums: &CenteredSums<N>,
    theta_centered: &[f64; N],
) -> Vec<[f64; N]> {
    let mut starts = Vec::with_capacity(2);
    if centre(sums, theta_centered).is_some() {
        starts.push(*theta_centered);
    }
    if let Some(t) = family_anchor(sums, theta_centered)
        .and_then(|anchor| scale_family_start(sums, &anchor))
        .filter(|t| centre(sums, t).is_some())
    {
        starts.push(t);
    }
    // Last resort: b = 0, D = 0 (θ' = 0), from which TWOSTEP converges in ~10 steps in good
    // geometry (`docs/estimators.md#twostep`) even when the centered solution is unusable.
    starts.push([0.0; N]);
    starts
}

/// A point of the centered solution line from which the scale family can be projected: θ̃*
/// when I + E is definite there; otherwise (θ̃* collapsed near E = −I, where every scale
/// family passes, `docs/estimators.md#scale-family`) the nearest point θ̃* + t·x along the weakest direction x of F̃ where
/// I + E is definite.
fn family_anchor<const N: usize>(sums: &CenteredSums<N>, theta: &[f64; N]) -> Option<[f64; N]> {
    if N < 6 {
        return None;
    }
    if is_definite(&i_plus_e(theta)) {
        return Some(*theta);
    }
    // Near E = −I the family direction cannot be read off θ̃* (I + E is rounding noise, and
    // the mean |a_k|² is a difference of nearly equal numbers): step away along x.
    let (_, _, vectors) = linalg::equilibrated_condition(&sums.f_tilde);
    let weakest: [f64; N] =
        std::array::from_fn(|i| vectors[i][0] / sums.f_tilde[i][i].max(f64::MIN_POSITIVE).sqrt());
    let e_norm = weakest[3..].iter().map(|v| v * v).sum::<f64>().sqrt();
    if !(e_norm > 0.0) {
        return None;
    }
    let x = weakest.map(|v| v / e_norm);
    (-8..=8)
        .flat_map(|k| [1.0, -1.0].map(|sign| sign * 2f64.powi(k)))
        .map(|t| std::array::from_fn(|i| theta[i] + t * x[i]))
        .find(|candidate: &[f64; N]| is_definite(&i_plus_e(candidate)))
}

fn i_plus_e<const N: usize>(theta: &[f64; N]) -> Mat3 {
    let e = model::theta_e(theta);
    std::array::from_fn(|i| std::array::from_fn(|j| IDENTITY3[i][j] + e[i][j]))
}

/// Whether a symmetric matrix is clearly (positive or negative) definite: all eigenvalues of one
/// sign, the smallest at least 10⁻³ of the largest, and the largest not lost in rounding.
fn is_definite(m: &Mat3) -> bool {
    let (eig, _) = linalg::symmetric_eigen(m);
    let (lo, hi) = (eig[0], eig[2]);
    let (small, large) = if lo > 0.0 {
        (lo, hi)
    } else if hi < 0.0 {
        (-hi, -lo)
    } else {
        return false;
    };
    large >= 1e-3 && small >= 1e-3 * large
}

/// θ'(α) = [αc; vec6(α(I+E) − I)] with the α that zeroes the centre residual; `None` for the
/// bias-only fit (no scale direction) or when α(I+E) is not positive definite.
fn scale_family_start<const N: usize>(
    sums: &CenteredSums<N>,
    theta: &[f64; N],
) -> Option<[f64; N]> {
    if N < 6 {
        return None;
    }
    let c = model::theta_c(theta);
    let i_plus_e = i_plus_e(theta);
    let inv = linalg::invert(&i_plus_e)?;
    let beta = linalg::dot(&c, &linalg::mat_vec(&inv, &c));
    let a2_bar = sums.b2_bar - linalg::dot(&sums.l_bar, theta) + beta;
    let alpha = sums.target_bar / a2_bar;
    let scaled: Mat3 = std::array::from_fn(|i| std::array::from_fn(|j| alpha * i_plus_e[i][j]));
    if !alpha.is_finite() || !linalg::is_positive_definite3(&scaled) {
        return None;
    }
    let new_e: Mat3 =
        std::array::from_fn(|i| std::array::from_fn(|j| scaled[i][j] - IDENTITY3[i][j]));
    Some(model::theta_from(&c.map(|v| alpha * v), &new_e))
}

/// The complete cost J over the centered sums, as the iteration sees it: every evaluation is
/// a small solve, whatever the number of samples.
struct Objective<'a, const N: usize> {
    sums: &'a CenteredSums<N>,
}

impl<const N: usize> solver::Objective for Objective<'_, N> {
    type Sums = ([f64; N], Centre<N>);

    fn dim(&self) -> usize {
        N
    }

    fn pass(&mut self, theta: &[f64]) -> Result<Option<Self::Sums>, CalibrationError> {
        let t: [f64; N] = std::array::from_fn(|i| theta[i]);
        Ok(centre(self.sums, &t).map(|c| (t, c)))
    }

    fn reweight(&mut self, _: &Self::Sums) {}

    fn evaluate(&self, (theta, c): &Self::Sums) -> Evaluation {
        let sums = self.sums;
        let f = fisher(sums, &c.h_bar);
        let ft = linalg::mat_vec(&sums.f_tilde, theta);
        let grad = (0..N)
            .map(|i| ft[i] - sums.g_tilde[i] - sums.w_sum * c.r_bar * c.h_bar[i])
            .collect();
        let mut information = Matrix::zeros(N);
        for i in 0..N {
            for j in 0..N {
                *information.at_mut(i, j) = f[i][j];
            }
        }
        // The complete cost: the centered quadratic, its constant ½Σw ỹ², and the centre term.
        let cost = c.cost + 0.5 * sums.y_tilde_sq;
        let dof = sums.count.saturating_sub(N).max(1) as f64;
        Evaluation {
            information,
            score: grad,
            cost,
            correction: vec![0.0; N],
            misfit: 2.0 * cost / dof,
        }
    }
}

/// Runs Fisher scoring from `start` ([`solver::run`]: full steps while they lower J, damped
/// otherwise; I + E stays positive definite). F is re-evaluated at the last iterate. Errors only
/// when the start is not admissible; a cap reached is `converged: false`.
pub(crate) fn iterate<const N: usize>(
    sums: &CenteredSums<N>,
    start: [f64; N],
    settings: Settings,
) -> Result<TwoStepSolution<N>, CalibrationError> {
    let mut objective = Objective { sums };
    let out = solver::run(&mut objective, &start, settings, |_| true).map_err(|_| {
        CalibrationError::NotPositiveDefinite {
            stage: "TWOSTEP start",
        }
    })?;
    let theta: [f64; N] = std::array::from_fn(|i| out.theta[i]);
    let current = centre(sums, &theta).ok_or(CalibrationError::NotPositiveDefinite {
        stage: "TWOSTEP solution",
    })?;
    Ok(TwoStepSolution {
        theta,
        information: fisher(sums, &current.h_bar),
        iterations: out.iterations,
        eta_history: out.eta_history,
        converged: out.converged,
        cost: current.cost + 0.5 * sums.y_tilde_sq,
    })
}
