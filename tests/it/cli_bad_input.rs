//! The `magcal` binary on hostile input: every malformed file is exit code 2 with one error line
//! naming the file and the place, never a panic (101) or an abort. Covers the time strings that
//! used to panic (`é12345`, `2026-06-01T00:00:ñ00000`), over-long lines, bytes that are not
//! UTF-8, and an MCAP file whose header declares a 4 GiB string, read under a tight
//! address-space limit.

use crate::mcap_util;

use std::path::Path;
use std::process::{Command, Output};

use mcap_util::{fixture, runtime, store_with};

/// Time strings that made the RFC 3339 parser slice inside a multi-byte character.
const PANIC_TIMES: [&str; 4] = [
    "é12345",
    "2026-06-01T00:00:ñ00000",
    "2026-06-01T00:00:00€00",
    "ñ2026-06-01T00:00:00+01:00",
];

fn magcal(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_magcal"))
        .args(args)
        .output()
        .expect("run magcal")
}

/// Asserts exit code 2 and one `magcal: error:` line that contains every `needle`.
fn assert_bad_input(out: &Output, what: &str, needles: &[&str]) {
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{what}: {stderr}");
    let errors: Vec<&str> = stderr
        .lines()
        .filter(|l| l.starts_with("magcal: error:"))
        .collect();
    assert_eq!(errors.len(), 1, "{what}: {stderr}");
    for needle in needles {
        assert!(
            errors[0].contains(needle),
            "{what}: {needle:?} not in {stderr}"
        );
    }
}

fn write(dir: &Path, name: &str, bytes: impl AsRef<[u8]>) -> String {
    let path = dir.join(name);
    std::fs::write(&path, bytes).unwrap();
    path.to_str().unwrap().to_string()
}

#[test]
fn field_reference_and_calibrate_reject_panic_prone_times_with_exit_2() {
    let dir = tempfile::tempdir().unwrap();
    let times_ok = write(dir.path(), "times.csv", "time\n2026-01-01T00:00:30Z\n");
    let oem = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/ephemeris/sample_oem.txt"
    );
    for (i, t) in PANIC_TIMES.iter().enumerate() {
        let points = write(
            dir.path(),
            &format!("points{i}.csv"),
            format!("time,lat_deg,lon_deg,alt_km\n2026-01-01T00:00:00Z,0,0,0\n{t},0,0,0\n"),
        );
        let out = magcal(&["field", "--input", &points]);
        assert_bad_input(&out, t, &[&points, "line 3", "\"time\"", t]);

        let times = write(dir.path(), &format!("times{i}.csv"), format!("time\n{t}\n"));
        let out = magcal(&["reference", "--ephemeris", oem, "--times", &times]);
        assert_bad_input(&out, t, &[&times, "line 2", t]);

        let vectors = write(
            dir.path(),
            &format!("vectors{i}.csv"),
            format!("time,x_km,y_km,z_km\n2026-01-01T00:00:00Z,7000,0,0\n{t},7000,10,0\n"),
        );
        let out = magcal(&[
            "reference",
            "--ephemeris",
            &vectors,
            "--kind",
            "csv",
            "--frame",
            "GCRF",
            "--times",
            &times_ok,
        ]);
        assert_bad_input(&out, t, &[&vectors, "line 3", t]);

        let mangled_oem = std::fs::read_to_string(oem)
            .unwrap()
            .replace("2026-01-01T00:01:00.000 ", &format!("{t} "));
        let mangled = write(dir.path(), &format!("oem{i}.txt"), mangled_oem);
        let out = magcal(&["reference", "--ephemeris", &mangled, "--times", &times_ok]);
        assert_bad_input(&out, t, &[&mangled, "line 18"]);

        let samples = write(
            dir.path(),
            &format!("samples{i}.csv"),
            format!("bx_nt,by_nt,bz_nt,r_nt\n1,2,3,4\n{t},2,3,4\n"),
        );
        let out = magcal(&["calibrate", "--input", &samples]);
        assert_bad_input(&out, t, &[&samples, "line 3", "\"bx_nt\""]);
    }
}

#[test]
fn long_lines_and_binary_files_are_bad_input() {
    let dir = tempfile::tempdir().unwrap();
    let long = write(
        dir.path(),
        "long.csv",
        format!(
            "time,lat_deg,lon_deg,alt_km\n2026-01-01T00:00:00Z,{},0,0\n",
            "1".repeat(70_000)
        ),
    );
    let out = magcal(&["field", "--input", &long]);
    assert_bad_input(&out, "long line", &[&long, "line 2", "65536"]);
    let out = magcal(&["calibrate", "--input", &long]);
    assert_bad_input(&out, "long line", &[&long]);

    let binary = write(dir.path(), "binary.csv", b"time\n\xff\xfe\x00\n");
    let out = magcal(&["field", "--input", &binary]);
    assert_bad_input(&out, "field", &[&binary, "UTF-8"]);
    // calibrate reads in blocks of lines, and names the line.
    let out = magcal(&["calibrate", "--input", &binary]);
    assert_bad_input(&out, "calibrate", &[&binary, "line 2", "UTF-8"]);
    let tle = write(
        dir.path(),
        "bad.tle",
        "1 00005U 58002B   00179.78495062  .00000023  00000-0  28098-4 0  475é\n\
         2 00005  34.2682 348.7242 1859667 331.7664  19.3264 10.82419157413667\n",
    );
    let times = write(dir.path(), "times.csv", "time\n2000-06-28T00:00:00Z\n");
    let out = magcal(&[
        "reference",
        "--ephemeris",
        &tle,
        "--kind",
        "tle",
        "--times",
        &times,
    ]);
    assert_bad_input(&out, "non-ASCII TLE", &[&tle, "line 1"]);
}

/// The 21-byte file of the issue: magic, then a header record of 4 bytes whose profile string
/// declares 0xFFFFFFFF bytes.
const HEADER_STRING_4GIB: [u8; 21] = [
    0x89, b'M', b'C', b'A', b'P', b'0', b'\r', b'\n', 0x01, 4, 0, 0, 0, 0, 0, 0, 0, 0xFF, 0xFF,
    0xFF, 0xFF,
];

/// Runs `magcal import mcap FILE` with at most `limit_kib` KiB of address space.
fn import_under_limit(file: &str, db: &Path, limit_kib: u64) -> Output {
    let bin = env!("CARGO_BIN_EXE_magcal");
    Command::new("sh")
        .arg("-c")
        .arg(format!(
            "ulimit -v {limit_kib} && exec \"$0\" import mcap \"$1\" --satellite sat-1 --sensor mag-1 --database \"$2\""
        ))
        .arg(bin)
        .arg(file)
        .arg(db)
        .output()
        .expect("run magcal under ulimit")
}

#[test]
fn mcap_with_huge_declared_lengths_is_exit_2_under_a_tight_address_space_limit() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("magcal.db");
    runtime().block_on(async { store_with(&db, &["mag-1"]).await.close().await });
    // 400 MB: far below the 4 GiB the header string declares.
    const LIMIT_KIB: u64 = 400_000;

    // The control: a good file imports under the same limit, so the limit itself is workable.
    let good = fixture("ros2_magneticfield_lz4.mcap");
    let out = import_under_limit(good.to_str().unwrap(), &db, LIMIT_KIB);
    assert!(
        out.status.success(),
        "good file under the limit: {}",
        String::from_utf8_lossy(&out.stderr)
    );

    let file = write(dir.path(), "header4gib.mcap", HEADER_STRING_4GIB);
    let out = import_under_limit(&file, &db, LIMIT_KIB);
    assert_bad_input(
        &out,
        "21-byte file",
        &[
            &file,
            "malformed header record",
            "field profile",
            "4294967295",
        ],
    );

    // The same trick in a schema's name, a channel's topic and a metadata map, each declaring
    // a length far beyond its record.
    let mut schema = Vec::from(&HEADER_STRING_4GIB[..8]);
    schema.extend_from_slice(&[0x01, 8, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0]);
    schema.extend_from_slice(&[0x03, 10, 0, 0, 0, 0, 0, 0, 0, 1, 0]);
    schema.extend_from_slice(&[0xF0, 0xFF, 0xFF, 0xFF, 0, 0, 0, 0]);
    let file = write(dir.path(), "schema.mcap", &schema);
    let out = import_under_limit(&file, &db, LIMIT_KIB);
    assert_bad_input(
        &out,
        "schema name",
        &[&file, "malformed schema record", "field name"],
    );

    let mut metadata = Vec::from(&HEADER_STRING_4GIB[..8]);
    metadata.extend_from_slice(&[0x01, 8, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0]);
    metadata.extend_from_slice(&[0x0C, 17, 0, 0, 0, 0, 0, 0, 0, 1, 0, 0, 0, b'm']);
    metadata.extend_from_slice(&[8, 0, 0, 0, 0xFF, 0xFF, 0xFF, 0x7F, 0, 0, 0, 0]);
    let file = write(dir.path(), "metadata.mcap", &metadata);
    let out = import_under_limit(&file, &db, LIMIT_KIB);
    assert_bad_input(
        &out,
        "metadata key",
        &[&file, "malformed metadata record", "metadata key"],
    );
}
