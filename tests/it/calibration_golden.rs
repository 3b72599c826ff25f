//! Golden cases B, C and F (`tests/data/golden`): the centered,
//! TWOSTEP and consistent estimates and sigmas in the reference configuration "H" (and "B0"),
//! to the tolerances of the golden README.

use crate::common;

use common::{golden_expected, golden_samples, nums};
use magcal::calibration::{
    self, CalibrationError, CenteredStatus, Fit, Method, Noise, Options, Weighting,
};
use serde_json::Value;

const SIGMA_MG: f64 = 0.5;

fn options(method: Method, fit: Fit, weighting: Weighting) -> Options {
    Options {
        method,
        fit,
        tolerance: 1e-12,
        robust: None,
        weighting,
        ..Options::default()
    }
}

/// Asserts |estimate − expected| < tol·σ element-wise, and (when given) σ to relative `sigma_tol`.
fn assert_estimate(label: &str, got: &[f64], expected: &[f64], sigma: &[f64], tol: f64) {
    for i in 0..expected.len() {
        let err = (got[i] - expected[i]).abs() / sigma[i];
        assert!(
            err < tol,
            "{label} parameter {i}: got {} expected {} ({err:.3e} sigma)",
            got[i],
            expected[i]
        );
    }
}

fn assert_sigma(label: &str, got: &[f64], expected: &[f64], rel: f64) {
    for i in 0..expected.len() {
        let err = (got[i] / expected[i] - 1.0).abs();
        assert!(
            err < rel,
            "{label} sigma {i}: got {} expected {} (rel {err:.3e})",
            got[i],
            expected[i]
        );
    }
}

fn b_and_d6(r: &Value, b: &str, d: &str) -> Vec<f64> {
    let mut v = nums(&r[b]);
    v.extend(nums(&r[d]));
    v
}

fn case(name: &str) -> Value {
    golden_expected()["cases"][name].clone()
}

#[test]
fn case_b_centered_twostep_consistent() {
    let samples = golden_samples("B_sphere.csv");
    let exp = case("B_sphere");
    for (variant, weighting) in [
        ("H", Weighting::ReferenceMagnitude),
        ("B0", Weighting::ZeroPrior),
    ] {
        let r = &exp["results"][variant];
        let noise = Noise::Isotropic { sigma: SIGMA_MG };
        let centered = calibration::calibrate(
            &samples,
            noise,
            &options(Method::Centered, Fit::Symmetric, weighting),
        )
        .unwrap();
        let sigma_c = nums(&r["sigma_bD_centered"]);
        assert_estimate(
            &format!("B/{variant} centered"),
            &centered.parameters(),
            &b_and_d6(r, "b_centered", "D6_centered"),
            &sigma_c,
            1e-6,
        );
        assert_sigma(
            &format!("B/{variant} centered"),
            &centered.sigma(),
            &sigma_c,
            1e-6,
        );
        assert_eq!(centered.centered_step, CenteredStatus::Ok);

        let ts = calibration::calibrate(
            &samples,
            noise,
            &options(Method::TwoStep, Fit::Symmetric, weighting),
        )
        .unwrap();
        let sigma_t = nums(&r["sigma_bD_twostep"]);
        assert_estimate(
            &format!("B/{variant} twostep"),
            &ts.parameters(),
            &b_and_d6(r, "b_twostep", "D6_twostep"),
            &sigma_t,
            1e-6,
        );
        assert_sigma(&format!("B/{variant} twostep"), &ts.sigma(), &sigma_t, 1e-6);
        assert_eq!(
            ts.iterations as u64,
            r["n_iter"].as_u64().unwrap(),
            "B/{variant} iterations"
        );
        let eta = nums(&r["eta_history"]);
        assert!(
            (ts.eta_history[0] / eta[0] - 1.0).abs() < 1e-6,
            "first eta {} vs {}",
            ts.eta_history[0],
            eta[0]
        );
        assert!(ts.warnings.is_empty(), "B/{variant}: {:?}", ts.warnings);
        assert!(ts.chi_square.unwrap().consistent);
    }
    let r = &exp["results"]["consistent"];
    let cs = calibration::calibrate(
        &samples,
        Noise::Isotropic { sigma: SIGMA_MG },
        &options(
            Method::Consistent,
            Fit::Symmetric,
            Weighting::ReferenceMagnitude,
        ),
    )
    .unwrap();
    let sigma = nums(&r["sigma_bD"]);
    assert_estimate(
        "B consistent",
        &cs.parameters(),
        &b_and_d6(r, "b", "D6"),
        &sigma,
        1e-6,
    );
    assert_sigma("B consistent", &cs.sigma(), &sigma, 1e-6);
}

#[test]
fn case_c_constant_magnitude() {
    let samples = golden_samples("C_sphere_constH.csv");
    let exp = case("C_sphere_constH");
    let noise = Noise::Isotropic { sigma: SIGMA_MG };
    let r = &exp["results"]["H"];
    let ts = calibration::calibrate(
        &samples,
        noise,
        &options(
            Method::TwoStep,
            Fit::Symmetric,
            Weighting::ReferenceMagnitude,
        ),
    )
    .unwrap();
    let sigma_t = nums(&r["sigma_bD_twostep"]);
    assert_estimate(
        "C twostep",
        &ts.parameters(),
        &b_and_d6(r, "b_twostep", "D6_twostep"),
        &sigma_t,
        1e-4,
    );
    assert_sigma("C twostep", &ts.sigma(), &sigma_t, 1e-4);
    // The first step from the degenerate centered point has eta ~4e8 (as in the JSON); the second
    // eta is rounding-dominated and depends on the centered solver (the golden README has seen
    // 2e-12 to 2e-10; this equilibrated, nondimensional solve gives ~5e-13), so the count is 2 or 3.
    assert!(
        (ts.eta_history[0] / 404994338.9719913 - 1.0).abs() < 1e-6,
        "C eta {:?}",
        ts.eta_history
    );
    assert!(
        (2..=3).contains(&ts.iterations),
        "C eta history {:?}",
        ts.eta_history
    );
    assert_eq!(ts.centered_step, CenteredStatus::Degenerate);
    assert!(
        ts.warnings
            .iter()
            .any(|w| w.code() == "centered_degenerate"),
        "{:?}",
        ts.warnings
    );

    let r0 = &exp["results"]["B0"];
    let ts0 = calibration::calibrate(
        &samples,
        noise,
        &options(Method::TwoStep, Fit::Symmetric, Weighting::ZeroPrior),
    )
    .unwrap();
    let sigma0 = nums(&r0["sigma_bD_twostep"]);
    assert_estimate(
        "C/B0 twostep",
        &ts0.parameters(),
        &b_and_d6(r0, "b_twostep", "D6_twostep"),
        &sigma0,
        1e-4,
    );

    let rc = &exp["results"]["consistent"];
    let cs = calibration::calibrate(
        &samples,
        noise,
        &options(
            Method::Consistent,
            Fit::Symmetric,
            Weighting::ReferenceMagnitude,
        ),
    )
    .unwrap();
    let sigma_c = nums(&rc["sigma_bD"]);
    assert_estimate(
        "C consistent",
        &cs.parameters(),
        &b_and_d6(rc, "b", "D6"),
        &sigma_c,
        1e-4,
    );
    assert_sigma("C consistent", &cs.sigma(), &sigma_c, 1e-4);

    let centered = calibration::calibrate(
        &samples,
        noise,
        &options(
            Method::Centered,
            Fit::Symmetric,
            Weighting::ReferenceMagnitude,
        ),
    );
    assert!(
        matches!(centered, Err(CalibrationError::Degenerate { .. })),
        "{centered:?}"
    );
}

#[test]
fn case_f_bias_only() {
    let samples = golden_samples("F_biasonly.csv");
    let exp = case("F_biasonly");
    let noise = Noise::Isotropic { sigma: SIGMA_MG };
    let r = &exp["results"]["H"];
    let sigma = nums(&r["sigma_b"]);
    let centered = calibration::calibrate(
        &samples,
        noise,
        &options(Method::Centered, Fit::Bias, Weighting::ReferenceMagnitude),
    )
    .unwrap();
    assert_estimate(
        "F centered",
        &centered.bias,
        &nums(&r["b_centered"]),
        &sigma,
        1e-6,
    );
    let ts = calibration::calibrate(
        &samples,
        noise,
        &options(Method::TwoStep, Fit::Bias, Weighting::ReferenceMagnitude),
    )
    .unwrap();
    assert_estimate("F twostep", &ts.bias, &nums(&r["b_twostep"]), &sigma, 1e-6);
    assert_sigma("F twostep", &ts.sigma()[..3], &sigma, 1e-6);
    assert_eq!(ts.iterations, 3);
    assert_eq!(ts.estimated, vec!["b1", "b2", "b3"]);
    assert!(ts.sigma3[3..].iter().all(|s| *s == 0.0) && ts.d == [[0.0; 3]; 3]);

    let rc = &exp["results"]["consistent"];
    let cs = calibration::calibrate(
        &samples,
        noise,
        &options(Method::Consistent, Fit::Bias, Weighting::ReferenceMagnitude),
    )
    .unwrap();
    let sigma_c = nums(&rc["sigma_bD"]);
    assert_estimate(
        "F consistent",
        &cs.bias,
        &nums(&rc["b"]),
        &sigma_c[..3],
        1e-6,
    );
    assert_sigma("F consistent", &cs.sigma()[..3], &sigma_c[..3], 1e-6);
}
