//! The estimators on real flight data: the Astro Pi Mark II magnetometer on the ISS
//! (`tests/data/real/astropi_mk2/`, 13,722 samples every 5 s over 19.5 h).
//!
//! There is no truth on this file; what is tested is that every fit answers (or refuses for a
//! named property of the data), that the uncertainty stays honest across the window, and that
//! the consistent fit reaches the least-squares optimum.

use magcal_core::calibration::{
    self, CalibrationError, Fit, Method, Noise, Options, Sample, WarningCode,
};
use magcal_core::geodesy::Geodetic;
use magcal_core::geomag::Igrf14;
use magcal_core::time::Epoch;

fn load() -> Vec<Sample> {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../tests/data/real/astropi_mk2/astropi_mk2_points.csv"
    );
    let text = std::fs::read_to_string(path).expect("the Astro Pi point file");
    let igrf = Igrf14::get();
    text.lines()
        .skip(1)
        .map(|line| {
            let f: Vec<&str> = line.split(',').collect();
            let t = Epoch::parse_rfc3339(f[0]).unwrap();
            let num = |i: usize| f[i].parse::<f64>().unwrap();
            let g = Geodetic::new(num(1), num(2), num(3)).unwrap();
            let r = igrf.field_geodetic(t, &g).unwrap().total_nt();
            Sample {
                measured: [num(4), num(5), num(6)],
                reference_magnitude: r,
            }
        })
        .collect()
}

fn pieces(n: usize) -> Vec<(String, std::ops::Range<usize>)> {
    let mut out = vec![("whole".to_string(), 0..n)];
    for (k, r) in [(0..n / 2), (n / 2..n)].into_iter().enumerate() {
        out.push((format!("half {}", k + 1), r));
    }
    for k in 0..4 {
        out.push((format!("quarter {}", k + 1), k * n / 4..(k + 1) * n / 4));
    }
    out
}

#[test]
#[ignore = "survey printed with --nocapture"]
fn survey() {
    let samples = load();
    for (name, range) in pieces(samples.len()) {
        for method in [Method::Consistent, Method::TwoStep] {
            for fit in [Fit::Bias, Fit::Diagonal, Fit::Symmetric, Fit::Auto] {
                let options = Options {
                    method,
                    fit,
                    ..Options::default()
                };
                let t0 = std::time::Instant::now();
                let r = calibration::calibrate(&samples[range.clone()], Noise::Unknown, &options);
                let ms = t0.elapsed().as_secs_f64() * 1e3;
                match r {
                    Ok(c) => println!(
                        "{name:10} {method:10} {fit:9} ok conv={} eig={:.3} eta={:?} it={:3} rms={:7.1} sigma={:7.1} b=({:8.0},{:8.0},{:8.0}) s3b=({:6.0},{:6.0},{:6.0}) lags={} halves={:?} {:.1}ms warn={:?}",
                        c.converged,
                        magcal_core::calibration::linalg::symmetric_eigen(&c.correction).0[0],
                        c.eta_history
                            .iter()
                            .rev()
                            .take(3)
                            .map(|e| format!("{e:.1e}"))
                            .collect::<Vec<_>>(),
                        c.iterations,
                        c.residual_rms.after,
                        c.noise.sigma.unwrap_or(f64::NAN),
                        c.bias[0],
                        c.bias[1],
                        c.bias[2],
                        c.sigma3[0],
                        c.sigma3[1],
                        c.sigma3[2],
                        c.diagnostics.newey_west_lags,
                        c.diagnostics
                            .halves
                            .as_ref()
                            .map(|h| (h.parameter.clone(), (h.max_abs_z * 10.0).round() / 10.0)),
                        ms,
                        c.warnings
                            .iter()
                            .map(|w| w.code())
                            .filter(|w| *w != "not_significant")
                            .collect::<Vec<_>>()
                    ),
                    Err(e) => println!("{name:10} {method:10} {fit:9} ERR {e}"),
                }
            }
        }
    }
}

const METHODS: [Method; 2] = [Method::Consistent, Method::TwoStep];
const FITS: [Fit; 4] = [Fit::Bias, Fit::Diagonal, Fit::Symmetric, Fit::Auto];

fn options(method: Method, fit: Fit) -> Options {
    Options {
        method,
        fit,
        ..Options::default()
    }
}

/// Every (method, fit) on the whole file, each half and each quarter gives a result, or, for
/// the diagonal and symmetric fits, a refusal that names the data property; the bias fit
/// converges everywhere.
#[test]
fn every_fit_answers_on_every_piece() {
    let samples = load();
    for (name, range) in pieces(samples.len()) {
        for method in METHODS {
            for fit in FITS {
                let r = calibration::calibrate(
                    &samples[range.clone()],
                    Noise::Unknown,
                    &options(method, fit),
                );
                match (fit, r) {
                    (Fit::Bias, Ok(c)) => {
                        assert!(c.converged, "{name} {method} bias did not converge")
                    }
                    (Fit::Auto, Ok(c)) => {
                        let selection = c.fit_selection.expect("auto says what it chose");
                        assert_eq!(selection.chosen, c.fit);
                        assert_eq!(selection.tried.len(), 3);
                    }
                    (_, Ok(c)) => {
                        assert_eq!(c.fit, fit);
                        if !c.converged {
                            assert!(
                                c.warnings
                                    .iter()
                                    .any(|w| w.code == WarningCode::NotConverged)
                            );
                        }
                    }
                    (
                        Fit::Diagonal | Fit::Symmetric,
                        Err(e @ CalibrationError::NotPhysical { .. }),
                    ) => {
                        let text = e.to_string();
                        assert!(text.contains("boundary of positive definiteness"), "{text}");
                        assert!(text.contains("fit is supported"), "{text}");
                    }
                    (_, Err(e)) => panic!("{name} {method} {fit}: {e}"),
                }
            }
        }
    }
}

/// Where both halves give a result, every parameter agrees within 4σ of the halves' own
/// covariances, or the whole-window result warns `unstable_across_window`.
#[test]
fn halves_agree_within_their_sigma_or_the_window_is_flagged() {
    let samples = load();
    let mid = samples.len() / 2;
    for method in METHODS {
        for fit in [Fit::Bias, Fit::Diagonal, Fit::Symmetric] {
            let o = options(method, fit);
            let (Ok(a), Ok(b)) = (
                calibration::calibrate(&samples[..mid], Noise::Unknown, &o),
                calibration::calibrate(&samples[mid..], Noise::Unknown, &o),
            ) else {
                continue;
            };
            let worst = (0..fit.parameter_count())
                .map(|i| {
                    let s = (a.sigma()[i].powi(2) + b.sigma()[i].powi(2)).sqrt();
                    (a.parameters()[i] - b.parameters()[i]).abs() / s
                })
                .fold(0.0, f64::max);
            if worst <= 4.0 {
                continue;
            }
            let whole = calibration::calibrate(&samples, Noise::Unknown, &o).unwrap();
            assert!(
                whole
                    .warnings
                    .iter()
                    .any(|w| w.code == WarningCode::UnstableAcrossWindow),
                "{method} {fit}: halves differ by {worst:.1}σ without a warning"
            );
            let halves = whole.diagnostics.halves.unwrap();
            assert!(
                (halves.max_abs_z - worst).abs() < 0.05 * worst,
                "{} vs {worst}",
                halves.max_abs_z
            );
        }
    }
}

/// Least squares of |(I+D)B − b| against |R| by Levenberg–Marquardt with a numerical
/// Jacobian, independent of the library's estimators: the residual rms at its optimum.
fn least_squares_rms(samples: &[Sample], start: [f64; 9]) -> f64 {
    use nalgebra::{DMatrix, DVector};
    let residuals = |p: &[f64; 9]| -> DVector<f64> {
        let d = [
            [1.0 + p[3], p[6], p[7]],
            [p[6], 1.0 + p[4], p[8]],
            [p[7], p[8], 1.0 + p[5]],
        ];
        DVector::from_iterator(
            samples.len(),
            samples.iter().map(|s| {
                let a: Vec<f64> = (0..3)
                    .map(|i| (0..3).map(|j| d[i][j] * s.measured[j]).sum::<f64>() - p[i])
                    .collect();
                (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt() - s.reference_magnitude
            }),
        )
    };
    let mut p = start;
    let mut r = residuals(&p);
    let mut lambda = 1e-3;
    for _ in 0..200 {
        let mut jac = DMatrix::zeros(samples.len(), 9);
        for i in 0..9 {
            let h = if i < 3 { 1.0 } else { 1e-6 };
            let mut q = p;
            q[i] += h;
            jac.set_column(i, &((residuals(&q) - &r) / h));
        }
        let jtj = jac.transpose() * &jac;
        let jtr = jac.transpose() * &r;
        let mut improved = false;
        for _ in 0..30 {
            let mut a = jtj.clone();
            for i in 0..9 {
                a[(i, i)] *= 1.0 + lambda;
            }
            let Some(step) = a.cholesky().map(|c| c.solve(&(-&jtr))) else {
                lambda *= 10.0;
                continue;
            };
            let q: [f64; 9] = std::array::from_fn(|i| p[i] + step[i]);
            let rq = residuals(&q);
            if rq.norm_squared() < r.norm_squared() {
                let gain = 1.0 - rq.norm_squared() / r.norm_squared();
                p = q;
                r = rq;
                lambda = (lambda / 3.0).max(1e-12);
                improved = gain > 1e-12;
                break;
            }
            lambda *= 10.0;
        }
        if !improved {
            break;
        }
    }
    (r.norm_squared() / samples.len() as f64).sqrt()
}

/// On the whole file the consistent symmetric fit ends within 10 % of the least-squares
/// optimum of the same model, and the white noise it estimates is below 400 nT.
#[test]
fn consistent_symmetric_reaches_the_least_squares_optimum() {
    let samples = load();
    let c = calibration::calibrate(
        &samples,
        Noise::Unknown,
        &options(Method::Consistent, Fit::Symmetric),
    )
    .unwrap();
    // The optimum over the samples the fit kept (the start-up rows are rejected as outliers).
    let kept: Vec<Sample> = samples
        .iter()
        .enumerate()
        .filter(|(k, _)| c.rejected_indices.binary_search(k).is_err())
        .map(|(_, s)| *s)
        .collect();
    let bias = calibration::calibrate(
        &kept,
        Noise::Unknown,
        &options(Method::Consistent, Fit::Bias),
    )
    .unwrap();
    let mut start = [0.0; 9];
    start[..3].copy_from_slice(&bias.bias);
    let optimum = least_squares_rms(&kept, start);
    let rms = c.residual_rms.after;
    assert!(
        (rms / optimum - 1.0).abs() < 0.10,
        "consistent rms {rms:.1} nT vs optimum {optimum:.1} nT"
    );
    let sigma = c.noise.sigma.unwrap();
    assert!(sigma < 400.0, "white noise {sigma:.1} nT");
    assert!(c.noise.total_rms.unwrap() > 3.0 * sigma);
    for code in [
        WarningCode::MisfitDominates,
        WarningCode::CorrelatedResiduals,
        WarningCode::PlanarField,
    ] {
        assert!(c.warnings.iter().any(|w| w.code == code), "{code} missing");
    }
    assert_eq!(
        c.diagnostics.covariance_reported,
        calibration::CovarianceSource::NeweyWest
    );
    assert!(
        c.diagnostics.newey_west_lags > 100,
        "lags {}",
        c.diagnostics.newey_west_lags
    );
}
