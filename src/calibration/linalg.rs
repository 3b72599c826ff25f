//! Small dense linear algebra for the estimators: fixed-size matrices up to 9×9.
//!
//! The estimators need only a handful of operations on matrices whose size is the number of
//! fitted parameters (3, 6 or 9): an equilibrated Cholesky solve (`calibration-math.md` §3.4),
//! a symmetric eigensolver (for the E → D map and condition numbers), and a general inverse for
//! the parameter Jacobian. Sizes are const generics so the hot loops unroll.

/// A square N×N matrix, row-major.
pub type Mat<const N: usize> = [[f64; N]; N];
/// A 3-vector.
pub type Vec3 = [f64; 3];
/// A 3×3 matrix, row-major.
pub type Mat3 = [[f64; 3]; 3];

/// The 3×3 identity.
pub const IDENTITY3: Mat3 = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];

/// The N×N zero matrix.
pub fn zeros<const N: usize>() -> Mat<N> {
    [[0.0; N]; N]
}

/// Dot product.
pub fn dot<const N: usize>(a: &[f64; N], b: &[f64; N]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// Matrix times vector.
pub fn mat_vec<const N: usize>(m: &Mat<N>, v: &[f64; N]) -> [f64; N] {
    std::array::from_fn(|i| dot(&m[i], v))
}

/// Matrix product `a · b`.
pub fn mat_mul<const N: usize>(a: &Mat<N>, b: &Mat<N>) -> Mat<N> {
    std::array::from_fn(|i| std::array::from_fn(|j| (0..N).map(|k| a[i][k] * b[k][j]).sum()))
}

/// Transpose.
pub fn transpose<const N: usize>(m: &Mat<N>) -> Mat<N> {
    std::array::from_fn(|i| std::array::from_fn(|j| m[j][i]))
}

/// `vᵀ M v`.
pub fn quad_form<const N: usize>(m: &Mat<N>, v: &[f64; N]) -> f64 {
    dot(v, &mat_vec(m, v))
}

/// Replaces `m` by `(m + mᵀ)/2`.
pub fn symmetrize<const N: usize>(m: &mut Mat<N>) {
    for i in 0..N {
        for j in i + 1..N {
            let avg = 0.5 * (m[i][j] + m[j][i]);
            m[i][j] = avg;
            m[j][i] = avg;
        }
    }
}

/// Copies the upper triangle onto the lower one (for matrices accumulated by upper triangle).
pub fn mirror_upper<const N: usize>(m: &mut Mat<N>) {
    for i in 0..N {
        for j in 0..i {
            m[i][j] = m[j][i];
        }
    }
}

/// Cholesky factorisation of `Δ⁻¹ M Δ⁻¹` with `Δ = diag(√M_ii)` (Jacobi equilibration).
///
/// Equilibration makes the factorisation insensitive to the very different scales of the
/// bias and the scale-factor parameters; solves and inverses undo it.
#[derive(Debug, Clone)]
pub struct EquilibratedCholesky<const N: usize> {
    lower: Mat<N>,
    inv_sqrt_diag: [f64; N],
}

impl<const N: usize> EquilibratedCholesky<N> {
    /// Factorises a symmetric matrix; `None` unless it is positive definite.
    pub fn factor(m: &Mat<N>) -> Option<Self> {
        let mut inv_sqrt_diag = [0.0; N];
        for i in 0..N {
            if !(m[i][i] > 0.0 && m[i][i].is_finite()) {
                return None;
            }
            inv_sqrt_diag[i] = 1.0 / m[i][i].sqrt();
        }
        let mut lower = zeros::<N>();
        for i in 0..N {
            for j in 0..=i {
                let scaled = m[i][j] * inv_sqrt_diag[i] * inv_sqrt_diag[j];
                let sum = scaled - (0..j).map(|k| lower[i][k] * lower[j][k]).sum::<f64>();
                if i == j {
                    if !(sum > 0.0) {
                        return None;
                    }
                    lower[i][i] = sum.sqrt();
                } else {
                    lower[i][j] = sum / lower[j][j];
                }
            }
        }
        Some(Self {
            lower,
            inv_sqrt_diag,
        })
    }

    /// Solves `M x = b`.
    pub fn solve(&self, b: &[f64; N]) -> [f64; N] {
        let mut y: [f64; N] = std::array::from_fn(|i| b[i] * self.inv_sqrt_diag[i]);
        for i in 0..N {
            let s = y[i] - (0..i).map(|k| self.lower[i][k] * y[k]).sum::<f64>();
            y[i] = s / self.lower[i][i];
        }
        for i in (0..N).rev() {
            let s = y[i] - (i + 1..N).map(|k| self.lower[k][i] * y[k]).sum::<f64>();
            y[i] = s / self.lower[i][i];
        }
        std::array::from_fn(|i| y[i] * self.inv_sqrt_diag[i])
    }

    /// `M⁻¹`, symmetrised.
    pub fn inverse(&self) -> Mat<N> {
        let mut inv = zeros::<N>();
        for j in 0..N {
            let mut e = [0.0; N];
            e[j] = 1.0;
            let col = self.solve(&e);
            for i in 0..N {
                inv[i][j] = col[i];
            }
        }
        symmetrize(&mut inv);
        inv
    }
}

/// Eigen-decomposition of a symmetric matrix by cyclic Jacobi rotations.
///
/// Returns the eigenvalues in ascending order and the matching unit eigenvectors as the
/// columns of the second matrix. Accurate to a few ulps of the largest eigenvalue.
pub fn symmetric_eigen<const N: usize>(m: &Mat<N>) -> ([f64; N], Mat<N>) {
    let mut a = *m;
    symmetrize(&mut a);
    let mut v = zeros::<N>();
    for (i, row) in v.iter_mut().enumerate() {
        row[i] = 1.0;
    }
    for _sweep in 0..100 {
        let off: f64 = (0..N)
            .flat_map(|i| (i + 1..N).map(move |j| (i, j)))
            .map(|(i, j)| a[i][j] * a[i][j])
            .sum();
        let diag: f64 = (0..N).map(|i| a[i][i] * a[i][i]).sum();
        if off <= 1e-32 * diag || off == 0.0 {
            break;
        }
        for p in 0..N {
            for q in p + 1..N {
                if a[p][q] != 0.0 {
                    jacobi_rotate(&mut a, &mut v, p, q);
                }
            }
        }
    }
    let mut order: [usize; N] = std::array::from_fn(|i| i);
    order.sort_by(|&i, &j| a[i][i].total_cmp(&a[j][j]));
    let values = std::array::from_fn(|k| a[order[k]][order[k]]);
    let vectors = std::array::from_fn(|i| std::array::from_fn(|k| v[i][order[k]]));
    (values, vectors)
}

fn jacobi_rotate<const N: usize>(a: &mut Mat<N>, v: &mut Mat<N>, p: usize, q: usize) {
    let theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
    let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
    let t = if theta == 0.0 { 1.0 } else { t };
    let c = 1.0 / (t * t + 1.0).sqrt();
    let s = t * c;
    for k in 0..N {
        let (akp, akq) = (a[k][p], a[k][q]);
        a[k][p] = c * akp - s * akq;
        a[k][q] = s * akp + c * akq;
    }
    for k in 0..N {
        let (apk, aqk) = (a[p][k], a[q][k]);
        a[p][k] = c * apk - s * aqk;
        a[q][k] = s * apk + c * aqk;
    }
    for row in v.iter_mut() {
        let (vkp, vkq) = (row[p], row[q]);
        row[p] = c * vkp - s * vkq;
        row[q] = s * vkp + c * vkq;
    }
}

/// The equilibrated form `Δ⁻¹ M Δ⁻¹`, `Δ = diag(√M_ii)`; `None` if a diagonal entry is not
/// positive.
pub fn equilibrate<const N: usize>(m: &Mat<N>) -> Option<Mat<N>> {
    let mut d = [0.0; N];
    for i in 0..N {
        if !(m[i][i] > 0.0 && m[i][i].is_finite()) {
            return None;
        }
        d[i] = 1.0 / m[i][i].sqrt();
    }
    Some(std::array::from_fn(|i| {
        std::array::from_fn(|j| m[i][j] * d[i] * d[j])
    }))
}

/// Condition number (ratio of extreme eigenvalues) of the equilibrated form of a symmetric
/// matrix, with its eigen-decomposition; infinite when it is not positive definite.
pub fn equilibrated_condition<const N: usize>(m: &Mat<N>) -> (f64, [f64; N], Mat<N>) {
    let Some(eq) = equilibrate(m) else {
        return (f64::INFINITY, [0.0; N], zeros());
    };
    let (values, vectors) = symmetric_eigen(&eq);
    let cond = if values[0] > 0.0 {
        values[N - 1] / values[0]
    } else {
        f64::INFINITY
    };
    (cond, values, vectors)
}

/// Inverse of a general square matrix by Gauss–Jordan elimination with partial pivoting;
/// `None` when it is singular to working precision.
pub fn invert<const N: usize>(m: &Mat<N>) -> Option<Mat<N>> {
    let mut a = *m;
    let mut inv = zeros::<N>();
    for (i, row) in inv.iter_mut().enumerate() {
        row[i] = 1.0;
    }
    let scale = m.iter().flatten().fold(0.0_f64, |acc, x| acc.max(x.abs()));
    if !(scale > 0.0 && scale.is_finite()) {
        return None;
    }
    for col in 0..N {
        let pivot = (col..N).max_by(|&i, &j| a[i][col].abs().total_cmp(&a[j][col].abs()))?;
        if a[pivot][col].abs() <= 1e-14 * scale {
            return None;
        }
        a.swap(col, pivot);
        inv.swap(col, pivot);
        let p = a[col][col];
        for k in 0..N {
            a[col][k] /= p;
            inv[col][k] /= p;
        }
        for r in 0..N {
            if r != col {
                let f = a[r][col];
                if f != 0.0 {
                    for k in 0..N {
                        a[r][k] -= f * a[col][k];
                        inv[r][k] -= f * inv[col][k];
                    }
                }
            }
        }
    }
    Some(inv)
}

/// Cholesky test for a symmetric 3×3 matrix: whether it is positive definite.
pub fn is_positive_definite3(m: &Mat3) -> bool {
    let l11 = m[0][0];
    if !(l11 > 0.0) {
        return false;
    }
    let minor2 = m[0][0] * m[1][1] - m[0][1] * m[1][0];
    if !(minor2 > 0.0) {
        return false;
    }
    det3(m) > 0.0
}

/// Determinant of a 3×3 matrix.
pub fn det3(m: &Mat3) -> f64 {
    m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
        - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
        + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
}

/// `|v|`.
pub fn norm3(v: &Vec3) -> f64 {
    dot(v, v).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spd9() -> Mat<9> {
        let mut m = zeros::<9>();
        for i in 0..9 {
            for j in 0..9 {
                let x = ((i * 7 + j * 3) % 11) as f64 - 5.0;
                m[i][j] = x * 0.1;
            }
        }
        let mut a = mat_mul(&transpose(&m), &m);
        for (i, row) in a.iter_mut().enumerate() {
            row[i] += 0.5 + i as f64 * 10.0_f64.powi(i as i32 - 4);
        }
        a
    }

    #[test]
    fn cholesky_solves_and_inverts() {
        let a = spd9();
        let chol = EquilibratedCholesky::factor(&a).unwrap();
        let x: [f64; 9] = std::array::from_fn(|i| i as f64 - 3.0);
        let b = mat_vec(&a, &x);
        let y = chol.solve(&b);
        for i in 0..9 {
            assert!(
                (x[i] - y[i]).abs() < 1e-9 * (1.0 + x[i].abs()),
                "{i}: {} {}",
                x[i],
                y[i]
            );
        }
        let prod = mat_mul(&a, &chol.inverse());
        for (i, row) in prod.iter().enumerate() {
            for (j, v) in row.iter().enumerate() {
                assert!((v - f64::from(i == j)).abs() < 1e-9);
            }
        }
        let mut neg = a;
        neg[0][0] = -1.0;
        assert!(EquilibratedCholesky::factor(&neg).is_none());
    }

    #[test]
    fn jacobi_reconstructs_the_matrix() {
        let a = spd9();
        let (vals, vecs) = symmetric_eigen(&a);
        assert!(vals.windows(2).all(|w| w[0] <= w[1]));
        for i in 0..9 {
            for j in 0..9 {
                let r: f64 = (0..9).map(|k| vecs[i][k] * vals[k] * vecs[j][k]).sum();
                assert!((r - a[i][j]).abs() < 1e-12 * vals[8], "{i}{j}");
            }
        }
    }

    #[test]
    fn general_inverse_and_singular_detection() {
        let a: Mat3 = [[0.0, 2.0, 1.0], [1.0, 0.0, 0.0], [3.0, 1.0, 4.0]];
        let inv = invert(&a).unwrap();
        let p = mat_mul(&a, &inv);
        for (i, row) in p.iter().enumerate() {
            for (j, v) in row.iter().enumerate() {
                assert!((v - f64::from(i == j)).abs() < 1e-14);
            }
        }
        assert!(invert(&[[1.0, 2.0, 3.0], [2.0, 4.0, 6.0], [0.0, 1.0, 1.0]]).is_none());
        assert!(is_positive_definite3(&IDENTITY3));
        assert!(!is_positive_definite3(&[
            [1.0, 2.0, 0.0],
            [2.0, 1.0, 0.0],
            [0.0, 0.0, 1.0]
        ]));
    }
}
