//! Helpers shared by the integration tests: golden data, seeded simulation of calibration data.
#![allow(dead_code)]

use std::path::PathBuf;

use magcal::calibration::{Params, Sample};
use rand::{RngExt, SeedableRng};
use rand_distr::{Distribution, StandardNormal};

/// Path of a file under `tests/data`.
pub fn data_path(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(rel)
}

/// Reads a golden CSV (`Bx_mG,By_mG,Bz_mG,Hnorm_mG`).
pub fn golden_samples(name: &str) -> Vec<Sample> {
    let text = std::fs::read_to_string(data_path(&format!("golden/{name}"))).unwrap();
    text.lines()
        .skip(1)
        .filter(|l| !l.trim().is_empty())
        .map(|l| {
            let v: Vec<f64> = l.split(',').map(|x| x.trim().parse().unwrap()).collect();
            Sample {
                measured: [v[0], v[1], v[2]],
                reference_magnitude: v[3],
            }
        })
        .collect()
}

/// The golden `expected.json`.
pub fn golden_expected() -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(data_path("golden/expected.json")).unwrap())
        .unwrap()
}

/// A JSON array of numbers as a Vec.
pub fn nums(v: &serde_json::Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

/// A seeded random generator.
pub fn rng(seed: u64) -> rand::rngs::StdRng {
    rand::rngs::StdRng::seed_from_u64(seed)
}

/// A standard normal 3-vector.
pub fn normal3(rng: &mut impl RngExt) -> [f64; 3] {
    [
        StandardNormal.sample(rng),
        StandardNormal.sample(rng),
        StandardNormal.sample(rng),
    ]
}

/// A uniformly random unit vector.
pub fn unit_vector(rng: &mut impl RngExt) -> [f64; 3] {
    loop {
        let g = normal3(rng);
        let n = (g[0] * g[0] + g[1] * g[1] + g[2] * g[2]).sqrt();
        if n > 1e-6 {
            return g.map(|x| x / n);
        }
    }
}

/// Simulates B_k = (I+D)⁻¹(h_k + b + s·g_k) for the given true field vectors h_k.
pub fn simulate(
    truth: &Params,
    fields: &[[f64; 3]],
    sigma: f64,
    rng: &mut impl RngExt,
) -> Vec<Sample> {
    let inv = magcal::calibration::linalg::invert(&truth.correction()).unwrap();
    fields
        .iter()
        .map(|h| {
            let e = normal3(rng);
            let v: [f64; 3] = std::array::from_fn(|i| h[i] + truth.b[i] + sigma * e[i]);
            let measured = magcal::calibration::linalg::mat_vec(&inv, &v);
            Sample {
                measured,
                reference_magnitude: (h[0] * h[0] + h[1] * h[1] + h[2] * h[2]).sqrt(),
            }
        })
        .collect()
}

/// Field vectors with uniform directions and magnitudes uniform in [lo, hi].
pub fn sphere_fields(n: usize, lo: f64, hi: f64, rng: &mut impl RngExt) -> Vec<[f64; 3]> {
    (0..n)
        .map(|_| {
            let u = unit_vector(rng);
            let m = lo + (hi - lo) * rng.random::<f64>();
            u.map(|x| x * m)
        })
        .collect()
}

/// Field vectors with directions uniform in a cone of half-angle `half_angle_deg` about
/// `axis` (unit) and magnitudes uniform in [lo, hi].
pub fn cone_fields(
    n: usize,
    axis: [f64; 3],
    half_angle_deg: f64,
    lo: f64,
    hi: f64,
    rng: &mut impl RngExt,
) -> Vec<[f64; 3]> {
    let cos_max = half_angle_deg.to_radians().cos();
    // An orthonormal basis around the axis.
    let helper = if axis[0].abs() < 0.9 {
        [1.0, 0.0, 0.0]
    } else {
        [0.0, 1.0, 0.0]
    };
    let e1 = normalize(cross(axis, helper));
    let e2 = cross(axis, e1);
    (0..n)
        .map(|_| {
            let cz = 1.0 - (1.0 - cos_max) * rng.random::<f64>();
            let sz = (1.0 - cz * cz).max(0.0).sqrt();
            let phi = std::f64::consts::TAU * rng.random::<f64>();
            let m = lo + (hi - lo) * rng.random::<f64>();
            std::array::from_fn(|i| {
                m * (cz * axis[i] + sz * (phi.cos() * e1[i] + phi.sin() * e2[i]))
            })
        })
        .collect()
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn normalize(v: [f64; 3]) -> [f64; 3] {
    let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    v.map(|x| x / n)
}

/// The golden truth b = [8, −12, 5] mG, D6 = [0.05, −0.03, 0.04, 0.01, −0.02, 0.015].
pub fn golden_truth() -> Params {
    Params::from_p(&[8.0, -12.0, 5.0, 0.05, -0.03, 0.04, 0.01, -0.02, 0.015])
}

/// The paper's sensor (Table 1), in nT: b = [7, 5, 9] µT, D = diag(0.8, 0.2, 0.5) with
/// D12 = 0.07, D13 = 0.08, D23 = 0.05.
pub fn paper_truth() -> Params {
    Params::from_p(&[7000.0, 5000.0, 9000.0, 0.8, 0.2, 0.5, 0.07, 0.08, 0.05])
}
