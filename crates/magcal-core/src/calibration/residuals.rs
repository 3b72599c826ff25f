//! Scalar residual series of a calibration, binned for plots: the residual |B_k| − |R_k|
//! before and |(I+D)B_k − b| − |R_k| after calibration (nT), summarised by time, by dipole
//! latitude and as histograms, in one streaming pass over the samples.
//!
//! An [`Accumulator`] takes the samples one at a time ([`Accumulator::push`]) and keeps only
//! fixed-size bins: [`TIME_BINS`] equal time bins over the samples' span, [`LATITUDE_BINS`]
//! dipole-latitude bins of [`LATITUDE_BIN_DEG`] from −90° to 90°, and two histograms of
//! [`HISTOGRAM_BINS`] bins over ±[`HISTOGRAM_HALF_WIDTH_RMS`] times the residual RMS of the
//! calibration (values outside count as `below` or `above`). Each bin holds the sample count,
//! the mean dipole latitude and the mean, min and max of both residuals.
//!
//! A [`ResidualSeries`] (what [`Accumulator::finish`] gives) is stored compactly
//! ([`ResidualSeries::to_bytes`], little-endian, single-precision values) and re-binned for an
//! answer of at most N points ([`ResidualSeries::time_bins`], [`ResidualSeries::latitude_bins`],
//! [`ResidualSeries::histograms`]): consecutive fine bins are merged in groups of ⌈F/N⌉ (F the
//! fine bin count), the mean weighted by the counts, min of the mins, max of the maxes, counts
//! summed. Empty bins are not kept (time and latitude) so a window with gaps has fewer bins.

use super::linalg::norm3;
use super::model::Params;

/// Fine time bins over the samples' span (the most points a time series can be re-binned to).
pub const TIME_BINS: usize = 2000;
/// Width of a dipole-latitude bin, deg.
pub const LATITUDE_BIN_DEG: f64 = 2.0;
/// Dipole-latitude bins from −90° to 90°.
pub const LATITUDE_BINS: usize = 90;
/// Bins of each histogram.
pub const HISTOGRAM_BINS: usize = 64;
/// Half-width of the histograms' range, in units of the calibration's residual RMS (before,
/// respectively after).
pub const HISTOGRAM_HALF_WIDTH_RMS: f64 = 4.0;

/// The residuals of one sample, nT: `(|B| − |R|, |(I+D)B − b| − |R|)` for the estimate `p`.
pub fn residual_pair(
    measured_nt: &[f64; 3],
    reference_magnitude_nt: f64,
    p: &Params,
) -> (f64, f64) {
    let before = norm3(measured_nt) - reference_magnitude_nt;
    let after = norm3(&p.apply(measured_nt)) - reference_magnitude_nt;
    (before, after)
}

/// Mean, min and max of a residual over the samples of a bin, nT.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stats {
    /// Mean, nT.
    pub mean: f64,
    /// Smallest value, nT.
    pub min: f64,
    /// Largest value, nT.
    pub max: f64,
}

/// One non-empty bin: its index among the bins of its kind, its samples, their mean dipole
/// latitude (deg) and both residuals.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bin {
    /// 0-based bin index (fine or re-binned, as given).
    pub index: u32,
    /// Samples in the bin (at least 1).
    pub samples: u64,
    /// Mean dipole latitude of the samples, deg.
    pub latitude_deg: f64,
    /// |B| − |R|, nT.
    pub before: Stats,
    /// |(I+D)B − b| − |R|, nT.
    pub after: Stats,
}

/// A re-binned time bin: `[start_ns, end_ns)` (Unix nanoseconds, UTC) and its bin.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TimeBin {
    /// Start of the bin (inclusive), Unix ns.
    pub start_ns: i64,
    /// End of the bin (exclusive), Unix ns.
    pub end_ns: i64,
    /// Samples and residuals.
    pub bin: Bin,
}

/// A re-binned latitude bin: `[lower_deg, upper_deg)` of dipole latitude (the last bin
/// includes 90°) and its bin.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LatitudeBin {
    /// Lower edge, deg.
    pub lower_deg: f64,
    /// Upper edge, deg.
    pub upper_deg: f64,
    /// Samples and residuals.
    pub bin: Bin,
}

/// A histogram of one residual: equal bins from `lower_nt` in steps of `width_nt`, and the
/// counts outside its range.
#[derive(Debug, Clone, PartialEq)]
pub struct Histogram {
    /// Lower edge of the first bin, nT.
    pub lower_nt: f64,
    /// Bin width, nT.
    pub width_nt: f64,
    /// Samples per bin.
    pub counts: Vec<u64>,
    /// Samples below `lower_nt`.
    pub below: u64,
    /// Samples at or above the upper edge of the last bin.
    pub above: u64,
}

/// One bin of a re-binned histogram: `[lower_nt, upper_nt)` and its count.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HistogramBin {
    /// Lower edge, nT.
    pub lower_nt: f64,
    /// Upper edge, nT.
    pub upper_nt: f64,
    /// Samples in it.
    pub samples: u64,
}

/// The binned residuals of a calibration (see the module documentation).
#[derive(Debug, Clone, PartialEq)]
pub struct ResidualSeries {
    /// Start of the first time bin (the first sample), Unix ns.
    pub start_ns: i64,
    /// Width of a fine time bin, ns (at least 1).
    pub bin_ns: i64,
    /// The non-empty fine time bins, ascending index `< TIME_BINS`.
    pub time: Vec<Bin>,
    /// The non-empty latitude bins, ascending index `< LATITUDE_BINS` (bin i spans
    /// `−90 + 2i` to `−88 + 2i` deg).
    pub latitude: Vec<Bin>,
    /// Histogram of the residual before calibration.
    pub histogram_before: Histogram,
    /// Histogram of the residual after calibration.
    pub histogram_after: Histogram,
    /// Samples not binned because a value was not finite.
    pub skipped: u64,
}

/// Why a series cannot be re-binned or decoded.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ResidualError {
    /// Zero points were asked for.
    #[error("points must be at least 1")]
    ZeroPoints,
    /// More points than the stored resolution.
    #[error("points {points} is more than the stored resolution of {max} bins")]
    TooManyPoints {
        /// Asked for.
        points: usize,
        /// The most there are.
        max: usize,
    },
    /// The stored bytes are not a residual series.
    #[error("residual series, byte {offset}: {what}")]
    Malformed {
        /// Byte offset of the problem.
        offset: usize,
        /// What is wrong.
        what: String,
    },
}

/// Running sums of one bin.
#[derive(Debug, Clone, Copy)]
struct Acc {
    samples: u64,
    latitude_sum: f64,
    before: StatsAcc,
    after: StatsAcc,
}

#[derive(Debug, Clone, Copy)]
struct StatsAcc {
    sum: f64,
    min: f64,
    max: f64,
}

impl StatsAcc {
    const EMPTY: StatsAcc = StatsAcc {
        sum: 0.0,
        min: f64::INFINITY,
        max: f64::NEG_INFINITY,
    };

    fn add(&mut self, v: f64, weight: f64) {
        self.sum += v * weight;
    }

    fn stats(&self, samples: u64) -> Stats {
        let min = self.min;
        let max = self.max;
        // Rounding of the sum must not put the mean outside its own range.
        let mean = (self.sum / samples as f64).clamp(min, max);
        Stats { mean, min, max }
    }
}

impl MergeInto<Bin> for Acc {
    const EMPTY: Acc = Acc {
        samples: 0,
        latitude_sum: 0.0,
        before: StatsAcc::EMPTY,
        after: StatsAcc::EMPTY,
    };

    /// Adds a bin of `samples` samples with the given means and extremes.
    fn merge(&mut self, b: &Bin) {
        let w = b.samples as f64;
        self.samples += b.samples;
        self.latitude_sum += b.latitude_deg * w;
        for (acc, s) in [(&mut self.before, &b.before), (&mut self.after, &b.after)] {
            acc.add(s.mean, w);
            acc.min = acc.min.min(s.min);
            acc.max = acc.max.max(s.max);
        }
    }

    fn bin(&self, index: u32) -> Option<Bin> {
        (self.samples > 0).then(|| Bin {
            index,
            samples: self.samples,
            latitude_deg: (self.latitude_sum / self.samples as f64).clamp(-90.0, 90.0),
            before: self.before.stats(self.samples),
            after: self.after.stats(self.samples),
        })
    }
}

impl Indexed for Bin {
    fn index(&self) -> u32 {
        self.index
    }
}

/// The histogram being filled.
#[derive(Debug, Clone)]
struct HistogramAcc(Histogram);

impl HistogramAcc {
    fn new(rms_nt: f64) -> Self {
        let half = if rms_nt.is_finite() && rms_nt > 0.0 {
            HISTOGRAM_HALF_WIDTH_RMS * rms_nt
        } else {
            1.0
        };
        HistogramAcc(Histogram {
            lower_nt: -half,
            width_nt: 2.0 * half / HISTOGRAM_BINS as f64,
            counts: vec![0; HISTOGRAM_BINS],
            below: 0,
            above: 0,
        })
    }

    fn push(&mut self, v: f64) {
        let h = &mut self.0;
        let x = (v - h.lower_nt) / h.width_nt;
        if x < 0.0 {
            h.below += 1;
        } else if x >= HISTOGRAM_BINS as f64 {
            h.above += 1;
        } else {
            h.counts[(x as usize).min(HISTOGRAM_BINS - 1)] += 1;
        }
    }
}

/// Bins residuals one sample at a time (see the module documentation); memory is fixed,
/// whatever the number of samples.
#[derive(Debug, Clone)]
pub struct Accumulator {
    start_ns: i64,
    bin_ns: i64,
    time: Vec<Acc>,
    latitude: Vec<Acc>,
    histogram_before: HistogramAcc,
    histogram_after: HistogramAcc,
    skipped: u64,
}

impl Accumulator {
    /// An accumulator for samples from `first_ns` to `last_ns` (Unix ns, inclusive), with the
    /// histogram ranges from the calibration's residual RMS before and after (nT; ±1 nT when
    /// not positive and finite).
    pub fn new(first_ns: i64, last_ns: i64, before_rms_nt: f64, after_rms_nt: f64) -> Self {
        let grid = TimeGrid::spanning(first_ns, last_ns);
        Self {
            start_ns: grid.start_ns,
            bin_ns: grid.bin_ns,
            time: vec![Acc::EMPTY; TIME_BINS],
            latitude: vec![Acc::EMPTY; LATITUDE_BINS],
            histogram_before: HistogramAcc::new(before_rms_nt),
            histogram_after: HistogramAcc::new(after_rms_nt),
            skipped: 0,
        }
    }

    /// Adds one sample: its instant (Unix ns; outside the span it goes to the first or last
    /// bin), dipole latitude (deg) and residuals before and after (nT). A sample with a value
    /// that is not finite is counted as skipped and not binned.
    pub fn push(&mut self, time_ns: i64, latitude_deg: f64, before_nt: f64, after_nt: f64) {
        if !(latitude_deg.is_finite() && before_nt.is_finite() && after_nt.is_finite()) {
            self.skipped += 1;
            return;
        }
        let grid = TimeGrid {
            start_ns: self.start_ns,
            bin_ns: self.bin_ns,
        };
        let t = grid.bin_of(time_ns);
        let latitude_deg = latitude_deg.clamp(-90.0, 90.0);
        let l = (((latitude_deg + 90.0) / LATITUDE_BIN_DEG) as usize).min(LATITUDE_BINS - 1);
        let sample = Bin {
            index: 0,
            samples: 1,
            latitude_deg,
            before: Stats {
                mean: before_nt,
                min: before_nt,
                max: before_nt,
            },
            after: Stats {
                mean: after_nt,
                min: after_nt,
                max: after_nt,
            },
        };
        self.time[t].merge(&sample);
        self.latitude[l].merge(&sample);
        self.histogram_before.push(before_nt);
        self.histogram_after.push(after_nt);
    }

    /// The binned series.
    pub fn finish(self) -> ResidualSeries {
        let bins = |accs: &[Acc]| -> Vec<Bin> {
            accs.iter()
                .enumerate()
                .filter_map(|(i, a)| a.bin(i as u32))
                .collect()
        };
        ResidualSeries {
            start_ns: self.start_ns,
            bin_ns: self.bin_ns,
            time: bins(&self.time),
            latitude: bins(&self.latitude),
            histogram_before: self.histogram_before.0,
            histogram_after: self.histogram_after.0,
            skipped: self.skipped,
        }
    }
}

/// Checks `points` (1 to `max`) and gives the number of fine bins merged into one.
fn group_size(points: usize, fine: usize) -> Result<usize, ResidualError> {
    if points == 0 {
        return Err(ResidualError::ZeroPoints);
    }
    if points > TIME_BINS {
        return Err(ResidualError::TooManyPoints {
            points,
            max: TIME_BINS,
        });
    }
    Ok(fine.div_ceil(points).max(1))
}

/// Merges consecutive fine bins (ascending index) in groups of `group`; the result's indices
/// are the group numbers.
pub fn rebin(bins: &[Bin], group: usize) -> Vec<Bin> {
    merge_groups::<Bin, Acc>(bins, group)
}

/// A bin of a binned series: its index on the fine grid.
pub(super) trait Indexed {
    /// The bin's index.
    fn index(&self) -> u32;
}

/// The running sums that bins of type `B` merge into.
pub(super) trait MergeInto<B>: Sized {
    /// No samples.
    const EMPTY: Self;
    /// Adds bin `b`.
    fn merge(&mut self, b: &B);
    /// The merged bin at `index`; `None` without samples.
    fn bin(&self, index: u32) -> Option<B>;
}

/// [`rebin`] for any bin type with its running sums `A`.
pub(super) fn merge_groups<B: Indexed, A: MergeInto<B>>(bins: &[B], group: usize) -> Vec<B> {
    let group = group.max(1) as u32;
    let mut out = Vec::new();
    let mut current: Option<(u32, A)> = None;
    for b in bins {
        let g = b.index() / group;
        match &mut current {
            Some((cg, acc)) if *cg == g => acc.merge(b),
            _ => {
                if let Some((cg, acc)) = current.take() {
                    out.extend(acc.bin(cg));
                }
                let mut acc = A::EMPTY;
                acc.merge(b);
                current = Some((g, acc));
            }
        }
    }
    if let Some((cg, acc)) = current {
        out.extend(acc.bin(cg));
    }
    out
}

/// The time grid of a series: [`TIME_BINS`] bins of `bin_ns` from `start_ns` (Unix ns).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct TimeGrid {
    pub start_ns: i64,
    pub bin_ns: i64,
}

impl TimeGrid {
    /// The grid for samples from `first_ns` to `last_ns` (inclusive): bins of
    /// ⌈span / TIME_BINS⌉ ns (span ≥ 1).
    pub fn spanning(first_ns: i64, last_ns: i64) -> Self {
        let span = (i128::from(last_ns) - i128::from(first_ns)).max(0) + 1;
        let bins = TIME_BINS as i128;
        let bin_ns = ((span + bins - 1) / bins).clamp(1, i128::from(i64::MAX));
        Self {
            start_ns: first_ns,
            bin_ns: bin_ns as i64,
        }
    }

    /// The bin of instant `time_ns`; outside the span, the first or the last.
    pub fn bin_of(&self, time_ns: i64) -> usize {
        let offset = (i128::from(time_ns) - i128::from(self.start_ns)).max(0);
        usize::try_from(offset / i128::from(self.bin_ns))
            .unwrap_or(usize::MAX)
            .min(TIME_BINS - 1)
    }

    /// The grouping of the grid into at most `points` bins.
    pub fn groups(&self, points: usize) -> Result<TimeGroups, ResidualError> {
        let group = group_size(points, TIME_BINS)?;
        Ok(TimeGroups {
            group,
            width: i128::from(self.bin_ns) * group as i128,
            start: i128::from(self.start_ns),
            end: i128::from(self.start_ns) + i128::from(self.bin_ns) * TIME_BINS as i128,
        })
    }
}

/// A [`TimeGrid`] grouped `group` fine bins at a time.
#[derive(Debug, Clone, Copy)]
pub(super) struct TimeGroups {
    /// Fine bins per group.
    pub group: usize,
    width: i128,
    start: i128,
    end: i128,
}

impl TimeGroups {
    /// The edges (start, end; Unix ns) of group `index`.
    pub fn edges(&self, index: u32) -> (i64, i64) {
        let clamp = |v: i128| v.clamp(i128::from(i64::MIN), i128::from(i64::MAX)) as i64;
        let start = self.start + self.width * i128::from(index);
        (clamp(start), clamp((start + self.width).min(self.end)))
    }
}

impl ResidualSeries {
    /// Samples binned (skipped ones excluded).
    pub fn samples(&self) -> u64 {
        self.time.iter().map(|b| b.samples).sum()
    }

    /// The time series in at most `points` bins (1 to [`TIME_BINS`]), empty bins left out.
    pub fn time_bins(&self, points: usize) -> Result<Vec<TimeBin>, ResidualError> {
        let grid = TimeGrid {
            start_ns: self.start_ns,
            bin_ns: self.bin_ns,
        };
        let groups = grid.groups(points)?;
        Ok(rebin(&self.time, groups.group)
            .into_iter()
            .map(|bin| {
                let (start_ns, end_ns) = groups.edges(bin.index);
                TimeBin {
                    start_ns,
                    end_ns,
                    bin,
                }
            })
            .collect())
    }

    /// The latitude series in at most `points` bins (1 to [`TIME_BINS`]; at most
    /// [`LATITUDE_BINS`] there are), empty bins left out.
    pub fn latitude_bins(&self, points: usize) -> Result<Vec<LatitudeBin>, ResidualError> {
        let group = group_size(points, LATITUDE_BINS)?;
        let width = LATITUDE_BIN_DEG * group as f64;
        Ok(rebin(&self.latitude, group)
            .into_iter()
            .map(|bin| {
                let lower = -90.0 + width * f64::from(bin.index);
                LatitudeBin {
                    lower_deg: lower,
                    upper_deg: (lower + width).min(90.0),
                    bin,
                }
            })
            .collect())
    }

    /// Both histograms (before, after) in at most `points` bins each (1 to [`TIME_BINS`]),
    /// empty bins included.
    pub fn histograms(
        &self,
        points: usize,
    ) -> Result<(Vec<HistogramBin>, Vec<HistogramBin>), ResidualError> {
        let group = group_size(points, HISTOGRAM_BINS)?;
        let merge = |h: &Histogram| -> Vec<HistogramBin> {
            let upper_all = h.lower_nt + h.width_nt * h.counts.len() as f64;
            h.counts
                .chunks(group)
                .enumerate()
                .map(|(g, c)| {
                    let lower = h.lower_nt + h.width_nt * (g * group) as f64;
                    HistogramBin {
                        lower_nt: lower,
                        upper_nt: (h.lower_nt + h.width_nt * ((g + 1) * group) as f64)
                            .min(upper_all),
                        samples: c.iter().sum(),
                    }
                })
                .collect()
        };
        Ok((merge(&self.histogram_before), merge(&self.histogram_after)))
    }
}

#[path = "residuals_codec.rs"]
mod codec;

#[cfg(test)]
#[path = "residuals_tests.rs"]
mod tests;
