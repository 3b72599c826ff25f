//! `magcal simulate --profile flight --write-dataset` and `magcal calibrate` with the flight
//! model options, end to end: recovery within 3σ, the JSON members, and bad input (exit 2
//! naming the column, channel or instant).

use std::process::{Command, Output};

use serde_json::Value;

fn magcal(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_magcal"))
        .args(args)
        .output()
        .expect("run magcal")
}

fn nums(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

fn dataset(dir: &std::path::Path) {
    let out = magcal(&[
        "simulate",
        "--profile",
        "flight",
        "--duration-h",
        "6",
        "--write-dataset",
        dir.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for f in ["calibration.csv", "index.csv", "orbit.oem", "truth.json"] {
        assert!(dir.join(f).exists(), "{f}");
    }
}

#[test]
fn flight_dataset_calibrates_within_three_sigma_with_the_full_model() {
    let dir = tempfile::tempdir().unwrap();
    dataset(dir.path());
    let input = dir.path().join("calibration.csv").display().to_string();
    let index = format!("index:{}", dir.path().join("index.csv").display());
    let truth: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("truth.json")).unwrap())
            .unwrap();
    let out = magcal(&[
        "calibrate",
        "--input",
        &input,
        "--sigma-nt",
        "15",
        "--aux",
        "temp_c=20",
        "--external",
        &index,
        "--max-magnetic-latitude-deg",
        "55",
        "--format",
        "json",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    let b = nums(&v["bias"]);
    let s3 = nums(&v["sigma3"]);
    let tb = nums(&truth["b_nt"]);
    for i in 0..3 {
        assert!(
            (b[i] - tb[i]).abs() <= s3[i],
            "b{i}: {} vs {} ± {}",
            b[i],
            tb[i],
            s3[i]
        );
    }
    let aux = &v["aux"][0];
    assert_eq!(aux["name"], "temp_c");
    assert_eq!(aux["reference"], 20.0);
    let c = nums(&aux["bias_nt_per_unit"]);
    let cs = nums(&aux["sigma3"]);
    let tc = nums(&truth["aux"][0]["bias_nt_per_unit"]);
    for i in 0..3 {
        assert!(
            (c[i] - tc[i]).abs() <= cs[i],
            "c{i}: {} vs {} ± {}",
            c[i],
            tc[i],
            cs[i]
        );
    }
    assert_eq!(v["external"]["model"], "index");
    let q = v["external"]["scale"].as_f64().unwrap();
    let qs = v["external"]["sigma3"].as_f64().unwrap();
    assert!((q - 1.0).abs() <= qs, "q {q} ± {qs}");
    assert!(v["selection"]["excluded_latitude"].as_u64().unwrap() > 0);
    assert!(v["selection"]["used"].as_u64().unwrap() > 1000);
    assert!(v["diagnostics"]["residual_lag1"].as_f64().unwrap().abs() < 0.2);
    assert!(v["diagnostics"]["effective_samples"].as_f64().unwrap() > 500.0);
    assert_eq!(
        v["diagnostics"]["covariance_newey_west"]
            .as_array()
            .unwrap()
            .len(),
        9
    );
    for w in v["warnings"].as_array().unwrap() {
        assert!(w["code"].is_string() && w["message"].is_string());
    }
    // The plain fit of the same file is flagged.
    let out = magcal(&["calibrate", "--input", &input, "--format", "json"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    let codes: Vec<&str> = v["warnings"]
        .as_array()
        .unwrap()
        .iter()
        .map(|w| w["code"].as_str().unwrap())
        .collect();
    assert!(codes.contains(&"correlated_residuals"), "{codes:?}");
    assert_eq!(v["diagnostics"]["covariance_reported"], "newey_west");
}

fn fails_naming(args: &[&str], needle: &str) {
    let out = magcal(args);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
    assert!(err.contains(needle), "{args:?}: {err} lacks {needle}");
}

#[test]
fn bad_flight_input_is_exit_2_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    dataset(dir.path());
    let text = std::fs::read_to_string(dir.path().join("calibration.csv")).unwrap();
    let index = format!("index:{}", dir.path().join("index.csv").display());
    let write = |name: &str, body: String| {
        let p = dir.path().join(name);
        std::fs::write(&p, body).unwrap();
        p.display().to_string()
    };
    // No reference vector: --external needs rx_nt.
    let lines: Vec<&str> = text.lines().collect();
    let no_vector: String = lines
        .iter()
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            let r = if f[0] == "time" {
                "r_nt".to_string()
            } else {
                let v: Vec<f64> = f[4..7].iter().map(|x| x.parse().unwrap()).collect();
                format!("{}", (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt())
            };
            format!("{},{},{}\n", f[..4].join(","), r, f[7..].join(","))
        })
        .collect();
    let p = write("novector.csv", no_vector);
    fails_naming(&["calibrate", "--input", &p, "--external", &index], "rx_nt");
    fails_naming(&["calibrate", "--input", &p, "--aux", "heater"], "heater");
    // A constant channel.
    let constant: String = lines
        .iter()
        .enumerate()
        .map(|(i, l)| format!("{l},{}\n", if i == 0 { "mode" } else { "3" }))
        .collect();
    let p = write("constant.csv", constant);
    fails_naming(&["calibrate", "--input", &p, "--aux", "mode"], "\"mode\"");
    // Two collinear channels.
    let collinear: String = lines
        .iter()
        .enumerate()
        .map(|(i, l)| {
            let last = l.rsplit(',').next().unwrap();
            let extra = if i == 0 {
                "temp_f".to_string()
            } else {
                format!("{}", last.parse::<f64>().unwrap() * 1.8 + 32.0)
            };
            format!("{l},{extra}\n")
        })
        .collect();
    let p = write("collinear.csv", collinear);
    fails_naming(
        &[
            "calibrate",
            "--input",
            &p,
            "--aux",
            "temp_c",
            "--aux",
            "temp_f",
        ],
        "collinear",
    );
    // A non-finite channel value.
    let mut nan = lines.clone();
    let bad = nan[5].rsplit_once(',').unwrap().0.to_string() + ",NaN";
    nan[5] = &bad;
    let p = write("nan.csv", nan.join("\n") + "\n");
    fails_naming(&["calibrate", "--input", &p], "temp_c");
    // An index that does not cover the samples.
    let idx = std::fs::read_to_string(dir.path().join("index.csv")).unwrap();
    let short: Vec<&str> = idx.lines().take(5).collect();
    let short_path = write("short.csv", short.join("\n") + "\n");
    let input = dir.path().join("calibration.csv").display().to_string();
    fails_naming(
        &[
            "calibrate",
            "--input",
            &input,
            "--external",
            &format!("index:{short_path}"),
        ],
        "does not cover",
    );
}
