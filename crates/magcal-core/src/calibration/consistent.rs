//! The consistent (corrected-score) estimator (`docs/estimators.md#consistent-estimator`).
//!
//! TWOSTEP's regressors are built from the noisy B_k, so its estimate drifts from the truth by
//! (s/|R|)·√N in units of its own σ. This estimator solves, directly in p = (b, D), the
//! estimating equation whose mean is zero at the truth to O(s²/R²):
//!
//! ```text
//! g(p) = Σ J_kᵀ r_k / v_k − c,   r_k = |a_k| − R_k − (tr Σ_k − v_k)/(2 R_k),   v_k = u_kᵀΣ_k u_k
//! ```
//!
//! with `a_k = (I+D)B_k − b`, `u_k = a_k/|a_k|`, `J_k = ∂|a_k|/∂p` and the correction
//! `c = Σ u_k ((I+D)⁻¹Σ_k u_k)ᵀ / v_k` folded into the D rows. Newton steps with the Fisher
//! information `H = Σ J_kᵀJ_k / v_k` start from TWOSTEP; P = H⁻¹ is already in p space.
//! With isotropic noise of unknown level, s² = Σ r_k²/(N − n_p) is re-estimated in every
//! pass, together with the fit.

use super::CalibrationError;
use super::gram::{COLS, Gram, SCALAR_A, SCALAR_B};
use super::linalg::{self, EquilibratedCholesky, Mat, Mat3, Vec3};
use super::model::Params;
use super::problem::Problem;
use super::twostep;

/// The converged consistent estimate.
#[derive(Debug, Clone)]
pub(crate) struct ConsistentSolution<const N: usize> {
    /// (b, D) in scaled units.
    pub params: Params,
    /// Fisher information H at the solution (scaled units).
    pub information: Mat<N>,
    /// Newton steps taken, including the last one.
    pub iterations: usize,
    /// η = Δᵀ H Δ of every step.
    pub eta_history: Vec<f64>,
    /// The noise variance s² (scaled) used at the solution.
    pub s2: Option<f64>,
}

/// Sums of one pass over the samples at fixed p.
struct Pass<const N: usize> {
    /// Σ J_kᵀ J_k / v_k (isotropic: without the 1/s² factor).
    h: Mat<N>,
    /// Σ J_k d_k / v_k, d_k = |a_k| − R_k (isotropic: without 1/s²).
    jd: [f64; N],
    /// Σ J_k shift_k / v_k; isotropic: Σ J_k / R_k, so the shift is s² times it.
    jq: [f64; N],
    /// Correction c (only the D rows are non-zero).
    correction: [f64; N],
    /// Σ d², Σ d/R, Σ 1/R² (for s² estimation; isotropic noise only).
    d2: f64,
    dq: f64,
    q2: f64,
    count: usize,
    /// Whether some calibrated sample was zero (no direction u_k).
    degenerate: bool,
}

/// Runs the corrected-score Newton iteration from `start` until η < `tolerance`.
/// `estimate_noise` re-estimates an isotropic s² in every pass.
pub(crate) fn iterate<const N: usize>(
    problem: &Problem<'_>,
    included: &[bool],
    start: Params,
    tolerance: f64,
    max_iterations: usize,
    estimate_noise: bool,
) -> Result<ConsistentSolution<N>, CalibrationError> {
    let mut p = start;
    let mut s2 = problem.isotropic_s2();
    let mut eta_history = Vec::new();
    for iteration in 1..=max_iterations {
        let pass = run_pass::<N>(problem, included, &p, s2.is_some())?;
        if estimate_noise {
            s2 = Some(estimate_s2(&pass, s2.unwrap_or(0.0)));
        }
        let (h, g) = score(&pass, s2);
        let chol = EquilibratedCholesky::factor(&h).ok_or_else(|| {
            CalibrationError::SingularInformation {
                what: "Fisher information of the consistent estimator".into(),
            }
        })?;
        let step = chol.solve(&g).map(|v| -v);
        let eta = linalg::quad_form(&h, &step);
        if !eta.is_finite() {
            return Err(CalibrationError::NotConverged {
                iterations: iteration,
                eta,
                max_iterations,
            });
        }
        p = admissible_step(&p, &step)?;
        eta_history.push(eta);
        if eta < tolerance || twostep::at_working_precision(&step, &p.to_p::<N>()) {
            // H (and s²) of this pass were evaluated at the iterate before a step with
            // η < tolerance, i.e. at the solution to within 10⁻⁵σ: no further pass is needed.
            return Ok(ConsistentSolution {
                params: p,
                information: h,
                iterations: iteration,
                eta_history,
                s2,
            });
        }
    }
    Err(CalibrationError::NotConverged {
        iterations: max_iterations,
        eta: eta_history.last().copied().unwrap_or(f64::NAN),
        max_iterations,
    })
}

/// p + λΔ with λ halved until I + D stays positive definite.
fn admissible_step<const N: usize>(
    p: &Params,
    step: &[f64; N],
) -> Result<Params, CalibrationError> {
    let base = p.to_p::<N>();
    let mut lambda = 1.0;
    for _ in 0..40 {
        let candidate = Params::from_p::<N>(&std::array::from_fn(|i| base[i] + lambda * step[i]));
        if candidate.is_admissible() {
            return Ok(candidate);
        }
        lambda *= 0.5;
    }
    Err(CalibrationError::NotPositiveDefinite {
        stage: "consistent step (no admissible step length)",
    })
}

/// H and g from the pass sums, for isotropic s² (`Some`) or per-sample covariances (`None`).
fn score<const N: usize>(pass: &Pass<N>, s2: Option<f64>) -> (Mat<N>, [f64; N]) {
    match s2 {
        Some(s2) => {
            let h = pass.h.map(|row| row.map(|v| v / s2));
            let g =
                std::array::from_fn(|i| (pass.jd[i] - s2 * pass.jq[i]) / s2 - pass.correction[i]);
            (h, g)
        }
        None => (
            pass.h,
            std::array::from_fn(|i| pass.jd[i] - pass.jq[i] - pass.correction[i]),
        ),
    }
}

/// Smallest s² (scaled) an estimate may take: 1e-9 of the field, quieter than any magnetometer.
pub(crate) const MIN_S2: f64 = 1e-18;

/// Solves s² = Σ (d_k − s²/R_k)² / (N − n_p) by fixed-point iteration from `previous`.
fn estimate_s2<const N: usize>(pass: &Pass<N>, previous: f64) -> f64 {
    let dof = (pass.count.saturating_sub(N)).max(1) as f64;
    let mut s2 = previous.max(0.0);
    for _ in 0..5 {
        s2 = ((pass.d2 - 2.0 * s2 * pass.dq + s2 * s2 * pass.q2) / dof).max(MIN_S2);
    }
    s2
}

/// The row J_k = ∂|a_k|/∂p (first N entries).
#[inline(always)]
pub(crate) fn jacobian_row<const N: usize>(u: &Vec3, b: &Vec3) -> [f64; N] {
    let full = [
        -u[0],
        -u[1],
        -u[2],
        u[0] * b[0],
        u[1] * b[1],
        u[2] * b[2],
        u[0] * b[1] + u[1] * b[0],
        u[0] * b[2] + u[2] * b[0],
        u[1] * b[2] + u[2] * b[1],
    ];
    std::array::from_fn(|i| full[i])
}

/// Adds the correction matrix M = Σ u_k (G Σ_k u_k)ᵀ / v_k to the D rows of `c`.
fn fold_correction<const N: usize>(m: &Mat3, c: &mut [f64; N]) {
    let full = [
        0.0,
        0.0,
        0.0,
        m[0][0],
        m[1][1],
        m[2][2],
        m[0][1] + m[1][0],
        m[0][2] + m[2][0],
        m[1][2] + m[2][1],
    ];
    for i in 3..N {
        c[i] += full[i];
    }
}

fn run_pass<const N: usize>(
    problem: &Problem<'_>,
    included: &[bool],
    p: &Params,
    isotropic: bool,
) -> Result<Pass<N>, CalibrationError> {
    let corr = p.correction();
    let g = linalg::invert(&corr).ok_or(CalibrationError::NotPositiveDefinite {
        stage: "consistent estimator",
    })?;
    let mut m_general = [[0.0; 3]; 3];
    let mut pass = if isotropic {
        accumulate::<N>(problem, included, p, |_, _, r| (1.0, 1.0 / r))
    } else {
        accumulate::<N>(problem, included, p, |k, u, r| {
            let (v, trace) = problem.radial_moments(k, u);
            let cov = problem.covariance(k);
            let gsu = linalg::mat_vec(&g, &linalg::mat_vec(&cov, u));
            for (row, ui) in m_general.iter_mut().zip(u) {
                for (cell, gj) in row.iter_mut().zip(gsu) {
                    *cell += ui * gj / v;
                }
            }
            (1.0 / v, (trace - v) / (2.0 * r))
        })
    };
    if pass.degenerate {
        return Err(CalibrationError::NotPositiveDefinite {
            stage: "consistent estimator (a calibrated sample is zero)",
        });
    }
    let m = if isotropic {
        // Σ u_k (G u_k)ᵀ = (Σ u_k u_kᵀ) G, and Σ u_k u_kᵀ is the bias block of H.
        let uu: Mat3 = std::array::from_fn(|i| std::array::from_fn(|j| pass.h[i][j]));
        linalg::mat_mul(&uu, &g)
    } else {
        m_general
    };
    fold_correction(&m, &mut pass.correction);
    Ok(pass)
}

/// One pass at p with `noise(k, u_k, R_k) = (1/v_k, shift_k)`.
#[inline(always)]
fn accumulate<const N: usize>(
    problem: &Problem<'_>,
    included: &[bool],
    p: &Params,
    mut noise: impl FnMut(usize, &Vec3, f64) -> (f64, f64),
) -> Pass<N> {
    let corr = p.correction();
    let mut gram = Gram::new();
    let mut degenerate = false;
    let mut count = 0usize;
    problem.for_each_included(included, |k, b, r| {
        let a: Vec3 = std::array::from_fn(|i| linalg::dot(&corr[i], &b) - p.b[i]);
        let rho = linalg::norm3(&a);
        degenerate |= !(rho > 0.0);
        let inv_rho = 1.0 / rho;
        let u = a.map(|v| v * inv_rho);
        let j = jacobian_row::<N>(&u, &b);
        let (inv_v, shift) = noise(k, &u, r);
        let mut row = [0.0; COLS];
        row[..N].copy_from_slice(&j);
        row[SCALAR_A] = rho - r;
        row[SCALAR_B] = shift;
        gram.push(inv_v, &row);
        count += 1;
    });
    let m = gram.finish();
    Pass {
        h: std::array::from_fn(|i| std::array::from_fn(|jj| m[i][jj])),
        jd: std::array::from_fn(|i| m[i][SCALAR_A]),
        jq: std::array::from_fn(|i| m[i][SCALAR_B]),
        correction: [0.0; N],
        d2: m[SCALAR_A][SCALAR_A],
        dq: m[SCALAR_A][SCALAR_B],
        q2: m[SCALAR_B][SCALAR_B],
        count,
        degenerate,
    }
}
