//! The centered linear estimator, step 1 of TWOSTEP (`docs/estimators.md#centered-estimator`).
//!
//! One pass over the samples accumulates the weighted centres and the centered normal
//! equations `F̃ θ' = g̃`; they are all that TWOSTEP's second step needs, so the Fisher-scoring
//! iteration never touches the samples again. The pass uses a shift taken from the first
//! samples (the "shifted data" form of the two-pass algorithm), so it stays accurate when the
//! centres are large against the spread.

use super::gram::{COLS, Gram, SCALAR_A, SCALAR_B};
use super::linalg::{self, EquilibratedCholesky, Mat};
use super::model::{Params, l_row};
use super::problem::{Problem, isotropic_z_moments};
use super::{CalibrationError, Weighting};

/// Weighted centres and centered normal equations of the linear measurement `y_k = L_k θ' − β`.
#[derive(Debug, Clone)]
pub(crate) struct CenteredSums<const N: usize> {
    /// Number of samples accumulated.
    pub count: usize,
    /// Σ w_k = 1/σ̄².
    pub w_sum: f64,
    /// Weighted mean of L_k.
    pub l_bar: [f64; N],
    /// Weighted mean of y_k = z_k − μ_k.
    pub y_bar: f64,
    /// F̃ = Σ w_k L̃_kᵀ L̃_k.
    pub f_tilde: Mat<N>,
    /// g̃ = Σ w_k L̃_kᵀ ỹ_k.
    pub g_tilde: [f64; N],
    /// Σ w_k ỹ_k²: the constant of the centered cost.
    pub y_tilde_sq: f64,
    /// Weighted mean of |B_k|².
    pub b2_bar: f64,
    /// Weighted mean of |R_k|² + μ_k.
    pub target_bar: f64,
    /// Weighted variance of |R_k|².
    pub r2_variance: f64,
}

/// How the centered solution was obtained, and whether it can be trusted on its own.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(rename_all = "snake_case")]
pub enum CenteredStatus {
    /// F̃ is well conditioned and the data constrain every direction.
    Ok,
    /// F̃ is (nearly) singular; the start came from a pseudo-inverse.
    IllConditioned,
    /// |R_k| does not vary enough for the centered problem to fix the overall scale (`docs/estimators.md#constant-magnitude`):
    /// the centered estimate is meaningless along that direction; TWOSTEP is required.
    Degenerate,
}

impl CenteredStatus {
    /// The lower-case name used in JSON and reports.
    pub fn as_str(self) -> &'static str {
        match self {
            CenteredStatus::Ok => "ok",
            CenteredStatus::IllConditioned => "ill_conditioned",
            CenteredStatus::Degenerate => "degenerate",
        }
    }
}

/// The centered estimate θ̃* with its information matrix F̃.
#[derive(Debug, Clone)]
pub(crate) struct CenteredSolution<const N: usize> {
    pub theta: [f64; N],
    pub status: CenteredStatus,
    /// Equilibrated condition number of F̃.
    pub condition_number: f64,
}

/// Condition number above which the centered normal equations are treated as singular.
const CENTERED_SINGULAR_CONDITION: f64 = 1e12;

/// Accumulates the centered sums over the included samples, with the weights of `weighting`
/// (isotropic noise) or evaluated at `prior` (per-sample covariances).
pub(crate) fn accumulate<const N: usize>(
    problem: &Problem<'_>,
    included: &[bool],
    prior: &Params,
    weighting: Weighting,
) -> CenteredSums<N> {
    match (problem.isotropic_s2(), weighting) {
        (Some(s2), Weighting::ReferenceMagnitude) => {
            accumulate_with::<N>(problem, included, |_, _, r| isotropic_z_moments(s2, r * r))
        }
        (Some(s2), Weighting::ZeroPrior) => accumulate_with::<N>(problem, included, |_, b, _| {
            isotropic_z_moments(s2, linalg::dot(b, b))
        }),
        (None, _) => accumulate_with::<N>(problem, included, |k, b, _| {
            problem.per_sample_z_moments(k, b, prior)
        }),
    }
}

/// The accumulation with `moments(k, B_k, R_k) = (μ_k, σ_k²)`.
#[inline(always)]
fn accumulate_with<const N: usize>(
    problem: &Problem<'_>,
    included: &[bool],
    moments: impl Fn(usize, &[f64; 3], f64) -> (f64, f64),
) -> CenteredSums<N> {
    let (shift_l, shift_y, shift_r2) = shift::<N>(problem, included);
    let mut count = 0usize;
    let (mut sb2, mut st, mut sr2, mut sr2r2) = (0.0, 0.0, 0.0, 0.0);
    // Rows [L_k − shift, y_k − shift, 1]: their Gram matrix holds Σw L̃L̃ᵀ, Σw L̃ỹ, Σw L̃, Σw ỹ, Σw.
    let mut gram = Gram::new();
    problem.for_each_included(included, |k, b, r| {
        let b2 = linalg::dot(&b, &b);
        let (mu, var) = moments(k, &b, r);
        let w = 1.0 / var;
        let l = l_row::<N>(&b);
        let mut row = [0.0; COLS];
        for i in 0..N {
            row[i] = l[i] - shift_l[i];
        }
        row[SCALAR_A] = b2 - r * r - mu - shift_y;
        row[SCALAR_B] = 1.0;
        gram.push(w, &row);
        count += 1;
        sb2 += w * b2;
        st += w * (r * r + mu);
        let dr2 = r * r - shift_r2;
        sr2 += w * dr2;
        sr2r2 += w * dr2 * dr2;
    });
    let m = gram.finish();
    let sw = m[SCALAR_B][SCALAR_B];
    let sy = m[SCALAR_A][SCALAR_B];
    let mean_l: [f64; N] = std::array::from_fn(|i| m[i][SCALAR_B] / sw);
    let mean_y = sy / sw;
    let f_tilde =
        std::array::from_fn(|i| std::array::from_fn(|j| m[i][j] - sw * mean_l[i] * mean_l[j]));
    CenteredSums {
        count,
        w_sum: sw,
        l_bar: std::array::from_fn(|i| shift_l[i] + mean_l[i]),
        y_bar: shift_y + mean_y,
        f_tilde,
        g_tilde: std::array::from_fn(|i| m[i][SCALAR_A] - sw * mean_l[i] * mean_y),
        y_tilde_sq: (m[SCALAR_A][SCALAR_A] - sw * mean_y * mean_y).max(0.0),
        b2_bar: sb2 / sw,
        target_bar: st / sw,
        r2_variance: (sr2r2 / sw - (sr2 / sw).powi(2)).max(0.0),
    }
}

/// A shift close to the centres: unweighted means over the first included samples.
fn shift<const N: usize>(problem: &Problem<'_>, included: &[bool]) -> ([f64; N], f64, f64) {
    let mut l = [0.0; N];
    let (mut y, mut r2, mut n) = (0.0, 0.0, 0.0);
    for (k, _) in included
        .iter()
        .enumerate()
        .filter(|(_, inc)| **inc)
        .take(256)
    {
        let (b, r) = problem.sample(k);
        let lk = l_row::<N>(&b);
        for i in 0..N {
            l[i] += lk[i];
        }
        y += linalg::dot(&b, &b) - r * r;
        r2 += r * r;
        n += 1.0;
    }
    if n == 0.0 {
        return (l, 0.0, 0.0);
    }
    (l.map(|v| v / n), y / n, r2 / n)
}

/// Solves the centered normal equations (equilibrated Cholesky), with a pseudo-inverse for a
/// singular F̃, and classifies the result.
pub(crate) fn solve<const N: usize>(
    sums: &CenteredSums<N>,
) -> Result<CenteredSolution<N>, CalibrationError> {
    // The mean per-sample variance of z_k: |R_k|² must vary by more than this for the centered
    // problem to see the overall scale (with |R| constant it cannot, `docs/estimators.md#constant-magnitude`).
    let noise_z_variance = sums.count as f64 / sums.w_sum;
    let (condition_number, values, vectors) = linalg::equilibrated_condition(&sums.f_tilde);
    let theta = match EquilibratedCholesky::factor(&sums.f_tilde) {
        Some(chol) if condition_number < CENTERED_SINGULAR_CONDITION => chol.solve(&sums.g_tilde),
        _ => pseudo_inverse_solve(sums, &values, &vectors)?,
    };
    let status = if N >= 6 && sums.r2_variance < noise_z_variance {
        CenteredStatus::Degenerate
    } else if condition_number >= CENTERED_SINGULAR_CONDITION {
        CenteredStatus::IllConditioned
    } else {
        CenteredStatus::Ok
    };
    Ok(CenteredSolution {
        theta,
        status,
        condition_number,
    })
}

/// Minimum-norm solution in the equilibrated space, dropping directions F̃ does not see.
fn pseudo_inverse_solve<const N: usize>(
    sums: &CenteredSums<N>,
    values: &[f64; N],
    vectors: &Mat<N>,
) -> Result<[f64; N], CalibrationError> {
    let diag = &sums.f_tilde;
    if (0..N).any(|i| !(diag[i][i] > 0.0)) || !(values[N - 1] > 0.0) {
        return Err(CalibrationError::SingularInformation {
            what: "centered normal equations (the data carry no information on some parameter)"
                .into(),
        });
    }
    let d: [f64; N] = std::array::from_fn(|i| 1.0 / diag[i][i].sqrt());
    let rhs: [f64; N] = std::array::from_fn(|i| sums.g_tilde[i] * d[i]);
    let mut x = [0.0; N];
    for k in 0..N {
        if values[k] > 1e-12 * values[N - 1] {
            let proj: f64 = (0..N).map(|i| vectors[i][k] * rhs[i]).sum::<f64>() / values[k];
            for i in 0..N {
                x[i] += proj * vectors[i][k];
            }
        }
    }
    Ok(std::array::from_fn(|i| x[i] * d[i]))
}
