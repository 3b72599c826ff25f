//! `magcal reference` end to end: the binary on OEM, TLE and CSV ephemerides.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use magcal::geomag::FieldModel;
use magcal::geomag::igrf::Igrf14;
use magcal::time::Epoch;

const SAMPLE: &str = include_str!("../data/ephemeris/sample_oem.txt");
const HEADER: &str = "time,x_km,y_km,z_km,lat_deg,lon_deg,alt_km,rx_nt,ry_nt,rz_nt,r_nt";

struct Dir(tempfile::TempDir);

impl Dir {
    fn new() -> Self {
        Self(tempfile::tempdir().unwrap())
    }

    fn file(&self, name: &str, text: &str) -> PathBuf {
        let p = self.0.path().join(name);
        std::fs::write(&p, text).unwrap();
        p
    }
}

fn magcal(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_magcal"))
        .args(args)
        .env_remove("MAGCAL_EOP_FILE")
        .output()
        .unwrap()
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// The output columns of every row (after the columns of the times file, which the header
/// must list before [`HEADER`]'s output columns).
fn rows(out: &Output) -> Vec<Vec<f64>> {
    let text = String::from_utf8(out.stdout.clone()).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap();
    let outputs = HEADER.strip_prefix("time").unwrap();
    assert!(
        header.starts_with("time") && header.ends_with(outputs),
        "{header}"
    );
    let skip = header.split(',').count() - 10;
    lines
        .map(|l| {
            l.split(',')
                .skip(skip)
                .map(|v| v.parse::<f64>().unwrap())
                .collect()
        })
        .collect()
}

#[test]
fn oem_reference_field_as_csv() {
    let d = Dir::new();
    let oem = d.file("sample_oem.txt", SAMPLE);
    let times = d.file(
        "times.csv",
        "time,note\n2026-01-01T00:00:00Z,a\n2026-01-01T00:00:30.5Z,b\n2026-01-01T00:02:00Z,c\n",
    );
    let out = magcal(&["reference", "--ephemeris", s(&oem), "--times", s(&times)]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    // The degree note is ours; nothing from satkit reaches stderr.
    assert!(
        stderr.contains("magcal: note:") && stderr.contains("has 3"),
        "{stderr}"
    );
    assert!(!stderr.contains("Warning"), "{stderr}");
    // The columns of the times file come first, as they are.
    let text = String::from_utf8(out.stdout.clone()).unwrap();
    assert_eq!(
        text.lines().next().unwrap(),
        format!("time,note{}", HEADER.strip_prefix("time").unwrap())
    );
    assert!(
        text.lines()
            .nth(2)
            .unwrap()
            .starts_with("2026-01-01T00:00:30.5Z,b,")
    );
    let rows = rows(&out);
    assert_eq!(rows.len(), 3);
    let model = Igrf14::get();
    // At the tabulated instants the ITRF radius is the state's (rotation keeps lengths).
    let radius = |row: &Vec<f64>| (row[0] * row[0] + row[1] * row[1] + row[2] * row[2]).sqrt();
    let last = (6730.0f64.powi(2) + 598.0f64.powi(2) + 694.0f64.powi(2)).sqrt();
    assert!(
        (radius(&rows[0]) - 6778.137).abs() < 1e-5,
        "{}",
        radius(&rows[0])
    );
    assert!(
        (radius(&rows[2]) - last).abs() < 1e-5,
        "{}",
        radius(&rows[2])
    );
    assert!(
        (6778.0..last).contains(&radius(&rows[1])),
        "{}",
        radius(&rows[1])
    );
    for row in &rows {
        assert!((380.0..440.0).contains(&row[5]), "altitude {}", row[5]);
        let b = (row[6] * row[6] + row[7] * row[7] + row[8] * row[8]).sqrt();
        assert!((b - row[9]).abs() < 2e-3, "|R| {b} vs {}", row[9]);
        assert!((15_000.0..65_000.0).contains(&row[9]), "{}", row[9]);
    }
    // The printed field is the model's at the printed position (to the printed digits).
    let t = Epoch::parse_rfc3339("2026-01-01T00:02:00Z").unwrap();
    let want = model
        .field_ecef_nt(t, [rows[2][0], rows[2][1], rows[2][2]])
        .unwrap();
    for c in 0..3 {
        assert!(
            (rows[2][6 + c] - want[c]).abs() < 0.01,
            "{:?} vs {want:?}",
            &rows[2][6..9]
        );
    }

    let json = magcal(&[
        "reference",
        "--ephemeris",
        s(&oem),
        "--times",
        s(&times),
        "--format",
        "json",
    ]);
    assert!(json.status.success());
    let doc: serde_json::Value = serde_json::from_slice(&json.stdout).unwrap();
    assert_eq!(doc["model"], model.name());
    assert_eq!(doc["ephemeris"]["kind"], "oem");
    assert_eq!(doc["ephemeris"]["frames"][0], "EME2000");
    assert_eq!(doc["samples"].as_array().unwrap().len(), 3);
    let ned = doc["samples"][0]["field_ned_nt"].as_array().unwrap();
    let n: f64 = ned
        .iter()
        .map(|v| v.as_f64().unwrap().powi(2))
        .sum::<f64>()
        .sqrt();
    assert!((n - rows[0][9]).abs() < 1e-3);
}

#[test]
fn bad_inputs_exit_2_naming_file_and_line() {
    let d = Dir::new();
    let oem = d.file("sample_oem.txt", SAMPLE);
    let times = d.file(
        "times.csv",
        "time\n2026-01-01T00:01:00Z\n2026-01-01T03:00:00Z\n",
    );
    let out = magcal(&["reference", "--ephemeris", s(&oem), "--times", s(&times)]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("times.csv: line 3, column \"time\": no ephemeris covers 2026-01-01T03:00:00Z: usable span 2026-01-01T00:00:00Z to 2026-01-01T00:02:00Z"), "{err}");

    let bad = d.file(
        "bad_oem.txt",
        &SAMPLE.replace("REF_FRAME = EME2000", "REF_FRAME = MOD"),
    );
    let ok_times = d.file("ok.csv", "time\n2026-01-01T00:01:00Z\n");
    let out = magcal(&["reference", "--ephemeris", s(&bad), "--times", s(&ok_times)]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("bad_oem.txt: line 9, REF_FRAME: "), "{err}");

    let sv = d.file(
        "sv.csv",
        "time,x_km,y_km,z_km\n2026-01-01T00:00:00Z,7000,0,0\n2026-01-01T00:02:00Z,7000,10,0\n",
    );
    let out = magcal(&["reference", "--ephemeris", s(&sv), "--times", s(&ok_times)]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--frame"));
    let out = magcal(&[
        "reference",
        "--ephemeris",
        s(&oem),
        "--frame",
        "GCRF",
        "--times",
        s(&ok_times),
    ]);
    assert_eq!(out.status.code(), Some(2));
    let out = magcal(&[
        "reference",
        "--ephemeris",
        s(&sv),
        "--frame",
        "ITRF",
        "--times",
        s(&ok_times),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // ITRF state vectors are used as given.
    assert!((rows(&out)[0][0] - 7000.0).abs() < 1e-6);

    let no_time = d.file("no_time.csv", "t\n2026-01-01T00:01:00Z\n");
    let out = magcal(&["reference", "--ephemeris", s(&oem), "--times", s(&no_time)]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("no_time.csv: line 1, column \"time\""));
}

#[test]
fn tle_input_and_an_eop_file() {
    let d = Dir::new();
    let tle = d.file(
        "iss.tle",
        "ISS (ZARYA)\n1 25544U 98067A   08264.51782528 -.00002182  00000-0 -11606-4 0  2927\n\
         2 25544  51.6416 247.4627 0006703 130.5360 325.0288 15.72125391563537\n",
    );
    let times = d.file("times.csv", "time\n2008-09-20T13:25:40.104192Z\n");
    let plain = magcal(&["reference", "--ephemeris", s(&tle), "--times", s(&times)]);
    assert!(
        plain.status.success(),
        "{}",
        String::from_utf8_lossy(&plain.stderr)
    );
    let a = rows(&plain)[0].clone();
    assert!((a[5] - 350.0).abs() < 60.0, "altitude {}", a[5]);

    // A finals2000A row pair with UT1 − UTC = −0.5 s turns the Earth back by 7.5″: a shift of
    // about 0.23 km at this radius, along the equator.
    let line = |date: &str, mjd: f64| {
        format!(
            "{date} {mjd:8.2} I {:9.6}{:9.6} {:9.6}{:9.6}  I{:10.7}{:10.7} {:7.4}{:7.4}  I {:9.3}{:9.3} {:9.3}{:9.3}",
            0.0, 0.0001, 0.0, 0.0001, -0.5, 0.00001, 0.0, 0.0, 0.0, 0.1, 0.0, 0.1
        )
    };
    let eop = d.file(
        "finals2000A.all",
        &format!(
            "{}\n{}\n",
            line("080920", 54_729.0),
            line("080921", 54_730.0)
        ),
    );
    let with = magcal(&[
        "reference",
        "--ephemeris",
        s(&tle),
        "--times",
        s(&times),
        "--eop",
        s(&eop),
    ]);
    assert!(
        with.status.success(),
        "{}",
        String::from_utf8_lossy(&with.stderr)
    );
    let b = rows(&with)[0].clone();
    let shift = ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt();
    let rho = a[0].hypot(a[1]);
    let expected = rho * 0.5 * 7.292_115e-5;
    assert!(
        (shift - expected).abs() < 0.01 * expected,
        "{shift} vs {expected}"
    );
    assert!((a[2] - b[2]).abs() < 1e-6);

    let broken = d.file("broken.all", "080920 54729.00 I  x.000000\n");
    let out = magcal(&[
        "reference",
        "--ephemeris",
        s(&tle),
        "--times",
        s(&times),
        "--eop",
        s(&broken),
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("broken.all: EOP file line 1"));
}
