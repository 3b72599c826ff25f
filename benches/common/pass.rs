//! The benchmarks' telemetry bodies, shared by `scale`, `postgres` and `cli`: the simulated pass
//! rounded to an instrument resolution, and split into bodies.
#![allow(dead_code)]

use std::fmt::Write as _;

/// The dataset's telemetry rounded to 0.001 nT.
pub fn quantized(csv: &str) -> String {
    let mut out = String::with_capacity(csv.len() / 2);
    for (k, line) in csv.lines().enumerate() {
        if k == 0 {
            out.push_str(line);
            out.push('\n');
            continue;
        }
        let mut fields = line.split(',');
        let time = fields.next().unwrap();
        out.push_str(time);
        for f in fields {
            let v: f64 = f.parse().unwrap();
            let _ = write!(out, ",{v:.3}");
        }
        out.push('\n');
    }
    out
}

/// Splits a CSV into bodies of at most `lines` data lines, each with the header.
pub fn bodies(csv: &str, lines: usize) -> Vec<String> {
    let mut it = csv.lines();
    let header = it.next().unwrap();
    let data: Vec<&str> = it.collect();
    data.chunks(lines)
        .map(|c| {
            let mut b = String::with_capacity(c.len() * 64);
            b.push_str(header);
            b.push('\n');
            for l in c {
                b.push_str(l);
                b.push('\n');
            }
            b
        })
        .collect()
}
