//! The stored form of a [`ResidualSeries`]: little-endian bytes, format 1.
//!
//! ```text
//! "MCRS" u16 format=1 u16 0
//! i64 start_ns  i64 bin_ns
//! u32 TIME_BINS  u32 LATITUDE_BINS  u32 HISTOGRAM_BINS  u32 0
//! u64 skipped
//! 2 × histogram (before, after): f64 lower_nt, f64 width_nt, u64 below, u64 above, u64 × HISTOGRAM_BINS counts
//! u32 time bin count  u32 latitude bin count
//! bins (time, then latitude), 40 bytes each:
//!   u32 index, u64 samples, f32 latitude_deg, f32 before mean, min, max, f32 after mean, min, max
//! ```
//!
//! Values are stored in single precision (about 7 significant digits: 10⁻³ nT on a residual
//! of 10⁴ nT), which keeps a full series under 90 kB.

use super::{
    Bin, HISTOGRAM_BINS, Histogram, LATITUDE_BINS, ResidualError, ResidualSeries, Stats, TIME_BINS,
};

const MAGIC: &[u8; 4] = b"MCRS";
const FORMAT: u16 = 1;
const BIN_BYTES: usize = 40;

impl ResidualSeries {
    /// The stored form (see the module `residuals_codec`).
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(
            64 + 2 * (32 + 8 * HISTOGRAM_BINS)
                + BIN_BYTES * (self.time.len() + self.latitude.len()),
        );
        out.extend_from_slice(MAGIC);
        out.extend_from_slice(&FORMAT.to_le_bytes());
        out.extend_from_slice(&0u16.to_le_bytes());
        out.extend_from_slice(&self.start_ns.to_le_bytes());
        out.extend_from_slice(&self.bin_ns.to_le_bytes());
        for n in [TIME_BINS, LATITUDE_BINS, HISTOGRAM_BINS, 0] {
            out.extend_from_slice(&(n as u32).to_le_bytes());
        }
        out.extend_from_slice(&self.skipped.to_le_bytes());
        for h in [&self.histogram_before, &self.histogram_after] {
            out.extend_from_slice(&h.lower_nt.to_le_bytes());
            out.extend_from_slice(&h.width_nt.to_le_bytes());
            out.extend_from_slice(&h.below.to_le_bytes());
            out.extend_from_slice(&h.above.to_le_bytes());
            for c in &h.counts {
                out.extend_from_slice(&c.to_le_bytes());
            }
        }
        out.extend_from_slice(&(self.time.len() as u32).to_le_bytes());
        out.extend_from_slice(&(self.latitude.len() as u32).to_le_bytes());
        for b in self.time.iter().chain(&self.latitude) {
            out.extend_from_slice(&b.index.to_le_bytes());
            out.extend_from_slice(&b.samples.to_le_bytes());
            for v in [
                b.latitude_deg,
                b.before.mean,
                b.before.min,
                b.before.max,
                b.after.mean,
                b.after.min,
                b.after.max,
            ] {
                out.extend_from_slice(&(v as f32).to_le_bytes());
            }
        }
        out
    }

    /// Reads the stored form back; an error names the byte offset of what is wrong.
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, ResidualError> {
        let mut r = Reader { bytes, at: 0 };
        if r.take(4)? != MAGIC {
            return Err(r.error(0, "not a residual series (no MCRS magic)"));
        }
        let format = r.u16()?;
        if format != FORMAT {
            return Err(r.error(4, format!("format {format}, only {FORMAT} is known")));
        }
        r.u16()?;
        let start_ns = r.i64()?;
        let at = r.at;
        let bin_ns = r.i64()?;
        if bin_ns < 1 {
            return Err(r.error(at, format!("time bin width {bin_ns} ns")));
        }
        for expected in [TIME_BINS, LATITUDE_BINS, HISTOGRAM_BINS, 0] {
            let at = r.at;
            let n = r.u32()? as usize;
            if n != expected {
                return Err(r.error(at, format!("bin count {n}, expected {expected}")));
            }
        }
        let skipped = r.u64()?;
        let mut histogram = || -> Result<Histogram, ResidualError> {
            let at = r.at;
            let lower_nt = r.f64()?;
            let width_nt = r.f64()?;
            if !(lower_nt.is_finite() && width_nt.is_finite() && width_nt > 0.0) {
                return Err(r.error(at, format!("histogram range {lower_nt} + {width_nt}·k")));
            }
            let below = r.u64()?;
            let above = r.u64()?;
            let counts = (0..HISTOGRAM_BINS)
                .map(|_| r.u64())
                .collect::<Result<_, _>>()?;
            Ok(Histogram {
                lower_nt,
                width_nt,
                counts,
                below,
                above,
            })
        };
        let histogram_before = histogram()?;
        let histogram_after = histogram()?;
        let n_time = r.u32()? as usize;
        let n_latitude = r.u32()? as usize;
        let time = r.bins(n_time, TIME_BINS)?;
        let latitude = r.bins(n_latitude, LATITUDE_BINS)?;
        if r.at != bytes.len() {
            return Err(r.error(r.at, format!("{} bytes after the end", bytes.len() - r.at)));
        }
        Ok(ResidualSeries {
            start_ns,
            bin_ns,
            time,
            latitude,
            histogram_before,
            histogram_after,
            skipped,
        })
    }
}

/// A cursor over the stored bytes.
struct Reader<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl Reader<'_> {
    fn error(&self, offset: usize, what: impl Into<String>) -> ResidualError {
        ResidualError::Malformed {
            offset,
            what: what.into(),
        }
    }

    fn take(&mut self, n: usize) -> Result<&[u8], ResidualError> {
        let end = self.at.checked_add(n).filter(|&e| e <= self.bytes.len());
        let Some(end) = end else {
            return Err(self.error(
                self.at,
                format!(
                    "truncated: {n} bytes needed, {} left",
                    self.bytes.len() - self.at
                ),
            ));
        };
        let s = &self.bytes[self.at..end];
        self.at = end;
        Ok(s)
    }

    fn array<const N: usize>(&mut self) -> Result<[u8; N], ResidualError> {
        let mut a = [0u8; N];
        a.copy_from_slice(self.take(N)?);
        Ok(a)
    }

    fn u16(&mut self) -> Result<u16, ResidualError> {
        Ok(u16::from_le_bytes(self.array()?))
    }

    fn u32(&mut self) -> Result<u32, ResidualError> {
        Ok(u32::from_le_bytes(self.array()?))
    }

    fn u64(&mut self) -> Result<u64, ResidualError> {
        Ok(u64::from_le_bytes(self.array()?))
    }

    fn i64(&mut self) -> Result<i64, ResidualError> {
        Ok(i64::from_le_bytes(self.array()?))
    }

    fn f64(&mut self) -> Result<f64, ResidualError> {
        Ok(f64::from_le_bytes(self.array()?))
    }

    fn f32(&mut self) -> Result<f64, ResidualError> {
        Ok(f64::from(f32::from_le_bytes(self.array()?)))
    }

    /// `n` bins with ascending indices below `max`, each non-empty with finite, ordered
    /// statistics.
    fn bins(&mut self, n: usize, max: usize) -> Result<Vec<Bin>, ResidualError> {
        if n > max {
            return Err(self.error(self.at, format!("{n} bins, at most {max}")));
        }
        let mut out: Vec<Bin> = Vec::with_capacity(n);
        for _ in 0..n {
            let at = self.at;
            let index = self.u32()?;
            let samples = self.u64()?;
            let mut v = [0.0; 7];
            for x in &mut v {
                *x = self.f32()?;
            }
            let stats = |i: usize| Stats {
                mean: v[i],
                min: v[i + 1],
                max: v[i + 2],
            };
            let bin = Bin {
                index,
                samples,
                latitude_deg: v[0],
                before: stats(1),
                after: stats(4),
            };
            let ordered = |s: &Stats| s.min <= s.mean && s.mean <= s.max;
            let problem = if index as usize >= max {
                Some(format!("bin index {index}, at most {}", max - 1))
            } else if out.last().is_some_and(|p| p.index >= index) {
                Some(format!("bin index {index} not ascending"))
            } else if samples == 0 {
                Some("a bin without samples".to_string())
            } else if !v.iter().all(|x| x.is_finite()) {
                Some("a value that is not finite".to_string())
            } else if !(ordered(&bin.before) && ordered(&bin.after)) {
                Some("min ≤ mean ≤ max does not hold".to_string())
            } else {
                None
            };
            if let Some(what) = problem {
                return Err(self.error(at, what));
            }
            out.push(bin);
        }
        Ok(out)
    }
}
