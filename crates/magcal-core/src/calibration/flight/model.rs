//! The extended model, its Jacobian and the corrected-score iteration.
//!
//! Parameter vector θ (scaled by h0 = sqrt(mean |R_k|²) like the 9-parameter estimators):
//! `[p (3, 6 or 9 of b0, D0) | c_j (3 per aux channel) | s_j (3 per aux_scale channel) | e (3)
//! or q (1)]`. Per sample, with Δx_j = x_jk − x_j,ref:
//!
//! ```text
//! D_k = D0 + Σ diag(s_j) Δx_j,   a_k = (I + D_k) B_k − b0 − Σ c_j Δx_j,   ρ_k = |a_k|, u = a/ρ
//! R'_k = |R_k| + R̂_k·e   or   |R_k| + q I_k (R̂_k·ẑ)
//! r_k = ρ_k − R'_k − s²/R'_k                                  (isotropic noise s²)
//! J_k = ∂(ρ_k − R'_k)/∂θ:  b0: −u;  D0_ii: u_i B_i;  D0_ij: u_i B_j + u_j B_i;
//!       c_j: −u Δx_j;  s_j,i: u_i B_i Δx_j;  e: −R̂_k;  q: −I_k (R̂_k·ẑ)
//! ```
//!
//! The estimating equation is `g(θ) = Σ J_k r_k / s² − Σ c_k = 0`. The shift s²/R' removes the
//! lengthening of a_k by the two tangential noise components. The second correction c_k
//! removes the correlation between the noise in B_k inside J_k and the radial noise u·ε_k:
//! at the truth B_k = (I + D_k)⁻¹(h_k + b_k + ε_k), so E[B_k,j (u·ε_k)] = s² (G_k u)_j with
//! G_k = (I + D_k)⁻¹. Every row of J that multiplies B_k picks this up: with M = u (G_k u)ᵀ,
//! the D0 rows get `M_ii` and `M_ij + M_ji`, and the s_j rows `Δx_j M_ii` (the scale terms
//! multiply B_k exactly like D_ii, times the noise-free Δx_j). The bias, c_j and external rows
//! do not contain B_k and need no correction. The iteration is Fisher scoring with
//! H = Σ J_k J_kᵀ / s², P = H⁻¹ at the solution.

use std::ops::Range;

use rayon::prelude::*;

use crate::calibration::gram::RowGram;
use crate::calibration::linalg::{self, Mat3, Vec3};
use crate::calibration::noise::{self, Levels, ResidualSums};
use crate::calibration::pipeline;
use crate::calibration::quality::Warning;
use crate::calibration::solver::{self, Evaluation};
use crate::calibration::{self as cal, CalibrationError, Method, Noise, Options};

use super::dense::{Cholesky, Matrix};
use super::diagnostics as diag;
use super::types::{ExternalModel, FlightCalibration, FlightData, FlightError, ModelOptions};

/// The prepared, selected and scaled problem.
pub(crate) struct Prepared {
    /// Original index of each selected sample.
    pub original: Vec<usize>,
    /// Scaled B_k.
    pub b: Vec<Vec3>,
    /// Scaled |R_k|.
    pub r: Vec<f64>,
    /// R̂_k (constant external model only).
    pub rhat: Vec<Vec3>,
    /// Scaled I_k (R̂_k·ẑ) (index model only).
    pub ext: Vec<f64>,
    /// Δx of each aux channel (bias model), per selected sample.
    pub aux: Vec<Vec<f64>>,
    /// Δx of each aux_scale channel.
    pub scale: Vec<Vec<f64>>,
    /// The external model.
    pub external: ExternalModel,
    /// Estimated entries of (b0, D0): 3, 6 or 9.
    pub base: usize,
    /// The field scale h0.
    pub h0: f64,
}

impl Prepared {
    /// Length of θ.
    pub fn dim(&self) -> usize {
        self.base
            + 3 * self.aux.len()
            + 3 * self.scale.len()
            + match self.external {
                ExternalModel::None => 0,
                ExternalModel::Constant => 3,
                ExternalModel::Index => 1,
            }
    }

    /// Number of selected samples.
    pub fn len(&self) -> usize {
        self.b.len()
    }

    /// Unit factor of θ_i to caller units (h0 for field-valued entries, 1 otherwise).
    pub fn unit(&self, i: usize) -> f64 {
        let aux_end = self.base + 3 * self.aux.len();
        let scale_end = aux_end + 3 * self.scale.len();
        let field = i < 3
            || (i >= self.base && i < aux_end)
            || (i >= scale_end && self.external == ExternalModel::Constant);
        if field { self.h0 } else { 1.0 }
    }
}

/// Unpacked θ.
struct Theta {
    b0: Vec3,
    d0: Mat3,
    c: Vec<Vec3>,
    s: Vec<Vec3>,
    e: Vec3,
    q: f64,
    /// (I + D0)⁻¹ when no scale term makes it vary per sample.
    g: Option<Mat3>,
}

fn unpack(prep: &Prepared, theta: &[f64]) -> Theta {
    let mut p9 = [0.0; 9];
    p9[..prep.base].copy_from_slice(&theta[..prep.base]);
    let base = cal::Params::from_p::<9>(&p9);
    let mut at = prep.base;
    let mut take3 = || {
        let v = [theta[at], theta[at + 1], theta[at + 2]];
        at += 3;
        v
    };
    let c = (0..prep.aux.len()).map(|_| take3()).collect();
    let s = (0..prep.scale.len()).map(|_| take3()).collect();
    let (e, q) = match prep.external {
        ExternalModel::None => ([0.0; 3], 0.0),
        ExternalModel::Constant => (take3(), 0.0),
        ExternalModel::Index => ([0.0; 3], theta[at]),
    };
    let g = if prep.scale.is_empty() {
        linalg::invert(&base.correction())
    } else {
        None
    };
    Theta {
        b0: base.b,
        d0: base.d,
        c,
        s,
        e,
        q,
        g,
    }
}

/// One sample at θ: the residual d = ρ − R', R', u, and J (written into `j`), and the
/// corrected-score term (written into `corr`, if given).
#[inline(always)]
fn eval_sample(
    prep: &Prepared,
    t: &Theta,
    k: usize,
    j: &mut [f64],
    corr: Option<&mut [f64]>,
) -> Option<(f64, f64)> {
    let bk = prep.b[k];
    let mut d = t.d0;
    for (sj, dx) in t.s.iter().zip(&prep.scale) {
        for i in 0..3 {
            d[i][i] += sj[i] * dx[k];
        }
    }
    let mut bias = t.b0;
    for (cj, dx) in t.c.iter().zip(&prep.aux) {
        for i in 0..3 {
            bias[i] += cj[i] * dx[k];
        }
    }
    let a: Vec3 = std::array::from_fn(|i| bk[i] + linalg::dot(&d[i], &bk) - bias[i]);
    let rho = linalg::norm3(&a);
    if !(rho > 0.0) {
        return None;
    }
    let u = a.map(|v| v / rho);
    let (rp, ext_row) = match prep.external {
        ExternalModel::None => (prep.r[k], 0.0),
        ExternalModel::Constant => (prep.r[k] + linalg::dot(&prep.rhat[k], &t.e), 0.0),
        ExternalModel::Index => (prep.r[k] + t.q * prep.ext[k], prep.ext[k]),
    };
    write_base(j, prep.base, [-u[0], -u[1], -u[2]], || {
        [
            u[0] * bk[0],
            u[1] * bk[1],
            u[2] * bk[2],
            u[0] * bk[1] + u[1] * bk[0],
            u[0] * bk[2] + u[2] * bk[0],
            u[1] * bk[2] + u[2] * bk[1],
        ]
    });
    let mut at = prep.base;
    for dx in &prep.aux {
        for i in 0..3 {
            j[at + i] = -u[i] * dx[k];
        }
        at += 3;
    }
    for dx in &prep.scale {
        for i in 0..3 {
            j[at + i] = u[i] * bk[i] * dx[k];
        }
        at += 3;
    }
    match prep.external {
        ExternalModel::None => {}
        ExternalModel::Constant => {
            for i in 0..3 {
                j[at + i] = -prep.rhat[k][i];
            }
        }
        ExternalModel::Index => j[at] = -ext_row,
    }
    if let Some(c) = corr {
        // (I + D_k)⁻¹: the same for every sample unless a scale term varies it.
        let g = match &t.g {
            Some(g) => *g,
            None => {
                let mut cm = d;
                for i in 0..3 {
                    cm[i][i] += 1.0;
                }
                linalg::invert(&cm)?
            }
        };
        let w = linalg::mat_vec(&g, &u);
        let m = |i: usize, l: usize| u[i] * w[l];
        write_base(c, prep.base, [0.0; 3], || {
            [
                m(0, 0),
                m(1, 1),
                m(2, 2),
                m(0, 1) + m(1, 0),
                m(0, 2) + m(2, 0),
                m(1, 2) + m(2, 1),
            ]
        });
        let mut at = prep.base;
        c[at..].iter_mut().for_each(|v| *v = 0.0);
        at += 3 * prep.aux.len();
        for dx in &prep.scale {
            for i in 0..3 {
                c[at + i] = dx[k] * m(i, i);
            }
            at += 3;
        }
    }
    Some((rho - rp, rp))
}

/// Writes the (b0, D0) part of a row: the bias entries, then the diagonal of D0 (`len` ≥ 6)
/// and its off-diagonal entries (`len` = 9) from `d_entries` (diagonal first). Element stores
/// rather than a copy of a run-time length, which would become a `memcpy` call per sample.
#[inline(always)]
fn write_base(dst: &mut [f64], len: usize, bias: [f64; 3], d_entries: impl FnOnce() -> [f64; 6]) {
    dst[0] = bias[0];
    dst[1] = bias[1];
    dst[2] = bias[2];
    if len >= 6 {
        let d = d_entries();
        dst[3] = d[0];
        dst[4] = d[1];
        dst[5] = d[2];
        if len == 9 {
            dst[6] = d[3];
            dst[7] = d[4];
            dst[8] = d[5];
        }
    }
}

/// The residual ρ_k − R'_k and R'_k of one sample at θ, and its Jacobian row (for tests).
#[cfg(test)]
pub(crate) fn residual_and_jacobian(
    prep: &Prepared,
    theta: &[f64],
    k: usize,
) -> Option<(f64, Vec<f64>)> {
    let t = unpack(prep, theta);
    let mut j = vec![0.0; prep.dim()];
    eval_sample(prep, &t, k, &mut j, None).map(|(d, _)| (d, j))
}

/// Samples per chunk of a parallel pass. Fixed, so that the chunk sums, added in chunk order,
/// and with them every result, do not depend on the number of threads.
pub(crate) const CHUNK: usize = 1 << 15;

/// The sample ranges of the chunks of a pass over `len` samples.
pub(crate) fn chunks(len: usize) -> impl IndexedParallelIterator<Item = Range<usize>> {
    (0..len.div_ceil(CHUNK))
        .into_par_iter()
        .map(move |c| c * CHUNK..((c + 1) * CHUNK).min(len))
}

/// Sums of one pass at θ over the included samples.
struct Pass {
    h: Matrix,
    jd: Vec<f64>,
    jq: Vec<f64>,
    c: Vec<f64>,
    d2: f64,
    dq: f64,
    q2: f64,
    count: usize,
    /// Σ (d_k − d_{k−1})² over consecutive included samples of a chunk, and their number.
    dd2: f64,
    pairs: usize,
}

impl Pass {
    fn zeros(n: usize) -> Self {
        Self {
            h: Matrix::zeros(n),
            jd: vec![0.0; n],
            jq: vec![0.0; n],
            c: vec![0.0; n],
            d2: 0.0,
            dq: 0.0,
            q2: 0.0,
            count: 0,
            dd2: 0.0,
            pairs: 0,
        }
    }

    fn add(&mut self, other: &Pass) {
        let sum = |a: &mut [f64], b: &[f64]| a.iter_mut().zip(b).for_each(|(x, y)| *x += y);
        sum(&mut self.h.data, &other.h.data);
        sum(&mut self.jd, &other.jd);
        sum(&mut self.jq, &other.jq);
        sum(&mut self.c, &other.c);
        self.d2 += other.d2;
        self.dq += other.dq;
        self.q2 += other.q2;
        self.count += other.count;
        self.dd2 += other.dd2;
        self.pairs += other.pairs;
    }
}

/// The sums of the included samples of `range` (upper triangle of H only).
///
/// The rows `[J_k, d_k, 1/R'_k]` go through a blocked Gram accumulator, whose sum holds H,
/// Σ J d, Σ J/R' and the three scalar sums at once.
fn pass_over(
    prep: &Prepared,
    t: &Theta,
    included: &[bool],
    range: Range<usize>,
) -> Result<Pass, CalibrationError> {
    let n = prep.dim();
    let cols = n + 2;
    let mut gram = RowGram::new(cols);
    let mut row = vec![0.0; cols];
    let mut ck = vec![0.0; n];
    let mut c = vec![0.0; n];
    let mut count = 0;
    let (mut dd2, mut pairs, mut previous) = (0.0, 0, None);
    for k in range {
        if !included[k] {
            continue;
        }
        let (d, rp) = eval_sample(prep, t, k, &mut row[..n], Some(&mut ck)).ok_or(
            CalibrationError::NotPositiveDefinite {
                stage: "flight model (a calibrated sample is zero)",
            },
        )?;
        row[n] = d;
        row[n + 1] = 1.0 / rp;
        gram.push(&row);
        c.iter_mut().zip(&ck).for_each(|(s, v)| *s += v);
        count += 1;
        if let Some(p) = previous {
            dd2 += (d - p) * (d - p);
            pairs += 1;
        }
        previous = Some(d);
    }
    let sum = gram.finish();
    let at = |i: usize, j: usize| sum[i * cols + j];
    let mut h = Matrix::zeros(n);
    for i in 0..n {
        h.data[i * n..(i + 1) * n].copy_from_slice(&sum[i * cols..i * cols + n]);
    }
    Ok(Pass {
        h,
        jd: (0..n).map(|i| at(i, n)).collect(),
        jq: (0..n).map(|i| at(i, n + 1)).collect(),
        c,
        d2: at(n, n),
        dq: at(n, n + 1),
        q2: at(n + 1, n + 1),
        count,
        dd2,
        pairs,
    })
}

/// One pass at θ over the included samples, in parallel chunks.
fn run_pass(prep: &Prepared, included: &[bool], theta: &[f64]) -> Result<Pass, CalibrationError> {
    let t = unpack(prep, theta);
    let parts: Vec<Result<Pass, CalibrationError>> = chunks(prep.len())
        .map(|range| pass_over(prep, &t, included, range))
        .collect();
    let mut pass = Pass::zeros(prep.dim());
    for part in parts {
        pass.add(&part?);
    }
    pass.h.mirror_upper();
    Ok(pass)
}

/// The white and total noise levels of a pass ([`noise::estimate`]; pairs across chunk
/// boundaries are not counted, a few in 10⁵).
fn estimate_levels(pass: &Pass, n: usize) -> Levels {
    noise::estimate(
        &ResidualSums {
            d2: pass.d2,
            dq: pass.dq,
            q2: pass.q2,
            count: pass.count,
            dd2: pass.dd2,
            pairs: pass.pairs,
        },
        n,
    )
}

/// The fit on one sample set at the end of the iteration.
pub(crate) struct Fit {
    pub theta: Vec<f64>,
    /// Fisher information (scaled units, weights at the total level).
    pub information: Matrix,
    pub covariance: Matrix,
    /// The noise levels (scaled) at the estimate.
    pub levels: Levels,
    pub iterations: usize,
    pub eta_history: Vec<f64>,
    /// Whether the iteration met its stopping rule within the cap.
    pub converged: bool,
}

/// The corrected score of the extended model as the iteration sees it.
struct Objective<'a> {
    prep: &'a Prepared,
    included: &'a [bool],
    levels: Levels,
    estimate_noise: bool,
}

impl solver::Objective for Objective<'_> {
    type Sums = Pass;

    fn dim(&self) -> usize {
        self.prep.dim()
    }

    fn pass(&mut self, theta: &[f64]) -> Result<Option<Pass>, CalibrationError> {
        let n = self.prep.dim();
        match run_pass(self.prep, self.included, theta) {
            Ok(pass) if pass.count < n + usize::from(self.estimate_noise) => {
                Err(CalibrationError::TooFewSamples {
                    samples: pass.count,
                    parameters: n,
                })
            }
            Ok(pass) => Ok(Some(pass)),
            Err(_) => Ok(None),
        }
    }

    fn reweight(&mut self, pass: &Pass) {
        if self.estimate_noise {
            self.levels = estimate_levels(pass, self.prep.dim());
        }
    }

    fn evaluate(&self, pass: &Pass) -> Evaluation {
        let n = self.prep.dim();
        let Levels { white, total } = self.levels;
        let mut information = pass.h.clone();
        information.data.iter_mut().for_each(|v| *v /= total);
        let correction: Vec<f64> = pass.c.iter().map(|c| c * white / total).collect();
        let score = (0..n)
            .map(|i| (pass.jd[i] - white * pass.jq[i]) / total - correction[i])
            .collect();
        let cost = 0.5 * (pass.d2 - 2.0 * white * pass.dq + white * white * pass.q2) / total;
        let dof = pass.count.saturating_sub(n).max(1) as f64;
        Evaluation {
            information,
            score,
            cost,
            correction,
            misfit: 2.0 * cost / dof,
        }
    }
}

/// The corrected-score iteration of the extended model from `start` ([`solver::run`]).
pub(crate) fn iterate(
    prep: &Prepared,
    included: &[bool],
    start: &[f64],
    levels: Levels,
    estimate_noise: bool,
    options: &Options,
) -> Result<Fit, CalibrationError> {
    let mut objective = Objective {
        prep,
        included,
        levels,
        estimate_noise,
    };
    let out = solver::run(&mut objective, start, pipeline::settings(options), |t| {
        unpack_params(prep, t).is_admissible()
    })?;
    let chol = Cholesky::factor(&out.last.information).ok_or_else(|| {
        CalibrationError::SingularInformation {
            what: "Fisher information of the flight model".into(),
        }
    })?;
    Ok(Fit {
        theta: out.theta,
        covariance: chol.inverse(),
        information: out.last.information,
        levels: objective.levels,
        iterations: out.iterations,
        eta_history: out.eta_history,
        converged: out.converged,
    })
}

fn unpack_params(prep: &Prepared, theta: &[f64]) -> cal::Params {
    let mut p9 = [0.0; 9];
    p9[..prep.base].copy_from_slice(&theta[..prep.base]);
    cal::Params::from_p::<9>(&p9)
}

/// The per-sample terms at θ for the diagnostics: see [`Terms::at`].
pub(crate) struct Terms<'a> {
    prep: &'a Prepared,
    t: Theta,
    levels: Levels,
    j: Vec<f64>,
    c: Vec<f64>,
    psi: Vec<f64>,
}

impl<'a> Terms<'a> {
    /// The terms of `prep` at θ = `theta` with the noise levels `levels` (scaled units): the
    /// white level in the shift, the total level as the weight.
    pub fn new(prep: &'a Prepared, theta: &[f64], levels: Levels) -> Self {
        let n = prep.dim();
        Self {
            prep,
            t: unpack(prep, theta),
            levels,
            j: vec![0.0; n],
            c: vec![0.0; n],
            psi: vec![0.0; n],
        }
    }

    /// Sample k: the normalised residual e_k = r_k/s_t, the score term
    /// ψ_k = J_k r_k/s_t² − (s_w²/s_t²) c_k and u_k; `None` when the calibrated sample is zero.
    pub fn at(&mut self, k: usize) -> Option<(f64, &[f64], Vec3)> {
        let (d, rp) = eval_sample(self.prep, &self.t, k, &mut self.j, Some(&mut self.c))?;
        let Levels { white, total } = self.levels;
        let r = d - white / rp;
        let ratio = white / total;
        for ((p, j), c) in self.psi.iter_mut().zip(&self.j).zip(&self.c) {
            *p = j * r / total - ratio * c;
        }
        // u_k is −J's bias part when the bias is estimated (always: base ≥ 3).
        let u = [-self.j[0], -self.j[1], -self.j[2]];
        Some((r / total.sqrt(), &self.psi, u))
    }

    /// Sample k: the normalised residual e_k = r_k/s and u_k, without the score term (a
    /// lighter evaluation for the passes that need no ψ_k); `None` when the calibrated sample
    /// is zero.
    pub fn residual(&mut self, k: usize) -> Option<(f64, Vec3)> {
        let (d, rp) = eval_sample(self.prep, &self.t, k, &mut self.j, None)?;
        let r = d - self.levels.white / rp;
        Some((
            r / self.levels.total.sqrt(),
            [-self.j[0], -self.j[1], -self.j[2]],
        ))
    }
}

/// Per-sample normalised residual r_k/s and u_k, for the diagnostics and the robust rounds;
/// calls `f(k, e_k, u_k)` for each included sample of `range` in order.
pub(crate) fn for_each_residual(
    prep: &Prepared,
    included: &[bool],
    theta: &[f64],
    levels: Levels,
    range: Range<usize>,
    mut f: impl FnMut(usize, f64, Vec3),
) {
    let mut terms = Terms::new(prep, theta, levels);
    for k in range {
        if !included[k] {
            continue;
        }
        if let Some((e, u)) = terms.residual(k) {
            f(k, e, u);
        }
    }
}

/// Whether each sample's normalised residual at θ is within `threshold` (robust rounds), and
/// the residual series of the samples within (see [`diag::Series`]; when the round settles,
/// it is the final fit's series, so the diagnostics need no pass of their own); in parallel
/// chunks.
fn within(
    prep: &Prepared,
    eligible: &[bool],
    theta: &[f64],
    levels: Levels,
    threshold: f64,
    with_directions: bool,
) -> (Vec<bool>, diag::Series) {
    let parts: Vec<(Vec<bool>, diag::Series)> = chunks(prep.len())
        .map(|range| {
            let mut kept = vec![false; range.len()];
            let mut series = diag::Series::with_capacity(range.len(), with_directions);
            let start = range.start;
            for_each_residual(prep, eligible, theta, levels, range, |k, e, u| {
                let inside = e.abs() <= threshold;
                kept[k - start] = inside;
                if inside {
                    series.push(e, u, prep.original[k]);
                }
            });
            (kept, series)
        })
        .collect();
    let mut kept = Vec::with_capacity(prep.len());
    let mut series = diag::Series::with_capacity(prep.len(), with_directions);
    for (k, s) in parts {
        kept.extend(k);
        series.append(s);
    }
    (kept, series)
}

/// Samples of the subsample that the start of a large problem is fitted on.
const START_SAMPLES: usize = 65_536;

/// Calibrates with the flight model of `model` on `data`.
///
/// A model with nothing beyond the 9 parameters (no channel terms, no external field, no
/// selection; σ isotropic or unknown) is the plain pipeline's consistent fit, what a job
/// without a flight model computes, with the flight diagnostics added (see `plain`).
/// Otherwise the steps are: validate the data and the options (missing, non-finite, constant or collinear
/// channels are errors naming them); select the samples (latitude cut, mask); the start: the
/// 9-parameter consistent fit (extra terms zero), then the extended model, both on an evenly
/// spaced subsample of at most 65,536 selected samples (the `centered_step` and
/// `direction_spread_deg` diagnostics come from this 9-parameter fit); Fisher
/// scoring on the corrected score of the extended model, with outlier rejection rounds when
/// `options.robust` is set and σ re-estimated in every pass when `noise` is unknown; then the
/// diagnostics and warnings on the time-ordered residuals. `options.method` is ignored (the
/// estimator is always the consistent one); `options.fit` chooses the (b, D) entries.
/// `Noise::PerSample` is not supported by the extended model (an error).
pub fn calibrate_flight(
    data: &FlightData,
    noise: Noise<'_>,
    options: &Options,
    model: &ModelOptions,
) -> Result<FlightCalibration, FlightError> {
    if model.is_plain() && !matches!(noise, Noise::PerSample(_)) {
        super::prepare::validate(data, model)?;
        return super::plain::calibrate(data, noise, options, model);
    }
    let (options, selection) = resolve_auto(data, noise, options)?;
    let options = &options;
    // The fit is resolved: the split-window check runs beside the fit of the whole window.
    let (whole, halves) = rayon::join(
        || calibrate_flight_fit(data, noise, options, model),
        || {
            options
                .split_window
                .then(|| halves(data, noise, options, model))
        },
    );
    let mut result = whole?;
    result.calibration.fit_selection = selection;
    if let Some(outcome) = halves {
        cal::halves::apply(&mut result.calibration, outcome);
    }
    Ok(result)
}

/// With `fit: auto`, the fit that the plain 9-parameter selection chooses on (a subsample of)
/// the samples, with its `fit_selection` carried into the result later.
fn resolve_auto(
    data: &FlightData,
    noise: Noise<'_>,
    options: &Options,
) -> Result<(Options, Option<cal::FitSelection>), FlightError> {
    if options.fit != cal::Fit::Auto {
        return Ok((*options, None));
    }
    let stride = data.samples.len().div_ceil(START_SAMPLES).max(1);
    let selected: Vec<cal::Sample> = data.samples.iter().step_by(stride).copied().collect();
    let base = cal::calibrate(
        &selected,
        noise,
        &Options {
            split_window: false,
            ..*options
        },
    )?;
    Ok((
        Options {
            fit: base.fit,
            ..*options
        },
        base.fit_selection,
    ))
}

/// The split-window check of the flight model: the same model on each half of the samples
/// (thinned like [`cal::halves`]), compared in the halves' σ of (b, D); the outcome
/// [`cal::halves::apply`] records, as [`cal::halves::check`] gives it.
fn halves(
    data: &FlightData,
    noise: Noise<'_>,
    options: &Options,
    model: &ModelOptions,
) -> Option<Result<cal::Halves, cal::halves::HalfRefused>> {
    let n_p = options.fit.parameter_count();
    let mid = data.samples.len() / 2;
    if mid < 10 * n_p.max(prepare_dim_hint(model)) {
        return None;
    }
    let stride = mid.div_ceil(cal::halves::HALF_SAMPLES).max(1);
    let half_options = Options {
        split_window: false,
        ..*options
    };
    let fit = |range: Range<usize>| {
        calibrate_flight_fit(&data.slice(range, stride), noise, &half_options, model)
    };
    let refused = |half: &'static str, e: FlightError| match e {
        FlightError::Calibration(
            e @ (CalibrationError::NotPhysical { .. }
            | CalibrationError::SingularInformation { .. }),
        ) => Some(Err(cal::halves::HalfRefused {
            half,
            reason: e.to_string(),
        })),
        _ => None,
    };
    // The two halves are independent fits: one on each core.
    let (first, second) = match rayon::join(|| fit(0..mid), || fit(mid..data.samples.len())) {
        (Ok(a), Ok(b)) => (a, b),
        (Err(e), _) => return refused("first", e),
        (_, Err(e)) => return refused("second", e),
    };
    cal::halves::compare(
        &first.calibration,
        &second.calibration,
        n_p,
        [mid, data.samples.len() - mid],
        stride,
    )
    .map(Ok)
}

/// Extra parameters of the model beyond (b, D), a lower bound for the halves' sizes.
fn prepare_dim_hint(model: &ModelOptions) -> usize {
    3 * (model.aux.len() + model.aux_scale.len()) + 3
}

/// One flight fit with the fit of `options` (never `auto`), without the split-window check.
fn calibrate_flight_fit(
    data: &FlightData,
    noise: Noise<'_>,
    options: &Options,
    model: &ModelOptions,
) -> Result<FlightCalibration, FlightError> {
    let (prep, selection, mut warnings) = super::prepare::prepare(data, model, options.fit)?;
    let noise_unknown = match noise {
        Noise::Isotropic { sigma } if sigma > 0.0 && sigma.is_finite() => false,
        Noise::Isotropic { sigma } => {
            return Err(CalibrationError::InvalidNoise(format!(
                "noise sigma must be positive and finite, got {sigma}"
            ))
            .into());
        }
        Noise::Unknown => true,
        Noise::PerSample(_) => {
            return Err(CalibrationError::InvalidNoise(
                "per-sample covariances are not supported by the flight model".into(),
            )
            .into());
        }
    };
    // The start: the 9-parameter fit, then the extended model, on an evenly spaced subsample
    // (all samples when there are few), so that the full passes start next to the solution.
    let stride = prep.len().div_ceil(START_SAMPLES).max(1);
    // A vector repeating the one before it (a stream read faster than the sensor updates) is
    // not independent information: it enters no pass, as in the plain pipeline.
    let marks = cal::repeated::mark(&data.samples);
    let repeated: Vec<bool> = prep.original.iter().map(|&k| marks[k]).collect();
    let eligible: Vec<bool> = repeated.iter().map(|r| !r).collect();
    let start_subset: Vec<bool> = (0..prep.len())
        .map(|k| k % stride == 0 && eligible[k])
        .collect();
    let selected: Vec<cal::Sample> = prep
        .original
        .iter()
        .step_by(stride)
        .map(|&k| data.samples[k])
        .collect();
    let base_options = Options {
        method: Method::Consistent,
        split_window: false,
        ..*options
    };
    let base = cal::calibrate(&selected, noise, &base_options)?;
    let h0 = prep.h0;
    let mut start = vec![0.0; prep.dim()];
    let p9 = base.parameters();
    for i in 0..prep.base {
        start[i] = if i < 3 { p9[i] / h0 } else { p9[i] };
    }
    let levels_start = match noise {
        Noise::Isotropic { sigma } => Levels::known((sigma / h0).powi(2)),
        _ => {
            let white = base.noise.sigma.map_or(1e-6, |s| (s / h0).powi(2));
            Levels {
                white,
                total: (base.noise.total_rms.unwrap_or(0.0) / h0)
                    .powi(2)
                    .max(white),
            }
        }
    };
    if stride > 1 {
        let coarse = iterate(
            &prep,
            &start_subset,
            &start,
            levels_start,
            noise_unknown,
            options,
        )?;
        start = coarse.theta;
    }
    let mut included = eligible.clone();
    let mut fit = iterate(
        &prep,
        &included,
        &start,
        levels_start,
        noise_unknown,
        options,
    )?;
    let mut unsettled = None;
    let mut series = None;
    let with_directions = !data.channels.is_empty();
    if let Some(robust) = options.robust {
        unsettled = Some(robust.max_rounds);
        for _ in 0..robust.max_rounds {
            let (kept, kept_series) = within(
                &prep,
                &eligible,
                &fit.theta,
                fit.levels,
                robust.threshold_sigma,
                with_directions,
            );
            if kept == included {
                unsettled = None;
                series = Some(kept_series);
                break;
            }
            included = kept;
            fit = iterate(
                &prep,
                &included,
                &fit.theta,
                fit.levels,
                noise_unknown,
                options,
            )?;
        }
    }
    if let Some(rounds) = unsettled {
        warnings.push(Warning::rejection_unsettled(rounds));
    }
    Ok(diag::assemble(
        data,
        model,
        options,
        diag::Converged {
            prep: &prep,
            included: &included,
            repeated: &repeated,
            fit,
            series,
        },
        noise_unknown,
        selection,
        &base,
        warnings,
    ))
}
