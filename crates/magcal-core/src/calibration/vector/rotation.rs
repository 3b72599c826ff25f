//! Rotations by their rotation vector: the exponential map, its left Jacobian, the logarithm
//! and the rotation nearest a 3×3 matrix (polar decomposition).

use crate::calibration::linalg::{self, IDENTITY3, Mat3, Vec3};

/// The cross-product matrix `[v]×` (so that `[v]× w = v × w`).
pub fn skew(v: &Vec3) -> Mat3 {
    [[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]]
}

fn add(a: &Mat3, b: &Mat3, s: f64) -> Mat3 {
    std::array::from_fn(|i| std::array::from_fn(|j| a[i][j] + s * b[i][j]))
}

/// `Q = exp([θ]×)`, θ a rotation vector in rad (Rodrigues' formula).
pub fn exp(theta: &Vec3) -> Mat3 {
    let phi2 = linalg::dot(theta, theta);
    let phi = phi2.sqrt();
    let (a, b) = if phi < 1e-6 {
        (1.0 - phi2 / 6.0, 0.5 - phi2 / 24.0)
    } else {
        (phi.sin() / phi, (1.0 - phi.cos()) / phi2)
    };
    let k = skew(theta);
    let k2 = linalg::mat_mul(&k, &k);
    add(&add(&IDENTITY3, &k, a), &k2, b)
}

/// The left Jacobian `J_l(θ)` of the exponential map: `exp([θ + δ]×) ≈ exp([J_l δ]×) exp([θ]×)`.
pub fn left_jacobian(theta: &Vec3) -> Mat3 {
    let phi2 = linalg::dot(theta, theta);
    let phi = phi2.sqrt();
    let (a, b) = if phi < 1e-5 {
        (0.5 - phi2 / 24.0, 1.0 / 6.0 - phi2 / 120.0)
    } else {
        ((1.0 - phi.cos()) / phi2, (phi - phi.sin()) / (phi2 * phi))
    };
    let k = skew(theta);
    let k2 = linalg::mat_mul(&k, &k);
    add(&add(&IDENTITY3, &k, a), &k2, b)
}

/// The rotation vector θ (rad, |θ| ≤ π) of a rotation matrix: `exp([log Q]×) = Q`.
pub fn log(q: &Mat3) -> Vec3 {
    let trace = q[0][0] + q[1][1] + q[2][2];
    let cos = ((trace - 1.0) / 2.0).clamp(-1.0, 1.0);
    let phi = cos.acos();
    let w = [q[2][1] - q[1][2], q[0][2] - q[2][0], q[1][0] - q[0][1]];
    if phi < 1e-6 {
        return w.map(|v| 0.5 * v);
    }
    if std::f64::consts::PI - phi < 1e-6 {
        // Near π: the axis is the column of (Q + I)/2 with the largest diagonal.
        let i = (0..3)
            .max_by(|&a, &b| q[a][a].total_cmp(&q[b][b]))
            .unwrap_or(0);
        let col: Vec3 = std::array::from_fn(|r| q[r][i] + IDENTITY3[r][i]);
        let n = linalg::norm3(&col).max(f64::MIN_POSITIVE);
        return col.map(|v| v / n * phi);
    }
    let s = phi / (2.0 * phi.sin());
    w.map(|v| v * s)
}

/// The rotation nearest `m` in the Frobenius norm when det m > 0: `m (mᵀm)^(−1/2)`; `None`
/// when m is singular or reflects.
pub fn nearest_rotation(m: &Mat3) -> Option<Mat3> {
    let det = determinant(m);
    if !(det > 0.0) {
        return None;
    }
    let mtm = linalg::mat_mul(&linalg::transpose(m), m);
    let (values, vectors) = linalg::symmetric_eigen(&mtm);
    if !(values[0] > 0.0) {
        return None;
    }
    let inv_root: Mat3 = std::array::from_fn(|i| {
        std::array::from_fn(|j| {
            (0..3)
                .map(|k| vectors[i][k] * vectors[j][k] / values[k].sqrt())
                .sum()
        })
    });
    Some(linalg::mat_mul(m, &inv_root))
}

/// det of a 3×3 matrix.
pub fn determinant(m: &Mat3) -> f64 {
    m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
        - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
        + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exp_and_log_are_inverse_and_match_a_known_rotation() {
        // 90° about z maps x to y.
        let q = exp(&[0.0, 0.0, std::f64::consts::FRAC_PI_2]);
        let y = linalg::mat_vec(&q, &[1.0, 0.0, 0.0]);
        assert!((y[0]).abs() < 1e-15 && (y[1] - 1.0).abs() < 1e-15);
        for theta in [[0.01, -0.02, 0.015], [1.0, 2.0, -0.5], [1e-9, 0.0, 2e-9]] {
            let back = log(&exp(&theta));
            for i in 0..3 {
                assert!((back[i] - theta[i]).abs() < 1e-12, "{theta:?} {back:?}");
            }
        }
    }

    #[test]
    fn left_jacobian_matches_finite_differences() {
        let theta = [0.3, -0.2, 0.5];
        let q = exp(&theta);
        let jl = left_jacobian(&theta);
        for l in 0..3 {
            let h = 1e-7;
            let mut up = theta;
            up[l] += h;
            // exp(θ + h e_l) Qᵀ ≈ I + h [J_l e_l]×
            let dq = linalg::mat_mul(&exp(&up), &linalg::transpose(&q));
            let w = [
                dq[2][1] - dq[1][2],
                dq[0][2] - dq[2][0],
                dq[1][0] - dq[0][1],
            ];
            for i in 0..3 {
                assert!((w[i] / (2.0 * h) - jl[i][l]).abs() < 1e-6, "{l} {i}");
            }
        }
    }

    #[test]
    fn nearest_rotation_undoes_a_symmetric_factor() {
        let q = exp(&[0.02, -0.01, 0.03]);
        let s = [
            [1.01, 0.002, -0.001],
            [0.002, 0.99, 0.003],
            [-0.001, 0.003, 1.02],
        ];
        let back = nearest_rotation(&linalg::mat_mul(&q, &s)).unwrap();
        for i in 0..3 {
            for j in 0..3 {
                assert!((back[i][j] - q[i][j]).abs() < 1e-14);
            }
        }
        let reflect = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]];
        assert!(nearest_rotation(&reflect).is_none());
    }
}
