//! The feature sums, the corrected-score objective and the fitting steps of the vector fit.
//!
//! Parameter vector (fields scaled by h0 = sqrt(mean |R_k|²)):
//! `[b (3) | D (0, 3 or 6 entries) | θ (3, rad) | c_j (3 per channel) | δt (1, s)]`. The
//! residual in the sensor frame is `r̃_k = M f_k` with
//!
//! ```text
//! f_k = [E_k, 1, Δx_1k … Δx_mk, R_k, Ṙ_k]
//! M   = [I + D, −b, −c_1 … −c_m, −Qᵀ, −δt Qᵀ]       (3 × F)
//! ```
//!
//! so that with S = Σ f_k f_kᵀ the cost is ½ tr(M S Mᵀ)/s², its gradient
//! tr(∂_a M S Mᵀ)/s² and the Gauss–Newton information tr(∂_a M S ∂_b Mᵀ)/s². Noise in E_k
//! also sits in the D columns of the Jacobian: at the truth E[Σ J̃_kᵀ r̃_k] = N s_w² κ with
//! κ = [G11, G22, G33, 2G12, 2G13, 2G23] on the D entries (G = (I + D)⁻¹) and zero elsewhere,
//! which the estimating function subtracts (the corrected score). The white level s_w² comes
//! from the first differences of the residuals, tr(M P Mᵀ)/(6 N_pairs) with
//! P = Σ (f_k − f_{k−1})(f_k − f_{k−1})ᵀ, the total level from the residuals themselves.

use std::ops::Range;

use rayon::prelude::*;

use crate::calibration::flight::dense::{Cholesky, Matrix};
use crate::calibration::flight::model::chunks;
use crate::calibration::flight::{
    AuxTerm, Channel, FlightCalibration, FlightData, FlightError, ModelOptions, calibrate_flight,
};
use crate::calibration::gram::RowGram;
use crate::calibration::linalg::{self, Mat3, Vec3};
use crate::calibration::noise::{Levels, MIN_S2};
use crate::calibration::solver::{self, Evaluation, Settings};
use crate::calibration::{
    Calibration, CalibrationError, Method, Noise, Options, PARAMETER_NAMES, Params, Sample, halves,
};

use super::assemble;
use super::rotation;
use super::types::{ScalarCheck, VectorCalibration, VectorData, VectorError, VectorOptions};

/// Where each quantity sits in the feature and parameter vectors.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Layout {
    /// Estimated (b, D) entries: 3, 6 or 9.
    pub base: usize,
    /// Auxiliary channels.
    pub aux: usize,
    /// Whether δt is estimated.
    pub time_shift: bool,
}

impl Layout {
    /// Length F of the feature vector.
    pub fn features(&self) -> usize {
        7 + self.aux + if self.time_shift { 3 } else { 0 }
    }
    /// Length n of the parameter vector.
    pub fn dim(&self) -> usize {
        self.base + 3 + 3 * self.aux + usize::from(self.time_shift)
    }
    const ONE: usize = 3;
    fn aux_col(&self, j: usize) -> usize {
        4 + j
    }
    fn r_col(&self) -> usize {
        4 + self.aux
    }
    fn rdot_col(&self) -> usize {
        7 + self.aux
    }
    /// Index of θ_1.
    pub fn theta_at(&self) -> usize {
        self.base
    }
    /// Index of c_j,1.
    pub fn c_at(&self, j: usize) -> usize {
        self.base + 3 + 3 * j
    }
    /// Index of δt.
    pub fn dt_at(&self) -> usize {
        self.base + 3 + 3 * self.aux
    }
    /// Whether parameter i is field-valued (scaled by h0).
    pub fn is_field(&self, i: usize) -> bool {
        i < 3 || (i >= self.c_at(0) && i < self.dt_at())
    }
}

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
    fn slice(&self, range: Range<usize>, stride: usize) -> Prepared {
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

/// Three rows of length F: a 3 × F matrix.
pub(crate) type Rows = [Vec<f64>; 3];

/// The model at one parameter vector: M and its derivatives ∂M/∂p_a.
pub(crate) struct Model {
    pub params: Params,
    pub q: Mat3,
    pub c: Vec<Vec3>,
    pub dt: f64,
    pub m: Rows,
    pub dm: Vec<Rows>,
    /// The corrected-score term of one sample (κ above), length n.
    pub kappa: Vec<f64>,
}

fn zero_rows(nf: usize) -> Rows {
    std::array::from_fn(|_| vec![0.0; nf])
}

/// (b, D) of θ (scaled b).
pub(crate) fn params_of(layout: &Layout, theta: &[f64]) -> Params {
    let mut p9 = [0.0; 9];
    p9[..layout.base].copy_from_slice(&theta[..layout.base]);
    Params::from_p::<9>(&p9)
}

/// θ's rotation vector.
pub(crate) fn rotation_of(layout: &Layout, theta: &[f64]) -> Vec3 {
    let t = layout.theta_at();
    [theta[t], theta[t + 1], theta[t + 2]]
}

/// M, ∂M and κ at θ.
pub(crate) fn model(layout: &Layout, theta: &[f64]) -> Model {
    let nf = layout.features();
    let n = layout.dim();
    let params = params_of(layout, theta);
    let rot = rotation_of(layout, theta);
    let q = rotation::exp(&rot);
    let jl = rotation::left_jacobian(&rot);
    let c: Vec<Vec3> = (0..layout.aux)
        .map(|j| {
            let a = layout.c_at(j);
            [theta[a], theta[a + 1], theta[a + 2]]
        })
        .collect();
    let dt = if layout.time_shift {
        theta[layout.dt_at()]
    } else {
        0.0
    };
    let corr = params.correction();
    let (rc, dc) = (layout.r_col(), layout.rdot_col());
    let mut m = zero_rows(nf);
    for i in 0..3 {
        m[i][..3].copy_from_slice(&corr[i]);
        m[i][Layout::ONE] = -params.b[i];
        for (j, cj) in c.iter().enumerate() {
            m[i][layout.aux_col(j)] = -cj[i];
        }
        for jj in 0..3 {
            // (Qᵀ)[i][jj] = Q[jj][i]
            m[i][rc + jj] = -q[jj][i];
            if layout.time_shift {
                m[i][dc + jj] = -dt * q[jj][i];
            }
        }
    }
    let mut dm = Vec::with_capacity(n);
    for a in 0..3 {
        let mut d = zero_rows(nf);
        d[a][Layout::ONE] = -1.0;
        dm.push(d);
    }
    const D_ENTRIES: [(usize, usize); 6] = [(0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)];
    for &(u, v) in &D_ENTRIES[..layout.base - 3] {
        let mut d = zero_rows(nf);
        d[u][v] = 1.0;
        d[v][u] = 1.0;
        dm.push(d);
    }
    let qt = linalg::transpose(&q);
    for l in 0..3 {
        // ∂Qᵀ/∂θ_l = −Qᵀ [w_l]×, w_l the l-th column of J_l; M's R block is −Qᵀ.
        let w = [jl[0][l], jl[1][l], jl[2][l]];
        let x = linalg::mat_mul(&qt, &rotation::skew(&w));
        let mut d = zero_rows(nf);
        for i in 0..3 {
            for jj in 0..3 {
                d[i][rc + jj] = x[i][jj];
                if layout.time_shift {
                    d[i][dc + jj] = dt * x[i][jj];
                }
            }
        }
        dm.push(d);
    }
    for j in 0..layout.aux {
        for i in 0..3 {
            let mut d = zero_rows(nf);
            d[i][layout.aux_col(j)] = -1.0;
            dm.push(d);
        }
    }
    if layout.time_shift {
        let mut d = zero_rows(nf);
        for i in 0..3 {
            for jj in 0..3 {
                d[i][dc + jj] = -q[jj][i];
            }
        }
        dm.push(d);
    }
    let mut kappa = vec![0.0; n];
    if layout.base > 3
        && let Some(g) = linalg::invert(&corr)
    {
        let full = [
            g[0][0],
            g[1][1],
            g[2][2],
            2.0 * g[0][1],
            2.0 * g[0][2],
            2.0 * g[1][2],
        ];
        kappa[3..layout.base].copy_from_slice(&full[..layout.base - 3]);
    }
    Model {
        params,
        q,
        c,
        dt,
        m,
        dm,
        kappa,
    }
}

fn mat_vec(s: &Matrix, v: &[f64]) -> Vec<f64> {
    (0..s.n)
        .map(|i| (0..s.n).map(|j| s.at(i, j) * v[j]).sum())
        .collect()
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// tr(A S Bᵀ) for 3 × F matrices A, B.
pub(crate) fn trace(a: &Rows, s: &Matrix, b: &Rows) -> f64 {
    (0..3).map(|i| dot(&a[i], &mat_vec(s, &b[i]))).sum()
}

/// The 3 × 3 matrix A S Bᵀ.
pub(crate) fn product(a: &Rows, s: &Matrix, b: &Rows) -> Mat3 {
    let sb: Vec<Vec<f64>> = (0..3).map(|j| mat_vec(s, &b[j])).collect();
    std::array::from_fn(|i| std::array::from_fn(|j| dot(&a[i], &sb[j])))
}

/// The residual r̃_k = M f_k.
#[inline(always)]
pub(crate) fn residual(m: &Rows, f: &[f64]) -> Vec3 {
    std::array::from_fn(|i| dot(&m[i], f))
}

/// The levels at `model` from the sums.
fn estimate_levels(sums: &Sums, model: &Model, n: usize) -> Levels {
    let dof = (3 * sums.count).saturating_sub(n).max(1) as f64;
    let total = (trace(&model.m, &sums.s, &model.m) / dof).max(MIN_S2);
    let white = if sums.pairs > 0 {
        trace(&model.m, &sums.p, &model.m) / (6.0 * sums.pairs as f64)
    } else {
        total
    }
    .max(MIN_S2);
    Levels {
        white: white.min(total),
        total,
    }
}

/// The objective as the shared iteration sees it.
struct Objective<'a> {
    layout: Layout,
    sums: &'a Sums,
    levels: Levels,
    estimate_noise: bool,
}

impl solver::Objective for Objective<'_> {
    type Sums = Model;

    fn dim(&self) -> usize {
        self.layout.dim()
    }

    fn pass(&mut self, theta: &[f64]) -> Result<Option<Model>, CalibrationError> {
        let n = self.layout.dim();
        if 3 * self.sums.count < n + usize::from(self.estimate_noise) {
            return Err(CalibrationError::TooFewSamples {
                samples: self.sums.count,
                parameters: n,
            });
        }
        Ok(theta
            .iter()
            .all(|v| v.is_finite())
            .then(|| model(&self.layout, theta)))
    }

    fn reweight(&mut self, model: &Model) {
        if self.estimate_noise {
            self.levels = estimate_levels(self.sums, model, self.layout.dim());
        }
    }

    fn evaluate(&self, model: &Model) -> Evaluation {
        let n = self.layout.dim();
        let Levels { white, total } = self.levels;
        let s = &self.sums.s;
        let ms: Vec<Vec<f64>> = (0..3).map(|i| mat_vec(s, &model.m[i])).collect();
        let raw = (0..3).map(|i| dot(&model.m[i], &ms[i])).sum::<f64>();
        let ratio = white / total;
        let count = self.sums.count as f64;
        let correction: Vec<f64> = model.kappa.iter().map(|k| k * ratio * count).collect();
        let score: Vec<f64> = (0..n)
            .map(|a| {
                (0..3).map(|i| dot(&model.dm[a][i], &ms[i])).sum::<f64>() / total - correction[a]
            })
            .collect();
        let mut information = Matrix::zeros(n);
        let t: Vec<Vec<Vec<f64>>> = (0..n)
            .map(|a| (0..3).map(|i| mat_vec(s, &model.dm[a][i])).collect())
            .collect();
        for a in 0..n {
            for b in a..n {
                let v = (0..3).map(|i| dot(&model.dm[b][i], &t[a][i])).sum::<f64>() / total;
                *information.at_mut(a, b) = v;
                *information.at_mut(b, a) = v;
            }
        }
        let dof = (3 * self.sums.count).saturating_sub(n).max(1) as f64;
        Evaluation {
            information,
            score,
            cost: 0.5 * raw / total,
            correction,
            misfit: raw / total / dof,
        }
    }
}

/// The end of the iteration on one sample set.
pub(crate) struct Fit {
    pub theta: Vec<f64>,
    pub information: Matrix,
    pub covariance: Matrix,
    pub levels: Levels,
    pub iterations: usize,
    pub eta_history: Vec<f64>,
    pub converged: bool,
}

/// The corrected-score iteration from `start` on the samples summed in `sums`.
fn iterate(
    layout: Layout,
    sums: &Sums,
    start: &[f64],
    levels: Levels,
    estimate_noise: bool,
    options: &Options,
) -> Result<Fit, CalibrationError> {
    let mut objective = Objective {
        layout,
        sums,
        levels,
        estimate_noise,
    };
    let settings = Settings {
        tolerance: options.tolerance,
        max_iterations: options.max_iterations,
    };
    let out = solver::run(&mut objective, start, settings, |t| {
        params_of(&layout, t).is_admissible()
    })?;
    if estimate_noise {
        // The levels at the final iterate (the iteration leaves those of the one before).
        objective.levels = estimate_levels(sums, &model(&layout, &out.theta), layout.dim());
    }
    let information = objective.evaluate(&model(&layout, &out.theta)).information;
    let chol =
        Cholesky::factor(&information).ok_or_else(|| CalibrationError::SingularInformation {
            what: "information of the vector fit (the attitude does not vary enough?)".into(),
        })?;
    Ok(Fit {
        theta: out.theta,
        covariance: chol.inverse(),
        information,
        levels: objective.levels,
        iterations: out.iterations,
        eta_history: out.eta_history,
        converged: out.converged,
    })
}

use solver::Objective as _;

/// Whether each sample's residual components are all within `threshold` σ (robust rounds).
fn within(prep: &Prepared, theta: &[f64], levels: Levels, threshold: f64) -> Vec<bool> {
    let model = model(&prep.layout, theta);
    let limit = threshold * levels.total.sqrt();
    let nf = prep.layout.features();
    let parts: Vec<Vec<bool>> = chunks(prep.len())
        .map(|range| {
            let mut f = vec![0.0; nf];
            range
                .map(|k| {
                    prep.features(k, &mut f);
                    residual(&model.m, &f).iter().all(|v| v.abs() <= limit)
                })
                .collect()
        })
        .collect();
    parts.concat()
}

/// How the noise enters.
#[derive(Debug, Clone, Copy)]
pub(crate) enum NoiseMode {
    /// Known variance (scaled).
    Known(f64),
    /// Estimated, starting from these levels.
    Unknown(Levels),
}

/// What the result needs besides the fit.
pub(crate) struct Context<'a> {
    pub options: &'a Options,
    pub noise: NoiseMode,
    pub aux: &'a [AuxTerm],
    /// The scalar fit (centered step, direction spread, field-direction axes, repeated
    /// samples, fit selection).
    pub scalar: &'a Calibration,
}

/// The vector fit of one sample set from `start`, with outlier rounds, and its result
/// without the scalar and split-window checks.
pub(crate) fn fit_window(
    prep: &Prepared,
    start: &[f64],
    ctx: &Context<'_>,
) -> Result<VectorCalibration, CalibrationError> {
    let (levels, estimate) = match ctx.noise {
        NoiseMode::Known(s2) => (Levels::known(s2), false),
        NoiseMode::Unknown(l) => (l, true),
    };
    let n = prep.layout.dim();
    let mut included = vec![true; prep.len()];
    let mut sums = accumulate(prep, &included);
    let mut fit = iterate(prep.layout, &sums, start, levels, estimate, ctx.options)?;
    let mut unsettled = None;
    if let Some(robust) = ctx.options.robust {
        unsettled = Some(robust.max_rounds);
        for _ in 0..robust.max_rounds {
            // In σ of the residuals themselves when they exceed the given noise (a misfit is
            // not an outlier).
            let empirical = estimate_levels(&sums, &model(&prep.layout, &fit.theta), n).total;
            let scale = Levels {
                total: fit.levels.total.max(empirical),
                ..fit.levels
            };
            let kept = within(prep, &fit.theta, scale, robust.threshold_sigma);
            if kept == included {
                unsettled = None;
                break;
            }
            included = kept;
            sums = accumulate(prep, &included);
            fit = iterate(
                prep.layout,
                &sums,
                &fit.theta,
                fit.levels,
                estimate,
                ctx.options,
            )?;
        }
    }
    Ok(assemble::assemble(
        prep, &included, &sums, fit, unsettled, ctx,
    ))
}

/// Checks the data and builds the scaled samples.
fn prepare(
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

/// The start: (b, D, c_j) of the scalar fit, the rotation that best maps its calibrated
/// vectors onto the references, δt = 0.
fn start_from_scalar(prep: &Prepared, scalar: &FlightCalibration) -> Result<Vec<f64>, VectorError> {
    let layout = prep.layout;
    let h0 = prep.h0;
    let mut theta = vec![0.0; layout.dim()];
    let p9 = scalar.calibration.parameters();
    for i in 0..layout.base {
        theta[i] = if i < 3 { p9[i] / h0 } else { p9[i] };
    }
    for (j, a) in scalar.aux.iter().enumerate().take(layout.aux) {
        for i in 0..3 {
            theta[layout.c_at(j) + i] = a.bias_nt_per_unit[i] / h0;
        }
    }
    let sums = accumulate(prep, &vec![true; prep.len()]);
    let m = model(&layout, &theta).m;
    // M's sensor part (θ = 0 leaves −I in the R block): a_k = M_a f_k.
    let nf = layout.features();
    let mut ma = m.clone();
    let mut mr = zero_rows(nf);
    for i in 0..3 {
        for jj in 0..3 {
            ma[i][layout.r_col() + jj] = 0.0;
        }
        if layout.time_shift {
            for jj in 0..3 {
                ma[i][layout.rdot_col() + jj] = 0.0;
            }
        }
        mr[i][layout.r_col() + i] = 1.0;
    }
    let b = product(&mr, &sums.s, &ma);
    let q = rotation::nearest_rotation(&b).ok_or(VectorError::NoRotation {
        determinant: rotation::determinant(&b),
    })?;
    let rot = rotation::log(&q);
    theta[layout.theta_at()..layout.theta_at() + 3].copy_from_slice(&rot);
    Ok(theta)
}

/// Calibrates a magnetometer against the body-frame reference (see the module doc).
///
/// Runs the consistent scalar fit of the same samples with the same auxiliary channels
/// (`options.fit`, `auto` resolved by it; its split-window check off), starts the vector fit
/// from it, iterates with outlier rounds when `options.robust` is set, adds the diagnostics
/// and, with `options.split_window`, the split-window check of the vector fit, and compares
/// (b, D) with the scalar fit (`scalar_check`, warning `vector_scalar_disagree` above 4σ).
/// `options.method` is ignored. `Noise::PerSample` is not supported (an error).
pub fn calibrate_vector(
    data: &VectorData,
    noise: Noise<'_>,
    options: &Options,
    vector: &VectorOptions,
) -> Result<VectorCalibration, VectorError> {
    if matches!(noise, Noise::PerSample(_)) {
        return Err(CalibrationError::InvalidNoise(
            "per-sample covariances are not supported by the vector fit".into(),
        )
        .into());
    }
    let flight = FlightData {
        samples: data
            .samples
            .iter()
            .map(|s| Sample {
                measured: s.measured,
                reference_magnitude: linalg::norm3(&s.reference_body),
            })
            .collect(),
        time_s: data.time_s.clone(),
        channels: data
            .channels
            .iter()
            .filter(|c| vector.aux.iter().any(|a| a.name == c.name))
            .cloned()
            .collect(),
        ..FlightData::default()
    };
    let scalar_options = Options {
        method: Method::Consistent,
        split_window: false,
        ..*options
    };
    let model_options = ModelOptions {
        aux: vector.aux.clone(),
        ..ModelOptions::default()
    };
    let scalar = calibrate_flight(&flight, noise, &scalar_options, &model_options)?;
    let fit = scalar.calibration.fit;
    let prep = prepare(data, vector, fit.parameter_count())?;
    let start = start_from_scalar(&prep, &scalar)?;
    let h0 = prep.h0;
    let mode = match noise {
        Noise::Isotropic { sigma } if sigma > 0.0 && sigma.is_finite() => {
            NoiseMode::Known((sigma / h0).powi(2))
        }
        Noise::Isotropic { sigma } => {
            return Err(CalibrationError::InvalidNoise(format!(
                "noise sigma must be positive and finite, got {sigma}"
            ))
            .into());
        }
        _ => {
            let s2 = scalar
                .calibration
                .noise
                .sigma
                .map_or(1e-6, |s| (s / h0).powi(2));
            NoiseMode::Unknown(Levels::known(s2))
        }
    };
    let window_options = Options { fit, ..*options };
    let ctx = Context {
        options: &window_options,
        noise: mode,
        aux: &vector.aux,
        scalar: &scalar.calibration,
    };
    let mut result = fit_window(&prep, &start, &ctx)?;
    result.calibration.fit_selection = scalar.calibration.fit_selection.clone();
    let check = scalar_check(&result, &scalar.calibration, fit.parameter_count());
    if let Some(check) = &check
        && check.max_abs_z > halves::UNSTABLE_Z
    {
        result
            .calibration
            .warnings
            .push(crate::calibration::Warning::vector_scalar_disagree(
                &check.parameter,
                check.max_abs_z,
            ));
    }
    result.scalar_check = check;
    if options.split_window {
        let theta = scaled_theta(&result, &prep);
        attach_halves(&mut result, &prep, &theta, &ctx);
    }
    Ok(result)
}

/// The full parameter vector of a result in scaled units.
fn scaled_theta(result: &VectorCalibration, prep: &Prepared) -> Vec<f64> {
    let layout = prep.layout;
    let full = result.parameters_full();
    // parameters_full: 9 of (b, D), θ, c, δt; the iteration's θ has only `base` of the nine.
    let mut theta = Vec::with_capacity(layout.dim());
    theta.extend_from_slice(&full[..layout.base]);
    theta.extend_from_slice(&full[9..]);
    for (i, v) in theta.iter_mut().enumerate() {
        if layout.is_field(i) {
            *v /= prep.h0;
        }
    }
    theta
}

/// z of each estimated (b, D) entry between the vector and the scalar fit.
fn scalar_check(
    vector: &VectorCalibration,
    scalar: &Calibration,
    n_p: usize,
) -> Option<ScalarCheck> {
    let (pv, ps) = (vector.calibration.parameters(), scalar.parameters());
    let (sv, ss) = (vector.calibration.sigma(), scalar.sigma());
    let z: Vec<f64> = (0..n_p)
        .map(|i| {
            let s = (sv[i] * sv[i] + ss[i] * ss[i]).sqrt();
            if s > 0.0 { (pv[i] - ps[i]) / s } else { 0.0 }
        })
        .collect();
    let (at, max_abs_z) = z
        .iter()
        .map(|v| v.abs())
        .enumerate()
        .max_by(|a, b| a.1.total_cmp(&b.1))?;
    Some(ScalarCheck {
        max_abs_z,
        parameter: PARAMETER_NAMES[at].to_string(),
        z,
    })
}

/// The split-window check of the vector fit: each half (thinned like the scalar check)
/// fitted from the whole window's estimate, compared in the halves' σ of (b, D).
fn attach_halves(
    result: &mut VectorCalibration,
    prep: &Prepared,
    theta: &[f64],
    ctx: &Context<'_>,
) {
    let n = prep.layout.dim();
    let mid = prep.len() / 2;
    if mid < 10 * n {
        return;
    }
    let stride = mid.div_ceil(halves::HALF_SAMPLES).max(1);
    let half_ctx = Context {
        options: &Options {
            split_window: false,
            ..*ctx.options
        },
        ..*ctx
    };
    let fit = |range: Range<usize>| fit_window(&prep.slice(range, stride), theta, &half_ctx);
    let refused = |half: &'static str, e: CalibrationError| match e {
        e @ (CalibrationError::NotPhysical { .. }
        | CalibrationError::SingularInformation { .. }) => Some(halves::HalfRefused {
            half,
            reason: e.to_string(),
        }),
        _ => None,
    };
    let fit_kind = result.calibration.fit;
    let (first, second) = match (fit(0..mid), fit(mid..prep.len())) {
        (Ok(a), Ok(b)) => (a, b),
        (Err(e), _) => {
            if let Some(r) = refused("first", e) {
                result.calibration.warnings.push(r.warning(fit_kind));
            }
            return;
        }
        (_, Err(e)) => {
            if let Some(r) = refused("second", e) {
                result.calibration.warnings.push(r.warning(fit_kind));
            }
            return;
        }
    };
    if let Some(h) = halves::compare(
        &first.calibration,
        &second.calibration,
        prep.layout.base,
        [mid, prep.len() - mid],
        stride,
    ) {
        halves::record(&mut result.calibration, h);
    }
}
