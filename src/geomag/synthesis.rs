//! Spherical-harmonic synthesis of the field from Gauss coefficients (`igrf-notes.md` §1, §4).
//!
//! Given the coefficients at one time ([`GaussTriangle`]) and a geocentric position as r and
//! (cos, sin) of the colatitude θ and the longitude φ, this computes B_r (up), B_θ (south) and
//! B_φ (east) in nT. The Schmidt quasi-normalised Legendre functions Pₙᵐ(cos θ), their
//! θ-derivatives and Tₙᵐ = m·Pₙᵐ/sin θ are carried together, row by row in n, with recursions
//! that never divide by sin θ: the sectoral step Pₙⁿ = kₙ sin θ Pₙ₋₁ⁿ⁻¹ and the vertical step
//! Pₙᵐ = aₙᵐ cos θ Pₙ₋₁ᵐ − bₙᵐ Pₙ₋₂ᵐ. T starts from T₁¹ = 1 and follows the same linear
//! recursions, so B_φ is exact at the poles without a branch.
//!
//! All recursion constants are precomputed once ([`Recursion`]); an evaluation does no
//! allocation and no trigonometry (the caller supplies cos and sin).

use std::sync::OnceLock;

use super::coefficients::{GaussTriangle, MAX_DEGREE, tri_index};

/// Reference radius of the IGRF, km (not the 6371.0 km mean Earth radius).
pub const IGRF_REFERENCE_RADIUS_KM: f64 = 6371.2;

const N1: usize = MAX_DEGREE + 1;
/// Triangle length including the n = 0 row (P₀⁰).
const FULL_LEN: usize = N1 * (N1 + 1) / 2;

/// Index of (n, m) in a triangle that includes n = 0.
#[inline(always)]
const fn full_index(n: usize, m: usize) -> usize {
    n * (n + 1) / 2 + m
}

/// Constants of the Schmidt recursions for n, m ≤ 13.
struct Recursion {
    /// aₙᵐ = (2n − 1) / √(n² − m²) at `full_index(n, m)`, m < n.
    a: [f64; FULL_LEN],
    /// bₙᵐ = √((n − 1)² − m²) / √(n² − m²) at `full_index(n, m)`, m < n (0 for m = n − 1).
    b: [f64; FULL_LEN],
    /// Sectoral factors kₙ: P₁¹ = sin θ, Pₙⁿ = √((2n − 1)/(2n)) sin θ Pₙ₋₁ⁿ⁻¹ for n ≥ 2.
    k: [f64; N1],
    /// Sectoral factors of T = m P / sin θ: Tₙⁿ = kₙ · n/(n − 1) · sin θ · Tₙ₋₁ⁿ⁻¹, n ≥ 2.
    kt: [f64; N1],
}

impl Recursion {
    fn new() -> Self {
        let mut r = Self {
            a: [0.0; FULL_LEN],
            b: [0.0; FULL_LEN],
            k: [0.0; N1],
            kt: [0.0; N1],
        };
        for n in 1..N1 {
            let nf = n as f64;
            for m in 0..n {
                let mf = m as f64;
                let denominator = (nf * nf - mf * mf).sqrt();
                r.a[full_index(n, m)] = (2.0 * nf - 1.0) / denominator;
                r.b[full_index(n, m)] =
                    ((nf - 1.0) * (nf - 1.0) - mf * mf).max(0.0).sqrt() / denominator;
            }
            if n == 1 {
                r.k[1] = 1.0;
                r.kt[1] = 1.0;
            } else {
                r.k[n] = ((2.0 * nf - 1.0) / (2.0 * nf)).sqrt();
                r.kt[n] = r.k[n] * nf / (nf - 1.0);
            }
        }
        r
    }

    fn get() -> &'static Self {
        static CONSTANTS: OnceLock<Recursion> = OnceLock::new();
        CONSTANTS.get_or_init(Recursion::new)
    }
}

/// Cosine and sine of the geocentric colatitude θ and the east longitude φ of a point, and
/// its radius.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct SphericalPoint {
    /// Geocentric radius, km.
    pub r_km: f64,
    /// cos θ (= z / r).
    pub cos_theta: f64,
    /// sin θ (= ρ / r), ≥ 0.
    pub sin_theta: f64,
    /// cos φ.
    pub cos_phi: f64,
    /// sin φ.
    pub sin_phi: f64,
}

/// The field in geocentric spherical components at `point`, nT: [B_r (up), B_θ (south),
/// B_φ (east)].
pub(crate) fn synthesize(gauss: &GaussTriangle, point: &SphericalPoint) -> [f64; 3] {
    let rc = Recursion::get();
    let (c, s) = (point.cos_theta, point.sin_theta);
    let ratio = IGRF_REFERENCE_RADIUS_KM / point.r_km;

    let mut cos_m = [0.0; N1];
    let mut sin_m = [0.0; N1];
    cos_m[0] = 1.0;
    cos_m[1] = point.cos_phi;
    sin_m[1] = point.sin_phi;
    for m in 2..N1 {
        cos_m[m] = cos_m[m - 1] * point.cos_phi - sin_m[m - 1] * point.sin_phi;
        sin_m[m] = sin_m[m - 1] * point.cos_phi + cos_m[m - 1] * point.sin_phi;
    }

    // P, dP/dθ and T = m P / sin θ, in triangles including n = 0 (P₀⁰ = 1, T₀⁰ = 0).
    let mut p = [0.0; FULL_LEN];
    let mut dp = [0.0; FULL_LEN];
    let mut t = [0.0; FULL_LEN];
    p[0] = 1.0;

    let mut q = ratio * ratio;
    let (mut b_r, mut b_theta, mut b_phi) = (0.0, 0.0, 0.0);
    for n in 1..N1 {
        q *= ratio;
        let row = full_index(n, 0);
        let prev = full_index(n - 1, 0);
        // Vertical step for m < n; P, dP and T of row n − 2 at m = n − 1 are absent (b = 0),
        // and index into row n − 1 there, which is harmless.
        let prev2 = if n >= 2 { full_index(n - 2, 0) } else { 0 };
        for m in 0..n {
            let a = rc.a[row + m];
            let b = rc.b[row + m];
            let ac = a * c;
            let (p2, dp2, t2) = if m + 2 <= n {
                (p[prev2 + m], dp[prev2 + m], t[prev2 + m])
            } else {
                (0.0, 0.0, 0.0)
            };
            p[row + m] = ac * p[prev + m] - b * p2;
            dp[row + m] = a * (c * dp[prev + m] - s * p[prev + m]) - b * dp2;
            t[row + m] = ac * t[prev + m] - b * t2;
        }
        // Sectoral step.
        let k = rc.k[n];
        p[row + n] = k * s * p[prev + n - 1];
        dp[row + n] = k * (s * dp[prev + n - 1] + c * p[prev + n - 1]);
        t[row + n] = if n == 1 {
            1.0
        } else {
            rc.kt[n] * s * t[prev + n - 1]
        };

        let base = tri_index(n, 0);
        let (mut sum_r, mut sum_theta, mut sum_phi) = (0.0, 0.0, 0.0);
        for m in 0..=n {
            let g = gauss.g[base + m];
            let h = gauss.h[base + m];
            let cos_part = g * cos_m[m] + h * sin_m[m];
            let sin_part = g * sin_m[m] - h * cos_m[m];
            sum_r += p[row + m] * cos_part;
            sum_theta += dp[row + m] * cos_part;
            sum_phi += t[row + m] * sin_part;
        }
        b_r += q * (n as f64 + 1.0) * sum_r;
        b_theta -= q * sum_theta;
        b_phi += q * sum_phi;
    }
    [b_r, b_theta, b_phi]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geomag::coefficients::TRIANGLE_LEN;

    /// Unnormalised associated Legendre function (no Condon–Shortley phase) by the closed
    /// forms for a few low orders, to check the Schmidt normalisation.
    fn schmidt_closed_form(n: usize, m: usize, theta: f64) -> f64 {
        let (s, c) = theta.sin_cos();
        match (n, m) {
            (1, 0) => c,
            (1, 1) => s,
            (2, 0) => 1.5 * c * c - 0.5,
            (2, 1) => 3.0_f64.sqrt() * c * s,
            (2, 2) => 3.0_f64.sqrt() / 2.0 * s * s,
            (3, 0) => 0.5 * c * (5.0 * c * c - 3.0),
            (3, 3) => (10.0_f64).sqrt() / 4.0 * s * s * s,
            _ => unreachable!(),
        }
    }

    /// With a single unit coefficient gₙᵐ, B_r at r = a and φ = 0 is (n + 1) Pₙᵐ(cos θ).
    #[test]
    fn normalisation_matches_the_closed_forms() {
        for (n, m) in [(1, 0), (1, 1), (2, 0), (2, 1), (2, 2), (3, 0), (3, 3)] {
            let mut gauss = GaussTriangle {
                g: [0.0; TRIANGLE_LEN],
                h: [0.0; TRIANGLE_LEN],
            };
            gauss.g[tri_index(n, m)] = 1.0;
            for theta in [0.3_f64, 1.1, 2.9] {
                let point = SphericalPoint {
                    r_km: IGRF_REFERENCE_RADIUS_KM,
                    cos_theta: theta.cos(),
                    sin_theta: theta.sin(),
                    cos_phi: 1.0,
                    sin_phi: 0.0,
                };
                let [b_r, ..] = synthesize(&gauss, &point);
                let expected = (n as f64 + 1.0) * schmidt_closed_form(n, m, theta);
                assert!(
                    (b_r - expected).abs() < 1e-13,
                    "n={n} m={m}: {b_r} vs {expected}"
                );
            }
        }
    }

    /// Per degree n, W = B_r / (n + 1) is r-scaled potential term, so B_θ = −∂W/∂θ and
    /// B_φ = −∂W/∂φ / sin θ: checks dP/dθ and T = m P / sin θ against central differences.
    #[test]
    fn derivatives_match_finite_differences() {
        let point = |theta: f64, phi: f64| SphericalPoint {
            r_km: 7000.0,
            cos_theta: theta.cos(),
            sin_theta: theta.sin(),
            cos_phi: phi.cos(),
            sin_phi: phi.sin(),
        };
        let step = 1e-6;
        for n in 1..=MAX_DEGREE {
            let mut one = GaussTriangle {
                g: [0.0; TRIANGLE_LEN],
                h: [0.0; TRIANGLE_LEN],
            };
            for m in 0..=n {
                one.g[tri_index(n, m)] = ((n * 31 + m * 7) % 19) as f64 - 9.0;
                if m > 0 {
                    one.h[tri_index(n, m)] = ((n * 13 + m * 5) % 17) as f64 - 8.0;
                }
            }
            let w =
                |theta: f64, phi: f64| synthesize(&one, &point(theta, phi))[0] / (n as f64 + 1.0);
            for (theta, phi) in [(1.0_f64, 0.7_f64), (0.05, -2.0), (3.0, 2.5)] {
                let [_, b_theta, b_phi] = synthesize(&one, &point(theta, phi));
                let dw_dtheta = (w(theta + step, phi) - w(theta - step, phi)) / (2.0 * step);
                let dw_dphi = (w(theta, phi + step) - w(theta, phi - step)) / (2.0 * step);
                let scale = 1.0 + b_theta.abs() + b_phi.abs();
                assert!((b_theta + dw_dtheta).abs() < 1e-6 * scale, "n={n}");
                assert!(
                    (b_phi + dw_dphi / theta.sin()).abs() < 1e-6 * scale,
                    "n={n}"
                );
            }
        }
    }
}
