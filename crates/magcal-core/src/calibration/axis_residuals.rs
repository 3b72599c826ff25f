//! Per-axis residual series of a vector calibration, binned for plots: the residual of each
//! body axis ([`crate::calibration::VectorCalibration::body_residual`], nT) against time, in
//! one streaming pass over the samples.
//!
//! An [`AxisAccumulator`] keeps [`TIME_BINS`] equal time bins over the samples' span (the
//! same bins as the scalar series of [`super::residuals`] over the same instants); each bin
//! holds the sample count and, per axis, the mean, min, max and root mean square. The RMS of
//! a bin is kept (not only the mean) so that re-binned series still give the RMS over all
//! samples exactly: `sqrt(Σ n_i rms_i² / Σ n_i)` ([`AxisResidualSeries::rms_nt`]).
//!
//! Stored form ([`AxisResidualSeries::to_bytes`], little-endian, format 1):
//!
//! ```text
//! "MCAR" u16 format=1 u16 0
//! i64 start_ns  i64 bin_ns  u32 TIME_BINS  u32 bin count  u64 skipped
//! bins, 60 bytes each: u32 index, u64 samples, 3 × (f32 mean, min, max, rms)
//! ```
//!
//! Single precision keeps a full series under 125 kB; re-binning ([`AxisResidualSeries::time_bins`])
//! merges consecutive fine bins in groups of ⌈TIME_BINS/N⌉ as the scalar series does.

use super::residuals::{Indexed, MergeInto, ResidualError, TIME_BINS, TimeGrid, merge_groups};

const MAGIC: &[u8; 4] = b"MCAR";
const FORMAT: u16 = 1;
const BIN_BYTES: usize = 60;

/// Mean, min, max and RMS of one axis' residual over the samples of a bin, nT.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisStats {
    /// Mean, nT.
    pub mean: f64,
    /// Smallest value, nT.
    pub min: f64,
    /// Largest value, nT.
    pub max: f64,
    /// Root mean square, nT.
    pub rms: f64,
}

/// One non-empty time bin: its index, its samples and the statistics of the three body axes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisBin {
    /// 0-based bin index (fine or re-binned, as given).
    pub index: u32,
    /// Samples in the bin (at least 1).
    pub samples: u64,
    /// Body x, y and z.
    pub axes: [AxisStats; 3],
}

/// A re-binned time bin: `[start_ns, end_ns)` (Unix nanoseconds, UTC) and its bin.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisTimeBin {
    /// Start of the bin (inclusive), Unix ns.
    pub start_ns: i64,
    /// End of the bin (exclusive), Unix ns.
    pub end_ns: i64,
    /// Samples and residuals.
    pub bin: AxisBin,
}

/// The binned per-axis residuals of a vector calibration (see the module documentation).
#[derive(Debug, Clone, PartialEq)]
pub struct AxisResidualSeries {
    /// Start of the first time bin (the first sample), Unix ns.
    pub start_ns: i64,
    /// Width of a fine time bin, ns (at least 1).
    pub bin_ns: i64,
    /// The non-empty fine time bins, ascending index `< TIME_BINS`.
    pub time: Vec<AxisBin>,
    /// Samples not binned because a value was not finite.
    pub skipped: u64,
}

/// Running sums of one axis.
#[derive(Debug, Clone, Copy)]
struct AxisAcc {
    sum: f64,
    sum_sq: f64,
    min: f64,
    max: f64,
}

impl AxisAcc {
    const EMPTY: AxisAcc = AxisAcc {
        sum: 0.0,
        sum_sq: 0.0,
        min: f64::INFINITY,
        max: f64::NEG_INFINITY,
    };

    fn merge(&mut self, s: &AxisStats, w: f64) {
        self.sum += s.mean * w;
        self.sum_sq += s.rms * s.rms * w;
        self.min = self.min.min(s.min);
        self.max = self.max.max(s.max);
    }

    fn stats(&self, samples: u64) -> AxisStats {
        let n = samples as f64;
        let mean = (self.sum / n).clamp(self.min, self.max);
        // The RMS is at least |mean| and at most the largest |value|.
        let bound = self.min.abs().max(self.max.abs());
        let rms = (self.sum_sq / n).max(0.0).sqrt().clamp(mean.abs(), bound);
        AxisStats {
            mean,
            min: self.min,
            max: self.max,
            rms,
        }
    }
}

/// Running sums of one bin.
#[derive(Debug, Clone, Copy)]
struct BinAcc {
    samples: u64,
    axes: [AxisAcc; 3],
}

impl MergeInto<AxisBin> for BinAcc {
    const EMPTY: BinAcc = BinAcc {
        samples: 0,
        axes: [AxisAcc::EMPTY; 3],
    };

    fn merge(&mut self, b: &AxisBin) {
        let w = b.samples as f64;
        self.samples += b.samples;
        for (acc, s) in self.axes.iter_mut().zip(&b.axes) {
            acc.merge(s, w);
        }
    }

    fn bin(&self, index: u32) -> Option<AxisBin> {
        (self.samples > 0).then(|| AxisBin {
            index,
            samples: self.samples,
            axes: self.axes.map(|a| a.stats(self.samples)),
        })
    }
}

impl Indexed for AxisBin {
    fn index(&self) -> u32 {
        self.index
    }
}

/// Bins per-axis residuals one sample at a time; memory is fixed, whatever the number of
/// samples.
#[derive(Debug, Clone)]
pub struct AxisAccumulator {
    start_ns: i64,
    bin_ns: i64,
    time: Vec<BinAcc>,
    skipped: u64,
}

impl AxisAccumulator {
    /// An accumulator for samples from `first_ns` to `last_ns` (Unix ns, inclusive); the bins
    /// are those of [`super::residuals::Accumulator::new`] for the same span.
    pub fn new(first_ns: i64, last_ns: i64) -> Self {
        let grid = TimeGrid::spanning(first_ns, last_ns);
        Self {
            start_ns: grid.start_ns,
            bin_ns: grid.bin_ns,
            time: vec![BinAcc::EMPTY; TIME_BINS],
            skipped: 0,
        }
    }

    /// Adds one sample: its instant (Unix ns; outside the span it goes to the first or last
    /// bin) and its residual along the body x, y and z axes (nT). A sample with a value that
    /// is not finite is counted as skipped and not binned.
    pub fn push(&mut self, time_ns: i64, residual_nt: [f64; 3]) {
        if !residual_nt.iter().all(|v| v.is_finite()) {
            self.skipped += 1;
            return;
        }
        let grid = TimeGrid {
            start_ns: self.start_ns,
            bin_ns: self.bin_ns,
        };
        let t = grid.bin_of(time_ns);
        let sample = AxisBin {
            index: 0,
            samples: 1,
            axes: residual_nt.map(|v| AxisStats {
                mean: v,
                min: v,
                max: v,
                rms: v.abs(),
            }),
        };
        self.time[t].merge(&sample);
    }

    /// The binned series.
    pub fn finish(self) -> AxisResidualSeries {
        AxisResidualSeries {
            start_ns: self.start_ns,
            bin_ns: self.bin_ns,
            time: self
                .time
                .iter()
                .enumerate()
                .filter_map(|(i, a)| a.bin(i as u32))
                .collect(),
            skipped: self.skipped,
        }
    }
}

impl AxisResidualSeries {
    /// Samples binned (skipped ones excluded).
    pub fn samples(&self) -> u64 {
        self.time.iter().map(|b| b.samples).sum()
    }

    /// The RMS of each axis' residual over every binned sample, nT (0 without samples).
    pub fn rms_nt(&self) -> [f64; 3] {
        let n = self.samples().max(1) as f64;
        std::array::from_fn(|i| {
            let s: f64 = self
                .time
                .iter()
                .map(|b| b.samples as f64 * b.axes[i].rms * b.axes[i].rms)
                .sum();
            (s / n).sqrt()
        })
    }

    /// The series in at most `points` bins (1 to [`TIME_BINS`]), empty bins left out.
    pub fn time_bins(&self, points: usize) -> Result<Vec<AxisTimeBin>, ResidualError> {
        let grid = TimeGrid {
            start_ns: self.start_ns,
            bin_ns: self.bin_ns,
        };
        let groups = grid.groups(points)?;
        Ok(merge_groups::<AxisBin, BinAcc>(&self.time, groups.group)
            .into_iter()
            .map(|bin| {
                let (start_ns, end_ns) = groups.edges(bin.index);
                AxisTimeBin {
                    start_ns,
                    end_ns,
                    bin,
                }
            })
            .collect())
    }

    /// The stored form (see the module documentation).
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(40 + BIN_BYTES * self.time.len());
        out.extend_from_slice(MAGIC);
        out.extend_from_slice(&FORMAT.to_le_bytes());
        out.extend_from_slice(&0u16.to_le_bytes());
        out.extend_from_slice(&self.start_ns.to_le_bytes());
        out.extend_from_slice(&self.bin_ns.to_le_bytes());
        out.extend_from_slice(&(TIME_BINS as u32).to_le_bytes());
        out.extend_from_slice(&(self.time.len() as u32).to_le_bytes());
        out.extend_from_slice(&self.skipped.to_le_bytes());
        for b in &self.time {
            out.extend_from_slice(&b.index.to_le_bytes());
            out.extend_from_slice(&b.samples.to_le_bytes());
            for a in &b.axes {
                for v in [a.mean, a.min, a.max, a.rms] {
                    out.extend_from_slice(&(v as f32).to_le_bytes());
                }
            }
        }
        out
    }

    /// Reads the stored form back; an error names the byte offset of what is wrong.
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, ResidualError> {
        let error = |offset: usize, what: String| ResidualError::Malformed { offset, what };
        let mut at = 0usize;
        let mut take = |n: usize| -> Result<(usize, &[u8]), ResidualError> {
            let start = at;
            let end = at
                .checked_add(n)
                .filter(|&e| e <= bytes.len())
                .ok_or_else(|| {
                    error(
                        start,
                        format!("truncated: {n} bytes needed, {} left", bytes.len() - start),
                    )
                })?;
            at = end;
            Ok((start, &bytes[start..end]))
        };
        fn le<const N: usize>(b: &[u8]) -> [u8; N] {
            let mut a = [0u8; N];
            a.copy_from_slice(b);
            a
        }
        if take(4)?.1 != MAGIC {
            return Err(error(
                0,
                "not a per-axis residual series (no MCAR magic)".into(),
            ));
        }
        let format = u16::from_le_bytes(le(take(2)?.1));
        if format != FORMAT {
            return Err(error(4, format!("format {format}, only {FORMAT} is known")));
        }
        take(2)?;
        let start_ns = i64::from_le_bytes(le(take(8)?.1));
        let (offset, raw) = take(8)?;
        let bin_ns = i64::from_le_bytes(le(raw));
        if bin_ns < 1 {
            return Err(error(offset, format!("time bin width {bin_ns} ns")));
        }
        let (offset, raw) = take(4)?;
        let fine = u32::from_le_bytes(le(raw)) as usize;
        if fine != TIME_BINS {
            return Err(error(
                offset,
                format!("bin count {fine}, expected {TIME_BINS}"),
            ));
        }
        let (offset, raw) = take(4)?;
        let n = u32::from_le_bytes(le(raw)) as usize;
        if n > TIME_BINS {
            return Err(error(offset, format!("{n} bins, at most {TIME_BINS}")));
        }
        let skipped = u64::from_le_bytes(le(take(8)?.1));
        let mut time: Vec<AxisBin> = Vec::with_capacity(n);
        for _ in 0..n {
            let (offset, raw) = take(BIN_BYTES)?;
            let index = u32::from_le_bytes(le(&raw[..4]));
            let samples = u64::from_le_bytes(le(&raw[4..12]));
            let v: [f64; 12] = std::array::from_fn(|i| {
                f64::from(f32::from_le_bytes(le(&raw[12 + 4 * i..16 + 4 * i])))
            });
            let axes: [AxisStats; 3] = std::array::from_fn(|a| AxisStats {
                mean: v[4 * a],
                min: v[4 * a + 1],
                max: v[4 * a + 2],
                rms: v[4 * a + 3],
            });
            let ordered = |s: &AxisStats| s.min <= s.mean && s.mean <= s.max && s.rms >= 0.0;
            let problem = if index as usize >= TIME_BINS {
                Some(format!("bin index {index}, at most {}", TIME_BINS - 1))
            } else if time.last().is_some_and(|p| p.index >= index) {
                Some(format!("bin index {index} not ascending"))
            } else if samples == 0 {
                Some("a bin without samples".to_string())
            } else if !v.iter().all(|x| x.is_finite()) {
                Some("a value that is not finite".to_string())
            } else if !axes.iter().all(ordered) {
                Some("min ≤ mean ≤ max and rms ≥ 0 do not hold".to_string())
            } else {
                None
            };
            if let Some(what) = problem {
                return Err(error(offset, what));
            }
            time.push(AxisBin {
                index,
                samples,
                axes,
            });
        }
        if at != bytes.len() {
            return Err(error(
                at,
                format!("{} bytes after the end", bytes.len() - at),
            ));
        }
        Ok(AxisResidualSeries {
            start_ns,
            bin_ns,
            time,
            skipped,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn series() -> (AxisResidualSeries, Vec<[f64; 3]>) {
        let mut acc = AxisAccumulator::new(0, 9_999);
        let mut values = Vec::new();
        for k in 0..10_000i64 {
            let x = (k as f64 * 0.01).sin() * 3.0;
            let r = [x, 0.5 * x + 1.0, -(k % 7) as f64];
            values.push(r);
            acc.push(k, r);
        }
        acc.push(5, [f64::NAN, 0.0, 0.0]);
        (acc.finish(), values)
    }

    #[test]
    fn rms_survives_rebinning_and_the_stored_form() {
        let (s, values) = series();
        assert_eq!(s.samples(), 10_000);
        assert_eq!(s.skipped, 1);
        let want: [f64; 3] = std::array::from_fn(|i| {
            (values.iter().map(|r| r[i] * r[i]).sum::<f64>() / values.len() as f64).sqrt()
        });
        let back = AxisResidualSeries::from_bytes(&s.to_bytes()).unwrap();
        for points in [1, 7, 400, TIME_BINS] {
            let bins = back.time_bins(points).unwrap();
            assert!(bins.len() <= points);
            let merged = AxisResidualSeries {
                time: bins.iter().map(|b| b.bin).collect(),
                ..back.clone()
            };
            let rms = merged.rms_nt();
            for i in 0..3 {
                assert!(
                    (rms[i] - want[i]).abs() <= 1e-6 * want[i],
                    "points {points}, axis {i}: {} vs {}",
                    rms[i],
                    want[i]
                );
            }
            for b in &bins {
                for a in &b.bin.axes {
                    assert!(a.min <= a.mean && a.mean <= a.max && a.rms >= a.mean.abs());
                }
            }
        }
        let one = back.time_bins(1).unwrap();
        assert_eq!(one.len(), 1);
        assert_eq!(one[0].bin.axes[2].min, -6.0);
        assert_eq!(one[0].bin.axes[2].max, 0.0);
    }

    #[test]
    fn damaged_bytes_are_refused_naming_the_offset() {
        let (s, _) = series();
        let bytes = s.to_bytes();
        let err = AxisResidualSeries::from_bytes(&bytes[..bytes.len() - 3]).unwrap_err();
        assert!(matches!(err, ResidualError::Malformed { .. }), "{err}");
        let mut bad = bytes.clone();
        bad[0] = b'X';
        let err = AxisResidualSeries::from_bytes(&bad).unwrap_err();
        assert_eq!(
            err,
            ResidualError::Malformed {
                offset: 0,
                what: "not a per-axis residual series (no MCAR magic)".into()
            }
        );
        let mut bad = bytes.clone();
        // The samples of the first bin (header 40 bytes, then u32 index).
        bad[44..52].copy_from_slice(&0u64.to_le_bytes());
        let err = AxisResidualSeries::from_bytes(&bad).unwrap_err();
        assert_eq!(
            err,
            ResidualError::Malformed {
                offset: 40,
                what: "a bin without samples".into()
            }
        );
        assert_eq!(s.time_bins(0), Err(ResidualError::ZeroPoints));
        assert!(s.time_bins(TIME_BINS + 1).is_err());
    }
}
