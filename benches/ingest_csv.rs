//! The telemetry CSV parser alone, without HTTP or storage, on 10^6 samples of the form
//! `magcal simulate` writes and the scale bench ingests (10 Hz, millisecond instants, the
//! field rounded to 0.001 nT, e.g. `2026-01-01T00:00:00.100Z,21000.125,-3200.250,40100.000`):
//! - `lines`: the line-by-line reader (`LineSplitter` and `CsvTelemetry`, one thread), what
//!   NDJSON-style streaming of a CSV costs;
//! - `pieces/1_thread`: `CsvIngest` cutting the text into 1 MiB pieces, parsed one after the
//!   other and reassembled;
//! - `pieces/2_threads`: the same with the pieces parsed on two threads, as the service does
//!   on its blocking pool while the body arrives.
//!
//! Run: `cargo bench --bench ingest_csv`.

use std::fmt::Write as _;
use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use magcal::telemetry::csv::CsvTelemetry;
use magcal::telemetry::csv_chunks::{CsvChunk, CsvIngest, CsvPiece};
use magcal::telemetry::{LineSplitter, TelemetryBatch, TelemetryError};

const SAMPLES: usize = 1_000_000;
/// The size of the body's chunks as they arrive (hyper hands out up to 16 KiB or so).
const ARRIVAL: usize = 16 << 10;

/// 10^6 samples at 10 Hz from 2026-01-01T00:00:00Z, a slowly turning field with a little
/// deterministic jitter, rounded to 0.001 nT.
fn text() -> String {
    let mut out = String::with_capacity(SAMPLES * 60);
    out.push_str("time,bx_nt,by_nt,bz_nt\n");
    let mut seed: u64 = 7;
    for k in 0..SAMPLES {
        seed = seed.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1);
        let jitter = (seed >> 40) as f64 / (1u64 << 24) as f64 * 10.0 - 5.0;
        let phase = k as f64 * 1e-4;
        let (ms, s) = ((k % 10) * 100, k / 10);
        let _ = writeln!(
            out,
            "2026-01-{:02}T{:02}:{:02}:{:02}.{ms:03}Z,{:.3},{:.3},{:.3}",
            1 + s / 86_400,
            (s / 3600) % 24,
            (s / 60) % 60,
            s % 60,
            21_000.0 * phase.cos() + jitter,
            -3_200.0 * phase.sin() - jitter,
            40_100.0 + jitter,
        );
    }
    out
}

fn by_lines(bytes: &[u8]) -> Result<TelemetryBatch, TelemetryError> {
    let mut splitter = LineSplitter::new();
    let mut csv = CsvTelemetry::new();
    let mut samples = Vec::new();
    let mut on_line = |n: usize, t: &str| -> Result<(), TelemetryError> {
        samples.extend(csv.line(n, t)?);
        Ok(())
    };
    for part in bytes.chunks(ARRIVAL) {
        splitter.push(part, &mut on_line)?;
    }
    splitter.finish(&mut on_line)?;
    Ok(TelemetryBatch {
        samples,
        aux: csv.into_aux(),
    })
}

fn pieces(bytes: &[u8]) -> (CsvIngest, Vec<CsvPiece>) {
    let mut ingest = CsvIngest::default();
    let mut pieces = Vec::new();
    for part in bytes.chunks(ARRIVAL) {
        pieces.extend(ingest.push(part).unwrap());
    }
    pieces.extend(ingest.finish().unwrap());
    (ingest, pieces)
}

fn by_pieces(bytes: &[u8], threads: usize) -> TelemetryBatch {
    let (mut ingest, pieces) = pieces(bytes);
    let results: Vec<Result<CsvChunk, TelemetryError>> = if threads <= 1 {
        pieces.into_iter().map(CsvPiece::parse).collect()
    } else {
        let per = pieces.len().div_ceil(threads).max(1);
        let mut groups: Vec<Vec<CsvPiece>> = Vec::new();
        let mut pieces = pieces.into_iter().peekable();
        while pieces.peek().is_some() {
            groups.push(pieces.by_ref().take(per).collect());
        }
        std::thread::scope(|s| {
            let handles: Vec<_> = groups
                .into_iter()
                .map(|group| {
                    s.spawn(move || group.into_iter().map(CsvPiece::parse).collect::<Vec<_>>())
                })
                .collect();
            handles
                .into_iter()
                .flat_map(|h| h.join().unwrap())
                .collect()
        })
    };
    for r in results {
        ingest.accept(r).unwrap();
    }
    ingest.into_batch().unwrap()
}

fn bench(c: &mut Criterion) {
    let text = text();
    let bytes = text.as_bytes();
    assert_eq!(by_lines(bytes).unwrap().samples.len(), SAMPLES);
    assert_eq!(
        by_pieces(bytes, 2).samples,
        by_lines(bytes).unwrap().samples
    );
    let mut g = c.benchmark_group("ingest_csv");
    g.throughput(Throughput::Elements(SAMPLES as u64));
    g.sample_size(10);
    g.measurement_time(Duration::from_secs(8));
    g.bench_function("lines", |b| b.iter(|| by_lines(black_box(bytes)).unwrap()));
    g.bench_function("pieces/1_thread", |b| {
        b.iter(|| by_pieces(black_box(bytes), 1))
    });
    g.bench_function("pieces/2_threads", |b| {
        b.iter(|| by_pieces(black_box(bytes), 2))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
