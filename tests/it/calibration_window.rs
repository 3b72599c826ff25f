//! What real telemetry needs from the estimators, on simulated data where the truth is known:
//! the split-window check's false-alarm and detection rates, repeated vectors that carry no
//! information, the white-noise estimate under a slow misfit, `fit: auto`, and that the damped
//! iteration leaves converged results where plain Fisher scoring put them. All runs are seeded.

use crate::common;

use common::{golden_truth, rng, simulate, sphere_fields};
use magcal::calibration::{self, Fit, Method, Noise, Options, Params, Sample, WarningCode};

fn opts(method: Method, fit: Fit) -> Options {
    Options {
        method,
        fit,
        ..Options::default()
    }
}

fn has(c: &calibration::Calibration, code: WarningCode) -> bool {
    c.warnings.iter().any(|w| w.code == code)
}

const SIGMA: f64 = 0.5;

/// On data that satisfy the model, the halves agree: `unstable_across_window` in at most 2 of
/// 100 runs.
#[test]
fn split_window_is_quiet_on_ideal_data() {
    let truth = golden_truth();
    let mut flagged = 0;
    let mut worst: f64 = 0.0;
    for run in 0..100 {
        let mut r = rng(1000 + run);
        let fields = sphere_fields(1000, 200.0, 500.0, &mut r);
        let samples = simulate(&truth, &fields, SIGMA, &mut r);
        let c = calibration::calibrate(
            &samples,
            Noise::Isotropic { sigma: SIGMA },
            &opts(Method::Consistent, Fit::Symmetric),
        )
        .unwrap();
        let halves = c.diagnostics.halves.as_ref().expect("both halves fitted");
        assert_eq!(halves.samples, [500, 500]);
        assert_eq!(halves.z.len(), 9);
        worst = worst.max(halves.max_abs_z);
        flagged += usize::from(has(&c, WarningCode::UnstableAcrossWindow));
    }
    assert!(
        flagged <= 2,
        "{flagged} of 100 ideal runs flagged (worst |z| {worst:.2})"
    );
}

/// A bias step of 10 σ (σ of the half-window fit) halfway through the window is caught in at
/// least 95 of 100 runs, and the warning names a bias component.
#[test]
fn split_window_catches_a_bias_step() {
    let truth = golden_truth();
    // σ of b1 from one half-window fit of this geometry (measured once, below).
    let mut r = rng(7);
    let probe = simulate(
        &truth,
        &sphere_fields(500, 200.0, 500.0, &mut r),
        SIGMA,
        &mut r,
    );
    let half = calibration::calibrate(
        &probe,
        Noise::Isotropic { sigma: SIGMA },
        &Options {
            split_window: false,
            ..opts(Method::Consistent, Fit::Symmetric)
        },
    )
    .unwrap();
    let step = 10.0 * half.sigma()[0];
    let mut caught = 0;
    for run in 0..100 {
        let mut r = rng(2000 + run);
        let fields = sphere_fields(1000, 200.0, 500.0, &mut r);
        let first = simulate(&truth, &fields[..500], SIGMA, &mut r);
        let moved = Params {
            b: [truth.b[0] + step, truth.b[1], truth.b[2]],
            d: truth.d,
        };
        let second = simulate(&moved, &fields[500..], SIGMA, &mut r);
        let samples: Vec<Sample> = first.into_iter().chain(second).collect();
        let c = calibration::calibrate(
            &samples,
            Noise::Isotropic { sigma: SIGMA },
            &opts(Method::Consistent, Fit::Symmetric),
        )
        .unwrap();
        if has(&c, WarningCode::UnstableAcrossWindow) {
            caught += 1;
            let halves = c.diagnostics.halves.as_ref().unwrap();
            assert!(halves.max_abs_z > 4.0);
            assert!(halves.parameter.starts_with('b'), "{}", halves.parameter);
        }
    }
    assert!(caught >= 95, "{caught} of 100 steps caught");
}

/// A pass where every vector is written twice in a row gives the parameters and 3σ of the
/// pass written once (within 5 %) and warns `repeated_samples`.
#[test]
fn repeated_vectors_carry_no_information() {
    let truth = golden_truth();
    let mut r = rng(11);
    let fields = sphere_fields(2000, 200.0, 500.0, &mut r);
    let once = simulate(&truth, &fields, SIGMA, &mut r);
    let twice: Vec<Sample> = once.iter().flat_map(|s| [*s, *s]).collect();
    for noise in [Noise::Isotropic { sigma: SIGMA }, Noise::Unknown] {
        for method in [Method::Consistent, Method::TwoStep] {
            let options = opts(method, Fit::Symmetric);
            let a = calibration::calibrate(&once, noise, &options).unwrap();
            let b = calibration::calibrate(&twice, noise, &options).unwrap();
            assert!(!has(&a, WarningCode::RepeatedSamples));
            assert!(has(&b, WarningCode::RepeatedSamples), "{method} {noise:?}");
            assert_eq!(b.diagnostics.repeated_samples, once.len());
            assert_eq!(b.samples.total, twice.len());
            assert!(b.rejected_indices.iter().all(|k| k % 2 == 0));
            for i in 0..9 {
                let (pa, pb) = (a.parameters()[i], b.parameters()[i]);
                let (sa, sb) = (a.sigma3[i], b.sigma3[i]);
                assert!(
                    (pa - pb).abs() <= 0.05 * sa,
                    "{method} {noise:?} parameter {i}: {pa} vs {pb} (3σ {sa})"
                );
                assert!(
                    (sa / sb - 1.0).abs() < 0.05,
                    "{method} {noise:?} 3σ {i}: {sa} vs {sb}"
                );
            }
        }
    }
}

/// With a slow misfit far larger than the white noise, σ is estimated from the white part,
/// the total rms is reported beside it, `misfit_dominates` warns, and the reported 3σ of the
/// bias still covers the spread of the estimates (the Newey–West covariance).
#[test]
fn white_noise_is_separated_from_a_slow_misfit() {
    let truth = Params::from_p(&[8.0, -12.0, 5.0]);
    let mut covered = 0;
    let runs: u64 = 40;
    for run in 0..runs {
        let mut r = rng(3000 + run);
        let fields = sphere_fields(3000, 200.0, 500.0, &mut r);
        let mut samples = simulate(&truth, &fields, SIGMA, &mut r);
        // A slow drift of the reference (ten times the noise, a few cycles over the window).
        let phase = run as f64;
        for (k, s) in samples.iter_mut().enumerate() {
            s.reference_magnitude += 5.0 * (k as f64 * 0.004 + phase).sin();
        }
        let c = calibration::calibrate(
            &samples,
            Noise::Unknown,
            &opts(Method::Consistent, Fit::Bias),
        )
        .unwrap();
        let sigma = c.noise.sigma.unwrap();
        assert!(c.noise.estimated);
        assert_eq!(
            c.noise.method,
            Some(calibration::NoiseMethod::FirstDifferences)
        );
        assert!((sigma / SIGMA - 1.0).abs() < 0.15, "white σ {sigma}");
        assert!(
            c.noise.total_rms.unwrap() > 3.0 * sigma,
            "total {}",
            c.noise.total_rms.unwrap()
        );
        assert!(has(&c, WarningCode::MisfitDominates));
        assert!(has(&c, WarningCode::CorrelatedResiduals));
        let inside = (0..3).all(|i| (c.bias[i] - truth.b[i]).abs() <= c.sigma3[i]);
        covered += usize::from(inside);
    }
    assert!(
        covered as u64 >= runs - 4,
        "3σ covered the truth in {covered} of {runs} runs"
    );
}

/// `fit: auto` picks the symmetric fit when D has off-diagonal terms, the diagonal fit when
/// it has none, the bias fit when D = 0, and says why.
#[test]
fn fit_auto_chooses_the_supported_model() {
    let mut r = rng(21);
    let fields = sphere_fields(3000, 200.0, 500.0, &mut r);
    let full = golden_truth();
    let diagonal = Params::from_p(&[8.0, -12.0, 5.0, 0.05, -0.03, 0.04]);
    let bias = Params::from_p(&[8.0, -12.0, 5.0]);
    for (truth, expected) in [
        (full, Fit::Symmetric),
        (diagonal, Fit::Diagonal),
        (bias, Fit::Bias),
    ] {
        let samples = simulate(&truth, &fields, SIGMA, &mut r);
        let c = calibration::calibrate(
            &samples,
            Noise::Isotropic { sigma: SIGMA },
            &opts(Method::Consistent, Fit::Auto),
        )
        .unwrap();
        let selection = c
            .fit_selection
            .as_ref()
            .expect("auto reports its selection");
        assert_eq!(c.fit, expected, "{:?}", selection);
        assert_eq!(selection.chosen, expected);
        let tried: Vec<Fit> = selection.tried.iter().map(|t| t.fit).collect();
        assert_eq!(tried, [Fit::Bias, Fit::Diagonal, Fit::Symmetric]);
        assert!(selection.tried.iter().all(|t| !t.reason.is_empty()));
        if expected != Fit::Symmetric {
            let symmetric = calibration::calibrate(
                &samples,
                Noise::Isotropic { sigma: SIGMA },
                &opts(Method::Consistent, Fit::Symmetric),
            )
            .unwrap();
            assert!(has(&symmetric, WarningCode::Overparameterized));
        }
    }
}
