//! The vector model in feature form: the residual in the sensor frame is linear in a
//! feature vector of each sample, with a coefficient matrix that depends on the parameters.
//!
//! Parameter vector (fields scaled by h0 = sqrt(mean |R_k|²)):
//! `[b (3) | D (0, 3 or 6 entries) | θ (3, rad) | c_j (3 per channel) | δt (1, s)]`. The
//! residual in the sensor frame is `r̃_k = M f_k` with
//!
//! ```text
//! f_k = [E_k, 1, Δx_1k … Δx_mk, R_k, Ṙ_k]
//! M   = [I + D, −b, −c_1 … −c_m, −Qᵀ, −δt Qᵀ]       (3 × F)
//! ```
//!
//! so that with S = Σ f_k f_kᵀ (see `samples`) the cost is ½ tr(M S Mᵀ)/s², its gradient
//! tr(∂_a M S Mᵀ)/s² and the Gauss–Newton information tr(∂_a M S ∂_b Mᵀ)/s².

use crate::calibration::Params;
use crate::calibration::flight::dense::Matrix;
use crate::calibration::linalg::{self, Mat3, Vec3};

use super::rotation;

/// Where each quantity sits in the feature and parameter vectors.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Layout {
    /// Estimated (b, D) entries: 3, 6 or 9.
    pub base: usize,
    /// Auxiliary channels.
    pub aux: usize,
    /// Whether δt is estimated.
    pub time_shift: bool,
}

impl Layout {
    /// Length F of the feature vector.
    pub fn features(&self) -> usize {
        7 + self.aux + if self.time_shift { 3 } else { 0 }
    }
    /// Length n of the parameter vector.
    pub fn dim(&self) -> usize {
        self.base + 3 + 3 * self.aux + usize::from(self.time_shift)
    }
    /// Feature column of the constant 1.
    pub const ONE: usize = 3;
    /// Feature column of channel j.
    pub fn aux_col(&self, j: usize) -> usize {
        4 + j
    }
    /// First feature column of R_k.
    pub fn r_col(&self) -> usize {
        4 + self.aux
    }
    /// First feature column of Ṙ_k.
    pub fn rdot_col(&self) -> usize {
        7 + self.aux
    }
    /// Index of θ_1.
    pub fn theta_at(&self) -> usize {
        self.base
    }
    /// Index of c_j,1.
    pub fn c_at(&self, j: usize) -> usize {
        self.base + 3 + 3 * j
    }
    /// Index of δt.
    pub fn dt_at(&self) -> usize {
        self.base + 3 + 3 * self.aux
    }
    /// Whether parameter i is field-valued (scaled by h0).
    pub fn is_field(&self, i: usize) -> bool {
        i < 3 || (i >= self.c_at(0) && i < self.dt_at())
    }
}

/// Three rows of length F: a 3 × F matrix.
pub(crate) type Rows = [Vec<f64>; 3];

/// The model at one parameter vector: M and its derivatives ∂M/∂p_a.
pub(crate) struct Model {
    pub params: Params,
    pub q: Mat3,
    /// The left Jacobian J_l(θ).
    pub jl: Mat3,
    pub c: Vec<Vec3>,
    pub dt: f64,
    pub m: Rows,
    pub dm: Vec<Rows>,
    /// The corrected-score term of one sample (κ above), length n.
    pub kappa: Vec<f64>,
}

pub(crate) fn zero_rows(nf: usize) -> Rows {
    std::array::from_fn(|_| vec![0.0; nf])
}

/// (b, D) of θ (scaled b).
pub(crate) fn params_of(layout: &Layout, theta: &[f64]) -> Params {
    let mut p9 = [0.0; 9];
    p9[..layout.base].copy_from_slice(&theta[..layout.base]);
    Params::from_p::<9>(&p9)
}

/// θ's rotation vector.
pub(crate) fn rotation_of(layout: &Layout, theta: &[f64]) -> Vec3 {
    let t = layout.theta_at();
    [theta[t], theta[t + 1], theta[t + 2]]
}

/// M, ∂M and κ at θ.
pub(crate) fn model(layout: &Layout, theta: &[f64]) -> Model {
    let nf = layout.features();
    let n = layout.dim();
    let params = params_of(layout, theta);
    let rot = rotation_of(layout, theta);
    let q = rotation::exp(&rot);
    let jl = rotation::left_jacobian(&rot);
    let c: Vec<Vec3> = (0..layout.aux)
        .map(|j| {
            let a = layout.c_at(j);
            [theta[a], theta[a + 1], theta[a + 2]]
        })
        .collect();
    let dt = if layout.time_shift {
        theta[layout.dt_at()]
    } else {
        0.0
    };
    let corr = params.correction();
    let (rc, dc) = (layout.r_col(), layout.rdot_col());
    let mut m = zero_rows(nf);
    for i in 0..3 {
        m[i][..3].copy_from_slice(&corr[i]);
        m[i][Layout::ONE] = -params.b[i];
        for (j, cj) in c.iter().enumerate() {
            m[i][layout.aux_col(j)] = -cj[i];
        }
        for jj in 0..3 {
            // (Qᵀ)[i][jj] = Q[jj][i]
            m[i][rc + jj] = -q[jj][i];
            if layout.time_shift {
                m[i][dc + jj] = -dt * q[jj][i];
            }
        }
    }
    let mut dm = Vec::with_capacity(n);
    for a in 0..3 {
        let mut d = zero_rows(nf);
        d[a][Layout::ONE] = -1.0;
        dm.push(d);
    }
    const D_ENTRIES: [(usize, usize); 6] = [(0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)];
    for &(u, v) in &D_ENTRIES[..layout.base - 3] {
        let mut d = zero_rows(nf);
        d[u][v] = 1.0;
        d[v][u] = 1.0;
        dm.push(d);
    }
    let qt = linalg::transpose(&q);
    for l in 0..3 {
        // ∂Qᵀ/∂θ_l = −Qᵀ [w_l]×, w_l the l-th column of J_l; M's R block is −Qᵀ.
        let w = [jl[0][l], jl[1][l], jl[2][l]];
        let x = linalg::mat_mul(&qt, &rotation::skew(&w));
        let mut d = zero_rows(nf);
        for i in 0..3 {
            for jj in 0..3 {
                d[i][rc + jj] = x[i][jj];
                if layout.time_shift {
                    d[i][dc + jj] = dt * x[i][jj];
                }
            }
        }
        dm.push(d);
    }
    for j in 0..layout.aux {
        for i in 0..3 {
            let mut d = zero_rows(nf);
            d[i][layout.aux_col(j)] = -1.0;
            dm.push(d);
        }
    }
    if layout.time_shift {
        let mut d = zero_rows(nf);
        for i in 0..3 {
            for jj in 0..3 {
                d[i][dc + jj] = -q[jj][i];
            }
        }
        dm.push(d);
    }
    let mut kappa = vec![0.0; n];
    if layout.base > 3
        && let Some(g) = linalg::invert(&corr)
    {
        let full = [
            g[0][0],
            g[1][1],
            g[2][2],
            2.0 * g[0][1],
            2.0 * g[0][2],
            2.0 * g[1][2],
        ];
        kappa[3..layout.base].copy_from_slice(&full[..layout.base - 3]);
    }
    Model {
        params,
        q,
        jl,
        c,
        dt,
        m,
        dm,
        kappa,
    }
}

pub(crate) fn mat_vec(s: &Matrix, v: &[f64]) -> Vec<f64> {
    (0..s.n)
        .map(|i| (0..s.n).map(|j| s.at(i, j) * v[j]).sum())
        .collect()
}

pub(crate) fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// tr(A S Bᵀ) for 3 × F matrices A, B.
pub(crate) fn trace(a: &Rows, s: &Matrix, b: &Rows) -> f64 {
    (0..3).map(|i| dot(&a[i], &mat_vec(s, &b[i]))).sum()
}

/// The 3 × 3 matrix A S Bᵀ.
pub(crate) fn product(a: &Rows, s: &Matrix, b: &Rows) -> Mat3 {
    let sb: Vec<Vec<f64>> = (0..3).map(|j| mat_vec(s, &b[j])).collect();
    std::array::from_fn(|i| std::array::from_fn(|j| dot(&a[i], &sb[j])))
}

/// The residual r̃_k = M f_k.
#[inline(always)]
pub(crate) fn residual(m: &Rows, f: &[f64]) -> Vec3 {
    std::array::from_fn(|i| dot(&m[i], f))
}
