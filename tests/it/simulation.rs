//! The paper's Monte Carlo experiment (`magcal::simulation`): the spherical and orbital profiles
//! with the default settings, determinism, failed runs, the SVG figures and the simulated data
//! set. Acceptance criteria from `docs/estimators.md#nees` and `docs/estimators.md#paper-experiment`.

use magcal::calibration::{self, Fit, Method, Noise, Options};
use magcal::simulation::montecarlo::{self, MethodStatus};
use magcal::simulation::{
    self, Attitude, AttitudeKind, CircularOrbit, OrbitProfile, PreparedProfile, ProfileKind,
    Report, Settings, dataset, plots,
};
use serde_json::Value;

const NAMES: [&str; 9] = ["b1", "b2", "b3", "D11", "D22", "D33", "D12", "D13", "D23"];

fn run(kind: ProfileKind, settings: &Settings) -> (Report, simulation::MonteCarlo) {
    simulation::simulate(kind, settings, &|_| {}).expect("simulation runs")
}

/// A short, cheap orbital setting for the tests that do not need the full defaults.
fn small(runs: usize, seed: u64) -> Settings {
    let mut s = Settings::default();
    s.orbit.duration_s = 3600.0;
    s.orbit.step_s = 10.0;
    s.monte_carlo.runs = runs;
    s.monte_carlo.seed = seed;
    s
}

#[test]
fn spherical_profile_with_the_defaults() {
    let settings = Settings::default();
    assert_eq!(settings.monte_carlo.runs, 100);
    let (report, _) = run(ProfileKind::Spherical, &settings);
    assert_eq!(report.settings.samples, 10_801);
    let [lo, hi] = report.settings.field_magnitude_nt;
    assert!((hi - lo) < 1e-12 * hi, "constant |R|: {lo} to {hi}");
    let sphere = report.settings.spherical.as_ref().unwrap();
    assert_eq!(sphere.magnitude_from, "orbit maximum");
    assert!((sphere.magnitude_nt - hi).abs() < 1e-9 && (40_000.0..50_000.0).contains(&hi));
    let cs = report.method(Method::Consistent);
    let ts = report.method(Method::TwoStep);
    assert_eq!((cs.status, cs.succeeded), (MethodStatus::Ok, 100));
    assert_eq!((ts.status, ts.succeeded), (MethodStatus::Ok, 100));
    // consistent is unbiased and consistent (`docs/estimators.md#nees`).
    for p in &cs.parameters {
        assert!(
            p.bias_std.abs() <= 0.4,
            "consistent {}: |mean - truth| = {:.2} sigma",
            p.name,
            p.bias_std
        );
    }
    let nees = cs.mean_nees.unwrap();
    assert!((7.7..=10.3).contains(&nees), "consistent mean NEES {nees}");
    // The Monte Carlo 3σ lies within 20 % of the predicted (Fisher) 3σ.
    for m in [ts, cs] {
        for p in &m.parameters {
            let ratio = p.sigma3 / p.predicted_sigma3;
            assert!(
                (ratio - 1.0).abs() <= 0.2,
                "{} {}: MC 3σ {} vs predicted {} (ratio {ratio:.3})",
                m.method,
                p.name,
                p.sigma3,
                p.predicted_sigma3
            );
        }
    }
    // TWOSTEP's scale factors are low by more than a sigma; consistent's are not.
    for i in 3..6 {
        let (t, c) = (&ts.parameters[i], &cs.parameters[i]);
        assert!(
            t.bias_std < -0.8 && t.bias_std.abs() > c.bias_std.abs() + 0.5,
            "{}: TWOSTEP bias {:.2} sigma, consistent {:.2} sigma",
            t.name,
            t.bias_std,
            c.bias_std
        );
    }
    assert!(ts.mean_nees.unwrap() > 10.3);
    // The centered method is degenerate with constant |R|: reported as such, without numbers.
    let ce = report.method(Method::Centered);
    assert_eq!(ce.status, MethodStatus::Degenerate);
    assert_eq!((ce.succeeded, ce.failed), (0, 100));
    assert!(ce.parameters.is_empty() && ce.mean_nees.is_none());
    assert_eq!(ce.failures[0].code, "degenerate");
    let json = serde_json::to_value(&report).unwrap();
    let centered = &json["methods"]["centered"];
    assert_eq!(centered["status"], "degenerate");
    assert!(
        NAMES.iter().all(|n| centered.get(n).is_none()),
        "{centered}"
    );
    assert!(json["nees"]["centered"].is_null());
    assert_eq!(json["profile"], "spherical");
    for m in ["twostep", "consistent"] {
        for n in NAMES {
            let p = &json["methods"][m][n];
            for key in ["truth", "mean", "std", "sigma3", "rmse", "predicted_sigma3"] {
                assert!(p[key].is_f64(), "{m} {n} {key}: {p}");
            }
        }
    }
    let md = report.to_markdown();
    assert!(md.contains("| b1 [µT] | 7.0000 | 6.9905 ± 0.0217 | degenerate | 7.0058 ± 0.0163 |"));
    assert!(md.contains("centered: degenerate (0/100 runs"));
}

#[test]
fn orbital_profile_with_the_defaults() {
    let (report, _) = run(ProfileKind::Orbit, &Settings::default());
    let ce = report.method(Method::Centered);
    let ts = report.method(Method::TwoStep);
    let cs = report.method(Method::Consistent);
    for m in [ce, ts, cs] {
        assert_eq!(m.succeeded, 100, "{}: {:?}", m.method, m.failures);
    }
    // TWOSTEP's centre term sharpens the bias: its scatter is not larger than centered's.
    for i in 0..3 {
        let (t, c) = (&ts.parameters[i], &ce.parameters[i]);
        assert!(
            t.std <= c.std,
            "{}: TWOSTEP std {} > centered std {}",
            t.name,
            t.std,
            c.std
        );
    }
    // The data are weakly observed (`docs/estimators.md#orbit-geometry`): the condition numbers are reported and
    // much larger than on the spherical profile; consistent stays consistent.
    assert!(ts.condition_number.unwrap().median > 50.0);
    assert!(ce.condition_number.unwrap().median > ts.condition_number.unwrap().median);
    let nees = cs.mean_nees.unwrap();
    assert!((7.7..=10.3).contains(&nees), "consistent mean NEES {nees}");
    assert!(cs.parameters.iter().all(|p| p.bias_std.abs() <= 0.4));
    // The paper's values sit beside ours.
    let md = report.to_markdown();
    assert!(md.contains("| D23 | 0.05000 | 0.0456 ± 0.0140 |"), "{md}");
    assert!(md.contains("body frame = ECEF"));
}

#[test]
fn same_seed_same_bytes_different_seed_different_runs() {
    let json = |seed: u64| {
        let mut out = String::new();
        for kind in [ProfileKind::Orbit, ProfileKind::Spherical] {
            let (report, _) = run(kind, &small(12, seed));
            out += &serde_json::to_string(&report).unwrap();
            out += &report.to_markdown();
        }
        out
    };
    let a = json(5);
    assert_eq!(a, json(5));
    assert_ne!(a, json(6));
    // Parallel execution gives exactly the sequential runs.
    let settings = small(6, 9);
    let profile = PreparedProfile::build(ProfileKind::Orbit, &settings).unwrap();
    let (_, mc) = run(ProfileKind::Orbit, &settings);
    for i in [0, 3, 5] {
        let sequential = montecarlo::one_run(
            &profile.fields_body_nt,
            &settings.sensor,
            &settings.monte_carlo,
            i,
        );
        assert_eq!(mc.runs[i], sequential, "run {i}");
    }
    // Runs differ from each other.
    let estimate = |i: usize| mc.runs[i][2].as_ref().unwrap().estimate;
    assert_ne!(estimate(0), estimate(1));
}

#[test]
fn failed_runs_are_counted_and_reported() {
    // Six minutes of orbit: far too little geometry for nine parameters.
    let mut settings = small(10, 3);
    settings.orbit.duration_s = 360.0;
    settings.orbit.step_s = 2.0;
    let (report, mc) = run(ProfileKind::Orbit, &settings);
    assert_eq!(mc.runs.len(), 10);
    let mut any_failed = false;
    for m in report.methods() {
        assert_eq!(m.succeeded + m.failed, 10);
        let counted: usize = m.failures.iter().map(|f| f.runs).sum();
        assert_eq!(counted, m.failed, "{}", m.method);
        any_failed |= m.failed > 0;
        if m.succeeded < 2 {
            assert!(matches!(
                m.status,
                MethodStatus::Degenerate | MethodStatus::Failed
            ));
            assert!(m.parameters.is_empty() && m.mean_nees.is_none());
        }
    }
    assert!(any_failed);
    let cs = report.method(Method::Consistent);
    assert!(cs.failed > 0, "{:?}", cs);
    let json = serde_json::to_value(&report).unwrap();
    assert_eq!(
        json["methods"]["consistent"]["failed"].as_u64(),
        Some(cs.failed as u64)
    );
    let md = report.to_markdown();
    assert!(md.contains("Failures: "), "{md}");
    // The plots still render.
    assert_eq!(plots::figures(&report, &mc).len(), 3);
}

#[test]
fn plots_are_valid_svg_with_one_figure_per_parameter_group() {
    for kind in [ProfileKind::Orbit, ProfileKind::Spherical] {
        let (report, mc) = run(kind, &small(20, 4));
        let figures = plots::figures(&report, &mc);
        let names: Vec<&str> = figures.iter().map(|f| f.file_name.as_str()).collect();
        let want: Vec<String> = ["bias", "scale", "nonorthogonality"]
            .iter()
            .map(|g| format!("{kind}-{g}.svg"))
            .collect();
        assert_eq!(names, want);
        for (figure, group) in figures.iter().zip(plots::GROUPS) {
            let doc = roxmltree::Document::parse(&figure.svg)
                .unwrap_or_else(|e| panic!("{}: {e}", figure.file_name));
            let root = doc.root_element();
            assert_eq!(root.tag_name().name(), "svg");
            assert_eq!(
                root.tag_name().namespace(),
                Some("http://www.w3.org/2000/svg")
            );
            let view_box: Vec<f64> = root
                .attribute("viewBox")
                .unwrap()
                .split(' ')
                .map(|v| v.parse().unwrap())
                .collect();
            assert_eq!(view_box.len(), 4);
            let count = |tag: &str| doc.descendants().filter(|n| n.has_tag_name(tag)).count();
            // One panel (clip region) per parameter.
            assert_eq!(count("clipPath"), 3, "{}", figure.file_name);
            let texts: Vec<String> = doc
                .descendants()
                .filter(|n| n.has_tag_name("text"))
                .filter_map(|n| n.text().map(str::to_string))
                .collect();
            for &i in &group.parameters {
                let name = NAMES[i];
                assert!(
                    texts.iter().any(|t| t.starts_with(name)),
                    "{}: no label {name}",
                    figure.file_name
                );
            }
            assert!(texts.iter().any(|t| t == "run"));
            assert!(texts.iter().any(|t| t == "truth"));
            // One marker per estimate in each panel, and one per method in the legend.
            let estimates: usize = report.methods().iter().map(|m| m.succeeded).sum();
            assert_eq!(count("circle"), 3 * estimates + 3);
            if kind == ProfileKind::Spherical {
                assert!(
                    texts
                        .iter()
                        .any(|t| t == "centered: degenerate, no estimates")
                );
            }
        }
    }
    // A bias-only fit has only the bias figure.
    let mut bias_only = small(5, 1);
    bias_only.monte_carlo.fit = Fit::Bias;
    let (report, mc) = run(ProfileKind::Orbit, &bias_only);
    assert_eq!(plots::figures(&report, &mc).len(), 1);
}

#[test]
fn attitudes_rotate_the_field_and_a_tumbling_pass_calibrates() {
    let orbit = CircularOrbit {
        duration_s: 7200.0,
        step_s: 10.0,
        ..CircularOrbit::paper_default()
    };
    let ecef = OrbitProfile::build(&orbit, Attitude::Ecef).unwrap();
    let mut settings = Settings {
        orbit,
        attitude: AttitudeKind::Tumbling,
        ..Settings::default()
    };
    let axis = |s: &Settings| match s.attitude() {
        Attitude::Tumbling { axis_eci, .. } => axis_eci,
        other => panic!("{other:?}"),
    };
    let first = axis(&settings);
    settings.monte_carlo.seed = 2;
    assert_ne!(first, axis(&settings));
    for attitude in [Attitude::Nadir, Attitude::Inertial, settings.attitude()] {
        let p = OrbitProfile::build(&orbit, attitude).unwrap();
        assert_eq!(p.field_ecef_nt, ecef.field_ecef_nt);
        for (body, reference) in p.field_body_nt.iter().zip(&ecef.field_body_nt) {
            let norm = |v: &[f64; 3]| (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
            assert!((norm(body) - norm(reference)).abs() < 1e-6);
        }
        assert_ne!(p.field_body_nt, ecef.field_body_nt);
    }
    // A tumbling spacecraft sees every direction: even two hours calibrate well.
    let data = dataset::pass(&settings).unwrap();
    let (samples, _) = magcal::cli::calibrate::read_samples(&data.calibration_csv).unwrap();
    assert_eq!(samples.len(), 721);
    let c = calibration::calibrate(
        &samples,
        Noise::Isotropic { sigma: 300.0 },
        &Options::default(),
    )
    .unwrap();
    let truth: Value = serde_json::from_str(&data.truth_json).unwrap();
    let values: Vec<f64> = truth["parameters"]["values"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    for i in 0..9 {
        let error = c.parameters()[i] - values[i];
        assert!(
            error.abs() < 4.0 * c.sigma()[i],
            "{}: {} vs {} (sigma {})",
            NAMES[i],
            c.parameters()[i],
            values[i],
            c.sigma()[i]
        );
    }
}

#[test]
fn dataset_files_are_service_inputs() {
    let settings = small(2, 1);
    let data = dataset::pass(&settings).unwrap();
    assert_eq!(data.samples, 361);
    assert_eq!(data.states, 61);
    let mut lines = data.telemetry_csv.lines();
    assert_eq!(lines.next(), Some("time,bx_nt,by_nt,bz_nt"));
    let first: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(first.len(), 4);
    assert_eq!(first[0], "2026-06-01T00:00:00Z");
    assert!(magcal::time::Epoch::parse_rfc3339(first[0]).is_ok());
    assert_eq!(data.telemetry_csv.lines().count(), 362);
    // The OEM states are on the orbit: radius a, speed relative to the Earth, 60 s apart.
    let radius = settings.orbit.radius_km();
    let states: Vec<Vec<&str>> = data
        .oem
        .lines()
        .skip_while(|l| *l != "META_STOP")
        .skip(1)
        .filter(|l| !l.trim().is_empty())
        .map(|l| l.split_whitespace().collect())
        .collect();
    assert_eq!(states.len(), 61);
    assert_eq!(states[1][0], "2026-06-01T00:01:00.000");
    for s in &states {
        let v: Vec<f64> = s[1..].iter().map(|x| x.parse().unwrap()).collect();
        let r = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        assert!((r - radius).abs() < 1e-5, "{r}");
    }
    for key in [
        "CCSDS_OEM_VERS = 2.0",
        "CENTER_NAME = EARTH",
        "REF_FRAME = ITRF",
        "TIME_SYSTEM = UTC",
        "META_START",
    ] {
        assert!(data.oem.lines().any(|l| l == key), "{key}");
    }
    let truth: Value = serde_json::from_str(&data.truth_json).unwrap();
    assert_eq!(truth["b_nt"], serde_json::json!([7000.0, 5000.0, 9000.0]));
    assert_eq!(truth["noise_sigma_nt"], 300.0);
    assert_eq!(truth["d"][0][1], 0.07);
    // The same seed gives the same files.
    assert_eq!(dataset::pass(&settings).unwrap(), data);
}

#[test]
fn the_committed_example_pass_is_what_the_simulation_writes() {
    // data/examples/pass: `magcal simulate --write-dataset data/examples/pass --attitude
    // tumbling --duration-h 2 --step-s 10`.
    let mut settings = Settings {
        attitude: AttitudeKind::Tumbling,
        ..Settings::default()
    };
    settings.orbit.duration_s = 7200.0;
    settings.orbit.step_s = 10.0;
    let data = dataset::pass(&settings).unwrap();
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("data/examples/pass");
    for (name, contents) in data.files() {
        let committed = std::fs::read_to_string(dir.join(name)).unwrap();
        assert!(
            committed == contents,
            "data/examples/pass/{name} is out of date"
        );
    }
}
