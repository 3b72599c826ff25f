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
//! `c = Σ u_k ((I+D)⁻¹Σ_k u_k)ᵀ / v_k` folded into the D rows. Fisher-scoring steps
//! with the information `H = Σ J_kᵀJ_k / v_k`, damped when needed ([`solver`]), start from
//! TWOSTEP or from the next smaller fit; P = H⁻¹ is already in p space. With isotropic noise
//! of unknown level, the white and total levels ([`noise`]) are re-estimated in every pass,
//! together with the fit.

use super::CalibrationError;
use super::flight::dense::Matrix;
use super::gram::{COLS, Gram, SCALAR_A, SCALAR_B};
use super::linalg::{self, EquilibratedCholesky, Mat, Mat3, Vec3};
use super::model::Params;
use super::noise::{self, Levels, ResidualSums};
use super::problem::Problem;
use super::solver::{self, Evaluation, Settings};

/// The consistent estimate at the end of the iteration.
#[derive(Debug, Clone)]
pub(crate) struct ConsistentSolution<const N: usize> {
    /// (b, D) in scaled units.
    pub params: Params,
    /// Fisher information H at the solution (scaled units, weights at the total level).
    pub information: Mat<N>,
    /// Steps taken, including the last one.
    pub iterations: usize,
    /// η = Δᵀ H Δ of every step.
    pub eta_history: Vec<f64>,
    /// Whether the iteration met its stopping rule within the cap.
    pub converged: bool,
    /// The noise levels (scaled) at the solution; `None` for per-sample covariances.
    pub levels: Option<Levels>,
}

/// Sums of one pass over the samples at fixed p.
pub(crate) struct Pass<const N: usize> {
    /// Σ J_kᵀ J_k / v_k (isotropic: without the 1/s² factor).
    h: Mat<N>,
    /// Σ J_k d_k / v_k, d_k = |a_k| − R_k (isotropic: without 1/s²).
    jd: [f64; N],
    /// Σ J_k shift_k / v_k; isotropic: Σ J_k / R_k, so the shift is s² times it.
    jq: [f64; N],
    /// Correction c (only the D rows are non-zero); isotropic: without the s² factor.
    correction: [f64; N],
    /// Σ d_k²/v_k, Σ d_k shift_k/v_k, Σ shift_k²/v_k (isotropic: Σ d², Σ d/R, Σ 1/R²).
    d2: f64,
    dq: f64,
    q2: f64,
    /// The residual sums for the noise estimates (isotropic noise only).
    residuals: ResidualSums,
    /// Whether some calibrated sample was zero (no direction u_k).
    degenerate: bool,
}

/// The corrected score as the iteration sees it.
struct Objective<'a, 'p> {
    problem: &'a Problem<'p>,
    included: &'a [bool],
    /// Isotropic levels (`None`: per-sample covariances).
    levels: Option<Levels>,
    estimate_noise: bool,
}

impl<const N: usize> solver::Objective for (Objective<'_, '_>, [(); N]) {
    type Sums = Pass<N>;

    fn dim(&self) -> usize {
        N
    }

    fn pass(&mut self, theta: &[f64]) -> Result<Option<Pass<N>>, CalibrationError> {
        let p = Params::from_p::<N>(&std::array::from_fn(|i| theta[i]));
        let o = &self.0;
        Ok(run_pass::<N>(o.problem, o.included, &p, o.levels.is_some()))
    }

    fn reweight(&mut self, pass: &Pass<N>) {
        if self.0.estimate_noise {
            self.0.levels = Some(noise::estimate(&pass.residuals, N));
        }
    }

    fn evaluate(&self, pass: &Pass<N>) -> Evaluation {
        let (h, g, cost, correction) = score(pass, self.0.levels);
        let dof = pass.residuals.count.saturating_sub(N).max(1) as f64;
        let mut information = Matrix::zeros(N);
        for i in 0..N {
            for j in 0..N {
                *information.at_mut(i, j) = h[i][j];
            }
        }
        Evaluation {
            information,
            score: g.to_vec(),
            cost,
            correction: correction.to_vec(),
            misfit: 2.0 * cost / dof,
        }
    }
}

/// Runs the corrected-score iteration ([`solver::run`]) from `start`, keeping I + D positive
/// definite. `estimate_noise` re-estimates the isotropic levels in every pass. Errors only when
/// the start is not admissible or H is singular there; a cap reached is `converged: false`.
pub(crate) fn iterate<const N: usize>(
    problem: &Problem<'_>,
    included: &[bool],
    start: Params,
    settings: Settings,
    levels: Option<Levels>,
    estimate_noise: bool,
) -> Result<ConsistentSolution<N>, CalibrationError> {
    let mut objective = (
        Objective {
            problem,
            included,
            levels,
            estimate_noise,
        },
        [(); N],
    );
    let start = start.to_p::<N>();
    let out = solver::run(&mut objective, &start, settings, |t| {
        Params::from_p::<N>(&std::array::from_fn(|i| t[i])).is_admissible()
    })?;
    let information =
        std::array::from_fn(|i| std::array::from_fn(|j| out.last.information.at(i, j)));
    if EquilibratedCholesky::factor(&information).is_none() {
        return Err(CalibrationError::SingularInformation {
            what: "Fisher information of the consistent estimator".into(),
        });
    }
    Ok(ConsistentSolution {
        params: Params::from_p::<N>(&std::array::from_fn(|i| out.theta[i])),
        information,
        iterations: out.iterations,
        eta_history: out.eta_history,
        converged: out.converged,
        levels: objective.0.levels,
    })
}

/// H, g, the cost ½ Σ r²/v and the correction term, for isotropic levels (`Some`) or
/// per-sample covariances (`None`). With isotropic noise the shift and the correction use
/// the white level, the weights the total level.
fn score<const N: usize>(
    pass: &Pass<N>,
    levels: Option<Levels>,
) -> (Mat<N>, [f64; N], f64, [f64; N]) {
    match levels {
        Some(Levels { white, total }) => {
            let h = pass.h.map(|row| row.map(|v| v / total));
            let correction = pass.correction.map(|c| c * white / total);
            let g =
                std::array::from_fn(|i| (pass.jd[i] - white * pass.jq[i]) / total - correction[i]);
            let cost = 0.5 * (pass.d2 - 2.0 * white * pass.dq + white * white * pass.q2) / total;
            (h, g, cost, correction)
        }
        None => (
            pass.h,
            std::array::from_fn(|i| pass.jd[i] - pass.jq[i] - pass.correction[i]),
            0.5 * (pass.d2 - 2.0 * pass.dq + pass.q2),
            pass.correction,
        ),
    }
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

/// One pass at p; `None` when I + D is singular or a calibrated sample is zero.
fn run_pass<const N: usize>(
    problem: &Problem<'_>,
    included: &[bool],
    p: &Params,
    isotropic: bool,
) -> Option<Pass<N>> {
    let corr = p.correction();
    let g = linalg::invert(&corr)?;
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
        return None;
    }
    let m = if isotropic {
        // Σ u_k (G u_k)ᵀ = (Σ u_k u_kᵀ) G, and Σ u_k u_kᵀ is the bias block of H.
        let uu: Mat3 = std::array::from_fn(|i| std::array::from_fn(|j| pass.h[i][j]));
        linalg::mat_mul(&uu, &g)
    } else {
        m_general
    };
    fold_correction(&m, &mut pass.correction);
    Some(pass)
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
    let mut residuals = ResidualSums::default();
    let mut previous = None;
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
        residuals.push(rho - r, r, previous);
        previous = Some(rho - r);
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
        residuals,
        degenerate,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::calibration::{Noise, Sample};

    /// Plain Fisher scoring, the iteration before the damped one: full steps (halved only to
    /// stay admissible), stop at η < tol.
    fn plain<const N: usize>(
        problem: &Problem<'_>,
        included: &[bool],
        start: Params,
        s2: f64,
    ) -> Params {
        let mut p = start;
        for _ in 0..50 {
            let pass = run_pass::<N>(problem, included, &p, true).unwrap();
            let (h, g, _, _) = score(&pass, Some(Levels::known(s2)));
            let step = EquilibratedCholesky::factor(&h)
                .unwrap()
                .solve(&g)
                .map(|v| -v);
            let eta = linalg::quad_form(&h, &step);
            let base = p.to_p::<N>();
            let mut lambda = 1.0;
            loop {
                let c = Params::from_p::<N>(&std::array::from_fn(|i| base[i] + lambda * step[i]));
                if c.is_admissible() {
                    p = c;
                    break;
                }
                lambda *= 0.5;
            }
            if eta < 1e-10 {
                return p;
            }
        }
        panic!("plain Fisher scoring did not converge");
    }

    /// With σ given, the damped iteration takes the full steps of plain Fisher scoring on
    /// well-posed data: the converged result is the same to 1e-12 relative.
    #[test]
    fn damped_iteration_keeps_plain_fisher_scoring_results() {
        let truth = Params::from_p::<9>(&[8.0, -12.0, 5.0, 0.05, -0.03, 0.04, 0.01, -0.02, 0.015]);
        let inv = linalg::invert(&truth.correction()).unwrap();
        let mut state = 99u64;
        let mut uniform = move || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((state >> 11) as f64 + 0.5) / (1u64 << 53) as f64
        };
        let samples: Vec<Sample> = (0..2000)
            .map(|_| {
                let z = 2.0 * uniform() - 1.0;
                let phi = std::f64::consts::TAU * uniform();
                let m = 200.0 + 300.0 * uniform();
                let h = [
                    m * (1.0 - z * z).sqrt() * phi.cos(),
                    m * (1.0 - z * z).sqrt() * phi.sin(),
                    m * z,
                ];
                let noise = [uniform() - 0.5, uniform() - 0.5, uniform() - 0.5];
                let v: [f64; 3] = std::array::from_fn(|i| h[i] + truth.b[i] + noise[i]);
                Sample {
                    measured: linalg::mat_vec(&inv, &v),
                    reference_magnitude: m,
                }
            })
            .collect();
        let sigma = (1.0f64 / 12.0).sqrt();
        let problem = Problem::new(&samples, &Noise::Isotropic { sigma }).unwrap();
        let s2 = problem.isotropic_s2().unwrap();
        let included = vec![true; samples.len()];
        // A start near the solution, as TWOSTEP gives one (scaled units).
        let start = Params {
            b: truth.b.map(|v| (v + 0.5) * problem.inv_h0),
            d: truth.d.map(|row| row.map(|v| 0.9 * v)),
        };
        let settings = Settings {
            tolerance: 1e-10,
            max_iterations: 50,
        };
        let damped = iterate::<9>(
            &problem,
            &included,
            start,
            settings,
            Some(Levels::known(s2)),
            false,
        )
        .unwrap();
        assert!(damped.converged);
        let reference = plain::<9>(&problem, &included, start, s2);
        for (a, b) in damped.params.to_p9().iter().zip(reference.to_p9()) {
            assert!((a - b).abs() <= 1e-12 * b.abs().max(1e-6), "{a} vs {b}");
        }
    }
}
