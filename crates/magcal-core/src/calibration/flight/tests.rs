//! Jacobians by finite differences, noise-free recovery and bad input of the flight model.

use super::model::{Prepared, residual_and_jacobian};
use super::*;
use crate::calibration::{Noise, Options, Params, Sample, linalg};

fn unit(v: [f64; 3]) -> [f64; 3] {
    let n = linalg::norm3(&v);
    v.map(|x| x / n)
}

/// Exact data of the extended model (|h_k| = |R_k| + R̂_k·e_k, no noise).
fn exact_data(n: usize, truth: &[f64], model: &ModelOptions) -> FlightData {
    let base = Params::from_p::<9>(&std::array::from_fn(|i| truth[i]));
    let z = unit([0.05, -0.16, 0.98]);
    let mut data = FlightData {
        dipole_axis: Some(z),
        ..FlightData::default()
    };
    let mut temp = Vec::new();
    let mut current = Vec::new();
    let mut dirs = Vec::new();
    let mut index = Vec::new();
    for k in 0..n {
        let t = k as f64;
        let h_dir = unit([
            (0.37 * t).sin(),
            (0.23 * t + 1.0).cos(),
            (0.11 * t).sin() + 0.3,
        ]);
        let rhat = unit([(0.05 * t).cos(), (0.05 * t).sin(), (0.013 * t).sin()]);
        let r = 30_000.0 + 12_000.0 * (0.031 * t).sin();
        let x = 20.0 + 10.0 * (0.017 * t).sin();
        let y = 0.5 * (0.007 * t + 0.4).cos();
        let idx = -20.0 + 10.0 * (0.002 * t).cos();
        temp.push(x);
        current.push(y);
        dirs.push(rhat);
        index.push(idx);
        // Unpack the extras in option order.
        let mut at = 9;
        let mut bias = base.b;
        let mut d = base.d;
        let channel = |name: &str| if name == "temp_c" { x } else { y };
        for a in &model.aux {
            for i in 0..3 {
                bias[i] += truth[at + i] * (channel(&a.name) - a.reference);
            }
            at += 3;
        }
        for s in &model.aux_scale {
            let reference = model
                .aux
                .iter()
                .find(|a| &a.name == s)
                .map_or(0.0, |a| a.reference);
            for i in 0..3 {
                d[i][i] += truth[at + i] * (channel(s) - reference);
            }
            at += 3;
        }
        let ext = match model.external {
            ExternalModel::None => 0.0,
            ExternalModel::Constant => {
                linalg::dot(&rhat, &[truth[at], truth[at + 1], truth[at + 2]])
            }
            ExternalModel::Index => truth[at] * idx * linalg::dot(&rhat, &z),
        };
        let h = h_dir.map(|v| v * (r + ext));
        let corr = Params { b: bias, d }.correction();
        let inv = linalg::invert(&corr).unwrap();
        let v: [f64; 3] = std::array::from_fn(|i| h[i] + bias[i]);
        data.samples.push(Sample {
            measured: linalg::mat_vec(&inv, &v),
            reference_magnitude: r,
        });
    }
    data.channels = vec![
        Channel {
            name: "temp_c".into(),
            values: temp,
        },
        Channel {
            name: "coil_a".into(),
            values: current,
        },
    ];
    data.reference_direction = Some(dirs);
    data.index_nt = Some(index);
    data
}

fn model(external: ExternalModel) -> ModelOptions {
    ModelOptions {
        aux: vec![
            AuxTerm {
                name: "temp_c".into(),
                reference: 20.0,
            },
            AuxTerm {
                name: "coil_a".into(),
                reference: 0.0,
            },
        ],
        aux_scale: vec!["temp_c".into()],
        external,
        ..ModelOptions::default()
    }
}

fn truth(external: ExternalModel) -> Vec<f64> {
    let mut t = vec![800.0, -1200.0, 500.0, 0.05, -0.03, 0.04, 0.01, -0.02, 0.015];
    t.extend([6.0, -4.0, 8.0, 40.0, 25.0, -30.0, 2e-4, -1e-4, 3e-4]);
    match external {
        ExternalModel::None => {}
        ExternalModel::Constant => t.extend([12.0, -7.0, 20.0]),
        ExternalModel::Index => t.push(0.9),
    }
    t
}

fn prepared(external: ExternalModel) -> (Prepared, Vec<f64>) {
    let m = model(external);
    let t = truth(external);
    let data = exact_data(200, &t, &m);
    let (prep, _, _) =
        super::prepare::prepare(&data, &m, crate::calibration::Fit::Symmetric).unwrap();
    let theta: Vec<f64> = t
        .iter()
        .enumerate()
        .map(|(i, v)| v / prep.unit(i) * 1.03 + 1e-3)
        .collect();
    (prep, theta)
}

#[test]
fn jacobian_matches_finite_differences() {
    for external in [
        ExternalModel::None,
        ExternalModel::Constant,
        ExternalModel::Index,
    ] {
        let (prep, theta) = prepared(external);
        for k in [0usize, 17, 123] {
            let (_, j) = residual_and_jacobian(&prep, &theta, k).unwrap();
            for i in 0..theta.len() {
                let h = 1e-6 * theta[i].abs().max(1e-3);
                let mut plus = theta.clone();
                plus[i] += h;
                let mut minus = theta.clone();
                minus[i] -= h;
                let fp = residual_and_jacobian(&prep, &plus, k).unwrap().0;
                let fm = residual_and_jacobian(&prep, &minus, k).unwrap().0;
                let fd = (fp - fm) / (2.0 * h);
                assert!(
                    (fd - j[i]).abs() <= 1e-5 * j[i].abs().max(1e-2),
                    "{external:?} sample {k} parameter {i}: J {} vs finite difference {fd}",
                    j[i]
                );
            }
        }
    }
}

#[test]
fn noise_free_data_recover_every_parameter() {
    for external in [ExternalModel::Constant, ExternalModel::Index] {
        let m = model(external);
        let t = truth(external);
        let data = exact_data(3000, &t, &m);
        let options = Options {
            robust: None,
            ..Options::default()
        };
        let c = calibrate_flight(&data, Noise::Isotropic { sigma: 1e-3 }, &options, &m).unwrap();
        let got = c.parameters_full();
        assert_eq!(got.len(), t.len());
        for (i, (g, w)) in got.iter().zip(&t).enumerate() {
            assert!(
                (g - w).abs() <= 1e-8 * w.abs(),
                "{external:?} {}: {g} vs {w}",
                c.parameter_names[i]
            );
        }
        assert_eq!(c.aux[0].name, "temp_c");
        assert_eq!(c.parameter_names.len(), c.covariance_full.len());
    }
}

#[test]
fn a_large_problem_starts_on_a_subsample_and_recovers_every_parameter() {
    // 150,000 samples: a 1-in-3 subsample for the start, and five chunks in every pass.
    let external = ExternalModel::Index;
    let m = model(external);
    let t = truth(external);
    let data = exact_data(150_000, &t, &m);
    let options = Options {
        robust: None,
        ..Options::default()
    };
    let c = calibrate_flight(&data, Noise::Isotropic { sigma: 1e-3 }, &options, &m).unwrap();
    for (i, (g, w)) in c.parameters_full().iter().zip(&t).enumerate() {
        assert!(
            (g - w).abs() <= 1e-8 * w.abs(),
            "{}: {g} vs {w}",
            c.parameter_names[i]
        );
    }
    // The weakest bias direction's 3σ is that of the reported covariance of all samples, not
    // of the start's subsample (√3 wider here).
    let cov = &c.calibration.covariance;
    let bias: [[f64; 3]; 3] = std::array::from_fn(|i| std::array::from_fn(|j| cov[i][j]));
    let want = 3.0 * linalg::symmetric_eigen(&bias).0[2].sqrt();
    let got = c.calibration.observability.weakest_bias_sigma3;
    assert!((got - want).abs() <= 1e-9 * want, "{got} vs {want}");
}

#[test]
fn a_plain_model_is_the_plain_fit_with_flight_diagnostics_and_counts_repeats_over_every_sample() {
    // 150,000 samples: more than the flight model's start subsample holds, so a repeat count
    // taken on a subsample would miss every repeat.
    let plain = ModelOptions::default();
    let mut data = exact_data(150_000, &truth(ExternalModel::None), &plain);
    data.time_s = (0..data.samples.len()).map(|k| k as f64 * 0.1).collect();
    let noise = Noise::Isotropic { sigma: 1e-3 };
    let options = Options::default();
    let c = calibrate_flight(&data, noise, &options, &plain).unwrap();
    let direct = crate::calibration::calibrate(
        &data.samples,
        noise,
        &Options {
            method: crate::calibration::Method::Consistent,
            ..options
        },
    )
    .unwrap();
    assert_eq!(c.calibration.parameters(), direct.parameters());
    assert_eq!(c.calibration.covariance, direct.covariance);
    assert_eq!(c.parameter_names.len(), 9);
    assert_eq!(c.covariance_full.len(), 9);
    assert_eq!(c.selection.used, data.samples.len());
    let with: Vec<&str> = c
        .calibration
        .diagnostics
        .correlations
        .iter()
        .map(|r| r.with.as_str())
        .collect();
    assert_eq!(with, ["temp_c", "coil_a", "time"]);
    // The channels drive no term of the data: their correlations are small.
    for r in &c.calibration.diagnostics.correlations {
        assert!(r.coefficient.abs() < r.threshold, "{r:?}");
    }
    // Gross outliers are rejected, and the correlations read the samples kept.
    let mut spoiled = data.clone();
    for k in (0..spoiled.samples.len()).step_by(15_000) {
        spoiled.samples[k].measured = spoiled.samples[k].measured.map(|v| 1.5 * v);
    }
    let r = calibrate_flight(&spoiled, noise, &options, &plain).unwrap();
    assert_eq!(r.calibration.samples.rejected, 10);
    assert_eq!(r.calibration.diagnostics.correlations.len(), 3);
    assert_close(&r, &c, 1e-6);
    // Every vector written twice in a row: the same fit, every repeat counted and warned.
    let d = calibrate_flight(&written_twice(&data), noise, &options, &plain).unwrap();
    assert_eq!(
        d.calibration.diagnostics.repeated_samples,
        data.samples.len()
    );
    assert!(
        d.calibration
            .warnings
            .iter()
            .any(|w| w.code == crate::calibration::quality::WarningCode::RepeatedSamples)
    );
    assert_close(&d, &c, 1e-9);
}

/// `data` with every sample written twice in a row (as a stream read faster than the sensor
/// updates gives it): each vector and channel value repeated, times 0.05 s apart.
fn written_twice(data: &FlightData) -> FlightData {
    let twice = |v: &[f64]| v.iter().flat_map(|&x| [x, x]).collect::<Vec<f64>>();
    FlightData {
        samples: data.samples.iter().flat_map(|&s| [s, s]).collect(),
        time_s: data.time_s.iter().flat_map(|&t| [t, t + 0.05]).collect(),
        channels: data
            .channels
            .iter()
            .map(|c| Channel {
                name: c.name.clone(),
                values: twice(&c.values),
            })
            .collect(),
        reference_direction: data
            .reference_direction
            .as_ref()
            .map(|r| r.iter().flat_map(|&u| [u, u]).collect()),
        index_nt: data.index_nt.as_deref().map(twice),
        magnetic_latitude_deg: data.magnetic_latitude_deg.as_deref().map(twice),
        dipole_axis: data.dipole_axis,
    }
}

#[test]
fn the_extended_model_counts_repeats_over_every_sample_and_learns_nothing_from_them() {
    // 2 × 60,000 samples: more than the start subsample holds.
    let external = ExternalModel::Constant;
    let m = model(external);
    let data = exact_data(60_000, &truth(external), &m);
    let noise = Noise::Isotropic { sigma: 1e-3 };
    let options = Options::default();
    let once = calibrate_flight(&data, noise, &options, &m).unwrap();
    let twice = calibrate_flight(&written_twice(&data), noise, &options, &m).unwrap();
    assert_eq!(once.calibration.diagnostics.repeated_samples, 0);
    assert_eq!(twice.calibration.diagnostics.repeated_samples, 60_000);
    assert_eq!(twice.calibration.samples.used, 60_000);
    assert_eq!(twice.calibration.samples.rejected, 0);
    assert!(
        twice
            .calibration
            .warnings
            .iter()
            .any(|w| w.code == crate::calibration::quality::WarningCode::RepeatedSamples)
    );
    assert_close(&twice, &once, 1e-9);
    // The repeats carry no information: the same 3σ, not 1/√2 of it.
    for (a, b) in twice
        .calibration
        .sigma3
        .iter()
        .zip(&once.calibration.sigma3)
    {
        assert!((a - b).abs() <= 0.05 * b, "{a} vs {b}");
    }
}

/// Every (b, D) parameter of `got` within `relative` of `want`'s (absolutely for those below
/// 1e-3).
fn assert_close(got: &FlightCalibration, want: &FlightCalibration, relative: f64) {
    let pairs = got
        .calibration
        .parameters()
        .into_iter()
        .zip(want.calibration.parameters());
    for (a, b) in pairs {
        assert!((a - b).abs() <= relative * b.abs().max(1e-3), "{a} vs {b}");
    }
}

#[test]
fn chunked_newey_west_equals_one_serial_pass() {
    use crate::calibration::diagnostics::NeweyWest;
    let external = ExternalModel::Constant;
    let m = model(external);
    let t = truth(external);
    let data = exact_data(3 * super::model::CHUNK + 123, &t, &m);
    let (prep, _, _) =
        super::prepare::prepare(&data, &m, crate::calibration::Fit::Symmetric).unwrap();
    // Off the solution, so that the score terms are not zero; some samples excluded, one
    // run of them across a chunk boundary.
    let theta: Vec<f64> = t
        .iter()
        .enumerate()
        .map(|(i, v)| v / prep.unit(i) * 1.001 + 1e-4)
        .collect();
    let boundary = super::model::CHUNK;
    let included: Vec<bool> = (0..prep.len())
        .map(|k| k % 7 != 3 && !(boundary - 5..boundary + 5).contains(&k))
        .collect();
    let (s2, lags) = (1e-6, 9);
    let mut serial = NeweyWest::new(prep.dim(), lags);
    let levels = crate::calibration::noise::Levels::known(s2);
    let mut terms = super::model::Terms::new(&prep, &theta, levels);
    for k in (0..prep.len()).filter(|&k| included[k]) {
        if let Some((_, psi, _)) = terms.at(k) {
            serial.push(psi);
        }
    }
    let serial = serial.finish();
    let chunked = super::diagnostics::newey_west(&prep, &included, &theta, levels, lags);
    for (a, b) in serial.data.iter().zip(&chunked.data) {
        assert!(
            (a - b).abs() <= 1e-9 * a.abs().max(1e-300),
            "serial {a} vs chunked {b}"
        );
    }
}

#[test]
fn bad_input_is_an_error_naming_it() {
    let m = model(ExternalModel::Index);
    let t = truth(ExternalModel::Index);
    let base = exact_data(300, &t, &m);
    let noise = Noise::Isotropic { sigma: 1.0 };
    let opts = Options::default();
    let run = |data: &FlightData, model: &ModelOptions| {
        calibrate_flight(data, noise, &opts, model)
            .unwrap_err()
            .to_string()
    };
    let mut constant = base.clone();
    constant.channels[1]
        .values
        .iter_mut()
        .for_each(|v| *v = 0.25);
    let e = run(&constant, &m);
    assert!(e.contains("\"coil_a\"") && e.contains("constant"), "{e}");
    let mut collinear = base.clone();
    let temp = collinear.channels[0].values.clone();
    collinear.channels[1].values = temp.iter().map(|x| 2.0 * x + 1.0).collect();
    let e = run(&collinear, &m);
    assert!(
        e.contains("\"temp_c\"") && e.contains("\"coil_a\"") && e.contains("collinear"),
        "{e}"
    );
    let mut with_r = base.clone();
    with_r.channels[1].values = with_r
        .samples
        .iter()
        .map(|s| s.reference_magnitude)
        .collect();
    let e = run(&with_r, &m);
    assert!(e.contains("\"coil_a\"") && e.contains("|R|"), "{e}");
    let mut nan = base.clone();
    nan.channels[0].values[42] = f64::NAN;
    let e = run(&nan, &m);
    assert!(e.contains("temp_c") && e.contains("sample 42"), "{e}");
    let mut absent = m.clone();
    absent.aux_scale = vec!["heater".into()];
    let e = run(&base, &absent);
    assert!(e.contains("\"heater\"") && e.contains("aux_scale"), "{e}");
    let mut no_index = base.clone();
    no_index.index_nt = None;
    let e = run(&no_index, &m);
    assert!(e.contains("index"), "{e}");
    let lat = ModelOptions {
        max_magnetic_latitude_deg: Some(55.0),
        ..ModelOptions::default()
    };
    let e = run(&base, &lat);
    assert!(e.contains("magnetic latitude"), "{e}");
}
