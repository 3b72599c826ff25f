//! Spherical-harmonic synthesis of the field from Gauss coefficients (`docs/architecture.md#legendre-functions`).
//!
//! Given the Gauss coefficients at one time and a geocentric position as r and (cos, sin) of
//! the colatitude θ and the longitude φ, this computes B_r (up), B_θ (south) and B_φ (east) in
//! nT. It works row by row in the degree n with Schmidt quasi-normalised functions:
//!
//! - m = 0: Pₙ⁰ by the vertical recursion Pₙ⁰ = aₙ⁰ cos θ Pₙ₋₁⁰ − bₙ⁰ Pₙ₋₂⁰, and
//!   dPₙ⁰/dθ = −√(n(n+1)/2) Pₙ¹.
//! - m ≥ 1: Sₙᵐ = Pₙᵐ / sin θ, carried through the same recursions (they are linear in P and
//!   their coefficients contain no sin θ): S₁¹ = 1, Sₙⁿ = √((2n−1)/(2n)) sin θ Sₙ₋₁ⁿ⁻¹,
//!   Sₙᵐ = aₙᵐ cos θ Sₙ₋₁ᵐ − bₙᵐ Sₙ₋₂ᵐ. Then Pₙᵐ = sin θ Sₙᵐ and
//!   dPₙᵐ/dθ = n cos θ Sₙᵐ − √(n² − m²) Sₙ₋₁ᵐ (the classic derivative identity with the
//!   division by sin θ already done by S).
//!
//! Nothing is divided by sin θ, so the poles need no branch: B_φ = Σ m Sₙᵐ (g sin mφ − h cos mφ)
//! is exact there too. All recursion constants are precomputed once; an evaluation does no
//! allocation and no trigonometry (the caller supplies cos and sin). The coefficients are
//! either a set interpolated beforehand or a linear piece evaluated on the fly (one
//! multiply-add per coefficient), for points that each have their own time.

use std::sync::OnceLock;

use super::coefficients::{GaussTriangle, MAX_DEGREE, tri_index};

/// Reference radius of the IGRF, km (not the 6371.0 km mean Earth radius).
pub const IGRF_REFERENCE_RADIUS_KM: f64 = 6371.2;

const N1: usize = MAX_DEGREE + 1;
/// Row length of the constant and work arrays (indices m = 0..=13 are used).
const ROW: usize = N1 + 2;

/// Constants of the Schmidt recursions for n, m ≤ 13, indexed [n][m].
struct Recursion {
    /// aₙᵐ = (2n − 1) / √(n² − m²), m < n.
    a: [[f64; ROW]; N1],
    /// bₙᵐ = √((n − 1)² − m²) / √(n² − m²), m < n − 1 (0 for m ≥ n − 1).
    b: [[f64; ROW]; N1],
    /// √(n² − m²), 1 ≤ m ≤ n.
    root: [[f64; ROW]; N1],
    /// Sectoral factors: Sₙⁿ = kₙ sin θ Sₙ₋₁ⁿ⁻¹ with kₙ = √((2n − 1)/(2n)), n ≥ 2.
    k: [f64; ROW],
    /// √(n (n + 1) / 2): dPₙ⁰/dθ = −that · Pₙ¹.
    zonal: [f64; ROW],
}

impl Recursion {
    fn new() -> Self {
        let mut r = Self {
            a: [[0.0; ROW]; N1],
            b: [[0.0; ROW]; N1],
            root: [[0.0; ROW]; N1],
            k: [0.0; ROW],
            zonal: [0.0; ROW],
        };
        for n in 1..N1 {
            let nf = n as f64;
            for m in 0..n {
                let mf = m as f64;
                let denominator = (nf * nf - mf * mf).sqrt();
                r.a[n][m] = (2.0 * nf - 1.0) / denominator;
                if m + 1 < n {
                    r.b[n][m] = ((nf - 1.0) * (nf - 1.0) - mf * mf).sqrt() / denominator;
                }
            }
            for m in 1..=n {
                let mf = m as f64;
                r.root[n][m] = (nf * nf - mf * mf).sqrt();
            }
            r.k[n] = ((2.0 * nf - 1.0) / (2.0 * nf)).sqrt();
            r.zonal[n] = (nf * (nf + 1.0) / 2.0).sqrt();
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

/// The field at `point` from coefficients already at the wanted time, nT:
/// [B_r (up), B_θ (south), B_φ (east)].
pub(crate) fn synthesize(gauss: &GaussTriangle, point: &SphericalPoint) -> [f64; 3] {
    synthesize_generic::<false>(gauss, gauss, 0.0, point)
}

/// The field at `point` from the linear piece `value + dt · slope` (dt in years), nT:
/// [B_r (up), B_θ (south), B_φ (east)].
pub(crate) fn synthesize_linear(
    value: &GaussTriangle,
    slope: &GaussTriangle,
    dt: f64,
    point: &SphericalPoint,
) -> [f64; 3] {
    synthesize_generic::<true>(value, slope, dt, point)
}

#[inline(always)]
fn synthesize_generic<const LINEAR: bool>(
    value: &GaussTriangle,
    slope: &GaussTriangle,
    dt: f64,
    point: &SphericalPoint,
) -> [f64; 3] {
    let mut kernel = Kernel::<LINEAR>::new(value, slope, dt, point);
    // One call per degree, with the degree as a constant so that every row is fully unrolled
    // and all indices are known at compile time.
    const _: () = assert!(MAX_DEGREE == 13);
    kernel.row::<1>();
    kernel.row::<2>();
    kernel.row::<3>();
    kernel.row::<4>();
    kernel.row::<5>();
    kernel.row::<6>();
    kernel.row::<7>();
    kernel.row::<8>();
    kernel.row::<9>();
    kernel.row::<10>();
    kernel.row::<11>();
    kernel.row::<12>();
    kernel.row::<13>();
    kernel.field
}

/// The state of one synthesis: inputs, longitude terms, the last Legendre rows and the sums.
struct Kernel<'a, const LINEAR: bool> {
    rc: &'static Recursion,
    value: &'a GaussTriangle,
    slope: &'a GaussTriangle,
    dt: f64,
    cos_theta: f64,
    sin_theta: f64,
    ratio: f64,
    /// (a/r)ⁿ⁺² of the current degree.
    q: f64,
    cos_m: [f64; ROW],
    sin_m: [f64; ROW],
    m_cos_m: [f64; ROW],
    m_sin_m: [f64; ROW],
    /// Rows of S = P / sin θ (index m ≥ 1) of degrees n, n − 1, n − 2, at index n mod 3.
    /// Entry m of a row of degree n' is written only for m ≤ n', so S at m > n' reads as 0.
    rows: [[f64; ROW]; 3],
    /// Pₙ₋₁⁰ and Pₙ₋₂⁰.
    p0: [f64; 2],
    /// [B_r, B_θ, B_φ] summed so far, nT.
    field: [f64; 3],
}

impl<'a, const LINEAR: bool> Kernel<'a, LINEAR> {
    #[inline(always)]
    fn new(
        value: &'a GaussTriangle,
        slope: &'a GaussTriangle,
        dt: f64,
        point: &SphericalPoint,
    ) -> Self {
        // cos mφ, sin mφ by angle addition, and m times them.
        let mut cos_m = [0.0; ROW];
        let mut sin_m = [0.0; ROW];
        cos_m[0] = 1.0;
        cos_m[1] = point.cos_phi;
        sin_m[1] = point.sin_phi;
        for m in 2..N1 {
            cos_m[m] = cos_m[m - 1] * point.cos_phi - sin_m[m - 1] * point.sin_phi;
            sin_m[m] = sin_m[m - 1] * point.cos_phi + cos_m[m - 1] * point.sin_phi;
        }
        let mut m_cos_m = [0.0; ROW];
        let mut m_sin_m = [0.0; ROW];
        for m in 1..N1 {
            m_cos_m[m] = m as f64 * cos_m[m];
            m_sin_m[m] = m as f64 * sin_m[m];
        }
        let ratio = IGRF_REFERENCE_RADIUS_KM / point.r_km;
        Self {
            rc: Recursion::get(),
            value,
            slope,
            dt,
            cos_theta: point.cos_theta,
            sin_theta: point.sin_theta,
            ratio,
            q: ratio * ratio,
            cos_m,
            sin_m,
            m_cos_m,
            m_sin_m,
            rows: [[0.0; ROW]; 3],
            p0: [1.0, 0.0],
            field: [0.0; 3],
        }
    }

    /// The coefficients (g, h) of degree `N`, order `m`, at the wanted time.
    #[inline(always)]
    fn coefficient<const N: usize>(&self, m: usize) -> (f64, f64) {
        let k = tri_index(N, m);
        if LINEAR {
            (
                self.value.g[k] + self.dt * self.slope.g[k],
                self.value.h[k] + self.dt * self.slope.h[k],
            )
        } else {
            (self.value.g[k], self.value.h[k])
        }
    }

    /// The coefficients of degree `N`, orders `m` and `m + 1` (m + 1 ≤ N), at the wanted time.
    #[inline(always)]
    fn coefficient_pair<const N: usize>(&self, m: usize) -> (F2, F2) {
        let k = tri_index(N, m);
        let g = F2::load(&self.value.g, k);
        let h = F2::load(&self.value.h, k);
        if LINEAR {
            let dt = F2::splat(self.dt);
            (
                g + dt * F2::load(&self.slope.g, k),
                h + dt * F2::load(&self.slope.h, k),
            )
        } else {
            (g, h)
        }
    }

    /// Advances the recursions to degree `N` and adds its terms to the field. Orders are
    /// taken in pairs (m, m + 1) so that the arithmetic runs two lanes at a time.
    #[inline(always)]
    fn row<const N: usize>(&mut self) {
        let (cur, prev, prev2) = (N % 3, (N + 2) % 3, (N + 1) % 3);
        let rc = self.rc;
        let (a, b, root) = (&rc.a[N], &rc.b[N], &rc.root[N]);
        let (c, s) = (self.cos_theta, self.sin_theta);
        self.q *= self.ratio;

        let p0 = a[0] * c * self.p0[0] - b[0] * self.p0[1];
        // Vertical step for 1 ≤ m < N. A pair may reach m = N: a and b are 0 there, and the
        // sectoral step below overwrites it.
        let c2 = F2::splat(c);
        let mut m = 1;
        while m < N {
            let value = F2::load(a, m) * c2 * F2::load(&self.rows[prev], m)
                - F2::load(b, m) * F2::load(&self.rows[prev2], m);
            value.store(&mut self.rows[cur], m);
            m += 2;
        }
        self.rows[cur][N] = if N == 1 {
            1.0
        } else {
            rc.k[N] * s * self.rows[prev][N - 1]
        };

        let (mut x, mut y, mut z) = (F2::ZERO, F2::ZERO, F2::ZERO);
        let mut m = 1;
        while m < N {
            let (g, h) = self.coefficient_pair::<N>(m);
            let cos_part = g * F2::load(&self.cos_m, m) + h * F2::load(&self.sin_m, m);
            let sin_part = g * F2::load(&self.m_sin_m, m) - h * F2::load(&self.m_cos_m, m);
            let u = F2::load(&self.rows[cur], m);
            x = x + u * cos_part;
            y = y + F2::load(root, m) * F2::load(&self.rows[prev], m) * cos_part;
            z = z + u * sin_part;
            m += 2;
        }
        let (mut x, mut y, mut z) = (x.sum(), y.sum(), z.sum());
        if N % 2 == 1 {
            let (g, h) = self.coefficient::<N>(N);
            let cos_part = g * self.cos_m[N] + h * self.sin_m[N];
            let sin_part = g * self.m_sin_m[N] - h * self.m_cos_m[N];
            let u = self.rows[cur][N];
            x += u * cos_part;
            y += root[N] * self.rows[prev][N] * cos_part;
            z += u * sin_part;
        }
        let (g0, _) = self.coefficient::<N>(0);
        let dp0 = -rc.zonal[N] * s * self.rows[cur][1];
        let nf = N as f64;
        let q = self.q;
        self.field[0] += q * (nf + 1.0) * (p0 * g0 + s * x);
        self.field[1] -= q * (dp0 * g0 + nf * c * x - y);
        self.field[2] += q * z;
        self.p0 = [p0, self.p0[0]];
    }
}

/// Two f64 lanes, for arithmetic the compiler maps onto one SIMD register (SSE2 on x86-64).
/// Every operation is the plain IEEE operation per lane, so results do not depend on the
/// target.
#[derive(Clone, Copy)]
struct F2([f64; 2]);

impl F2 {
    const ZERO: Self = Self([0.0; 2]);

    #[inline(always)]
    fn splat(v: f64) -> Self {
        Self([v, v])
    }

    #[inline(always)]
    fn load(slice: &[f64], at: usize) -> Self {
        Self([slice[at], slice[at + 1]])
    }

    #[inline(always)]
    fn store(self, slice: &mut [f64], at: usize) {
        slice[at] = self.0[0];
        slice[at + 1] = self.0[1];
    }

    #[inline(always)]
    fn sum(self) -> f64 {
        self.0[0] + self.0[1]
    }
}

impl std::ops::Add for F2 {
    type Output = Self;
    #[inline(always)]
    fn add(self, o: Self) -> Self {
        Self([self.0[0] + o.0[0], self.0[1] + o.0[1]])
    }
}

impl std::ops::Sub for F2 {
    type Output = Self;
    #[inline(always)]
    fn sub(self, o: Self) -> Self {
        Self([self.0[0] - o.0[0], self.0[1] - o.0[1]])
    }
}

impl std::ops::Mul for F2 {
    type Output = Self;
    #[inline(always)]
    fn mul(self, o: Self) -> Self {
        Self([self.0[0] * o.0[0], self.0[1] * o.0[1]])
    }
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
