//! `magcal calibrate` end to end: the built binary on the golden cases, both reference column
//! forms, the JSON layout, and bad input (exit code 2, one line naming line and column).

use crate::common;

use std::path::Path;
use std::process::{Command, Output};

use common::{data_path, golden_expected, nums};
use serde_json::Value;

fn magcal(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_magcal"))
        .args(args)
        .output()
        .expect("run magcal")
}

/// Writes the golden CSV with the column names of the CLI contract (values byte-identical).
fn golden_as_cli_csv(dir: &Path, name: &str) -> String {
    let text = std::fs::read_to_string(data_path(&format!("golden/{name}"))).unwrap();
    let body = text.split_once('\n').unwrap().1;
    let path = dir.join(name);
    std::fs::write(&path, format!("bx_nt,by_nt,bz_nt,r_nt\n{body}")).unwrap();
    path.display().to_string()
}

fn run_json(args: &[&str]) -> Value {
    let out = magcal(args);
    assert!(
        out.status.success(),
        "magcal {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("JSON output")
}

fn params(v: &Value) -> Vec<f64> {
    let b = nums(&v["bias"]);
    let d: Vec<Vec<f64>> = v["d"].as_array().unwrap().iter().map(nums).collect();
    vec![
        b[0], b[1], b[2], d[0][0], d[1][1], d[2][2], d[0][1], d[0][2], d[1][2],
    ]
}

fn assert_close(label: &str, got: &[f64], want: &[f64], sigma: &[f64], tol: f64) {
    for i in 0..want.len() {
        assert!(
            (got[i] - want[i]).abs() < tol * sigma[i],
            "{label} {i}: {} vs {}",
            got[i],
            want[i]
        );
    }
}

#[test]
fn golden_cases_through_the_cli() {
    let dir = tempfile::tempdir().unwrap();
    let exp = golden_expected();
    let fixed = [
        "--sigma-nt",
        "0.5",
        "--tolerance",
        "1e-12",
        "--no-robust",
        "--format",
        "json",
    ];
    for (case, file, tol) in [
        ("B_sphere", "B_sphere.csv", 1e-6),
        ("C_sphere_constH", "C_sphere_constH.csv", 1e-4),
    ] {
        let path = golden_as_cli_csv(dir.path(), file);
        let r = &exp["cases"][case]["results"];
        for (method, key_b, key_d, key_s) in [
            ("twostep", "b_twostep", "D6_twostep", "sigma_bD_twostep"),
            ("consistent", "b", "D6", "sigma_bD"),
        ] {
            let block = if method == "twostep" {
                &r["H"]
            } else {
                &r["consistent"]
            };
            let mut args = vec!["calibrate", "--input", &path, "--method", method];
            args.extend(fixed);
            let v = run_json(&args);
            let mut want = nums(&block[key_b]);
            want.extend(nums(&block[key_d]));
            let sigma = nums(&block[key_s]);
            assert_close(&format!("{case} {method}"), &params(&v), &want, &sigma, tol);
            let sigma3 = nums(&v["sigma3"]);
            for i in 0..9 {
                assert!((sigma3[i] / (3.0 * sigma[i]) - 1.0).abs() < tol.max(1e-6));
            }
            assert_eq!(v["method"], method);
            assert_eq!(v["fit"], "symmetric");
            assert_eq!(v["converged"], true);
            assert_eq!(v["covariance"].as_array().unwrap().len(), 9);
            assert!(
                v["covariance"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .all(|row| row.as_array().unwrap().len() == 9)
            );
            assert_eq!(v["samples"]["used"], 2000);
            assert_eq!(v["samples"]["rejected"], 0);
            assert!(v["condition_number"].as_f64().unwrap() > 1.0);
            assert!(
                v["residual_rms"]["after"].as_f64().unwrap()
                    < v["residual_rms"]["before"].as_f64().unwrap()
            );
            assert!(v["warnings"].is_array());
        }
    }
    // Case F, bias fit: the 9-parameter layout with zeros for D, and the estimated list.
    let path = golden_as_cli_csv(dir.path(), "F_biasonly.csv");
    let mut args = vec![
        "calibrate",
        "--input",
        &path,
        "--method",
        "twostep",
        "--fit",
        "bias",
    ];
    args.extend(fixed);
    let v = run_json(&args);
    let r = &exp["cases"]["F_biasonly"]["results"]["H"];
    assert_close(
        "F twostep",
        &nums(&v["bias"]),
        &nums(&r["b_twostep"]),
        &nums(&r["sigma_b"]),
        1e-6,
    );
    assert_eq!(v["estimated"], serde_json::json!(["b1", "b2", "b3"]));
    assert!(params(&v)[3..].iter().all(|x| *x == 0.0));
    assert!(nums(&v["sigma3"])[3..].iter().all(|x| *x == 0.0));
    assert_eq!(v["iterations"], 3);
}

#[test]
fn reference_vector_columns_and_extra_columns() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(data_path("golden/B_sphere.csv")).unwrap();
    let mut csv = String::from("time,bx_nt,by_nt,bz_nt,rx_nt,ry_nt,rz_nt,temp_c\n");
    for (k, line) in text.lines().skip(1).enumerate() {
        let v: Vec<&str> = line.split(',').collect();
        // Put the whole magnitude on x: only |R| matters.
        csv.push_str(&format!(
            "2026-01-01T00:{:02}:{:02}Z,{},{},{},{},0,0,21.5\n",
            k / 60 % 60,
            k % 60,
            v[0],
            v[1],
            v[2],
            v[3]
        ));
    }
    let path = dir.path().join("vec.csv");
    std::fs::write(&path, csv).unwrap();
    let p = path.display().to_string();
    let v = run_json(&[
        "calibrate",
        "--input",
        &p,
        "--sigma-nt",
        "0.5",
        "--format",
        "json",
    ]);
    let exp = golden_expected();
    let r = &exp["cases"]["B_sphere"]["results"]["consistent"];
    let mut want = nums(&r["b"]);
    want.extend(nums(&r["D6"]));
    // Default tolerance 1e-10 and robust mode on: the same estimate to well within 1e-3 sigma.
    assert_close(
        "vector columns",
        &params(&v),
        &want,
        &nums(&r["sigma_bD"]),
        1e-3,
    );
    assert_eq!(v["method"], "consistent");

    let out = magcal(&["calibrate", "--input", &p, "--sigma-nt", "0.5"]);
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(
        text.contains("D23") && text.contains("chi-square") && text.contains("warnings"),
        "{text}"
    );
}

fn assert_bad_input(content: &str, expected: &[&str]) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad.csv");
    std::fs::write(&path, content).unwrap();
    let out = magcal(&[
        "calibrate",
        "--input",
        &path.display().to_string(),
        "--sigma-nt",
        "1",
    ]);
    assert_eq!(
        out.status.code(),
        Some(2),
        "stderr: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let err = String::from_utf8(out.stderr).unwrap();
    assert_eq!(
        err.trim_end().lines().count(),
        1,
        "one line expected: {err}"
    );
    assert!(err.contains("bad.csv"), "{err}");
    for e in expected {
        assert!(err.contains(e), "{err:?} should contain {e:?}");
    }
}

#[test]
fn bad_input_exits_with_code_2_and_names_line_and_column() {
    let good_row = "100,200,300,400\n";
    let rows = good_row.repeat(20);
    assert_bad_input(
        &format!("bx_nt,by_nt,r_nt\n{rows}"),
        &["column \"bz_nt\"", "missing"],
    );
    assert_bad_input(
        &format!("bx_nt,by_nt,bz_nt\n{}", "1,2,3\n".repeat(20)),
        &["r_nt"],
    );
    assert_bad_input(
        &format!("bx_nt,by_nt,bz_nt,r_nt\n{rows}1,abc,3,4\n"),
        &["line 22", "column \"by_nt\"", "abc"],
    );
    assert_bad_input(
        &format!("bx_nt,by_nt,bz_nt,r_nt\n1,2,NaN,4\n{rows}"),
        &["line 2", "column \"bz_nt\"", "not finite"],
    );
    assert_bad_input(
        &format!("bx_nt,by_nt,bz_nt,r_nt\n{rows}1,2,3,inf\n"),
        &["line 22", "column \"r_nt\""],
    );
    assert_bad_input(
        &format!("bx_nt,by_nt,bz_nt,r_nt\n{rows}1,2,3\n"),
        &["line 22", "expected 4 fields"],
    );
    assert_bad_input("", &["empty"]);
    assert_bad_input("bx_nt,by_nt,bz_nt,r_nt\n", &["no data rows"]);
    assert_bad_input(
        &format!("bx_nt,by_nt,bz_nt,r_nt\n{}", good_row.repeat(5)),
        &["5 samples", "9 parameters"],
    );
    assert_bad_input(
        &format!("bx_nt,by_nt,bz_nt,r_nt\n{rows}1,2,3,-4\n"),
        &["line 22", "column \"r_nt\"", "positive"],
    );
    let out = magcal(&["calibrate", "--input", "/nonexistent/x.csv"]);
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn compare_against_the_truth() {
    let dir = tempfile::tempdir().unwrap();
    let input = data_path("../../data/examples/sphere.csv");
    let out = magcal(&[
        "calibrate",
        "--input",
        &input.display().to_string(),
        "--sigma-nt",
        "50",
        "--format",
        "json",
    ]);
    assert!(out.status.success());
    let cal = dir.path().join("cal.json");
    std::fs::write(&cal, &out.stdout).unwrap();
    let truth = dir.path().join("truth.json");
    let d = [
        [0.05, 0.01, -0.02],
        [0.01, -0.03, 0.015],
        [-0.02, 0.015, 0.04],
    ];
    std::fs::write(
        &truth,
        serde_json::json!({"b_nt": [800.0, -1200.0, 500.0], "d": d}).to_string(),
    )
    .unwrap();
    let out = magcal(&[
        "compare",
        "--calibration",
        &cal.display().to_string(),
        "--truth",
        &truth.display().to_string(),
    ]);
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(
        text.contains("every estimated parameter within 3 sigma"),
        "{text}"
    );
    // A wrong truth is flagged.
    std::fs::write(
        &truth,
        serde_json::json!({"b_nt": [900.0, -1200.0, 500.0], "d": d}).to_string(),
    )
    .unwrap();
    let out = magcal(&[
        "compare",
        "--calibration",
        &cal.display().to_string(),
        "--truth",
        &truth.display().to_string(),
    ]);
    assert!(
        String::from_utf8(out.stdout)
            .unwrap()
            .contains("MORE THAN 3 SIGMA")
    );
    std::fs::write(&truth, "{\"b_nt\": [1, 2]}").unwrap();
    let out = magcal(&[
        "compare",
        "--calibration",
        &cal.display().to_string(),
        "--truth",
        &truth.display().to_string(),
    ]);
    assert_eq!(out.status.code(), Some(2));
}
