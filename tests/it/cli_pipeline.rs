//! The commands as a pipeline, through real pipes between spawned processes: `field` and
//! `reference` write calibration input (`calibrate --input -` reads it), the reference output
//! keeps the telemetry's columns, reference-field and position columns never become channels
//! (the Astro Pi flight file), a pipeline whose first command failed is named bad input, and a
//! reader that closes the pipe early ends every writer quietly.

use std::io::{Read as _, Write as _};
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

use magcal::geomag::igrf::Igrf14;
use magcal::orbit::Ephemeris;
use magcal::reference::reference_field;
use magcal::tabular::Table;
use magcal::time::Epoch;

use crate::support::{Dataset, dataset};

/// The reference-field and position columns `field` and `reference` write: never channels.
const NEVER_CHANNELS: [&str; 16] = [
    "north_nt",
    "east_nt",
    "down_nt",
    "total_nt",
    "x_ecef_nt",
    "y_ecef_nt",
    "z_ecef_nt",
    "rx_nt",
    "ry_nt",
    "rz_nt",
    "x_km",
    "y_km",
    "z_km",
    "lat_deg",
    "lon_deg",
    "alt_km",
];

const ASTROPI: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/tests/data/real/astropi_mk2/astropi_mk2_points.csv"
);

fn magcal() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_magcal"));
    c.env_remove("MAGCAL_EOP_FILE");
    c
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

/// Runs `magcal FIRST | magcal SECOND` with a real pipe; the outputs of both.
fn pipe(first: &[&str], second: &[&str]) -> (Output, Output) {
    let mut a = magcal()
        .args(first)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let b = magcal()
        .args(second)
        .stdin(Stdio::from(a.stdout.take().unwrap()))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let second = b.wait_with_output().unwrap();
    let first = a.wait_with_output().unwrap();
    (first, second)
}

/// `magcal ARGS` with `input` on its standard input.
fn with_stdin(args: &[&str], input: &[u8]) -> Output {
    let mut child = magcal()
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut stdin = child.stdin.take().unwrap();
    let _ = stdin.write_all(input);
    drop(stdin);
    child.wait_with_output().unwrap()
}

fn ok(out: &Output) -> serde_json::Value {
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{:?}: {stderr}", out.status);
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!(
            "{e}: {}",
            String::from_utf8_lossy(&out.stdout[..out.stdout.len().min(400)])
        )
    })
}

/// The geodetic positions of the simulated pass at its telemetry instants, and its telemetry
/// with a temperature column: the points file of `magcal field`.
fn points(data: &Dataset) -> String {
    let table = Table::parse(&data.telemetry_csv).unwrap();
    let times: Vec<Epoch> = table
        .records()
        .map(|r| r.unwrap().epoch(0).unwrap())
        .collect();
    let ephemeris = Ephemeris::from_oem(&data.oem).unwrap();
    let field = reference_field(&ephemeris, Igrf14::get(), &times).unwrap();
    let mut out = String::from("time,lat_deg,lon_deg,alt_km,bx_nt,by_nt,bz_nt,temp_c\n");
    for ((k, line), r) in data.telemetry_csv.lines().skip(1).enumerate().zip(&field) {
        let (time, b) = line.split_once(',').unwrap();
        let g = r.geodetic;
        let temp = 20.0 + (k % 50) as f64 * 0.1;
        out.push_str(&format!(
            "{time},{},{},{},{b},{temp:.1}\n",
            g.lat_deg, g.lon_deg, g.alt_km
        ));
    }
    out
}

/// The estimate is within 3 sigma of the truth, parameter by parameter.
fn within_3_sigma(result: &serde_json::Value, truth: &[f64; 9]) {
    let names: Vec<&str> = result["estimated"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    let b: Vec<f64> = (0..3)
        .map(|i| result["bias"][i].as_f64().unwrap())
        .collect();
    for (i, name) in names.iter().enumerate().take(3) {
        let s3 = result["sigma3"][i].as_f64().unwrap();
        assert!(
            (b[i] - truth[i]).abs() < s3,
            "{name}: {} vs {} ± {s3}",
            b[i],
            truth[i]
        );
    }
}

#[test]
fn field_output_is_calibration_input_through_a_pipe() {
    let dir = tempfile::tempdir().unwrap();
    let data = dataset(3000, 2.0, 7);
    let input = write(dir.path(), "points.csv", &points(&data));
    let (field, calibrate) = pipe(
        &["field", "--input", input.to_str().unwrap()],
        &[
            "calibrate",
            "--input",
            "-",
            "--method",
            "twostep",
            "--sigma-nt",
            "5",
            "--format",
            "json",
        ],
    );
    assert!(field.status.success(), "{:?}", field);
    let result = ok(&calibrate);
    assert_eq!(result["samples"]["used"], 3000);
    within_3_sigma(&result, &data.truth.to_p9());

    // The flight model on the same pipe: temp_c is the only channel.
    let (_, flight) = pipe(
        &["field", "--input", input.to_str().unwrap()],
        &["calibrate", "--input", "-", "--format", "json"],
    );
    let result = ok(&flight);
    within_3_sigma(&result, &data.truth.to_p9());
    let text = String::from_utf8(flight.stdout).unwrap();
    assert!(text.contains("temp_c"), "the channel is reported: {text}");
    for name in NEVER_CHANNELS {
        assert!(!text.contains(name), "{name} appears in the output: {text}");
    }
}

#[test]
fn reference_output_keeps_the_telemetry_and_is_calibration_input() {
    let dir = tempfile::tempdir().unwrap();
    let data = dataset(3000, 2.0, 8);
    let oem = write(dir.path(), "orbit.oem", &data.oem);
    let mut telemetry = String::from("time,bx_nt,by_nt,bz_nt,temp_c\n");
    for (k, line) in data.telemetry_csv.lines().skip(1).enumerate() {
        telemetry.push_str(&format!("{line},{:.1}\n", 20.0 + (k % 40) as f64 * 0.1));
    }
    let times = write(dir.path(), "telemetry.csv", &telemetry);
    let reference = [
        "reference",
        "--ephemeris",
        oem.to_str().unwrap(),
        "--times",
        times.to_str().unwrap(),
    ];

    let out = magcal().args(reference).output().unwrap();
    assert!(out.status.success(), "{out:?}");
    let text = String::from_utf8(out.stdout).unwrap();
    let mut lines = text.lines();
    assert_eq!(
        lines.next().unwrap(),
        "time,bx_nt,by_nt,bz_nt,temp_c,x_km,y_km,z_km,lat_deg,lon_deg,alt_km,rx_nt,ry_nt,rz_nt,r_nt"
    );
    for (got, input) in lines.zip(telemetry.lines().skip(1)) {
        assert!(got.starts_with(&format!("{input},")), "{got} vs {input}");
        assert_eq!(got.split(',').count(), 15);
    }

    let (first, calibrate) = pipe(
        &reference,
        &[
            "calibrate",
            "--input",
            "-",
            "--method",
            "twostep",
            "--sigma-nt",
            "5",
            "--format",
            "json",
        ],
    );
    assert!(first.status.success(), "{first:?}");
    let result = ok(&calibrate);
    assert_eq!(result["samples"]["used"], 3000);
    within_3_sigma(&result, &data.truth.to_p9());

    let (_, flight) = pipe(
        &reference,
        &["calibrate", "--input", "-", "--format", "json"],
    );
    let result = ok(&flight);
    within_3_sigma(&result, &data.truth.to_p9());
    let text = String::from_utf8(flight.stdout).unwrap();
    for name in NEVER_CHANNELS {
        assert!(!text.contains(name), "{name} appears in the output: {text}");
    }

    // A channel option naming a reference column says why it is not one.
    let (_, refused) = pipe(&reference, &["calibrate", "--input", "-", "--aux", "rx_nt"]);
    assert_eq!(refused.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&refused.stderr);
    assert!(
        stderr.contains("<stdin>") && stderr.contains("rx_nt") && stderr.contains("never"),
        "{stderr}"
    );
}

#[test]
fn the_astro_pi_file_calibrates_through_a_pipe() {
    for method in ["twostep", "consistent"] {
        let (field, calibrate) = pipe(
            &["field", "--input", ASTROPI],
            &[
                "calibrate",
                "--input",
                "-",
                "--fit",
                "bias",
                "--method",
                method,
                "--format",
                "json",
            ],
        );
        assert!(field.status.success(), "{field:?}");
        let stderr = String::from_utf8_lossy(&calibrate.stderr);
        assert!(!stderr.contains("panicked"), "{stderr}");
        // Before the damped iteration of issue 22 the bias fit of this file stopped with "fit
        // did not converge" (exit 1), by twostep and by consistent; it must answer.
        let result = ok(&calibrate);
        let calibration = &result;
        assert_eq!(calibration["fit"], "bias", "{method}");
        let used = calibration["samples"]["used"].as_u64().unwrap();
        assert!((10_000..=13_723).contains(&used), "{method}: {used} used");
        let text = String::from_utf8(calibrate.stdout).unwrap();
        for name in NEVER_CHANNELS {
            assert!(
                !text.contains(name),
                "{method}: {name} appears in the output: {text}"
            );
        }
    }
}

/// A bad-input exit: code 2, one message naming the input and what is wrong.
fn bad_input(out: &Output, expected: &[&str]) {
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    for e in expected {
        assert!(stderr.contains(e), "{stderr:?} should contain {e:?}");
    }
}

#[test]
fn empty_or_cut_standard_input_is_named() {
    let calibrate = ["calibrate", "--input", "-", "--fit", "bias"];
    bad_input(&with_stdin(&calibrate, b""), &["<stdin>", "empty"]);
    bad_input(
        &with_stdin(&["field", "--input", "-"], b""),
        &["<stdin>", "empty", "before the pipe"],
    );
    // A writer that stopped in the middle of a line.
    let cut =
        b"time,bx_nt,by_nt,bz_nt,r_nt\n2026-01-01T00:00:00Z,1,2,3,40000\n2026-01-01T00:00:01Z,1,2";
    bad_input(
        &with_stdin(&calibrate, cut),
        &["<stdin>", "line 3", "cut off"],
    );
    // Only the header: the first command failed after writing it.
    bad_input(
        &with_stdin(&calibrate, b"bx_nt,by_nt,bz_nt,r_nt\n"),
        &["<stdin>", "no data rows"],
    );

    // A pipeline whose first command failed: calibrate names its empty input.
    let dir = tempfile::tempdir().unwrap();
    let bad = write(
        dir.path(),
        "bad.csv",
        "time,lat_deg,lon_deg,alt_km,bx_nt,by_nt,bz_nt\n2026-01-01T00:00:00Z,95,0,400,1,2,3\n",
    );
    let (field, calibrate) = pipe(
        &["field", "--input", bad.to_str().unwrap()],
        &["calibrate", "--input", "-"],
    );
    bad_input(&field, &["bad.csv", "line 2", "lat_deg"]);
    bad_input(&calibrate, &["<stdin>", "empty"]);
}

#[test]
fn the_start_up_rows_alone_are_too_few() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(ASTROPI).unwrap();
    let head: Vec<&str> = text.lines().take(4).collect();
    let start = write(dir.path(), "start.csv", &(head.join("\n") + "\n"));
    for method in ["twostep", "consistent"] {
        let (_, calibrate) = pipe(
            &["field", "--input", start.to_str().unwrap()],
            &[
                "calibrate",
                "--input",
                "-",
                "--fit",
                "bias",
                "--method",
                method,
            ],
        );
        bad_input(&calibrate, &["<stdin>", "3 samples", "3 parameters"]);
    }
    let field = magcal()
        .args(["field", "--input", start.to_str().unwrap()])
        .output()
        .unwrap();
    let points = write(
        dir.path(),
        "start_field.csv",
        &String::from_utf8(field.stdout).unwrap(),
    );
    let out = magcal()
        .args([
            "calibrate",
            "--input",
            points.to_str().unwrap(),
            "--fit",
            "bias",
        ])
        .output()
        .unwrap();
    bad_input(&out, &["start_field.csv", "3 samples"]);
}

/// Runs `magcal ARGS | (read one line, close)`: the exit status and stderr of magcal.
fn closed_after_one_line(args: &[&str]) -> (std::process::ExitStatus, String) {
    let mut child = magcal()
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut stdout = child.stdout.take().unwrap();
    let mut first = [0_u8; 1];
    // Wait until the command has written something, then close the pipe.
    let _ = stdout.read(&mut first);
    drop(stdout);
    let out = child.wait_with_output().unwrap();
    (
        out.status,
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn a_closed_pipe_ends_every_writer_quietly() {
    use std::os::unix::process::ExitStatusExt as _;
    let dir = tempfile::tempdir().unwrap();
    let data = dataset(40_000, 0.5, 9);
    let oem = write(dir.path(), "orbit.oem", &data.oem);
    let telemetry = write(dir.path(), "telemetry.csv", &data.telemetry_csv);
    let points = write(dir.path(), "points.csv", &points(&data));
    let out = magcal()
        .args(["field", "--input", points.to_str().unwrap()])
        .output()
        .unwrap();
    let field_csv = write(
        dir.path(),
        "field.csv",
        &String::from_utf8(out.stdout).unwrap(),
    );
    let sim = dir.path().join("sim");
    let commands: Vec<Vec<&str>> = vec![
        vec!["field", "--input", points.to_str().unwrap()],
        vec![
            "field",
            "--input",
            points.to_str().unwrap(),
            "--format",
            "json",
        ],
        vec![
            "reference",
            "--ephemeris",
            oem.to_str().unwrap(),
            "--times",
            telemetry.to_str().unwrap(),
        ],
        vec![
            "reference",
            "--ephemeris",
            oem.to_str().unwrap(),
            "--times",
            telemetry.to_str().unwrap(),
            "--format",
            "json",
        ],
        vec![
            "calibrate",
            "--input",
            field_csv.to_str().unwrap(),
            "--method",
            "twostep",
        ],
        vec![
            "calibrate",
            "--input",
            field_csv.to_str().unwrap(),
            "--format",
            "json",
        ],
        vec![
            "simulate",
            "--runs",
            "8",
            "--duration-h",
            "1",
            "--step-s",
            "10",
            "--format",
            "json",
        ],
        vec![
            "simulate",
            "--write-dataset",
            sim.to_str().unwrap(),
            "--duration-h",
            "0.5",
            "--step-s",
            "10",
        ],
        vec!["openapi"],
        vec!["--help"],
    ];
    for args in &commands {
        let (status, stderr) = closed_after_one_line(args);
        assert!(!stderr.contains("panicked"), "{args:?}: {stderr}");
        assert!(!stderr.contains("Broken pipe"), "{args:?}: {stderr}");
        let quiet = status.code() == Some(0) || status.signal() == Some(13);
        assert!(quiet, "{args:?}: {status:?} {stderr}");
    }
}

/// The pass's orbit as geodetic positions every 10 s (full precision), from 5 minutes before
/// its first sample to 5 minutes after its last.
fn geodetic_positions(data: &Dataset) -> String {
    let ephemeris = Ephemeris::from_oem(&data.oem).unwrap();
    let start = data.first.checked_add_ns(-300_000_000_000).unwrap();
    let count = (data.last.unix_ns() - start.unix_ns()) / 10_000_000_000 + 31;
    let times: Vec<Epoch> = (0..count)
        .map(|k| start.checked_add_ns(k * 10_000_000_000).unwrap())
        .collect();
    let field = reference_field(&ephemeris, Igrf14::get(), &times).unwrap();
    let mut out = String::from("# GPS fixes\ntime,lat_deg,lon_deg,alt_km,fix\n");
    for (t, r) in times.iter().zip(&field) {
        let g = r.geodetic;
        out.push_str(&format!("{t},{},{},{},3\n", g.lat_deg, g.lon_deg, g.alt_km));
    }
    out
}

#[test]
fn a_csv_of_geodetic_positions_is_an_ephemeris() {
    let dir = tempfile::tempdir().unwrap();
    let data = dataset(1500, 2.0, 10);
    let oem = write(dir.path(), "orbit.oem", &data.oem);
    let geodetic = write(dir.path(), "gps.csv", &geodetic_positions(&data));
    let times = write(dir.path(), "telemetry.csv", &data.telemetry_csv);
    let run = |ephemeris: &Path| {
        let out = magcal()
            .args(["reference", "--ephemeris", ephemeris.to_str().unwrap()])
            .args(["--times", times.to_str().unwrap()])
            .output()
            .unwrap();
        assert!(out.status.success(), "{out:?}");
        let text = String::from_utf8(out.stdout).unwrap();
        text.lines()
            .skip(1)
            .map(|l| {
                l.split(',')
                    .skip(4)
                    .map(|v| v.parse::<f64>().unwrap())
                    .collect::<Vec<f64>>()
            })
            .collect::<Vec<_>>()
    };
    let (from_oem, from_gps) = (run(&oem), run(&geodetic));
    assert_eq!(from_oem.len(), 1500);
    for (a, b) in from_oem.iter().zip(&from_gps) {
        for c in 0..3 {
            assert!((a[c] - b[c]).abs() < 1e-3, "position {a:?} vs {b:?}");
        }
        assert!((a[9] - b[9]).abs() < 0.05, "|R| {} vs {}", a[9], b[9]);
    }

    // Through the pipe: the GPS positions calibrate as the OEM does.
    let (_, calibrate) = pipe(
        &[
            "reference",
            "--ephemeris",
            geodetic.to_str().unwrap(),
            "--times",
            times.to_str().unwrap(),
        ],
        &[
            "calibrate",
            "--input",
            "-",
            "--method",
            "twostep",
            "--format",
            "json",
        ],
    );
    within_3_sigma(&ok(&calibrate), &data.truth.to_p9());

    // Bad files name the line and column; a geodetic CSV takes no frame but ITRF.
    let cases = [
        (
            "2026-06-01T00:00:10Z,91,0,500",
            "line 4, column \"lat_deg\"",
        ),
        ("2026-06-01T00:00:00Z,10,0,500", "line 4, column \"time\""),
        (
            "2026-06-01T00:00:10Z,10,east,500",
            "line 4, column \"lon_deg\"",
        ),
    ];
    for (row, want) in cases {
        let text =
            format!("# GPS\ntime,lat_deg,lon_deg,alt_km\n2026-06-01T00:00:00Z,10,0,500\n{row}\n");
        let bad = write(dir.path(), "bad_gps.csv", &text);
        let out = magcal()
            .args(["reference", "--ephemeris", bad.to_str().unwrap()])
            .args(["--times", times.to_str().unwrap()])
            .output()
            .unwrap();
        bad_input(&out, &["bad_gps.csv", want]);
    }
    let out = magcal()
        .args(["reference", "--ephemeris", geodetic.to_str().unwrap()])
        .args(["--frame", "GCRF", "--times", times.to_str().unwrap()])
        .output()
        .unwrap();
    bad_input(&out, &["gps.csv", "ITRF"]);
}

#[test]
fn the_astro_pi_positions_are_an_ephemeris_for_its_telemetry() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(ASTROPI).unwrap();
    let mut telemetry = String::new();
    for line in text.lines() {
        let cells: Vec<&str> = line.split(',').collect();
        telemetry.push_str(&format!("{},{}\n", cells[0], cells[4..].join(",")));
    }
    let times = write(dir.path(), "astropi_telemetry.csv", &telemetry);
    let reference = [
        "reference",
        "--ephemeris",
        ASTROPI,
        "--times",
        times.to_str().unwrap(),
    ];
    // At the logged instants the interpolated position is the logged one: the field is the
    // one `magcal field` gives at the logged coordinates.
    let out = magcal().args(reference).output().unwrap();
    assert!(out.status.success(), "{out:?}");
    let by_reference = String::from_utf8(out.stdout).unwrap();
    let out = magcal()
        .args(["field", "--input", ASTROPI])
        .output()
        .unwrap();
    let by_field = String::from_utf8(out.stdout).unwrap();
    assert!(by_reference.starts_with("time,bx_nt,by_nt,bz_nt,temp_c,x_km,"));
    let mut rows = 0;
    for (a, b) in by_reference.lines().skip(1).zip(by_field.lines().skip(1)) {
        let r_nt: f64 = a.rsplit(',').next().unwrap().parse().unwrap();
        let total_nt: f64 = b.split(',').nth(11).unwrap().parse().unwrap();
        assert!((r_nt - total_nt).abs() < 0.01, "{a} vs {b}");
        rows += 1;
    }
    assert_eq!(rows, 13_723);
    // And it is calibration input (the centered estimator: no iteration to converge).
    let (_, calibrate) = pipe(
        &reference,
        &[
            "calibrate",
            "--input",
            "-",
            "--fit",
            "bias",
            "--method",
            "centered",
            "--format",
            "json",
        ],
    );
    let result = ok(&calibrate);
    assert_eq!(result["fit"], "bias");
    assert_eq!(result["samples"]["total"], 13_723);
}
