//! Small dense linear algebra for the estimators: fixed-size matrices up to 9×9.
//!
//! The estimators need only a handful of operations on matrices whose size is the number of
//! fitted parameters (3, 6 or 9): an equilibrated Cholesky solve (`docs/estimators.md#scaling`),
//! a symmetric eigensolver (for the E → D map and condition numbers), and a general inverse for
//! the parameter Jacobian. The estimators hold their matrices as row-major arrays
//! ([`Mat`]); the factorisations are nalgebra's on fixed-size `SMatrix` values (Cholesky,
//! `SymmetricEigen`, LU with partial pivoting). The elementwise helpers (dot products,
//! matrix–vector products) and the 3×3 positive-definiteness test stay plain array code: they
//! run per sample, and the fused Gram accumulation of [`super::gram`] is hand-written for the
//! same reason.

use nalgebra::{Cholesky, Const, DMatrix, LU, SMatrix, SymmetricEigen};

/// A square N×N matrix, row-major.
pub type Mat<const N: usize> = [[f64; N]; N];
/// A 3-vector.
pub type Vec3 = [f64; 3];
/// A 3×3 matrix, row-major.
pub type Mat3 = [[f64; 3]; 3];

/// The 3×3 identity.
pub const IDENTITY3: Mat3 = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];

/// Most implicit QR iterations of the symmetric eigensolver before it gives up (it needs a
/// few per eigenvalue).
const MAX_EIGEN_ITERATIONS: usize = 1000;

/// The N×N zero matrix.
pub fn zeros<const N: usize>() -> Mat<N> {
    [[0.0; N]; N]
}

/// The nalgebra matrix of a row-major array.
fn to_smatrix<const N: usize>(m: &Mat<N>) -> SMatrix<f64, N, N> {
    SMatrix::from_fn(|i, j| m[i][j])
}

/// The row-major array of an N×N nalgebra matrix (fixed or dynamic size).
fn to_array<const N: usize>(at: impl Fn(usize, usize) -> f64) -> Mat<N> {
    std::array::from_fn(|i| std::array::from_fn(|j| at(i, j)))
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
    let p = to_smatrix(a) * to_smatrix(b);
    to_array(|i, j| p[(i, j)])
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

/// `Δ⁻¹ = diag(1/√M_ii)`; `None` if a diagonal entry is not positive and finite.
fn inverse_sqrt_diagonal<const N: usize>(m: &Mat<N>) -> Option<[f64; N]> {
    let mut d = [0.0; N];
    for i in 0..N {
        if !(m[i][i] > 0.0 && m[i][i].is_finite()) {
            return None;
        }
        d[i] = 1.0 / m[i][i].sqrt();
    }
    Some(d)
}

/// nalgebra's Cholesky factorisation (of the lower triangle), refusing a factor with a
/// non-finite entry (nalgebra lets a NaN through).
fn cholesky<const N: usize>(m: SMatrix<f64, N, N>) -> Option<Cholesky<f64, Const<N>>> {
    let factor = Cholesky::new(m)?;
    let lower = factor.l_dirty();
    let finite = (0..N).all(|j| (j..N).all(|i| lower[(i, j)].is_finite()));
    finite.then_some(factor)
}

/// Cholesky factorisation of `Δ⁻¹ M Δ⁻¹` with `Δ = diag(√M_ii)` (Jacobi equilibration).
///
/// Equilibration makes the factorisation insensitive to the very different scales of the
/// bias and the scale-factor parameters; solves and inverses undo it.
#[derive(Debug, Clone)]
pub struct EquilibratedCholesky<const N: usize> {
    factor: Cholesky<f64, Const<N>>,
    inv_sqrt_diag: [f64; N],
}

impl<const N: usize> EquilibratedCholesky<N> {
    /// Factorises a symmetric matrix (its lower triangle is read); `None` unless it is
    /// positive definite.
    pub fn factor(m: &Mat<N>) -> Option<Self> {
        let d = inverse_sqrt_diagonal(m)?;
        let scaled = SMatrix::from_fn(|i, j| m[i][j] * d[i] * d[j]);
        Some(Self {
            factor: cholesky(scaled)?,
            inv_sqrt_diag: d,
        })
    }

    /// Solves `M x = b`.
    pub fn solve(&self, b: &[f64; N]) -> [f64; N] {
        let d = &self.inv_sqrt_diag;
        let y = self
            .factor
            .solve(&SMatrix::<f64, N, 1>::from_fn(|i, _| b[i] * d[i]));
        std::array::from_fn(|i| y[i] * d[i])
    }

    /// `M⁻¹`, symmetrised.
    pub fn inverse(&self) -> Mat<N> {
        let d = &self.inv_sqrt_diag;
        let scaled = self.factor.inverse();
        let mut inv = to_array(|i, j| scaled[(i, j)] * d[i] * d[j]);
        symmetrize(&mut inv);
        inv
    }
}

/// Eigen-decomposition of a symmetric matrix (nalgebra's `SymmetricEigen`: Householder
/// tridiagonalisation and implicit QR).
///
/// Returns the eigenvalues in ascending order and the matching unit eigenvectors as the
/// columns of the second matrix. Accurate to a few ulps of the largest eigenvalue. A matrix
/// with a non-finite entry gives NaN throughout.
pub fn symmetric_eigen<const N: usize>(m: &Mat<N>) -> ([f64; N], Mat<N>) {
    let mut a = *m;
    symmetrize(&mut a);
    let decomposed = if a.iter().flatten().all(|x| x.is_finite()) {
        // nalgebra's decompositions need a size it can compute with at compile time: the
        // estimators' sizes get fixed-size matrices, any other size a dynamic one.
        match N {
            3 => eigen3(&a),
            6 => eigen6(&a),
            9 => eigen9(&a),
            _ => eigen_dynamic(&a),
        }
    } else {
        None
    };
    decomposed.unwrap_or(([f64::NAN; N], [[f64::NAN; N]; N]))
}

/// The fixed-size forms of [`symmetric_eigen`] and [`invert`] for one size `M` (called with
/// `N` = `M`): nalgebra's decompositions need a size known to the type system (`SMatrix` of
/// `M`×`M`), which a generic `N` is not.
macro_rules! fixed_size {
    ($eigen:ident, $invert:ident, $m:literal) => {
        fn $eigen<const N: usize>(a: &Mat<N>) -> Option<([f64; N], Mat<N>)> {
            let matrix = SMatrix::<f64, $m, $m>::from_fn(|i, j| a[i][j]);
            let e = SymmetricEigen::try_new(matrix, f64::EPSILON, MAX_EIGEN_ITERATIONS)?;
            Some(ascending(
                |k| e.eigenvalues[k],
                |i, k| e.eigenvectors[(i, k)],
            ))
        }

        fn $invert<const N: usize>(m: &Mat<N>, tolerance: f64) -> Option<Mat<N>> {
            let lu = LU::new(SMatrix::<f64, $m, $m>::from_fn(|i, j| m[i][j]));
            let u = lu.u();
            if (0..$m).any(|i| u[(i, i)].abs() <= tolerance) {
                return None;
            }
            let inv = lu.try_inverse()?;
            Some(to_array(|i, j| inv[(i, j)]))
        }
    };
}

fixed_size!(eigen3, invert3, 3);
fixed_size!(eigen6, invert6, 6);
fixed_size!(eigen9, invert9, 9);

/// [`symmetric_eigen`] on a dynamic-size matrix.
fn eigen_dynamic<const N: usize>(a: &Mat<N>) -> Option<([f64; N], Mat<N>)> {
    if N == 0 {
        return Some(([0.0; N], zeros()));
    }
    let matrix = DMatrix::from_fn(N, N, |i, j| a[i][j]);
    let e = SymmetricEigen::try_new(matrix, f64::EPSILON, MAX_EIGEN_ITERATIONS)?;
    Some(ascending(
        |k| e.eigenvalues[k],
        |i, k| e.eigenvectors[(i, k)],
    ))
}

/// Eigenvalues sorted ascending, with their eigenvectors (columns) in the same order.
fn ascending<const N: usize>(
    value: impl Fn(usize) -> f64,
    vector: impl Fn(usize, usize) -> f64,
) -> ([f64; N], Mat<N>) {
    let mut order: [usize; N] = std::array::from_fn(|i| i);
    order.sort_by(|&i, &j| value(i).total_cmp(&value(j)));
    let values = std::array::from_fn(|k| value(order[k]));
    let vectors = to_array(|i, k| vector(i, order[k]));
    (values, vectors)
}

/// The equilibrated form `Δ⁻¹ M Δ⁻¹`, `Δ = diag(√M_ii)`; `None` if a diagonal entry is not
/// positive.
pub fn equilibrate<const N: usize>(m: &Mat<N>) -> Option<Mat<N>> {
    let d = inverse_sqrt_diagonal(m)?;
    Some(to_array(|i, j| m[i][j] * d[i] * d[j]))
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

/// Inverse of a general square matrix (nalgebra's LU with partial pivoting); `None` when it
/// is singular to working precision: a pivot at most 1e-14 times the largest entry.
pub fn invert<const N: usize>(m: &Mat<N>) -> Option<Mat<N>> {
    let scale = m.iter().flatten().fold(0.0_f64, |acc, x| acc.max(x.abs()));
    if !(scale > 0.0 && scale.is_finite()) {
        return None;
    }
    let tolerance = 1e-14 * scale;
    match N {
        3 => invert3(m, tolerance),
        6 => invert6(m, tolerance),
        9 => invert9(m, tolerance),
        _ => invert_dynamic(m, tolerance),
    }
}

/// [`invert`] on a dynamic-size matrix.
fn invert_dynamic<const N: usize>(m: &Mat<N>, tolerance: f64) -> Option<Mat<N>> {
    let lu = LU::new(DMatrix::from_fn(N, N, |i, j| m[i][j]));
    let u = lu.u();
    if (0..N).any(|i| u[(i, i)].abs() <= tolerance) {
        return None;
    }
    let inv = lu.try_inverse()?;
    Some(to_array(|i, j| inv[(i, j)]))
}

/// Cholesky test for a symmetric 3×3 matrix: whether it is positive definite (Sylvester's
/// criterion, the leading minors of the Cholesky factorisation in closed form).
///
/// Hand-written like [`super::gram`]: it validates every sample's noise covariance, where
/// nalgebra's general factorisation costs about a hundred times more.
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

/// Determinant of a 3×3 matrix (cofactor expansion).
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
