//! Statistical and behavioural acceptance tests of the calibration core: noise-free recovery,
//! Monte Carlo NEES (`docs/estimators.md#nees`), TWOSTEP's bias against `consistent`,
//! constant |R|, poor geometry, outliers, unknown and per-sample noise. All runs are seeded.

use crate::common;

use common::{cone_fields, golden_truth, paper_truth, rng, simulate, sphere_fields, unit_vector};
use magcal::calibration::linalg::{self, Mat};
use magcal::calibration::{
    self, Calibration, CalibrationError, CenteredStatus, Fit, Method, Noise, Options, Params,
    Sample,
};

fn opts(method: Method, fit: Fit) -> Options {
    Options {
        method,
        fit,
        ..Options::default()
    }
}

/// NEES (p̂ − p)ᵀ P⁻¹ (p̂ − p) over the estimated parameters.
fn nees(c: &Calibration, truth: &Params) -> f64 {
    let n = c.estimated.len();
    let p = c.parameters();
    let t = truth.to_p9();
    let cov: Mat<9> = std::array::from_fn(|i| {
        std::array::from_fn(|j| match (i < n && j < n, i == j) {
            (true, _) => c.covariance[i][j],
            (false, true) => 1.0,
            (false, false) => 0.0,
        })
    });
    let inv = linalg::invert(&cov).expect("covariance invertible");
    let e: [f64; 9] = std::array::from_fn(|i| if i < n { p[i] - t[i] } else { 0.0 });
    linalg::quad_form(&inv, &e)
}

/// Monte Carlo summary: mean NEES and, per parameter, (mean − truth)/std.
struct MonteCarlo {
    mean_nees: f64,
    bias_in_std: Vec<f64>,
    std: Vec<f64>,
    mean_predicted_sigma: Vec<f64>,
}

fn monte_carlo(runs: &[Calibration], truth: &Params) -> MonteCarlo {
    let n = runs[0].estimated.len();
    let count = runs.len() as f64;
    let t = truth.to_p9();
    let mean: Vec<f64> = (0..n)
        .map(|i| runs.iter().map(|c| c.parameters()[i]).sum::<f64>() / count)
        .collect();
    let std: Vec<f64> = (0..n)
        .map(|i| {
            (runs
                .iter()
                .map(|c| (c.parameters()[i] - mean[i]).powi(2))
                .sum::<f64>()
                / (count - 1.0))
                .sqrt()
        })
        .collect();
    MonteCarlo {
        mean_nees: runs.iter().map(|c| nees(c, truth)).sum::<f64>() / count,
        bias_in_std: (0..n).map(|i| (mean[i] - t[i]) / std[i]).collect(),
        mean_predicted_sigma: (0..n)
            .map(|i| runs.iter().map(|c| c.sigma()[i]).sum::<f64>() / count)
            .collect(),
        std,
    }
}

fn worst_bias(mc: &MonteCarlo) -> f64 {
    mc.bias_in_std.iter().fold(0.0_f64, |m, b| m.max(b.abs()))
}

#[test]
fn noise_free_data_are_recovered_exactly() {
    let mut rng = rng(1);
    let truth = golden_truth();
    let fields = sphere_fields(500, 200.0, 500.0, &mut rng);
    let exact = simulate(&truth, &fields, 0.0, &mut rng);
    let bias_truth = Params {
        b: truth.b,
        d: [[0.0; 3]; 3],
    };
    let bias_only = simulate(&bias_truth, &fields, 0.0, &mut rng);
    let diag_truth = Params::from_p(&[8.0, -12.0, 5.0, 0.05, -0.03, 0.04]);
    let diag_only = simulate(&diag_truth, &fields, 0.0, &mut rng);
    let cases: [(&[Sample], Fit, &Params); 3] = [
        (&exact, Fit::Symmetric, &truth),
        (&bias_only, Fit::Bias, &bias_truth),
        (&diag_only, Fit::Diagonal, &diag_truth),
    ];
    for (samples, fit, t) in cases {
        for method in [Method::Centered, Method::TwoStep, Method::Consistent] {
            for noise in [Noise::Isotropic { sigma: 1e-3 }, Noise::Unknown] {
                let c = calibration::calibrate(samples, noise, &opts(method, fit)).unwrap();
                for (i, (got, want)) in c
                    .parameters()
                    .iter()
                    .zip(t.to_p9())
                    .enumerate()
                    .take(fit.parameter_count())
                {
                    let rel = (got - want).abs() / want.abs();
                    assert!(
                        rel < 1e-9,
                        "{method} {fit} {noise:?} parameter {i}: {got} vs {want} (rel {rel:.2e})"
                    );
                }
                assert_eq!(c.samples.rejected, 0);
            }
        }
    }
}

#[test]
fn golden_truth_full_sphere_nees() {
    // `docs/estimators.md#nees`: mean NEES over 200 runs in [8.1, 9.9] for TWOSTEP (F at the estimate) and for the
    // centered estimator with F̃.
    let truth = golden_truth();
    let mut rng = rng(2024);
    let (mut twostep, mut centered) = (Vec::new(), Vec::new());
    for _ in 0..200 {
        let samples = simulate(
            &truth,
            &sphere_fields(2000, 200.0, 500.0, &mut rng),
            0.5,
            &mut rng,
        );
        let noise = Noise::Isotropic { sigma: 0.5 };
        twostep.push(
            calibration::calibrate(&samples, noise, &opts(Method::TwoStep, Fit::Symmetric))
                .unwrap(),
        );
        centered.push(
            calibration::calibrate(&samples, noise, &opts(Method::Centered, Fit::Symmetric))
                .unwrap(),
        );
    }
    let ts = monte_carlo(&twostep, &truth);
    let ce = monte_carlo(&centered, &truth);
    assert!(
        (8.1..=9.9).contains(&ts.mean_nees),
        "TWOSTEP mean NEES {}",
        ts.mean_nees
    );
    assert!(
        (8.1..=9.9).contains(&ce.mean_nees),
        "centered mean NEES {}",
        ce.mean_nees
    );
    // Centering loses the centre information: its scale-factor sigmas are larger (`docs/estimators.md#centering-loss`).
    for i in 3..6 {
        assert!(ce.mean_predicted_sigma[i] > 1.1 * ts.mean_predicted_sigma[i]);
    }
    let rejected: usize = twostep.iter().map(|c| c.samples.rejected).sum();
    assert!(
        rejected <= 3,
        "{rejected} clean samples rejected in 400000 (Gaussian rate at 5 sigma: 0.2)"
    );
}

/// Generates the field vectors of one Monte Carlo run.
type FieldGenerator = Box<dyn Fn(&mut rand::rngs::StdRng) -> Vec<[f64; 3]>>;

/// The paper's sensor, `docs/estimators.md#nees`: the full-sphere and the 40° cone cases.
fn paper_cases() -> Vec<(&'static str, FieldGenerator)> {
    vec![
        (
            "full sphere, |R| = 48000 nT, N = 30000",
            Box::new(|r| sphere_fields(30_000, 48_000.0, 48_000.0, r)),
        ),
        (
            "40 degree cone, |R| in [20000, 50000] nT, N = 10000",
            Box::new(|r| {
                let axis = unit_vector(r);
                cone_fields(10_000, axis, 40.0, 20_000.0, 50_000.0, r)
            }),
        ),
    ]
}

#[test]
fn consistent_removes_the_twostep_bias_on_the_paper_sensor() {
    let truth = paper_truth();
    for (seed, (label, fields)) in paper_cases().into_iter().enumerate() {
        let mut rng = rng(77 + seed as u64);
        let (mut ts, mut cs) = (Vec::new(), Vec::new());
        for _ in 0..100 {
            let samples = simulate(&truth, &fields(&mut rng), 300.0, &mut rng);
            let noise = Noise::Isotropic { sigma: 300.0 };
            let run = ts.len();
            let fail = |e| panic!("{label}, run {run}: {e}");
            ts.push(
                calibration::calibrate(&samples, noise, &opts(Method::TwoStep, Fit::Symmetric))
                    .unwrap_or_else(fail),
            );
            cs.push(
                calibration::calibrate(&samples, noise, &opts(Method::Consistent, Fit::Symmetric))
                    .unwrap_or_else(fail),
            );
        }
        let (ts, cs) = (monte_carlo(&ts, &truth), monte_carlo(&cs, &truth));
        assert!(
            (7.7..=10.3).contains(&cs.mean_nees),
            "{label}: consistent mean NEES {}",
            cs.mean_nees
        );
        assert!(
            worst_bias(&cs) <= 0.4,
            "{label}: consistent bias {:?}",
            cs.bias_in_std
        );
        // TWOSTEP on the same data fails both criteria: that is the point of the method.
        assert!(
            ts.mean_nees > 10.3,
            "{label}: TWOSTEP mean NEES {}",
            ts.mean_nees
        );
        assert!(
            worst_bias(&ts) > 0.4,
            "{label}: TWOSTEP bias {:?}",
            ts.bias_in_std
        );
        // The predicted sigma of consistent matches the Monte Carlo scatter.
        for i in 0..9 {
            let ratio = cs.mean_predicted_sigma[i] / cs.std[i];
            assert!(
                (0.8..1.25).contains(&ratio),
                "{label}: parameter {i} predicted/observed sigma {ratio}"
            );
        }
    }
}

#[test]
fn constant_magnitude_twostep_converges_and_centered_is_degenerate() {
    let truth = golden_truth();
    let mut rng = rng(9);
    let samples = simulate(
        &truth,
        &sphere_fields(2000, 450.0, 450.0, &mut rng),
        0.5,
        &mut rng,
    );
    let noise = Noise::Isotropic { sigma: 0.5 };
    for method in [Method::TwoStep, Method::Consistent] {
        let c = calibration::calibrate(&samples, noise, &opts(method, Fit::Symmetric)).unwrap();
        assert_eq!(c.centered_step, CenteredStatus::Degenerate);
        assert!(c.warnings.iter().any(|w| w.code() == "centered_degenerate"));
        assert!(
            nees(&c, &truth) < 30.0,
            "{method}: NEES {}",
            nees(&c, &truth)
        );
    }
    let centered = calibration::calibrate(&samples, noise, &opts(Method::Centered, Fit::Symmetric));
    assert!(
        matches!(centered, Err(CalibrationError::Degenerate { .. })),
        "{centered:?}"
    );
}

#[test]
fn narrow_cone_with_constant_magnitude_is_never_a_confident_answer() {
    let truth = golden_truth();
    for seed in 0..5 {
        let mut rng = rng(300 + seed);
        let axis = unit_vector(&mut rng);
        let samples = simulate(
            &truth,
            &cone_fields(2000, axis, 20.0, 450.0, 450.0, &mut rng),
            0.5,
            &mut rng,
        );
        for method in [Method::TwoStep, Method::Consistent] {
            match calibration::calibrate(
                &samples,
                Noise::Isotropic { sigma: 0.5 },
                &opts(method, Fit::Symmetric),
            ) {
                Err(_) => {}
                Ok(c) => {
                    let codes: Vec<&str> = c.warnings.iter().map(|w| w.code()).collect();
                    assert!(
                        codes.contains(&"narrow_coverage"),
                        "seed {seed} {method}: {codes:?}"
                    );
                    assert!(c.direction_spread_deg < 25.0);
                }
            }
        }
    }
}

/// 2000 samples with 1 % (every 100th, from index 7) corrupted by ±5000σ spikes on one axis.
fn spiked(truth: &Params, lo: f64, hi: f64, sigma: f64, seed: u64) -> (Vec<Sample>, Vec<usize>) {
    let mut rng = rng(seed);
    let mut samples = simulate(
        truth,
        &sphere_fields(2000, lo, hi, &mut rng),
        sigma,
        &mut rng,
    );
    let spiked: Vec<usize> = (0..20).map(|i| i * 100 + 7).collect();
    for (n, &k) in spiked.iter().enumerate() {
        let sign = if n % 2 == 0 { 1.0 } else { -1.0 };
        samples[k].measured[n % 3] += sign * 5000.0 * sigma;
    }
    (samples, spiked)
}

fn assert_spikes_rejected(
    label: &str,
    samples: &[Sample],
    spiked: &[usize],
    truth: &Params,
    sigma: f64,
) {
    for method in [Method::TwoStep, Method::Consistent] {
        let c = calibration::calibrate(
            samples,
            Noise::Isotropic { sigma },
            &opts(method, Fit::Symmetric),
        )
        .unwrap();
        assert!(
            spiked.iter().all(|k| c.rejected_indices.contains(k)),
            "{label} {method}: {:?}",
            c.rejected_indices
        );
        assert!(
            c.samples.rejected <= spiked.len() + 2,
            "{label} {method}: {} rejected",
            c.samples.rejected
        );
        for (i, (got, want)) in c.parameters().iter().zip(truth.to_p9()).enumerate() {
            assert!(
                (got - want).abs() < c.sigma3[i],
                "{label} {method} parameter {i}: {got} vs {want} ± {}",
                c.sigma3[i]
            );
        }
        assert!(c.chi_square.unwrap().consistent, "{label} {method}");
    }
}

#[test]
fn spikes_are_rejected_and_fail_the_fit_without_robust_mode() {
    // A LEO-like sensor: |R| 20 to 50 µT, 2 nT noise; the spikes are 10 µT telemetry glitches.
    let truth = paper_truth();
    let (samples, spiked_idx) = spiked(&truth, 20_000.0, 50_000.0, 2.0, 5000);
    assert_spikes_rejected("LEO", &samples, &spiked_idx, &truth, 2.0);
    for method in [Method::TwoStep, Method::Consistent] {
        let plain = Options {
            robust: None,
            ..opts(method, Fit::Symmetric)
        };
        let c = calibration::calibrate(&samples, Noise::Isotropic { sigma: 2.0 }, &plain).unwrap();
        let chi = c.chi_square.unwrap();
        assert!(
            !chi.consistent && chi.value > 100.0 * chi.expected_high,
            "{method}: {chi:?}"
        );
        assert!(
            c.warnings.iter().any(|w| w.code() == "poor_fit"),
            "{method}: {:?}",
            c.warnings
        );
        assert_eq!(c.samples.rejected, 0);
    }
    // The golden truth in mG: here 5000σ is five times the field itself. Robust mode still
    // recovers the truth; without it no admissible calibration fits the data at all.
    let golden = golden_truth();
    let (samples, spiked_idx) = spiked(&golden, 200.0, 500.0, 0.5, 5001);
    assert_spikes_rejected("golden", &samples, &spiked_idx, &golden, 0.5);
    for method in [Method::TwoStep, Method::Consistent] {
        let plain = Options {
            robust: None,
            ..opts(method, Fit::Symmetric)
        };
        match calibration::calibrate(&samples, Noise::Isotropic { sigma: 0.5 }, &plain) {
            Err(e) => assert!(
                matches!(
                    e,
                    CalibrationError::NotConverged { .. }
                        | CalibrationError::NotPositiveDefinite { .. }
                        | CalibrationError::NotPhysical { .. }
                ),
                "{e}"
            ),
            // The damped iteration reaches the best fit of the spiked data: a bad one.
            Ok(c) => assert!(!c.chi_square.unwrap().consistent),
        }
    }
}

#[test]
fn unknown_noise_is_estimated_and_scales_the_covariance() {
    let truth = golden_truth();
    let mut rng = rng(11);
    let samples = simulate(
        &truth,
        &sphere_fields(4000, 200.0, 500.0, &mut rng),
        0.5,
        &mut rng,
    );
    let known = calibration::calibrate(
        &samples,
        Noise::Isotropic { sigma: 0.5 },
        &Options::default(),
    )
    .unwrap();
    let unknown = calibration::calibrate(&samples, Noise::Unknown, &Options::default()).unwrap();
    let s = unknown.noise.sigma.unwrap();
    assert!(
        unknown.noise.estimated && (s / 0.5 - 1.0).abs() < 0.05,
        "estimated sigma {s}"
    );
    assert!(unknown.chi_square.is_none());
    for i in 0..9 {
        let ratio = unknown.sigma()[i] / known.sigma()[i];
        assert!(
            (ratio / (s / 0.5) - 1.0).abs() < 0.01,
            "parameter {i}: sigma ratio {ratio}"
        );
        assert!((unknown.parameters()[i] - known.parameters()[i]).abs() < 0.05 * known.sigma()[i]);
    }
}

#[test]
fn per_sample_covariance_gives_consistent_estimates() {
    // Anisotropic noise Σ = diag(0.3², 0.5², 0.9²) mG², given per sample.
    let truth = golden_truth();
    let sd = [0.3, 0.5, 0.9];
    let cov = [
        [sd[0] * sd[0], 0.0, 0.0],
        [0.0, sd[1] * sd[1], 0.0],
        [0.0, 0.0, sd[2] * sd[2]],
    ];
    let inv = linalg::invert(&truth.correction()).unwrap();
    let mut rng = rng(12);
    let (mut ts, mut cs) = (Vec::new(), Vec::new());
    for _ in 0..100 {
        let fields = sphere_fields(2000, 200.0, 500.0, &mut rng);
        let samples: Vec<Sample> = fields
            .iter()
            .map(|h| {
                let e = common::normal3(&mut rng);
                let v: [f64; 3] = std::array::from_fn(|i| h[i] + truth.b[i] + sd[i] * e[i]);
                Sample {
                    measured: linalg::mat_vec(&inv, &v),
                    reference_magnitude: linalg::norm3(h),
                }
            })
            .collect();
        let covs = vec![cov; samples.len()];
        ts.push(
            calibration::calibrate(
                &samples,
                Noise::PerSample(&covs),
                &opts(Method::TwoStep, Fit::Symmetric),
            )
            .unwrap(),
        );
        cs.push(
            calibration::calibrate(
                &samples,
                Noise::PerSample(&covs),
                &opts(Method::Consistent, Fit::Symmetric),
            )
            .unwrap(),
        );
    }
    for (label, runs) in [("twostep", ts), ("consistent", cs)] {
        let mc = monte_carlo(&runs, &truth);
        assert!(
            (7.7..=10.3).contains(&mc.mean_nees),
            "{label}: mean NEES {}",
            mc.mean_nees
        );
        assert!(worst_bias(&mc) < 0.4, "{label}: {:?}", mc.bias_in_std);
        assert!(runs[0].noise.sigma.is_none());
    }
}

#[test]
fn unusable_inputs_are_errors() {
    let truth = golden_truth();
    let mut rng = rng(13);
    let samples = simulate(
        &truth,
        &sphere_fields(8, 200.0, 500.0, &mut rng),
        0.5,
        &mut rng,
    );
    let noise = Noise::Isotropic { sigma: 0.5 };
    assert!(matches!(
        calibration::calibrate(&samples, noise, &Options::default()),
        Err(CalibrationError::TooFewSamples {
            samples: 8,
            parameters: 9
        })
    ));
    let same = vec![samples[0]; 100];
    assert!(calibration::calibrate(&same, noise, &Options::default()).is_err());
    let mut bad = simulate(
        &truth,
        &sphere_fields(100, 200.0, 500.0, &mut rng),
        0.5,
        &mut rng,
    );
    bad[42].measured[1] = f64::NAN;
    assert!(matches!(
        calibration::calibrate(&bad, noise, &Options::default()),
        Err(CalibrationError::InvalidSample { index: 42, .. })
    ));
    bad[42].measured[1] = 1.0;
    bad[7].reference_magnitude = 0.0;
    assert!(matches!(
        calibration::calibrate(&bad, noise, &Options::default()),
        Err(CalibrationError::InvalidSample { index: 7, .. })
    ));
    assert!(matches!(
        calibration::calibrate(
            &bad[8..],
            Noise::Isotropic { sigma: -1.0 },
            &Options::default()
        ),
        Err(CalibrationError::InvalidNoise(_))
    ));
}

#[test]
fn few_samples_and_insignificant_parameters_are_warned() {
    let truth = Params::from_p(&[8.0, -12.0, 5.0, 0.05, -0.03, 0.04, 0.0001, -0.02, 0.015]);
    let mut rng = rng(14);
    let samples = simulate(
        &truth,
        &sphere_fields(60, 200.0, 500.0, &mut rng),
        0.5,
        &mut rng,
    );
    let c = calibration::calibrate(
        &samples,
        Noise::Isotropic { sigma: 0.5 },
        &Options::default(),
    )
    .unwrap();
    let codes: Vec<&str> = c.warnings.iter().map(|w| w.code()).collect();
    assert!(codes.contains(&"few_samples"), "{codes:?}");
    assert!(
        c.warnings.iter().any(|w| w.to_string().starts_with("D12 ")),
        "{:?}",
        c.warnings
    );
}
