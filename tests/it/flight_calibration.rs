//! Monte Carlo of the flight model on the simulated flight profile: honest bounds with the
//! full model, visible over-confidence without it, no false alarms on ideal data.

use magcal::calibration::flight::{AuxTerm, ExternalModel, FlightCalibration, ModelOptions};
use magcal::calibration::{self, FlightData, Noise, Options, calibrate_flight};
use magcal::simulation::flight::{self, FlightEffects, FlightPass};
use magcal::simulation::{AttitudeKind, Settings, montecarlo::stream_rng};
use rayon::prelude::*;

const RUNS: usize = 100;

fn settings() -> Settings {
    let mut s = Settings::default();
    s.orbit.altitude_km = 500.0;
    s.orbit.inclination_deg = 97.4;
    s.orbit.duration_s = 12.0 * 3600.0;
    s.orbit.step_s = 10.0;
    s.attitude = AttitudeKind::Tumbling;
    s.tumble_rate_deg_s = 0.5;
    s.sensor = flight::flight_sensor();
    s
}

fn pass(effects: &FlightEffects) -> FlightPass {
    flight::flight_pass(&settings(), effects).unwrap()
}

fn data(pass: &FlightPass, run: usize) -> FlightData {
    let mut rng = stream_rng(77, run as u64);
    let samples = flight::measure(pass, &flight::flight_sensor(), &mut rng);
    flight::flight_data(pass, samples)
}

fn full_model() -> ModelOptions {
    ModelOptions {
        aux: vec![AuxTerm {
            name: "temp_c".into(),
            reference: 20.0,
        }],
        external: ExternalModel::Index,
        max_magnetic_latitude_deg: Some(55.0),
        ..ModelOptions::default()
    }
}

fn codes(c: &FlightCalibration) -> Vec<&'static str> {
    c.calibration.warnings.iter().map(|w| w.code()).collect()
}

/// (x − t)ᵀ P⁻¹ (x − t) over the entries `range` of the full vector.
fn nees(c: &FlightCalibration, truth: &[f64], range: std::ops::Range<usize>) -> f64 {
    let p = c.parameters_full();
    let idx: Vec<usize> = range.collect();
    let n = idx.len();
    let mut m = vec![vec![0.0; n]; n];
    for (a, &i) in idx.iter().enumerate() {
        for (b, &j) in idx.iter().enumerate() {
            m[a][b] = c.covariance_full[i][j];
        }
    }
    let d: Vec<f64> = idx.iter().map(|&i| p[i] - truth[i]).collect();
    // Gaussian elimination solve.
    let mut aug: Vec<Vec<f64>> = m
        .iter()
        .zip(&d)
        .map(|(row, v)| {
            let mut r = row.clone();
            r.push(*v);
            r
        })
        .collect();
    for col in 0..n {
        let piv = (col..n)
            .max_by(|&a, &b| aug[a][col].abs().total_cmp(&aug[b][col].abs()))
            .unwrap();
        aug.swap(col, piv);
        for row in 0..n {
            if row != col {
                let f = aug[row][col] / aug[col][col];
                let pivot_row = aug[col].clone();
                for (x, y) in aug[row].iter_mut().zip(&pivot_row).skip(col) {
                    *x -= f * y;
                }
            }
        }
    }
    (0..n).map(|i| d[i] * aug[i][n] / aug[i][i]).sum()
}

#[test]
fn full_model_has_honest_bounds_and_the_plain_model_is_flagged() {
    let effects = FlightEffects::default();
    let pass = pass(&effects);
    let sensor = flight::flight_sensor();
    let mut truth: Vec<f64> = sensor.truth.to_p9().to_vec();
    truth.extend(effects.bias_nt_per_c);
    truth.push(effects.ring_scale);
    let opts = Options::default();
    let results: Vec<_> = (0..RUNS)
        .into_par_iter()
        .map(|run| {
            let d = data(&pass, run);
            let sigma = Noise::Isotropic { sigma: 15.0 };
            let full = calibrate_flight(&d, sigma, &opts, &full_model()).unwrap();
            let off_known = calibrate_flight(&d, sigma, &opts, &ModelOptions::default()).unwrap();
            let off_unknown =
                calibrate_flight(&d, Noise::Unknown, &opts, &ModelOptions::default()).unwrap();
            (full, off_known, off_unknown)
        })
        .collect();
    let nees_bd: f64 = results
        .iter()
        .map(|r| nees(&r.0, &truth, 0..9))
        .sum::<f64>()
        / RUNS as f64;
    let nees_extra: f64 = results
        .iter()
        .map(|r| nees(&r.0, &truth, 9..13))
        .sum::<f64>()
        / RUNS as f64;
    let mut worst = 0.0f64;
    for (i, t) in truth.iter().enumerate() {
        let errors: Vec<f64> = results
            .iter()
            .map(|r| (r.0.parameters_full()[i] - t) / (r.0.covariance_full[i][i].sqrt()))
            .collect();
        let mean = errors.iter().sum::<f64>() / RUNS as f64;
        worst = worst.max(mean.abs());
    }
    let flagged = |c: &FlightCalibration| {
        codes(c)
            .iter()
            .any(|w| *w == "correlated_residuals" || *w == "poor_fit")
    };
    let known = results.iter().filter(|r| flagged(&r.1)).count();
    let unknown = results.iter().filter(|r| flagged(&r.2)).count();
    let lag1: f64 = results
        .iter()
        .map(|r| r.0.calibration.diagnostics.residual_lag1)
        .sum::<f64>()
        / RUNS as f64;
    eprintln!(
        "full model: NEES(b,D) {nees_bd:.2}, NEES(extra, 4) {nees_extra:.2}, worst |mean error| {worst:.3} sigma, lag1 {lag1:.3}; model off flagged {known}/{RUNS} (sigma known), {unknown}/{RUNS} (estimated)"
    );
    eprintln!("full model warnings run 0: {:?}", codes(&results[0].0));
    eprintln!(
        "off warnings run 0: {:?}",
        results[0].2.calibration.warnings
    );
    assert!((7.7..=10.3).contains(&nees_bd), "NEES {nees_bd}");
    assert!((2.8..=5.4).contains(&nees_extra), "NEES extra {nees_extra}");
    assert!(worst <= 0.4, "worst mean error {worst} sigma");
    assert!(known >= 95 && unknown >= 95, "{known} {unknown}");
    // The model-on fits raise no new warning in most runs.
    let clean = results
        .iter()
        .filter(|r| {
            !codes(&r.0)
                .iter()
                .any(|c| *c == "correlated_residuals" || *c == "residuals_correlate_with")
        })
        .count();
    assert!(clean >= 95, "{clean}");
}

#[test]
fn ideal_data_raises_none_of_the_new_warnings() {
    let effects = FlightEffects {
        bias_nt_per_c: [0.0; 3],
        ring_scale: 0.0,
        aurora_max_nt: 0.0,
        ..FlightEffects::default()
    };
    let pass = pass(&effects);
    let new_codes = ["correlated_residuals", "residuals_correlate_with"];
    for noise in [Noise::Isotropic { sigma: 15.0 }, Noise::Unknown] {
        let clean = (0..RUNS)
            .into_par_iter()
            .filter(|&run| {
                let d = data(&pass, run);
                let plain =
                    calibrate_flight(&d, noise, &Options::default(), &ModelOptions::default())
                        .unwrap();
                let lib = calibration::calibrate(&d.samples, noise, &Options::default()).unwrap();
                let quiet = !codes(&plain).iter().any(|c| new_codes.contains(c))
                    && !lib.warnings.iter().any(|w| new_codes.contains(&w.code()));
                if !quiet {
                    eprintln!("run {run}: {:?}", plain.calibration.warnings);
                }
                quiet
            })
            .count();
        assert!(clean >= 95, "{clean} of {RUNS} clean");
    }
}
