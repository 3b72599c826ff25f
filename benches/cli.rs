//! The command line at the core's speed, measured as a user runs it: the whole process (start,
//! read, compute, write) of the release binary, on files generated once in a temp dir.
//!
//! - `cli/calibrate_twostep/100000`: `magcal calibrate --method twostep` on 10⁵ samples
//!   (`bx_nt,by_nt,bz_nt,r_nt` at full `f64` precision, the slow case for the parser);
//! - `cli/field_csv/200000`: `magcal field` on 2·10⁵ points, CSV written to a pipe that a
//!   reader drains (points/s);
//! - `cli/reference_into_calibrate/1000000`: `magcal reference --ephemeris orbit.oem --times
//!   telemetry.csv | magcal calibrate --input -` on the 10⁶-sample pass of `benches/scale.rs`
//!   (10 Hz, telemetry at 0.001 nT), whose service job (`scale/job_end_to_end`) is the
//!   comparison; `cli/reference_into_calibrate_sigma/1000000` the same with `--sigma-nt`
//!   given, as the job's sensor gives it.
//!
//! Run: `cargo bench --bench cli` (a few minutes; `MAGCAL_BENCH_PIPELINE=N` changes the
//! pipeline's size; `MAGCAL_BENCH_INPUTS=DIR` writes the inputs to DIR and stops, for
//! running the commands by hand).
//!
//! `MAGCAL_BENCH_PAIRED=RUNS` measures the ratio itself instead (a harness figure, not
//! criterion): it starts `magcal serve` on a SQLite file, ingests the pass, and then runs, in
//! turn, RUNS times, the service's job over the pass (`scale/job_end_to_end`: from submission
//! to success) and the σ-given pipeline on the same pass, so that both see the same moments of
//! a machine whose speed drifts by a third within minutes; it prints the best and median of
//! each and the median of the paired ratios (`cli/pipeline_vs_job/N`).

#[path = "../tests/it/support/mod.rs"]
mod support;

#[path = "common/pass.rs"]
mod pass;

#[path = "common/service.rs"]
mod service;

use std::fmt::Write as _;
use std::io::Read as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use criterion::{Criterion, Throughput};
use magcal::geomag::igrf::Igrf14;
use magcal::orbit::Ephemeris;
use magcal::reference::reference_field;
use magcal::time::Epoch;
use pass::quantized;
use support::{Dataset, dataset};

const BIN: &str = env!("CARGO_BIN_EXE_magcal");

/// The pass's reference field at its samples.
fn reference(data: &Dataset) -> Vec<magcal::reference::ReferenceSample> {
    let times: Vec<Epoch> = data
        .telemetry_csv
        .lines()
        .skip(1)
        .map(|l| Epoch::parse_rfc3339(l.split(',').next().unwrap()).unwrap())
        .collect();
    let ephemeris = Ephemeris::from_oem(&data.oem).unwrap();
    reference_field(&ephemeris, Igrf14::get(), &times).unwrap()
}

/// Calibration samples `bx_nt,by_nt,bz_nt,r_nt` at full precision.
fn samples_csv(data: &Dataset) -> String {
    let mut out = String::from("bx_nt,by_nt,bz_nt,r_nt\n");
    for (line, r) in data.telemetry_csv.lines().skip(1).zip(reference(data)) {
        let b = line.split_once(',').unwrap().1;
        let _ = writeln!(out, "{b},{}", r.magnitude_nt);
    }
    out
}

/// Field points `time,lat_deg,lon_deg,alt_km` at full precision.
fn points_csv(data: &Dataset) -> String {
    let mut out = String::from("time,lat_deg,lon_deg,alt_km\n");
    for (line, r) in data.telemetry_csv.lines().skip(1).zip(reference(data)) {
        let time = line.split(',').next().unwrap();
        let g = r.geodetic;
        let _ = writeln!(out, "{time},{},{},{}", g.lat_deg, g.lon_deg, g.alt_km);
    }
    out
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

/// Runs `magcal ARGS`, its output drained and dropped; panics unless it succeeds.
fn run(args: &[&str]) {
    let out = Command::new(BIN)
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Runs `magcal FIRST` with its standard output read to the end by this process.
fn run_drained(args: &[&str]) -> usize {
    let mut child = Command::new(BIN)
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut stdout = child.stdout.take().unwrap();
    let mut buffer = vec![0_u8; 1 << 20];
    let mut total = 0;
    loop {
        match stdout.read(&mut buffer) {
            Ok(0) => break,
            Ok(n) => total += n,
            Err(e) => panic!("{e}"),
        }
    }
    assert!(child.wait().unwrap().success(), "{args:?}");
    total
}

/// Runs `magcal FIRST | magcal SECOND`; panics unless both succeed.
fn run_pipe(first: &[&str], second: &[&str]) {
    let mut a = Command::new(BIN)
        .args(first)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let b = Command::new(BIN)
        .args(second)
        .stdin(Stdio::from(a.stdout.take().unwrap()))
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .output()
        .unwrap();
    assert!(
        b.status.success(),
        "{second:?}: {}",
        String::from_utf8_lossy(&b.stderr)
    );
    assert!(a.wait().unwrap().success(), "{first:?}");
}

/// The files of the pipeline and the pass's σ.
struct Pipeline<'a> {
    oem: &'a str,
    telemetry: &'a str,
    sigma: &'a str,
}

impl Pipeline<'_> {
    /// Runs the σ-given pipeline once; returns its wall time, s.
    fn run(&self) -> f64 {
        let t = Instant::now();
        run_pipe(
            &[
                "reference",
                "--ephemeris",
                self.oem,
                "--times",
                self.telemetry,
            ],
            &["calibrate", "--input", "-", "--sigma-nt", self.sigma],
        );
        t.elapsed().as_secs_f64()
    }
}

/// The median of `v` (the upper one of an even count).
fn median(v: &[f64]) -> f64 {
    let mut sorted = v.to_vec();
    sorted.sort_by(f64::total_cmp);
    sorted[sorted.len() / 2]
}

/// `MAGCAL_BENCH_PAIRED`: the service's job and the pipeline on the same pass, in turn, `runs`
/// times (see the module documentation); the database lives in `dir`.
fn paired(runs: usize, pass: &Dataset, pipeline: &Pipeline<'_>, dir: &Path) {
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap();
    let database = dir.join("paired.db");
    let csv = quantized(&pass.telemetry_csv);
    runtime.block_on(async {
        let server = support::binary::Binary::start(&database, &[]);
        service::setup(&server, "mag", pass).await;
        let (status, body) = server
            .post_body("/satellites/sat/sensors/mag/telemetry", "text/csv", csv)
            .await;
        assert_eq!(status, 200, "{body}");
        // A fresh process, as `postgres` times its jobs: the ingest's memory is not the job's.
        let server = server.restart(&[]);
        let (mut jobs, mut pipes) = (Vec::new(), Vec::new());
        for _ in 0..runs {
            jobs.push(service::job(&server, "mag", pass).await);
            pipes.push(pipeline.run());
        }
        let ratios: Vec<f64> = pipes.iter().zip(&jobs).map(|(p, j)| p / j).collect();
        let best = |v: &[f64]| v.iter().copied().fold(f64::INFINITY, f64::min);
        println!(
            "cli/pipeline_vs_job/{}: pipeline (σ given) best {:.3} s, median {:.3} s; job \
             (SQLite) best {:.3} s, median {:.3} s; paired ratios median {:.2}, best/best \
             {:.2}; {runs} pairs, pipeline {pipes:.3?}, job {jobs:.3?}",
            pass.telemetry_csv.lines().count() - 1,
            best(&pipes),
            median(&pipes),
            best(&jobs),
            median(&jobs),
            median(&ratios),
            best(&pipes) / best(&jobs),
        );
    });
    let _ = std::fs::remove_file(&database);
}

fn main() {
    let pipeline: usize = std::env::var("MAGCAL_BENCH_PIPELINE")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(1_000_000);
    let dir = tempfile::tempdir().unwrap();
    // `MAGCAL_BENCH_INPUTS=DIR`: the inputs are written to DIR and kept (for profiling the
    // commands by hand), and nothing is measured.
    let keep = std::env::var_os("MAGCAL_BENCH_INPUTS").map(PathBuf::from);
    let base = keep.clone().unwrap_or_else(|| dir.path().to_path_buf());
    eprintln!("generating the inputs in {} ...", base.display());
    let small = dataset(100_000, 1.0, 3);
    let samples = write(&base, "samples.csv", &samples_csv(&small));
    let points = write(&base, "points.csv", &points_csv(&dataset(200_000, 0.5, 4)));
    let pass = dataset(pipeline, 0.1, 7);
    let oem = write(&base, "orbit.oem", &pass.oem);
    let telemetry = write(&base, "telemetry.csv", &quantized(&pass.telemetry_csv));
    let sigma = format!("{}", pass.sigma_nt);
    if keep.is_some() {
        return;
    }
    let s = |p: &PathBuf| p.to_str().unwrap().to_string();
    let (samples, points, oem, telemetry) = (s(&samples), s(&points), s(&oem), s(&telemetry));
    if let Some(runs) = std::env::var("MAGCAL_BENCH_PAIRED")
        .ok()
        .and_then(|v| v.parse().ok())
    {
        let pipeline = Pipeline {
            oem: &oem,
            telemetry: &telemetry,
            sigma: &sigma,
        };
        paired(runs, &pass, &pipeline, base.as_path());
        return;
    }
    drop(pass);

    let mut c = Criterion::default()
        .configure_from_args()
        .warm_up_time(Duration::from_secs(2));
    let mut group = c.benchmark_group("cli");
    group.sample_size(20);
    group.throughput(Throughput::Elements(100_000));
    group.bench_function("calibrate_twostep/100000", |b| {
        b.iter(|| run(&["calibrate", "--input", &samples, "--method", "twostep"]))
    });
    group.throughput(Throughput::Elements(200_000));
    group.bench_function("field_csv/200000", |b| {
        b.iter(|| run_drained(&["field", "--input", &points]))
    });
    group.sample_size(10);
    group.measurement_time(Duration::from_secs(15));
    group.throughput(Throughput::Elements(pipeline as u64));
    group.bench_function(format!("reference_into_calibrate/{pipeline}"), |b| {
        b.iter(|| {
            run_pipe(
                &["reference", "--ephemeris", &oem, "--times", &telemetry],
                &["calibrate", "--input", "-"],
            )
        })
    });
    // The job knows the sensor's noise (its `noise_sigma_nt`, the pass's σ): the same
    // information given to the command.
    group.bench_function(format!("reference_into_calibrate_sigma/{pipeline}"), |b| {
        b.iter(|| {
            run_pipe(
                &["reference", "--ephemeris", &oem, "--times", &telemetry],
                &["calibrate", "--input", "-", "--sigma-nt", &sigma],
            )
        })
    });
    group.finish();
    c.final_summary();
}
