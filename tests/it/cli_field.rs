//! `magcal field` end to end: the built binary on the 50 development vectors (CSV and JSON
//! output) and on bad input (exit code 2, file, line and column in the message).

use std::path::Path;
use std::process::{Command, Output};

use magcal::cli::field::OUTPUT_COLUMNS;
use magcal::tabular::Table;

const VECTORS: &str = include_str!("../data/igrf/vectors_dev.csv");

fn run(dir: &Path, name: &str, input: &str, extra: &[&str]) -> Output {
    let path = dir.join(name);
    std::fs::write(&path, input).unwrap();
    Command::new(env!("CARGO_BIN_EXE_magcal"))
        .arg("field")
        .arg("--input")
        .arg(&path)
        .args(extra)
        .output()
        .unwrap()
}

/// The vectors as the CLI input (the four input columns) and the expected outputs per row.
fn vectors() -> (String, Vec<[f64; 7]>) {
    let table = Table::parse(VECTORS).unwrap();
    let h = table.header();
    let inputs = ["time", "lat_deg", "lon_deg", "alt_km"].map(|c| h.require(c).unwrap());
    let outputs = [
        "B_north_nT",
        "B_east_nT",
        "B_down_nT",
        "F_nT",
        "B_x_ecef_nT",
        "B_y_ecef_nT",
        "B_z_ecef_nT",
    ]
    .map(|c| h.require(c).unwrap());
    let mut text = String::from("# from vectors_dev.csv\ntime,lat_deg,lon_deg,alt_km\n");
    let mut expected = Vec::new();
    for record in table.records() {
        let r = record.unwrap();
        let cells: Vec<&str> = inputs.iter().map(|&i| r.text(i)).collect();
        text.push_str(&cells.join(","));
        text.push('\n');
        expected.push(outputs.map(|i| r.finite(i).unwrap()));
    }
    (text, expected)
}

#[test]
fn csv_output_matches_the_vectors() {
    let dir = tempfile::tempdir().unwrap();
    let (input, expected) = vectors();
    let out = run(dir.path(), "points.csv", &input, &[]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).unwrap();
    let table = Table::parse(&text).unwrap();
    assert_eq!(
        table.header().names().join(","),
        "time,lat_deg,lon_deg,alt_km,north_nt,east_nt,down_nt,total_nt,x_ecef_nt,y_ecef_nt,z_ecef_nt"
    );
    assert_eq!(table.len(), expected.len());
    let columns = OUTPUT_COLUMNS.map(|c| table.header().require(c).unwrap());
    let input_lines: Vec<&str> = input.lines().skip(2).collect();
    for ((record, want), input_line) in table.records().zip(&expected).zip(input_lines) {
        let r = record.unwrap();
        assert_eq!(r.fields()[..4].join(","), input_line);
        for (i, &column) in columns.iter().enumerate() {
            let got = r.finite(column).unwrap();
            assert!(
                (got - want[i]).abs() <= 1e-3,
                "line {}: {}: {got} vs {}",
                r.line(),
                OUTPUT_COLUMNS[i],
                want[i]
            );
        }
    }
}

#[test]
fn json_output_matches_the_vectors() {
    let dir = tempfile::tempdir().unwrap();
    let (input, expected) = vectors();
    let out = run(dir.path(), "points.csv", &input, &["--format", "json"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let value: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let rows = value.as_array().unwrap();
    assert_eq!(rows.len(), expected.len());
    for (row, want) in rows.iter().zip(&expected) {
        assert!(row["time"].is_string() && row["lat_deg"].is_number());
        assert!(row["lon_deg"].is_number() && row["alt_km"].is_number());
        for (i, c) in OUTPUT_COLUMNS.iter().enumerate() {
            let got = row[c].as_f64().unwrap();
            assert!((got - want[i]).abs() <= 1e-3, "{c}: {got} vs {}", want[i]);
        }
    }
}

#[test]
fn validity_end_is_inclusive() {
    let dir = tempfile::tempdir().unwrap();
    let input = "time,lat_deg,lon_deg,alt_km\n2030-01-01T00:00:00Z,-90,0,100000\n\
                 1900-01-01T00:00:00Z,0,-180,-1000\n";
    let out = run(dir.path(), "ends.csv", input, &[]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(String::from_utf8(out.stdout).unwrap().lines().count(), 3);
}

#[test]
fn bad_input_exits_2_with_line_and_column() {
    let dir = tempfile::tempdir().unwrap();
    let good = "2026-01-01T00:00:00Z,10,20,400";
    let cases = [
        (
            "2026-06-15T00:00:00Z,90.5,0,0",
            "lat_deg",
            "outside [-90, 90]",
        ),
        (
            "2026-06-15T00:00:00Z,-91,0,0",
            "lat_deg",
            "outside [-90, 90]",
        ),
        (
            "2026-06-15T00:00:00Z,0,0,-1000.5",
            "alt_km",
            "outside [-1000, 100000]",
        ),
        (
            "2026-06-15T00:00:00Z,0,0,100001",
            "alt_km",
            "outside [-1000, 100000]",
        ),
        ("2026-06-15T00:00:00Z,nan,0,0", "lat_deg", "not finite"),
        ("2026-06-15T00:00:00Z,0,NaN,0", "lon_deg", "not finite"),
        ("2026-06-15T00:00:00Z,0,0,x", "alt_km", "not a number"),
        ("2026-06-15 12:00,0,0,0", "time", "malformed time"),
        ("2026-13-01T00:00:00Z,0,0,0", "time", "malformed time"),
        (
            "2030-01-02T00:00:00Z,0,0,0",
            "time",
            "outside the validity of IGRF-14",
        ),
        (
            "1899-12-31T00:00:00Z,0,0,0",
            "time",
            "outside the validity of IGRF-14",
        ),
    ];
    for (row, column, reason) in cases {
        let input = format!("time,lat_deg,lon_deg,alt_km\n{good}\n{row}\n{good}\n");
        let out = run(dir.path(), "bad.csv", &input, &[]);
        assert_eq!(out.status.code(), Some(2), "{row}");
        assert!(
            out.stdout.is_empty(),
            "{row}: output written despite the error"
        );
        let stderr = String::from_utf8(out.stderr).unwrap();
        let location = format!("bad.csv: line 3, column \"{column}\"");
        assert!(
            stderr.contains(&location) && stderr.contains(reason),
            "{row}: {stderr}"
        );
        assert_eq!(stderr.trim_end().lines().count(), 1, "{stderr}");
    }
    let out = run(
        dir.path(),
        "short.csv",
        "time,lat_deg,lon_deg,alt_km\n2026-01-01T00:00:00Z,1,2\n",
        &[],
    );
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("short.csv: line 2"));
    let out = run(dir.path(), "nocol.csv", "time,lat_deg,lon_deg\n", &[]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("\"alt_km\""));
}
