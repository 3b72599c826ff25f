//! The attitude-aided vector fit on synthetic data: noise-free recovery of every parameter, a
//! 100-run Monte Carlo of its covariance, and the scalar check against a wrong attitude.
//!
//! The data: a tilted dipole field along a circular 51.6° orbit (inertial frame), a body that
//! turns slowly about two axes (so the field sweeps all body directions), a sensor with bias,
//! symmetric D, a 1° misalignment about an oblique axis, two magnetorquer currents coupling
//! into it, and (where asked) a 0.2 s error of its time tags.

// Index loops read like the formulas.
#![allow(clippy::needless_range_loop)]

use magcal_core::calibration::flight::{AuxTerm, Channel};
use magcal_core::calibration::vector::reference_rate;
use magcal_core::calibration::vector::rotation;
use magcal_core::calibration::{
    Noise, Options, VectorData, VectorOptions, VectorSample, WarningCode, calibrate_vector,
};

/// A deterministic Gaussian source (SplitMix64 and Box–Muller).
struct Gauss(u64);

impl Gauss {
    fn uniform(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        ((z >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }
    fn next(&mut self) -> f64 {
        let (a, b) = (self.uniform(), self.uniform());
        (-2.0 * a.ln()).sqrt() * (std::f64::consts::TAU * b).cos()
    }
}

type V3 = [f64; 3];
type M3 = [[f64; 3]; 3];

fn mat_vec(m: &M3, v: &V3) -> V3 {
    std::array::from_fn(|i| (0..3).map(|j| m[i][j] * v[j]).sum())
}

fn transpose(m: &M3) -> M3 {
    std::array::from_fn(|i| std::array::from_fn(|j| m[j][i]))
}

fn invert(m: &M3) -> M3 {
    let det = rotation::determinant(m);
    let c = |i: usize, j: usize| {
        let (r0, r1) = ((i + 1) % 3, (i + 2) % 3);
        let (c0, c1) = ((j + 1) % 3, (j + 2) % 3);
        m[r0][c0] * m[r1][c1] - m[r0][c1] * m[r1][c0]
    };
    std::array::from_fn(|i| std::array::from_fn(|j| c(j, i) / det))
}

/// The true sensor.
#[derive(Clone)]
struct Truth {
    b: V3,
    d: M3,
    theta: V3,
    c: [V3; 2],
    dt: f64,
}

fn truth() -> Truth {
    let axis = [0.3, -0.5, 0.8];
    let norm = (axis.iter().map(|v| v * v).sum::<f64>()).sqrt();
    let angle = 1.0_f64.to_radians();
    Truth {
        b: [120.0, -80.0, 45.0],
        d: [
            [0.012, 0.003, -0.002],
            [0.003, -0.008, 0.004],
            [-0.002, 0.004, 0.006],
        ],
        theta: axis.map(|v| v / norm * angle),
        c: [[0.8, -0.3, 0.5], [-0.2, 0.6, 0.4]],
        dt: 0.2,
    }
}

/// Body-frame reference of sample k (nT), the inertial field rotated by the attitude; the
/// attitude optionally off by a fixed rotation of its inertial frame.
fn reference(t: f64, attitude_error: Option<&M3>) -> V3 {
    let r_e = 6371.2;
    let radius: f64 = 6778.0;
    let n = (398_600.441_8_f64 / radius.powi(3)).sqrt();
    let (inc, u) = (51.6_f64.to_radians(), n * t);
    let r_hat = [u.cos(), u.sin() * inc.cos(), u.sin() * inc.sin()];
    let m_hat = rotation::exp(&[0.17, 0.05, 0.0]);
    let m: V3 = mat_vec(&m_hat, &[0.0, 0.0, -1.0]);
    let dot: f64 = (0..3).map(|i| m[i] * r_hat[i]).sum();
    let b0 = 30_000.0 * (r_e / radius).powi(3) * 2.2;
    let field: V3 = std::array::from_fn(|i| b0 * (3.0 * dot * r_hat[i] - m[i]));
    let field = match attitude_error {
        Some(err) => mat_vec(err, &field),
        None => field,
    };
    let attitude = rotation::exp(&[0.0011 * t + 0.2, 0.3 * (0.0007 * t).sin(), 0.0004 * t]);
    mat_vec(&attitude, &field)
}

struct Case {
    data: VectorData,
    options: VectorOptions,
}

/// `n` samples every `step_s` s; sensor noise σ (nT, 0: none), the time shift modelled or not.
fn case(truth: &Truth, n: usize, step_s: f64, sigma: f64, seed: u64, err: Option<&M3>) -> Case {
    let mut gauss = Gauss(seed);
    let time_s: Vec<f64> = (0..n).map(|k| k as f64 * step_s).collect();
    let r: Vec<V3> = time_s.iter().map(|&t| reference(t, None)).collect();
    // What the fit is given: the reference through the (possibly wrong) attitude.
    let given: Vec<V3> = time_s.iter().map(|&t| reference(t, err)).collect();
    let rate = reference_rate(&r, &time_s);
    let currents: [Vec<f64>; 2] = [
        time_s
            .iter()
            .map(|t| 120.0 * (0.013 * t).sin().signum() * (0.5 + 0.5 * (0.0021 * t).cos()))
            .collect(),
        time_s
            .iter()
            .map(|t| 90.0 * (0.0093 * t + 1.0).cos())
            .collect(),
    ];
    let q = rotation::exp(&truth.theta);
    let g = invert(&std::array::from_fn(|i| {
        std::array::from_fn(|j| truth.d[i][j] + if i == j { 1.0 } else { 0.0 })
    }));
    let samples = (0..n)
        .map(|k| {
            // The sample tagged t_k sees the field at t_k + δt (to first order, as fitted).
            let rp: V3 = std::array::from_fn(|i| r[k][i] + truth.dt * rate[k][i]);
            let h = mat_vec(&transpose(&q), &rp);
            let raw: V3 = std::array::from_fn(|i| {
                h[i] + sigma * gauss.next()
                    + truth.b[i]
                    + truth.c[0][i] * currents[0][k]
                    + truth.c[1][i] * currents[1][k]
            });
            VectorSample {
                measured: mat_vec(&g, &raw),
                reference_body: given[k],
            }
        })
        .collect();
    let channels = vec![
        Channel {
            name: "mtq_x_ma".into(),
            values: currents[0].clone(),
        },
        Channel {
            name: "mtq_y_ma".into(),
            values: currents[1].clone(),
        },
    ];
    Case {
        data: VectorData {
            samples,
            time_s,
            channels,
        },
        options: VectorOptions {
            aux: vec![
                AuxTerm {
                    name: "mtq_x_ma".into(),
                    reference: 0.0,
                },
                AuxTerm {
                    name: "mtq_y_ma".into(),
                    reference: 0.0,
                },
            ],
            time_shift: truth.dt != 0.0,
        },
    }
}

fn relative(a: &[f64], b: &[f64]) -> f64 {
    let diff: f64 = a
        .iter()
        .zip(b)
        .map(|(x, y)| (x - y).powi(2))
        .sum::<f64>()
        .sqrt();
    let norm: f64 = b.iter().map(|y| y * y).sum::<f64>().sqrt();
    diff / norm
}

#[test]
fn noise_free_data_give_every_parameter_to_1e_8() {
    let t = truth();
    let c = case(&t, 4000, 2.0, 0.0, 1, None);
    let result = calibrate_vector(
        &c.data,
        Noise::Isotropic { sigma: 1e-2 },
        &Options::default(),
        &c.options,
    )
    .unwrap();
    assert!(result.calibration.converged);
    let d = result.calibration.d;
    let flat = |m: &M3| m.iter().flatten().copied().collect::<Vec<f64>>();
    let theta = result.misalignment.rotation_vector_deg.map(f64::to_radians);
    let dt = result.time_shift_s.unwrap();
    let checks = [
        ("b", relative(&result.calibration.bias, &t.b)),
        ("D", relative(&flat(&d), &flat(&t.d))),
        ("theta", relative(&theta, &t.theta)),
        ("c1", relative(&result.aux[0].bias_nt_per_unit, &t.c[0])),
        ("c2", relative(&result.aux[1].bias_nt_per_unit, &t.c[1])),
        ("dt", ((dt - t.dt) / t.dt).abs()),
    ];
    for (name, err) in checks {
        assert!(err < 1e-8, "{name}: relative error {err:e}");
    }
    // C = Q (I + D).
    let q = rotation::exp(&t.theta);
    for i in 0..3 {
        for j in 0..3 {
            let expected: f64 = (0..3)
                .map(|k| q[i][k] * (t.d[k][j] + if k == j { 1.0 } else { 0.0 }))
                .sum();
            assert!((result.calibration.correction[i][j] - expected).abs() < 1e-9);
        }
    }
    assert!((result.misalignment.angle_deg - 1.0).abs() < 1e-8);
    assert!(result.residual_rms_nt.iter().all(|r| *r < 1e-6));
}

/// A fixed 0.5° rotation of the attitude's inertial frame: not a body-frame misalignment, so
/// Q cannot absorb it.
fn attitude_error() -> M3 {
    rotation::exp(&[0.0, 0.5_f64.to_radians(), 0.0])
}

#[test]
fn monte_carlo_covariance_is_honest_and_a_wrong_attitude_is_flagged() {
    let mut t = truth();
    t.dt = 0.0;
    let runs = 100;
    let sigma = 5.0;
    let (mut nees_sum, mut quiet, mut flagged) = (0.0, 0, 0);
    let mut errors: Vec<Vec<f64>> = Vec::new();
    let options = Options::default();
    for run in 0..runs {
        let c = case(&t, 3000, 2.0, sigma, 1000 + run, None);
        let r =
            calibrate_vector(&c.data, Noise::Isotropic { sigma }, &options, &c.options).unwrap();
        let p = r.parameters_full();
        let mut truth12 = vec![
            t.b[0], t.b[1], t.b[2], t.d[0][0], t.d[1][1], t.d[2][2], t.d[0][1], t.d[0][2],
            t.d[1][2],
        ];
        truth12.extend(t.theta);
        let e: Vec<f64> = (0..12).map(|i| p[i] - truth12[i]).collect();
        // NEES with the reported covariance's 12×12 block, by Cholesky.
        let cov: Vec<Vec<f64>> = (0..12)
            .map(|i| (0..12).map(|j| r.covariance_full[i][j]).collect())
            .collect();
        nees_sum += quad_inverse(&cov, &e);
        errors.push((0..12).map(|i| e[i] / cov[i][i].sqrt()).collect());
        let check = r.scalar_check.as_ref().unwrap();
        if check.max_abs_z <= 4.0
            && !r
                .calibration
                .warnings
                .iter()
                .any(|w| w.code == WarningCode::VectorScalarDisagree)
        {
            quiet += 1;
        }
        let bad = case(&t, 3000, 2.0, sigma, 5000 + run, Some(&attitude_error()));
        let rb = calibrate_vector(
            &bad.data,
            Noise::Isotropic { sigma },
            &options,
            &bad.options,
        )
        .unwrap();
        if rb
            .calibration
            .warnings
            .iter()
            .any(|w| w.code == WarningCode::VectorScalarDisagree || w.code == WarningCode::PoorFit)
        {
            flagged += 1;
        }
    }
    let nees = nees_sum / runs as f64;
    eprintln!(
        "mean NEES {nees:.2}, scalar check quiet {quiet}/{runs}, wrong attitude flagged {flagged}/{runs}"
    );
    assert!((10.0..=14.1).contains(&nees), "mean NEES {nees}");
    for i in 0..12 {
        let mean = errors.iter().map(|e| e[i]).sum::<f64>() / runs as f64;
        assert!(mean.abs() <= 0.4, "parameter {i}: mean error {mean} sigma");
    }
    assert!(quiet >= 95, "scalar check quiet in {quiet} of {runs}");
    assert!(
        flagged >= 95,
        "wrong attitude flagged in {flagged} of {runs}"
    );
}

/// eᵀ P⁻¹ e by Cholesky of P.
fn quad_inverse(p: &[Vec<f64>], e: &[f64]) -> f64 {
    let n = e.len();
    let mut l = vec![vec![0.0; n]; n];
    for i in 0..n {
        for j in 0..=i {
            let s: f64 = p[i][j] - (0..j).map(|k| l[i][k] * l[j][k]).sum::<f64>();
            l[i][j] = if i == j { s.sqrt() } else { s / l[j][j] };
        }
    }
    let mut y = vec![0.0; n];
    for i in 0..n {
        y[i] = (e[i] - (0..i).map(|k| l[i][k] * y[k]).sum::<f64>()) / l[i][i];
    }
    y.iter().map(|v| v * v).sum()
}
