//! The measurement model and its two parameterisations (`docs/estimators.md#parameterization`, `docs/estimators.md#twostep`, `docs/estimators.md#covariance`).
//!
//! Physical parameters `p = [b1, b2, b3, D11, D22, D33, D12, D13, D23]` with D symmetric and
//! I + D positive definite; transformed parameters `θ' = [c; vec6(E)]` with `c = (I+D) b` and
//! `E = 2D + D²`, in which the centered problem is linear. A fit estimates a prefix of either
//! vector: 3 entries (`bias`), 6 (`diagonal`) or 9 (`symmetric`); the rest are held at zero.
//!
//! Everything here works in whatever units the caller uses; the estimators call it with
//! nondimensional values (field divided by h0).

use super::linalg::{self, IDENTITY3, Mat, Mat3, Vec3};

/// The parameters of the calibration `a = (I + D) B − b`: bias `b` and symmetric `D`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Params {
    /// Bias b, in the units of the field.
    pub b: Vec3,
    /// Symmetric scale-factor / non-orthogonality matrix D (dimensionless).
    pub d: Mat3,
}

impl Params {
    /// No bias, D = 0.
    pub const ZERO: Params = Params {
        b: [0.0; 3],
        d: [[0.0; 3]; 3],
    };

    /// The parameters from the first N entries of `p` (the rest taken as zero).
    pub fn from_p<const N: usize>(p: &[f64; N]) -> Self {
        let mut full = [0.0; 9];
        full[..N].copy_from_slice(p);
        let [b1, b2, b3, d11, d22, d33, d12, d13, d23] = full;
        Params {
            b: [b1, b2, b3],
            d: [[d11, d12, d13], [d12, d22, d23], [d13, d23, d33]],
        }
    }

    /// All nine entries of `p` in the parameter order.
    pub fn to_p9(&self) -> [f64; 9] {
        let d = &self.d;
        [
            self.b[0], self.b[1], self.b[2], d[0][0], d[1][1], d[2][2], d[0][1], d[0][2], d[1][2],
        ]
    }

    /// The first N entries of `p`.
    pub fn to_p<const N: usize>(&self) -> [f64; N] {
        let full = self.to_p9();
        std::array::from_fn(|i| full[i])
    }

    /// The correction matrix I + D.
    pub fn correction(&self) -> Mat3 {
        std::array::from_fn(|i| std::array::from_fn(|j| IDENTITY3[i][j] + self.d[i][j]))
    }

    /// The calibrated vector `(I + D) B − b`.
    pub fn apply(&self, measured: &Vec3) -> Vec3 {
        let m = self.correction();
        std::array::from_fn(|i| linalg::dot(&m[i], measured) - self.b[i])
    }

    /// Whether I + D is positive definite (the model's admissible region).
    pub fn is_admissible(&self) -> bool {
        linalg::is_positive_definite3(&self.correction())
    }
}

/// `vec6(M) = [M11, M22, M33, M12, M13, M23]` of a symmetric matrix.
pub fn vec6(m: &Mat3) -> [f64; 6] {
    [m[0][0], m[1][1], m[2][2], m[0][1], m[0][2], m[1][2]]
}

/// The symmetric matrix with `vec6` equal to `v`.
pub fn unvec6(v: &[f64; 6]) -> Mat3 {
    [[v[0], v[3], v[4]], [v[3], v[1], v[5]], [v[4], v[5], v[2]]]
}

/// The first N entries of the row `L(B) = [2B1, 2B2, 2B3, −S(B)ᵀ]`, with
/// `S(B) = [B1², B2², B3², 2B1B2, 2B1B3, 2B2B3]` (`docs/estimators.md#parameterization`: the factor 2 is on the cross products).
#[inline(always)]
pub fn l_row<const N: usize>(b: &Vec3) -> [f64; N] {
    let full = [
        2.0 * b[0],
        2.0 * b[1],
        2.0 * b[2],
        -b[0] * b[0],
        -b[1] * b[1],
        -b[2] * b[2],
        -2.0 * b[0] * b[1],
        -2.0 * b[0] * b[2],
        -2.0 * b[1] * b[2],
    ];
    std::array::from_fn(|i| full[i])
}

/// `c` from θ'.
pub fn theta_c<const N: usize>(theta: &[f64; N]) -> Vec3 {
    [theta[0], theta[1], theta[2]]
}

/// `E` from θ' (zeros where the fit does not estimate it).
pub fn theta_e<const N: usize>(theta: &[f64; N]) -> Mat3 {
    let mut v = [0.0; 6];
    v[..N - 3].copy_from_slice(&theta[3..]);
    unvec6(&v)
}

/// θ' from its parts.
pub fn theta_from<const N: usize>(c: &Vec3, e: &Mat3) -> [f64; N] {
    let v = vec6(e);
    std::array::from_fn(|i| if i < 3 { c[i] } else { v[i - 3] })
}

/// The nonlinear centre term of θ' (`docs/estimators.md#twostep`): `β = cᵀ(I+E)⁻¹c` and its gradient `L(u)`,
/// `u = (I+E)⁻¹c`. `None` when I + E is not positive definite (no physical D exists).
pub fn center_term<const N: usize>(theta: &[f64; N]) -> Option<(f64, [f64; N])> {
    let c = theta_c(theta);
    let e = theta_e(theta);
    let i_plus_e: Mat3 =
        std::array::from_fn(|i| std::array::from_fn(|j| IDENTITY3[i][j] + e[i][j]));
    if !linalg::is_positive_definite3(&i_plus_e) {
        return None;
    }
    let inv = linalg::invert(&i_plus_e)?;
    let u = linalg::mat_vec(&inv, &c);
    Some((linalg::dot(&c, &u), l_row::<N>(&u)))
}

/// Maps θ' to (b, D) by the principal square root (`docs/estimators.md#inverse-map`); `None` when I + E is not positive
/// definite.
pub fn theta_to_params<const N: usize>(theta: &[f64; N]) -> Option<Params> {
    let c = theta_c(theta);
    let e = theta_e(theta);
    let (s, u) = linalg::symmetric_eigen(&e);
    if s.iter().any(|&si| !(1.0 + si > 0.0)) {
        return None;
    }
    let d_diag: Vec3 = std::array::from_fn(|i| s[i] / (1.0 + (1.0 + s[i]).sqrt()));
    let inv_root: Vec3 = std::array::from_fn(|i| 1.0 / (1.0 + s[i]).sqrt());
    let compose = |diag: &Vec3| -> Mat3 {
        std::array::from_fn(|i| {
            std::array::from_fn(|j| (0..3).map(|k| u[i][k] * diag[k] * u[j][k]).sum())
        })
    };
    let mut d = compose(&d_diag);
    linalg::symmetrize(&mut d);
    let b = linalg::mat_vec(&compose(&inv_root), &c);
    Some(Params { b, d })
}

/// Maps (b, D) to θ' = [(I+D) b; vec6(2D + D²)] (first N entries).
pub fn params_to_theta<const N: usize>(p: &Params) -> [f64; N] {
    let c = linalg::mat_vec(&p.correction(), &p.b);
    let dd = linalg::mat_mul(&p.d, &p.d);
    let e: Mat3 = std::array::from_fn(|i| std::array::from_fn(|j| 2.0 * p.d[i][j] + dd[i][j]));
    theta_from(&c, &e)
}

/// The leading N×N block of `J_p = ∂θ'/∂p` at (b, D) (`docs/estimators.md#covariance`).
pub fn jacobian_p<const N: usize>(p: &Params) -> Mat<N> {
    let [b1, b2, b3] = p.b;
    let d = &p.d;
    let (d11, d22, d33, d12, d13, d23) = (d[0][0], d[1][1], d[2][2], d[0][1], d[0][2], d[1][2]);
    let m_cd = [
        [b1, 0.0, 0.0, b2, b3, 0.0],
        [0.0, b2, 0.0, b1, 0.0, b3],
        [0.0, 0.0, b3, 0.0, b1, b2],
    ];
    let m_ed = [
        [2.0 * d11, 0.0, 0.0, 2.0 * d12, 2.0 * d13, 0.0],
        [0.0, 2.0 * d22, 0.0, 2.0 * d12, 0.0, 2.0 * d23],
        [0.0, 0.0, 2.0 * d33, 0.0, 2.0 * d13, 2.0 * d23],
        [d12, d12, 0.0, d11 + d22, d23, d13],
        [d13, 0.0, d13, d23, d11 + d33, d12],
        [0.0, d23, d23, d13, d12, d22 + d33],
    ];
    let corr = p.correction();
    let mut full = [[0.0; 9]; 9];
    for i in 0..3 {
        full[i][..3].copy_from_slice(&corr[i]);
        full[i][3..].copy_from_slice(&m_cd[i]);
    }
    for i in 0..6 {
        for j in 0..6 {
            full[3 + i][3 + j] = m_ed[i][j] + if i == j { 2.0 } else { 0.0 };
        }
    }
    std::array::from_fn(|i| std::array::from_fn(|j| full[i][j]))
}

/// Names of the nine parameters in order.
pub const PARAMETER_NAMES: [&str; 9] = ["b1", "b2", "b3", "D11", "D22", "D33", "D12", "D13", "D23"];

#[cfg(test)]
mod tests {
    use super::*;

    fn truth() -> Params {
        Params::from_p(&[8.0, -12.0, 5.0, 0.05, -0.03, 0.04, 0.01, -0.02, 0.015])
    }

    #[test]
    fn theta_of_the_golden_truth() {
        let theta = params_to_theta::<9>(&truth());
        let expected = [
            8.18, -11.485, 4.86, 0.103, -0.058775, 0.082225, 0.0199, -0.04165, 0.02995,
        ];
        for i in 0..9 {
            assert!((theta[i] - expected[i]).abs() < 1e-12, "{i}");
        }
        let back = theta_to_params(&theta).unwrap();
        for (x, y) in back.to_p9().iter().zip(truth().to_p9()) {
            assert!((x - y).abs() < 1e-13);
        }
    }

    #[test]
    fn center_term_matches_bias_norm_and_finite_differences() {
        let theta = params_to_theta::<9>(&truth());
        let (beta, grad) = center_term(&theta).unwrap();
        assert!((beta - linalg::dot(&truth().b, &truth().b)).abs() < 1e-10);
        for i in 0..9 {
            let h = 1e-6 * (1.0 + theta[i].abs());
            let (mut up, mut dn) = (theta, theta);
            up[i] += h;
            dn[i] -= h;
            let fd = (center_term(&up).unwrap().0 - center_term(&dn).unwrap().0) / (2.0 * h);
            assert!(
                (fd - grad[i]).abs() < 1e-6 * (1.0 + grad[i].abs()),
                "{i}: {fd} {}",
                grad[i]
            );
        }
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        let p = truth();
        let j = jacobian_p::<9>(&p);
        let p9 = p.to_p9();
        for col in 0..9 {
            let h = 1e-7;
            let (mut up, mut dn) = (p9, p9);
            up[col] += h;
            dn[col] -= h;
            let tu = params_to_theta::<9>(&Params::from_p(&up));
            let td = params_to_theta::<9>(&Params::from_p(&dn));
            for row in 0..9 {
                let fd = (tu[row] - td[row]) / (2.0 * h);
                assert!(
                    (fd - j[row][col]).abs() < 1e-7,
                    "{row},{col}: {fd} {}",
                    j[row][col]
                );
            }
        }
    }

    #[test]
    fn negative_scale_corrections_survive_the_map() {
        let p = Params::from_p(&[1.0, 2.0, 3.0, -0.4, 0.3, -0.2, 0.05, 0.0, -0.1]);
        let back = theta_to_params(&params_to_theta::<9>(&p)).unwrap();
        for (x, y) in back.to_p9().iter().zip(p.to_p9()) {
            assert!((x - y).abs() < 1e-12);
        }
        let bad = [0.0, 0.0, 0.0, -1.5, 0.0, 0.0, 0.0, 0.0, 0.0];
        assert!(theta_to_params(&bad).is_none());
        assert!(center_term(&bad).is_none());
    }
}
