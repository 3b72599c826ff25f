//! Unit quaternions as frame transformations, and their spherical linear interpolation.
//!
//! Convention (`docs/formats.md#attitude`): a [`Quaternion`] `q = (w, x, y, z)` (scalar first,
//! Hamilton product) describes the attitude of a frame B relative to a frame A, and transforms
//! vector **components** from A to B with Shuster's attitude matrix
//!
//! ```text
//! v_B = A(q) · v_A,   A(q) = (w² − |q_v|²) I + 2 q_v q_vᵀ − 2 w [q_v]×
//! ```
//!
//! `A(q)` is the transpose of the active rotation matrix of `q`: frame B is frame A turned by
//! the rotation `q`, so a vector fixed in space has components turned the other way in B. For
//! `q` = 90° about z, `A(q) · x̂ = −ŷ`. Composition: when `v_B = A(p) v_A` and
//! `v_C = A(q) v_B`, then `v_C = A(p ⊗ q) v_A` ([`Quaternion::then`]). `q` and `−q` are the same
//! attitude.

use std::ops::{Mul, Neg};

/// A quaternion `w + x i + y j + z k`: scalar `w`, vector `(x, y, z)`. As an attitude it is a
/// unit quaternion and a frame transformation (module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Quaternion {
    /// Scalar part (`QC` of CCSDS, `w` of ROS).
    pub w: f64,
    /// First vector component.
    pub x: f64,
    /// Second vector component.
    pub y: f64,
    /// Third vector component.
    pub z: f64,
}

/// Below this angle between two quaternions (as 4-vectors, radians) SLERP weights are taken as
/// linear: the difference is of order θ², below 1e-16 relative.
const SLERP_LINEAR_BELOW: f64 = 1e-8;

impl Quaternion {
    /// The identity: frames A and B coincide.
    pub const IDENTITY: Self = Self::new(1.0, 0.0, 0.0, 0.0);

    /// The quaternion with scalar `w` and vector `(x, y, z)`.
    pub const fn new(w: f64, x: f64, y: f64, z: f64) -> Self {
        Self { w, x, y, z }
    }

    /// The attitude of a frame B that is frame A turned by `angle_rad` about `axis` (in A,
    /// any length but not zero): `(cos(θ/2), sin(θ/2)·axis/|axis|)`. `None` for a zero or
    /// non-finite axis.
    pub fn from_axis_angle(axis: [f64; 3], angle_rad: f64) -> Option<Self> {
        let n = (axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2]).sqrt();
        if !(n > 0.0 && n.is_finite() && angle_rad.is_finite()) {
            return None;
        }
        let (s, c) = (0.5 * angle_rad).sin_cos();
        Some(Self::new(
            c,
            s * axis[0] / n,
            s * axis[1] / n,
            s * axis[2] / n,
        ))
    }

    /// The Euclidean norm of the four components.
    pub fn norm(self) -> f64 {
        self.dot(self).sqrt()
    }

    /// The four-dimensional dot product.
    pub fn dot(self, o: Self) -> f64 {
        self.w * o.w + self.x * o.x + self.y * o.y + self.z * o.z
    }

    /// The quaternion scaled to unit norm; `None` when the norm is zero or not finite.
    pub fn normalized(self) -> Option<Self> {
        let n = self.norm();
        (n > 0.0 && n.is_finite()).then(|| self.scale(1.0 / n))
    }

    /// The conjugate `(w, −x, −y, −z)`: for a unit quaternion, the inverse attitude (B to A).
    pub fn conjugate(self) -> Self {
        Self::new(self.w, -self.x, -self.y, -self.z)
    }

    fn scale(self, k: f64) -> Self {
        Self::new(self.w * k, self.x * k, self.y * k, self.z * k)
    }

    /// The transformation A → C made of `self` (A → B) followed by `next` (B → C): the Hamilton
    /// product `self ⊗ next` (module docs).
    pub fn then(self, next: Self) -> Self {
        self * next
    }

    /// The components in B of a vector whose components in A are `v`: `A(q) · v`.
    #[inline]
    pub fn transform(self, v: [f64; 3]) -> [f64; 3] {
        // A(q) v is the active rotation of v by the conjugate (w, −u), u = q_v:
        // with t = 2 (v × u), A(q) v = v + w t + t × u.
        let (u0, u1, u2) = (self.x, self.y, self.z);
        let t0 = 2.0 * (v[1] * u2 - v[2] * u1);
        let t1 = 2.0 * (v[2] * u0 - v[0] * u2);
        let t2 = 2.0 * (v[0] * u1 - v[1] * u0);
        [
            v[0] + self.w * t0 + (t1 * u2 - t2 * u1),
            v[1] + self.w * t1 + (t2 * u0 - t0 * u2),
            v[2] + self.w * t2 + (t0 * u1 - t1 * u0),
        ]
    }

    /// The attitude matrix `A(q)` (row-major, `m[i][j]` row i, column j) of a unit quaternion.
    pub fn frame_matrix(self) -> [[f64; 3]; 3] {
        let Self { w, x, y, z } = self;
        [
            [
                w * w + x * x - y * y - z * z,
                2.0 * (x * y + w * z),
                2.0 * (x * z - w * y),
            ],
            [
                2.0 * (x * y - w * z),
                w * w - x * x + y * y - z * z,
                2.0 * (y * z + w * x),
            ],
            [
                2.0 * (x * z + w * y),
                2.0 * (y * z - w * x),
                w * w - x * x - y * y + z * z,
            ],
        ]
    }

    /// The unit quaternion whose attitude matrix is the rotation matrix `m` (row-major,
    /// `v_B = m · v_A`), by Shepperd's method (the largest of the four squared components is
    /// taken from the trace, so no precision is lost near any angle). The scalar is made
    /// non-negative.
    pub fn from_frame_matrix(m: &[[f64; 3]; 3]) -> Self {
        // A(q) = R(q)ᵀ, so R = mᵀ: r[i][j] = m[j][i].
        let r = |i: usize, j: usize| m[j][i];
        let trace = r(0, 0) + r(1, 1) + r(2, 2);
        let q = if trace >= r(0, 0).max(r(1, 1)).max(r(2, 2)) {
            let s = 2.0 * (1.0 + trace).sqrt();
            Self::new(
                0.25 * s,
                (r(2, 1) - r(1, 2)) / s,
                (r(0, 2) - r(2, 0)) / s,
                (r(1, 0) - r(0, 1)) / s,
            )
        } else if r(0, 0) >= r(1, 1) && r(0, 0) >= r(2, 2) {
            let s = 2.0 * (1.0 + r(0, 0) - r(1, 1) - r(2, 2)).sqrt();
            Self::new(
                (r(2, 1) - r(1, 2)) / s,
                0.25 * s,
                (r(0, 1) + r(1, 0)) / s,
                (r(0, 2) + r(2, 0)) / s,
            )
        } else if r(1, 1) >= r(2, 2) {
            let s = 2.0 * (1.0 + r(1, 1) - r(0, 0) - r(2, 2)).sqrt();
            Self::new(
                (r(0, 2) - r(2, 0)) / s,
                (r(0, 1) + r(1, 0)) / s,
                0.25 * s,
                (r(1, 2) + r(2, 1)) / s,
            )
        } else {
            let s = 2.0 * (1.0 + r(2, 2) - r(0, 0) - r(1, 1)).sqrt();
            Self::new(
                (r(1, 0) - r(0, 1)) / s,
                (r(0, 2) + r(2, 0)) / s,
                (r(1, 2) + r(2, 1)) / s,
                0.25 * s,
            )
        };
        let q = q.normalized().unwrap_or(Self::IDENTITY);
        if q.w < 0.0 { -q } else { q }
    }

    /// The rotation angle between two attitudes, radians in [0, π] (`q` and `−q` are the same
    /// attitude, so the sign does not matter).
    pub fn angle_to(self, other: Self) -> f64 {
        // 2·atan2(|a − b|, |a + b|) is the angle between the 4-vectors, exact near 0 and π.
        let b = if self.dot(other) < 0.0 { -other } else { other };
        let d = Self::new(self.w - b.w, self.x - b.x, self.y - b.y, self.z - b.z).norm();
        let s = Self::new(self.w + b.w, self.x + b.x, self.y + b.y, self.z + b.z).norm();
        4.0 * d.atan2(s)
    }

    /// Spherical linear interpolation from `a` (at `u = 0`) to `b` (at `u = 1`) along the
    /// shorter arc: `b` is replaced by `−b` when they are more than 90° apart as 4-vectors, so
    /// the interpolated attitude turns by the smaller angle. A rotation at constant rate about a
    /// fixed axis is reproduced exactly. Unit inputs give a unit output.
    pub fn slerp(a: Self, b: Self, u: f64) -> Self {
        SlerpArc::new(a, b).at(u)
    }
}

/// The arc between two unit quaternions, prepared once for many [`SlerpArc::at`] calls (the
/// sign flip and the angle are computed here, so one interpolation costs two sines).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SlerpArc {
    a: Quaternion,
    b: Quaternion,
    /// Angle between `a` and `b` as 4-vectors (half the rotation angle), radians.
    theta: f64,
    /// `cos(theta)` and `1 / sin(theta)` (unused when `theta` is tiny).
    cos: f64,
    inv_sin: f64,
}

impl SlerpArc {
    /// The shorter arc from `a` to `b` (both unit).
    pub fn new(a: Quaternion, b: Quaternion) -> Self {
        let b = if a.dot(b) < 0.0 { -b } else { b };
        let d = Quaternion::new(a.w - b.w, a.x - b.x, a.y - b.y, a.z - b.z).norm();
        let s = Quaternion::new(a.w + b.w, a.x + b.x, a.y + b.y, a.z + b.z).norm();
        let theta = 2.0 * d.atan2(s);
        let (sin, cos) = theta.sin_cos();
        Self {
            a,
            b,
            theta,
            cos,
            inv_sin: 1.0 / sin,
        }
    }

    /// The attitude at fraction `u` of the arc (0 at the start, 1 at the end).
    #[inline]
    pub fn at(&self, u: f64) -> Quaternion {
        let (wa, wb) = if self.theta < SLERP_LINEAR_BELOW {
            (1.0 - u, u)
        } else {
            // sin((1 − u)θ) = sin θ cos uθ − cos θ sin uθ: one sin_cos per interpolation.
            let (s, c) = small_sin_cos(u * self.theta);
            (c - self.cos * s * self.inv_sin, s * self.inv_sin)
        };
        let (a, b) = (self.a, self.b);
        Quaternion::new(
            wa * a.w + wb * b.w,
            wa * a.x + wb * b.x,
            wa * a.y + wb * b.y,
            wa * a.z + wb * b.z,
        )
    }
}

/// Below this argument (radians) [`small_sin_cos`] uses its series.
const SERIES_BELOW: f64 = 0.01;

/// `(sin x, cos x)`; for |x| < 0.01 (the arcs between attitude records a second apart, and
/// between the frame-rotation grid nodes) by the Taylor series to x⁷ and x⁸, whose first
/// omitted terms are below 3e-21 — rounding-level — at a fraction of the cost of `sin_cos`.
#[inline]
fn small_sin_cos(x: f64) -> (f64, f64) {
    if x.abs() >= SERIES_BELOW {
        return x.sin_cos();
    }
    let x2 = x * x;
    let sin = x * (1.0 - x2 / 6.0 * (1.0 - x2 / 20.0 * (1.0 - x2 / 42.0)));
    let cos = 1.0 - x2 / 2.0 * (1.0 - x2 / 12.0 * (1.0 - x2 / 30.0 * (1.0 - x2 / 56.0)));
    (sin, cos)
}

impl Mul for Quaternion {
    type Output = Self;

    /// The Hamilton product.
    fn mul(self, o: Self) -> Self {
        Self::new(
            self.w * o.w - self.x * o.x - self.y * o.y - self.z * o.z,
            self.w * o.x + self.x * o.w + self.y * o.z - self.z * o.y,
            self.w * o.y - self.x * o.z + self.y * o.w + self.z * o.x,
            self.w * o.z + self.x * o.y - self.y * o.x + self.z * o.w,
        )
    }
}

impl Neg for Quaternion {
    type Output = Self;

    fn neg(self) -> Self {
        Self::new(-self.w, -self.x, -self.y, -self.z)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: [f64; 3], b: [f64; 3], tol: f64) -> bool {
        a.iter().zip(&b).all(|(x, y)| (x - y).abs() <= tol)
    }

    fn mat_vec(m: &[[f64; 3]; 3], v: [f64; 3]) -> [f64; 3] {
        [0, 1, 2].map(|i| m[i][0] * v[0] + m[i][1] * v[1] + m[i][2] * v[2])
    }

    #[test]
    fn ninety_degrees_about_z_turns_components_the_other_way() {
        let q = Quaternion::from_axis_angle([0.0, 0.0, 1.0], 90f64.to_radians()).unwrap();
        assert!(close(q.transform([1.0, 0.0, 0.0]), [0.0, -1.0, 0.0], 1e-15));
        assert!(close(q.transform([0.0, 1.0, 0.0]), [1.0, 0.0, 0.0], 1e-15));
        assert!(close(q.transform([0.0, 0.0, 1.0]), [0.0, 0.0, 1.0], 1e-15));
    }

    #[test]
    fn transform_matrix_composition_and_inverse_agree() {
        let p = Quaternion::new(0.3, -0.5, 0.7, 0.2).normalized().unwrap();
        let q = Quaternion::new(-0.1, 0.4, 0.4, -0.8).normalized().unwrap();
        let v = [3.0, -2.0, 5.0];
        assert!(close(p.transform(v), mat_vec(&p.frame_matrix(), v), 1e-14));
        assert!(close(
            p.then(q).transform(v),
            q.transform(p.transform(v)),
            1e-13
        ));
        assert!(close(p.conjugate().transform(p.transform(v)), v, 1e-14));
        for candidate in [p, q, -p, Quaternion::IDENTITY] {
            let back = Quaternion::from_frame_matrix(&candidate.frame_matrix());
            assert!(back.angle_to(candidate) < 1e-14, "{candidate:?} → {back:?}");
        }
        // Near 180° (the trace is −1): Shepperd's other branches.
        for axis in [
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, 0.0, 1.0],
            [1.0, 2.0, -3.0],
        ] {
            let h = Quaternion::from_axis_angle(axis, std::f64::consts::PI - 1e-9).unwrap();
            let back = Quaternion::from_frame_matrix(&h.frame_matrix());
            assert!(back.angle_to(h) < 1e-12);
        }
    }

    #[test]
    fn slerp_is_exact_at_the_ends_and_uniform_between() {
        let a = Quaternion::from_axis_angle([1.0, 1.0, 0.0], 0.3).unwrap();
        let step = Quaternion::from_axis_angle([0.0, 0.0, 1.0], 1.2).unwrap();
        let b = a.then(step);
        assert!(Quaternion::slerp(a, b, 0.0).angle_to(a) < 1e-15);
        assert!(Quaternion::slerp(a, b, 1.0).angle_to(b) < 1e-15);
        for u in [0.25, 0.5, 0.8] {
            let expected = a.then(Quaternion::from_axis_angle([0.0, 0.0, 1.0], 1.2 * u).unwrap());
            assert!(Quaternion::slerp(a, b, u).angle_to(expected) < 1e-14);
        }
        // The far sign of b gives the same path.
        assert!(Quaternion::slerp(a, -b, 0.5).angle_to(Quaternion::slerp(a, b, 0.5)) < 1e-15);
    }

    #[test]
    fn the_series_agrees_with_sin_cos() {
        let mut worst: f64 = 0.0;
        for k in 0..=2000 {
            let x = SERIES_BELOW * (f64::from(k) / 1000.0 - 1.0) * 0.99999;
            let (s, c) = small_sin_cos(x);
            worst = worst.max((s - x.sin()).abs()).max((c - x.cos()).abs());
        }
        assert!(worst <= 2.3e-16, "{worst:e}");
        // Arcs on either side of the series bound interpolate alike.
        for theta in [0.9 * SERIES_BELOW, 1.1 * SERIES_BELOW, 0.5] {
            let a = Quaternion::from_axis_angle([0.0, 1.0, 1.0], 0.4).unwrap();
            let b = a.then(Quaternion::from_axis_angle([1.0, 0.0, 0.0], 2.0 * theta).unwrap());
            for u in [0.1, 0.5, 0.93] {
                let expected =
                    a.then(Quaternion::from_axis_angle([1.0, 0.0, 0.0], 2.0 * theta * u).unwrap());
                let got = Quaternion::slerp(a, b, u);
                assert!(got.angle_to(expected) < 1e-15, "θ {theta}, u {u}");
                assert!((got.norm() - 1.0).abs() < 1e-15);
            }
        }
    }

    #[test]
    fn angle_to_is_accurate_for_tiny_angles() {
        let a = Quaternion::from_axis_angle([0.2, -0.4, 1.0], 0.7).unwrap();
        let b = a.then(Quaternion::from_axis_angle([1.0, 0.0, 0.0], 1e-12).unwrap());
        // (acos of the dot product would be off by about 1e-8 here.)
        assert!((a.angle_to(b) - 1e-12).abs() < 1e-15);
        assert!((a.angle_to(-b) - 1e-12).abs() < 1e-15);
    }
}
