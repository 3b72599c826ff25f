//! `magcal simulate` end to end: JSON layout of one and of both profiles, markdown, plots,
//! the simulated data set, determinism across processes and bad options (exit code 2).

use std::process::{Command, Output};

use serde_json::Value;

fn magcal(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_magcal"))
        .args(args)
        .output()
        .expect("run magcal")
}

fn ok(args: &[&str]) -> Vec<u8> {
    let out = magcal(args);
    assert!(
        out.status.success(),
        "magcal {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out.stdout
}

/// A short run: 1 h of orbit at 10 s, 8 runs.
const SHORT: [&str; 6] = ["--runs", "8", "--duration-h", "1", "--step-s", "10"];

fn args<'a>(extra: &[&'a str]) -> Vec<&'a str> {
    let mut v = vec!["simulate"];
    v.extend_from_slice(&SHORT);
    v.extend_from_slice(extra);
    v
}

#[test]
fn json_report_layout() {
    let out = ok(&args(&[
        "--profile",
        "spherical",
        "--format",
        "json",
        "--seed",
        "3",
    ]));
    let v: Value = serde_json::from_slice(&out).unwrap();
    assert_eq!(v["profile"], "spherical");
    assert_eq!(v["runs"], 8);
    assert_eq!(v["seed"], 3);
    assert_eq!(v["settings"]["samples"], 361);
    assert_eq!(v["settings"]["orbit"]["inclination_deg"], 51.6);
    assert_eq!(v["settings"]["attitude"]["kind"], "ecef");
    assert_eq!(v["settings"]["sensor"]["noise_sigma_nt"], 300.0);
    assert_eq!(v["methods"]["centered"]["status"], "degenerate");
    for m in ["twostep", "consistent"] {
        let method = &v["methods"][m];
        for p in ["b1", "b2", "b3", "D11", "D22", "D33", "D12", "D13", "D23"] {
            for key in ["truth", "mean", "std", "sigma3", "rmse", "predicted_sigma3"] {
                assert!(method[p][key].is_f64(), "{m} {p} {key}");
            }
        }
        assert!(v["nees"][m].is_f64());
    }
    assert_eq!(v["methods"]["twostep"]["b1"]["truth"], 7000.0);
    // Both profiles: an array of the two reports, orbit first.
    let out = ok(&args(&["--format", "json"]));
    let both: Value = serde_json::from_slice(&out).unwrap();
    let reports = both.as_array().unwrap();
    assert_eq!(reports.len(), 2);
    assert_eq!(reports[0]["profile"], "orbit");
    assert_eq!(reports[1]["profile"], "spherical");
    // The same command gives the same bytes, in another process too.
    assert_eq!(ok(&args(&["--format", "json"])), out);
}

#[test]
fn markdown_plots_and_dataset() {
    let dir = tempfile::tempdir().unwrap();
    let plots = dir.path().join("plots");
    let plots_arg = plots.display().to_string();
    let out = ok(&args(&["--plots", &plots_arg]));
    let md = String::from_utf8(out).unwrap();
    assert!(md.contains("## Orbital profile") && md.contains("## Spherical profile"));
    assert!(md.contains(
        "| parameter | truth | paper centered | centered | paper two-step | twostep | consistent |"
    ));
    let mut files: Vec<String> = std::fs::read_dir(&plots)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    files.sort();
    assert_eq!(
        files,
        [
            "orbit-bias.svg",
            "orbit-nonorthogonality.svg",
            "orbit-scale.svg",
            "spherical-bias.svg",
            "spherical-nonorthogonality.svg",
            "spherical-scale.svg"
        ]
    );
    let svg = std::fs::read_to_string(plots.join("orbit-scale.svg")).unwrap();
    assert!(roxmltree::Document::parse(&svg).is_ok());

    let data = dir.path().join("pass");
    let data_arg = data.display().to_string();
    let out = ok(&[
        "simulate",
        "--write-dataset",
        &data_arg,
        "--duration-h",
        "0.5",
        "--step-s",
        "10",
        "--attitude",
        "tumbling",
        "--format",
        "json",
    ]);
    let summary: Value = serde_json::from_slice(&out).unwrap();
    assert_eq!(summary["samples"], 181);
    assert_eq!(summary["oem_states"], 31);
    let telemetry = std::fs::read_to_string(data.join("telemetry.csv")).unwrap();
    assert!(telemetry.starts_with("time,bx_nt,by_nt,bz_nt\n2026-06-01T00:00:00Z,"));
    let truth: Value =
        serde_json::from_str(&std::fs::read_to_string(data.join("truth.json")).unwrap()).unwrap();
    assert_eq!(truth["attitude"]["kind"], "tumbling");
    let oem = std::fs::read_to_string(data.join("orbit.oem")).unwrap();
    assert!(oem.starts_with("CCSDS_OEM_VERS = 2.0\n"));
    // The calibration file feeds `magcal calibrate`.
    let calibration = data.join("calibration.csv").display().to_string();
    let out = ok(&[
        "calibrate",
        "--input",
        &calibration,
        "--sigma-nt",
        "300",
        "--format",
        "json",
    ]);
    let c: Value = serde_json::from_slice(&out).unwrap();
    assert_eq!(c["samples"]["used"], 181);
}

#[test]
fn bad_options_exit_with_code_2() {
    let dir = tempfile::tempdir().unwrap();
    let target = dir.path().join("x").display().to_string();
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (vec!["simulate", "--runs", "1"], "--runs"),
        (
            vec!["simulate", "--inclination-deg", "200"],
            "--inclination-deg",
        ),
        (vec!["simulate", "--step-s", "0"], "--step-s"),
        (vec!["simulate", "--duration-h=-1"], "--duration-h"),
        (vec!["simulate", "--bias-nt", "1,2"], "--bias-nt"),
        (vec!["simulate", "--d=-1.5,0,0,0,0,0"], "--d"),
        (vec!["simulate", "--sigma-nt", "0"], "--sigma-nt"),
        (vec!["simulate", "--start", "yesterday"], "--start"),
        (
            vec!["simulate", "--start", "2031-01-01T00:00:00Z"],
            "IGRF-14",
        ),
        (vec!["simulate", "--samples", "3"], "--samples"),
        (vec!["simulate", "--attitude", "upside-down"], "attitude"),
        (
            vec![
                "simulate",
                "--profile",
                "spherical",
                "--write-dataset",
                &target,
            ],
            "--write-dataset",
        ),
    ];
    for (args, needle) in cases {
        let out = magcal(&args);
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(needle), "{args:?}: {err}");
    }
    assert!(!dir.path().join("x").exists());
}

#[test]
fn help_states_the_defaults() {
    let out = ok(&["simulate", "--help"]);
    let help = String::from_utf8(out).unwrap();
    for needle in [
        "51.6",
        "2026-06-01T00:00:00Z",
        "10801 samples",
        "[default: 100]",
        "[default: ecef]",
        "[default: 7000,5000,9000]",
    ] {
        assert!(help.contains(needle), "{needle}");
    }
}
