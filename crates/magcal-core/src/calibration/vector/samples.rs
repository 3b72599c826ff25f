//! The scaled samples of a vector fit and the sums of one pass over them: S = Σ f_k f_kᵀ of
//! the feature vectors (module `model`) and P = Σ (f_k − f_{k−1})(f_k − f_{k−1})ᵀ over
//! consecutive included samples, from which every iteration is computed without another pass.

use std::ops::Range;

use rayon::prelude::*;

use crate::calibration::CalibrationError;
use crate::calibration::flight::dense::Matrix;
use crate::calibration::flight::model::chunks;
use crate::calibration::flight::{Channel, FlightError};
use crate::calibration::gram::RowGram;
use crate::calibration::linalg::{self, Vec3};

use super::model::Layout;
use super::types::{VectorData, VectorError, VectorOptions};

/// The scaled samples.
pub(crate) struct Prepared {
    pub layout: Layout,
    pub h0: f64,
    e: Vec<Vec3>,
    r: Vec<Vec3>,
    rdot: Vec<Vec3>,
    aux: Vec<Vec<f64>>,
}

impl Prepared {
    /// Number of samples.
    pub fn len(&self) -> usize {
        self.e.len()
    }

    /// Writes f_k into `out` (length F).
    #[inline(always)]
    pub fn features(&self, k: usize, out: &mut [f64]) {
        let l = &self.layout;
        out[..3].copy_from_slice(&self.e[k]);
        out[Layout::ONE] = 1.0;
        for (j, dx) in self.aux.iter().enumerate() {
            out[l.aux_col(j)] = dx[k];
        }
        let rc = l.r_col();
        out[rc..rc + 3].copy_from_slice(&self.r[k]);
        if l.time_shift {
            let dc = l.rdot_col();
            out[dc..dc + 3].copy_from_slice(&self.rdot[k]);
        }
    }

    /// Every `stride`-th sample of `range`.
    pub(crate) fn slice(&self, range: Range<usize>, stride: usize) -> Prepared {
        fn pick<T: Copy>(v: &[T], range: &Range<usize>, stride: usize) -> Vec<T> {
            v.get(range.clone())
                .unwrap_or(&[])
                .iter()
                .step_by(stride)
                .copied()
                .collect()
        }
        Prepared {
            layout: self.layout,
            h0: self.h0,
            e: pick(&self.e, &range, stride),
            r: pick(&self.r, &range, stride),
            rdot: pick(&self.rdot, &range, stride),
            aux: self.aux.iter().map(|a| pick(a, &range, stride)).collect(),
        }
    }
}

/// The sums of one pass over the included samples.
pub(crate) struct Sums {
    /// Σ f fᵀ (F × F).
    pub s: Matrix,
    /// Σ Δf Δfᵀ over consecutive included samples.
    pub p: Matrix,
    pub count: usize,
    pub pairs: usize,
}

fn gram_to_matrix(sum: &[f64], n: usize) -> Matrix {
    let mut m = Matrix::zeros(n);
    m.data.copy_from_slice(sum);
    m.mirror_upper();
    m
}

/// The sums over the included samples, in parallel chunks added in chunk order.
pub(crate) fn accumulate(prep: &Prepared, included: &[bool]) -> Sums {
    let nf = prep.layout.features();
    let parts: Vec<(Vec<f64>, Vec<f64>, usize, usize)> = chunks(prep.len())
        .map(|range| {
            let mut gs = RowGram::new(nf);
            let mut gp = RowGram::new(nf);
            let mut f = vec![0.0; nf];
            let mut prev = vec![0.0; nf];
            let mut diff = vec![0.0; nf];
            let (mut count, mut pairs, mut have_prev) = (0, 0, false);
            for k in range {
                if !included[k] {
                    continue;
                }
                prep.features(k, &mut f);
                gs.push(&f);
                count += 1;
                if have_prev {
                    for i in 0..nf {
                        diff[i] = f[i] - prev[i];
                    }
                    gp.push(&diff);
                    pairs += 1;
                }
                std::mem::swap(&mut f, &mut prev);
                have_prev = true;
            }
            (gs.finish(), gp.finish(), count, pairs)
        })
        .collect();
    let mut s = vec![0.0; nf * nf];
    let mut p = vec![0.0; nf * nf];
    let (mut count, mut pairs) = (0, 0);
    for (ps, pp, c, q) in parts {
        s.iter_mut().zip(&ps).for_each(|(a, b)| *a += b);
        p.iter_mut().zip(&pp).for_each(|(a, b)| *a += b);
        count += c;
        pairs += q;
    }
    Sums {
        s: gram_to_matrix(&s, nf),
        p: gram_to_matrix(&p, nf),
        count,
        pairs,
    }
}

/// Checks the data and builds the scaled samples.
pub(crate) fn prepare(
    data: &VectorData,
    vector: &VectorOptions,
    base: usize,
) -> Result<Prepared, VectorError> {
    let n = data.samples.len();
    for (k, s) in data.samples.iter().enumerate() {
        if !s.measured.iter().all(|v| v.is_finite()) {
            return Err(VectorError::NonFinite {
                what: "measured field",
                index: k,
            });
        }
        if !s.reference_body.iter().all(|v| v.is_finite()) {
            return Err(VectorError::NonFinite {
                what: "body-frame reference",
                index: k,
            });
        }
    }
    if vector.time_shift || !data.time_s.is_empty() {
        if data.time_s.len() != n {
            return Err(VectorError::LengthMismatch {
                what: "time_s".into(),
                found: data.time_s.len(),
                samples: n,
            });
        }
        for (k, w) in data.time_s.windows(2).enumerate() {
            if !(w[1] > w[0]) && vector.time_shift {
                return Err(VectorError::TimeNotIncreasing { index: k + 1 });
            }
        }
    }
    let mean2 = data
        .samples
        .iter()
        .map(|s| linalg::dot(&s.reference_body, &s.reference_body))
        .sum::<f64>()
        / n.max(1) as f64;
    let h0 = mean2.sqrt();
    if !(h0 > 0.0) {
        return Err(CalibrationError::InvalidInput("the reference field is zero".into()).into());
    }
    let aux = vector
        .aux
        .iter()
        .map(|term| {
            let channel: &Channel = data
                .channels
                .iter()
                .find(|c| c.name == term.name)
                .ok_or_else(|| FlightError::MissingChannel {
                    name: term.name.clone(),
                    option: "aux",
                })?;
            if channel.values.len() != n {
                return Err(VectorError::LengthMismatch {
                    what: format!("channel {:?}", term.name),
                    found: channel.values.len(),
                    samples: n,
                });
            }
            Ok(channel.values.iter().map(|v| v - term.reference).collect())
        })
        .collect::<Result<Vec<Vec<f64>>, VectorError>>()?;
    let scale = |v: &Vec3| v.map(|x| x / h0);
    let r: Vec<Vec3> = data
        .samples
        .iter()
        .map(|s| scale(&s.reference_body))
        .collect();
    let rdot = if vector.time_shift {
        reference_rate(&r, &data.time_s)
    } else {
        Vec::new()
    };
    Ok(Prepared {
        layout: Layout {
            base,
            aux: vector.aux.len(),
            time_shift: vector.time_shift,
        },
        h0,
        e: data.samples.iter().map(|s| scale(&s.measured)).collect(),
        r,
        rdot,
        aux,
    })
}

/// Ṙ_k by central differences of the samples' references (one-sided at the ends), per s.
pub fn reference_rate(r: &[Vec3], time_s: &[f64]) -> Vec<Vec3> {
    let n = r.len();
    (0..n)
        .map(|k| {
            let (a, b) = (k.saturating_sub(1), (k + 1).min(n.saturating_sub(1)));
            let dt = time_s.get(b).copied().unwrap_or(0.0) - time_s.get(a).copied().unwrap_or(0.0);
            if b == a || !(dt > 0.0) {
                return [0.0; 3];
            }
            std::array::from_fn(|i| (r[b][i] - r[a][i]) / dt)
        })
        .collect()
}
