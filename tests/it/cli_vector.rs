//! The attitude-aided vector fit end to end through the built binary: `simulate --case
//! vector` writes telemetry with two magnetorquer currents, an OEM and an AEM; `reference
//! --attitude` adds the body-frame reference and keeps the telemetry's columns; `calibrate
//! --method vector` recovers the misalignment, the coupling and the sensor. A wrong attitude
//! direction, a time-tag error and bad input each show as they must.

use std::path::Path;
use std::process::{Command, Output};

use magcal::time::Epoch;
use serde_json::Value;

fn magcal(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_magcal"))
        .env_remove("MAGCAL_EOP_FILE")
        .args(args)
        .output()
        .expect("run magcal")
}

fn ok(args: &[&str]) -> Output {
    let out = magcal(args);
    assert!(
        out.status.success(),
        "magcal {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

fn nums(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

/// Simulates the vector case (1 h at 2 s, tumbling, 20 nT noise) into `dir`.
fn simulate(dir: &Path) {
    let d = dir.display().to_string();
    ok(&[
        "simulate",
        "--case",
        "vector",
        "--write-dataset",
        &d,
        "--attitude",
        "tumbling",
        "--duration-h",
        "1",
        "--step-s",
        "2",
        "--sigma-nt",
        "20",
    ]);
}

/// `magcal reference --attitude` on the data set, written to `out`.
fn reference(dir: &Path, times: &str, attitude: &str, out: &str) {
    let p = |n: &str| dir.join(n).display().to_string();
    let o = ok(&[
        "reference",
        "--ephemeris",
        &p("orbit.oem"),
        "--attitude",
        &p(attitude),
        "--times",
        &p(times),
    ]);
    std::fs::write(dir.join(out), &o.stdout).unwrap();
}

fn calibrate(dir: &Path, input: &str, extra: &[&str]) -> Value {
    let input = dir.join(input).display().to_string();
    let mut args = vec![
        "calibrate",
        "--method",
        "vector",
        "--input",
        &input,
        "--aux",
        "mtq_x_ma",
        "--aux",
        "mtq_y_ma=0",
        "--sigma-nt",
        "20",
        "--format",
        "json",
    ];
    args.extend_from_slice(extra);
    serde_json::from_slice(&ok(&args).stdout).unwrap()
}

fn codes(v: &Value) -> Vec<String> {
    v["warnings"]
        .as_array()
        .unwrap()
        .iter()
        .map(|w| w["code"].as_str().unwrap().to_string())
        .collect()
}

#[test]
fn cli_vector_fit_recovers_the_simulated_misalignment_and_coupling() {
    let dir = tempfile::tempdir().unwrap();
    simulate(dir.path());
    reference(dir.path(), "telemetry.csv", "attitude.aem", "input.csv");
    let input = std::fs::read_to_string(dir.path().join("input.csv")).unwrap();
    let header = input.lines().next().unwrap();
    assert!(
        header.starts_with("time,bx_nt,by_nt,bz_nt,mtq_x_ma,mtq_y_ma,")
            && header.ends_with(",r_nt,rbx_nt,rby_nt,rbz_nt"),
        "{header}"
    );
    let truth: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("truth.json")).unwrap())
            .unwrap();
    let v = calibrate(dir.path(), "input.csv", &[]);
    assert_eq!(v["method"], "vector");
    let theta = nums(&v["misalignment"]["rotation_vector_deg"]);
    let theta_s3 = nums(&v["misalignment"]["sigma3_deg"]);
    let want = nums(&truth["misalignment"]["rotation_vector_deg"]);
    for i in 0..3 {
        // 4σ (the star tracker's 5 arcsec adds to the sensor noise the fit assumes).
        assert!(
            (theta[i] - want[i]).abs() < 4.0 * theta_s3[i] / 3.0 + 2e-3,
            "theta {i}: {} vs {} (3σ {})",
            theta[i],
            want[i],
            theta_s3[i]
        );
    }
    assert!((v["misalignment"]["angle_deg"].as_f64().unwrap() - 1.0).abs() < 0.02);
    for (j, aux) in v["aux"].as_array().unwrap().iter().enumerate() {
        let c = nums(&aux["bias_nt_per_unit"]);
        let s3 = nums(&aux["sigma3"]);
        let want = nums(&truth["aux"][j]["bias_nt_per_unit"]);
        for i in 0..3 {
            assert!(
                (c[i] - want[i]).abs() < 4.0 * s3[i] / 3.0,
                "c{j} {i}: {c:?}"
            );
        }
    }
    let b = nums(&v["bias"]);
    let s3 = nums(&v["sigma3"]);
    let b_true = nums(&truth["b_nt"]);
    for i in 0..3 {
        assert!((b[i] - b_true[i]).abs() < 4.0 * s3[i] / 3.0, "b {i}: {b:?}");
    }
    // C = Q (I + D) against the truth's.
    let c: Vec<Vec<f64>> = v["correction"]
        .as_array()
        .unwrap()
        .iter()
        .map(nums)
        .collect();
    let c_true: Vec<Vec<f64>> = truth["correction"]
        .as_array()
        .unwrap()
        .iter()
        .map(nums)
        .collect();
    for i in 0..3 {
        for j in 0..3 {
            assert!((c[i][j] - c_true[i][j]).abs() < 5e-3, "C[{i}][{j}]");
        }
    }
    let rms = nums(&v["residual_rms_nt"]);
    assert!(rms.iter().all(|r| (15.0..30.0).contains(r)), "{rms:?}");
    assert!(v["scalar_check"]["max_abs_z"].as_f64().unwrap() < 4.0);
    assert!(!codes(&v).contains(&"vector_scalar_disagree".into()), "{v}");
    assert!(!codes(&v).contains(&"poor_fit".into()), "{v}");
    assert!(v.get("time_shift_s").is_none());
    assert_eq!(v["covariance_full"].as_array().unwrap().len(), 9 + 3 + 6);

    // The text report names the misalignment and the scalar check.
    let text = ok(&[
        "calibrate",
        "--method",
        "vector",
        "--input",
        &dir.path().join("input.csv").display().to_string(),
        "--aux",
        "mtq_x_ma",
        "--aux",
        "mtq_y_ma",
    ]);
    let text = String::from_utf8(text.stdout).unwrap();
    assert!(
        text.contains("misalignment (sensor to body): angle 0.9"),
        "{text}"
    );
    assert!(text.contains("scalar check:"), "{text}");
}

/// The attitude read in the wrong direction (B2A for A2B) rotates the reference by a
/// time-varying rotation no misalignment can absorb: the fit says so.
#[test]
fn cli_vector_fit_flags_a_wrong_attitude_direction() {
    let dir = tempfile::tempdir().unwrap();
    simulate(dir.path());
    let aem = std::fs::read_to_string(dir.path().join("attitude.aem")).unwrap();
    assert!(aem.contains("ATTITUDE_DIR = A2B"));
    std::fs::write(
        dir.path().join("wrong.aem"),
        aem.replace("ATTITUDE_DIR = A2B", "ATTITUDE_DIR = B2A"),
    )
    .unwrap();
    reference(dir.path(), "telemetry.csv", "wrong.aem", "wrong.csv");
    let input = dir.path().join("wrong.csv").display().to_string();
    let out = magcal(&[
        "calibrate",
        "--method",
        "vector",
        "--input",
        &input,
        "--aux",
        "mtq_x_ma",
        "--aux",
        "mtq_y_ma",
        "--sigma-nt",
        "20",
        "--format",
        "json",
    ]);
    if out.status.success() {
        let v: Value = serde_json::from_slice(&out.stdout).unwrap();
        let codes = codes(&v);
        assert!(
            codes.contains(&"poor_fit".into()) || codes.contains(&"vector_scalar_disagree".into()),
            "{codes:?}"
        );
        let rms = nums(&v["residual_rms_nt"]);
        assert!(rms.iter().any(|r| *r > 1000.0), "{rms:?}");
    } else {
        // Or no rotation maps the calibrated vectors onto the references at all.
        assert_eq!(out.status.code(), Some(1));
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains("check the attitude convention"), "{err}");
    }
}

/// Time tags half a second late: `--time-shift` finds δt = −0.5 s (the sample tagged t was
/// taken at t − 0.5 s).
#[test]
fn cli_vector_fit_estimates_a_time_tag_error() {
    let dir = tempfile::tempdir().unwrap();
    simulate(dir.path());
    let telemetry = std::fs::read_to_string(dir.path().join("telemetry.csv")).unwrap();
    let mut late = String::new();
    let rows = telemetry.lines().count();
    // The last row would fall past the ephemeris; it is left out.
    for (i, line) in telemetry.lines().take(rows - 1).enumerate() {
        if i == 0 {
            late.push_str(line);
        } else {
            let (time, rest) = line.split_once(',').unwrap();
            let t = Epoch::parse_rfc3339(time)
                .unwrap()
                .checked_add_ns(500_000_000)
                .unwrap();
            late.push_str(&format!("{},{rest}", t.to_rfc3339()));
        }
        late.push('\n');
    }
    std::fs::write(dir.path().join("late.csv"), late).unwrap();
    reference(dir.path(), "late.csv", "attitude.aem", "late_input.csv");
    let v = calibrate(dir.path(), "late_input.csv", &["--time-shift"]);
    let dt = v["time_shift_s"].as_f64().unwrap();
    let s3 = v["time_shift_sigma3_s"].as_f64().unwrap();
    assert!(
        (dt + 0.5).abs() < 4.0 * s3 / 3.0 + 0.01,
        "dt {dt} (3σ {s3})"
    );
    assert!(s3 < 0.1, "3σ {s3}");
    assert_eq!(
        v["parameter_names"].as_array().unwrap().last().unwrap(),
        "dt_s"
    );
}

#[test]
fn cli_vector_bad_input_names_the_column() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("no_body.csv");
    std::fs::write(&path, "bx_nt,by_nt,bz_nt,r_nt\n1,2,3,4\n").unwrap();
    let p = path.display().to_string();
    let out = magcal(&["calibrate", "--method", "vector", "--input", &p]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("rbx_nt"), "{err}");
    let out = magcal(&["calibrate", "--input", &p, "--time-shift"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--method vector"));
    let path = dir.path().join("body.csv");
    std::fs::write(
        &path,
        "bx_nt,by_nt,bz_nt,rbx_nt,rby_nt,rbz_nt\n1,2,3,4,5,6\n1,2,3,x,5,6\n",
    )
    .unwrap();
    let out = magcal(&[
        "calibrate",
        "--method",
        "vector",
        "--input",
        &path.display().to_string(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("line 3") && err.contains("rbx_nt"), "{err}");
    let out = magcal(&["simulate", "--case", "vector"]);
    assert_eq!(out.status.code(), Some(2));
}
