//! Blocked accumulation of weighted Gram matrices `Σ_k w_k x_k x_kᵀ`: the hot loop of the
//! estimators.
//!
//! Every pass over the samples builds a normal matrix from per-sample rows (L_k for the
//! centered step, J_k for the consistent step) plus two scalar columns. Accumulating sample by
//! sample keeps 66 running sums that cannot all live in registers, so such a loop is bound by
//! stores. Here rows are buffered column-wise in blocks of [`BLOCK`] samples and each block is
//! reduced pair by pair with the inner loop over samples. On x86-64 CPUs with AVX2 and FMA a
//! reduction written with those instructions is chosen at run time; elsewhere a portable one
//! runs (the build itself targets plain x86-64).
//!
//! [`Gram`] rows always have [`COLS`] = 11 entries: up to nine parameter columns (zero-padded
//! for the smaller fits) and two scalar columns at [`SCALAR_A`] and [`SCALAR_B`]. [`RowGram`]
//! takes unit-weight rows of a width chosen at run time (the flight model's extended parameter
//! vector and its Newey–West windows); both share the block reductions.

/// Samples per block.
pub(crate) const BLOCK: usize = 64;
/// Entries per row.
pub(crate) const COLS: usize = 11;
/// Index of the first scalar column.
pub(crate) const SCALAR_A: usize = 9;
/// Index of the second scalar column.
pub(crate) const SCALAR_B: usize = 10;

/// The accumulated matrix.
pub(crate) type GramMatrix = [[f64; COLS]; COLS];

/// Accumulates `Σ w_k x_k x_kᵀ` over rows of [`COLS`] entries.
pub(crate) struct Gram {
    len: usize,
    x: [[f64; BLOCK]; COLS],
    w: [f64; BLOCK],
    sum: GramMatrix,
}

impl Gram {
    /// An empty accumulator (boxed: it holds two blocks of rows).
    pub(crate) fn new() -> Box<Self> {
        Box::new(Self {
            len: 0,
            x: [[0.0; BLOCK]; COLS],
            w: [0.0; BLOCK],
            sum: [[0.0; COLS]; COLS],
        })
    }

    /// Adds `w · row rowᵀ`.
    #[inline(always)]
    pub(crate) fn push(&mut self, w: f64, row: &[f64; COLS]) {
        let k = self.len;
        for c in 0..COLS {
            self.x[c][k] = row[c];
        }
        self.w[k] = w;
        self.len += 1;
        if self.len == BLOCK {
            self.flush();
        }
    }

    /// The accumulated matrix, symmetric.
    pub(crate) fn finish(mut self: Box<Self>) -> GramMatrix {
        if self.len > 0 {
            let len = self.len;
            self.w[len..].fill(0.0);
            for col in self.x.iter_mut() {
                col[len..].fill(0.0);
            }
            self.flush();
        }
        let mut m = self.sum;
        for i in 0..COLS {
            for j in 0..i {
                m[i][j] = m[j][i];
            }
        }
        m
    }

    fn flush(&mut self) {
        reduce(&self.x, &self.w, self.sum.as_flattened_mut());
        self.len = 0;
    }
}

/// Accumulates `Σ x_k x_kᵀ` over rows of a width fixed at construction (unit weights).
pub(crate) struct RowGram {
    len: usize,
    x: Vec<[f64; BLOCK]>,
    w: [f64; BLOCK],
    sum: Vec<f64>,
}

impl RowGram {
    /// An empty accumulator for rows of `cols` entries.
    pub(crate) fn new(cols: usize) -> Self {
        Self {
            len: 0,
            x: vec![[0.0; BLOCK]; cols],
            w: [1.0; BLOCK],
            sum: vec![0.0; cols * cols],
        }
    }

    /// Adds `row rowᵀ`; `row` has the accumulator's width.
    #[inline(always)]
    pub(crate) fn push(&mut self, row: &[f64]) {
        let k = self.len;
        for (col, v) in self.x.iter_mut().zip(row) {
            col[k] = *v;
        }
        self.len += 1;
        if self.len == BLOCK {
            reduce(&self.x, &self.w, &mut self.sum);
            self.len = 0;
        }
    }

    /// The accumulated matrix, `cols × cols` row-major, upper triangle only (the lower one is
    /// zero).
    pub(crate) fn finish(mut self) -> Vec<f64> {
        if self.len > 0 {
            let len = self.len;
            for col in self.x.iter_mut() {
                col[len..].fill(0.0);
            }
            reduce(&self.x, &self.w, &mut self.sum);
        }
        self.sum
    }
}

/// Adds the weighted block `Σ_k w_k x_k x_kᵀ` (upper triangle) to `sum`, a `x.len()`-square
/// row-major matrix, with the fastest reduction this CPU has.
fn reduce(x: &[[f64; BLOCK]], w: &[f64; BLOCK], sum: &mut [f64]) {
    debug_assert_eq!(sum.len(), x.len() * x.len());
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
        {
            // SAFETY: the CPU supports AVX2 and FMA, checked just above.
            unsafe { x86::reduce_avx2_fma(x, w, sum) };
            return;
        }
    }
    reduce_portable(x, w, sum);
}

/// The portable block reduction.
fn reduce_portable(x: &[[f64; BLOCK]], w: &[f64; BLOCK], sum: &mut [f64]) {
    const LANES: usize = 4;
    let cols = x.len();
    for i in 0..cols {
        let wx: [f64; BLOCK] = std::array::from_fn(|k| w[k] * x[i][k]);
        for j in i..cols {
            let mut acc = [0.0; LANES];
            for (a, b) in wx.chunks_exact(LANES).zip(x[j].chunks_exact(LANES)) {
                for l in 0..LANES {
                    acc[l] += a[l] * b[l];
                }
            }
            sum[i * cols + j] += acc.iter().sum::<f64>();
        }
    }
}

#[cfg(target_arch = "x86_64")]
mod x86 {
    use std::arch::x86_64::{
        __m256d, _mm256_add_pd, _mm256_fmadd_pd, _mm256_loadu_pd, _mm256_mul_pd, _mm256_setzero_pd,
        _mm256_storeu_pd,
    };

    use super::BLOCK;

    /// The block reduction with 4-wide fused multiply-adds.
    #[target_feature(enable = "avx2,fma")]
    pub(super) fn reduce_avx2_fma(x: &[[f64; BLOCK]], w: &[f64; BLOCK], sum: &mut [f64]) {
        let cols = x.len();
        let load = |a: &[f64; BLOCK], k: usize| -> __m256d {
            debug_assert!(k + 4 <= BLOCK);
            // SAFETY: k + 4 <= BLOCK (k steps by 4 below BLOCK, a multiple of 4), so the four
            // doubles read are inside `a`; unaligned loads have no alignment requirement.
            unsafe { _mm256_loadu_pd(a.as_ptr().add(k)) }
        };
        for i in 0..cols {
            let mut wx = [0.0; BLOCK];
            for k in (0..BLOCK).step_by(4) {
                let v = _mm256_mul_pd(load(w, k), load(&x[i], k));
                // SAFETY: as for the loads, the four doubles written are inside `wx`.
                unsafe { _mm256_storeu_pd(wx.as_mut_ptr().add(k), v) };
            }
            for j in i..cols {
                let (mut a0, mut a1) = (_mm256_setzero_pd(), _mm256_setzero_pd());
                for k in (0..BLOCK).step_by(8) {
                    a0 = _mm256_fmadd_pd(load(&wx, k), load(&x[j], k), a0);
                    a1 = _mm256_fmadd_pd(load(&wx, k + 4), load(&x[j], k + 4), a1);
                }
                let mut lanes = [0.0; 4];
                // SAFETY: `lanes` holds exactly four doubles.
                unsafe { _mm256_storeu_pd(lanes.as_mut_ptr(), _mm256_add_pd(a0, a1)) };
                sum[i * cols + j] += lanes.iter().sum::<f64>();
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn direct_and_blocked(n: usize) -> (GramMatrix, GramMatrix) {
        let mut g = Gram::new();
        let mut direct = [[0.0; COLS]; COLS];
        for k in 0..n {
            let row: [f64; COLS] =
                std::array::from_fn(|c| ((k * (c + 3)) as f64 * 0.37).sin() + c as f64);
            let w = 1.0 + (k % 7) as f64;
            g.push(w, &row);
            for i in 0..COLS {
                for j in 0..COLS {
                    direct[i][j] += w * row[i] * row[j];
                }
            }
        }
        (direct, g.finish())
    }

    #[test]
    fn matches_the_direct_sum() {
        for n in [0, 1, 63, 64, 150] {
            let (direct, m) = direct_and_blocked(n);
            for i in 0..COLS {
                for j in 0..COLS {
                    assert!(
                        (m[i][j] - direct[i][j]).abs() <= 1e-12 * direct[i][j].abs().max(1.0),
                        "n {n} ({i},{j})"
                    );
                }
            }
        }
    }

    #[test]
    fn portable_reduction_matches() {
        let x: [[f64; BLOCK]; COLS] =
            std::array::from_fn(|c| std::array::from_fn(|k| (k + c) as f64 * 0.5));
        let w: [f64; BLOCK] = std::array::from_fn(|k| 1.0 + k as f64 * 0.01);
        let mut sum = [[0.0; COLS]; COLS];
        reduce_portable(&x, &w, sum.as_flattened_mut());
        let expected: f64 = (0..BLOCK).map(|k| w[k] * x[2][k] * x[5][k]).sum();
        assert!((sum[2][5] - expected).abs() < 1e-9 * expected);
    }

    #[test]
    fn row_gram_matches_the_direct_sum() {
        for (cols, n) in [(1, 5), (4, 64), (13, 200), (20, 129)] {
            let mut g = RowGram::new(cols);
            let mut direct = vec![0.0; cols * cols];
            for k in 0..n {
                let row: Vec<f64> = (0..cols)
                    .map(|c| ((k * (c + 2)) as f64 * 0.29).cos() - c as f64)
                    .collect();
                g.push(&row);
                for i in 0..cols {
                    for j in i..cols {
                        direct[i * cols + j] += row[i] * row[j];
                    }
                }
            }
            let m = g.finish();
            for (a, b) in m.iter().zip(&direct) {
                assert!((a - b).abs() <= 1e-12 * b.abs().max(1.0), "{cols}×{n}");
            }
        }
    }
}
