//! From the vector fit to the reported [`VectorCalibration`]: covariance (Fisher or
//! Newey–West), residual statistics, diagnostics and warnings, with the scaling undone.

use crate::calibration::diagnostics::{self, BandwidthRule, CovarianceSource, Diagnostics};
use crate::calibration::flight::AuxEstimate;
use crate::calibration::flight::dense::{self, Matrix};
use crate::calibration::flight::model::chunks;
use crate::calibration::linalg::{self, Mat3};
use crate::calibration::noise::Levels;
use crate::calibration::observability::Observability;
use crate::calibration::quality::{self, ChiSquare, Warning};
use crate::calibration::result::{NoiseMethod, NoiseReport, ResidualRms, SampleCounts};
use crate::calibration::{Calibration, Method, PARAMETER_NAMES};

use rayon::prelude::*;

use super::fit::{self, Context, Fit, Layout, Model, NoiseMode, Prepared, Rows, Sums};
use super::types::{Misalignment, VectorCalibration};

/// Names of the full parameter vector (the nine of (b, D) first).
fn parameter_names(ctx: &Context<'_>, time_shift: bool) -> Vec<String> {
    let mut names: Vec<String> = PARAMETER_NAMES.iter().map(|s| s.to_string()).collect();
    names.extend((1..=3).map(|i| format!("theta_{i}")));
    for a in ctx.aux {
        names.extend((1..=3).map(|i| format!("c_{}_{i}", a.name)));
    }
    if time_shift {
        names.push("dt_s".into());
    }
    names
}

/// Index of iteration parameter i in the full vector (the nine of (b, D) first).
fn full_index(base: usize, i: usize) -> usize {
    if i < base { i } else { i - base + 9 }
}

/// Serial statistics of the time-ordered residuals.
struct Serial {
    lag1: f64,
    threshold: f64,
    lags: usize,
    /// The long-run covariance of the scores.
    s: Matrix,
}

/// Lag-1 autocorrelation (mean of the three axes) of the normalised residuals and the
/// Newey–West long-run covariance of ψ_k = J̃_kᵀ r̃_k / s_t² − (s_w²/s_t²) κ.
fn serial(prep: &Prepared, included: &[bool], model: &Model, levels: Levels) -> Serial {
    let layout = prep.layout;
    let (nf, n) = (layout.features(), layout.dim());
    let scale = 1.0 / levels.total.sqrt();
    let axes: Vec<[Vec<f64>; 3]> = chunks(prep.len())
        .map(|range| {
            let mut f = vec![0.0; nf];
            let mut out: [Vec<f64>; 3] = std::array::from_fn(|_| Vec::new());
            for k in range.filter(|&k| included[k]) {
                prep.features(k, &mut f);
                let r = fit::residual(&model.m, &f);
                for i in 0..3 {
                    out[i].push(r[i] * scale);
                }
            }
            out
        })
        .collect();
    let lag1 = (0..3)
        .map(|i| {
            let series: Vec<f64> = axes.iter().flat_map(|a| a[i].iter().copied()).collect();
            diagnostics::lag1_autocorrelation(&series)
        })
        .sum::<f64>()
        / 3.0;
    let used = included.iter().filter(|i| **i).count();
    let lags = diagnostics::newey_west_lags(used, lag1);
    let s = diagnostics::chunked_newey_west(
        included,
        n,
        lags,
        || (vec![0.0; nf], vec![0.0; n]),
        |(f, psi), k, push| {
            prep.features(k, f);
            scores(&prep.layout, model, levels, f, psi);
            push(psi);
        },
    );
    Serial {
        lag1,
        threshold: diagnostics::correlated_threshold(used),
        lags,
        s,
    }
}

/// ψ_k = J̃_kᵀ r̃_k / s_t² − (s_w²/s_t²) κ of the sample with features `f`, written into
/// `psi`, from the columns of J̃_k in closed form (module `fit`): −r̃ for b; r̃_u E_v + r̃_v E_u
/// for D_uv; J_lᵀ (R'_k × Q r̃) for θ (R' = R + δt Ṙ); −r̃ Δx_j for c_j; −(Q r̃)·Ṙ for δt.
#[inline(always)]
fn scores(layout: &Layout, model: &Model, levels: Levels, f: &[f64], psi: &mut [f64]) {
    let r = fit::residual(&model.m, f);
    let e = [f[0], f[1], f[2]];
    let rc = layout.r_col();
    let mut rp = [f[rc], f[rc + 1], f[rc + 2]];
    let rdot = if layout.time_shift {
        let dc = layout.rdot_col();
        [f[dc], f[dc + 1], f[dc + 2]]
    } else {
        [0.0; 3]
    };
    for i in 0..3 {
        rp[i] += model.dt * rdot[i];
    }
    psi[0] = -r[0];
    psi[1] = -r[1];
    psi[2] = -r[2];
    const D_ENTRIES: [(usize, usize); 6] = [(0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)];
    for (a, &(u, v)) in D_ENTRIES[..layout.base - 3].iter().enumerate() {
        psi[3 + a] = if u == v {
            r[u] * e[u]
        } else {
            r[u] * e[v] + r[v] * e[u]
        };
    }
    let body = linalg::mat_vec(&model.q, &r);
    let x = [
        rp[1] * body[2] - rp[2] * body[1],
        rp[2] * body[0] - rp[0] * body[2],
        rp[0] * body[1] - rp[1] * body[0],
    ];
    let t = layout.theta_at();
    for l in 0..3 {
        psi[t + l] = (0..3).map(|i| model.jl[i][l] * x[i]).sum();
    }
    for j in 0..layout.aux {
        let dx = f[layout.aux_col(j)];
        let c = layout.c_at(j);
        for i in 0..3 {
            psi[c + i] = -r[i] * dx;
        }
    }
    if layout.time_shift {
        psi[layout.dt_at()] = -linalg::dot(&body, &rdot);
    }
    let ratio = levels.white / levels.total;
    for (p, k) in psi.iter_mut().zip(&model.kappa) {
        *p = *p / levels.total - ratio * k;
    }
}

/// [`scores`] into a new vector (tests).
#[cfg(test)]
pub(crate) fn scores_for_tests(
    layout: &Layout,
    model: &Model,
    levels: Levels,
    f: &[f64],
) -> Vec<f64> {
    let mut psi = vec![0.0; layout.dim()];
    scores(layout, model, levels, f, &mut psi);
    psi
}

/// The 9×9 (b, D) block of an n×n matrix in the iteration's order (zeros where not
/// estimated).
fn block9(m: &[Vec<f64>], base: usize) -> [[f64; 9]; 9] {
    std::array::from_fn(|i| {
        std::array::from_fn(|j| if i < base && j < base { m[i][j] } else { 0.0 })
    })
}

/// An n×n matrix in caller units, in the full order (nine of (b, D) first).
fn unscale_full(m: &Matrix, prep: &Prepared) -> Vec<Vec<f64>> {
    let layout = prep.layout;
    let n = layout.dim();
    let total = n - layout.base + 9;
    let unit = |i: usize| if layout.is_field(i) { prep.h0 } else { 1.0 };
    let mut out = vec![vec![0.0; total]; total];
    for i in 0..n {
        for j in 0..n {
            out[full_index(layout.base, i)][full_index(layout.base, j)] =
                m.at(i, j) * unit(i) * unit(j);
        }
    }
    out
}

/// The result of the fit on one sample set (no scalar or split-window check).
pub(crate) fn assemble(
    prep: &Prepared,
    included: &[bool],
    sums: &Sums,
    fit: Fit,
    unsettled: Option<usize>,
    ctx: &Context<'_>,
) -> VectorCalibration {
    let layout = prep.layout;
    let (n, base, h0) = (layout.dim(), layout.base, prep.h0);
    let model = fit::model(&layout, &fit.theta);
    let used = sums.count;
    let total = prep.len();
    let serial = serial(prep, included, &model, fit.levels);
    let newey_west = diagnostics::sandwich(&fit.covariance, &serial.s);
    let correlated = serial.lag1 > serial.threshold;
    let reported = if correlated {
        diagnostics::conservative(&fit.covariance, &newey_west)
    } else {
        fit.covariance.clone()
    };
    let covariance_full = unscale_full(&reported, prep);
    let covariance_full_newey_west = unscale_full(&newey_west, prep);
    let fisher_full = unscale_full(&fit.covariance, prep);
    let sigma_full: Vec<f64> = (0..covariance_full.len())
        .map(|i| covariance_full[i][i].max(0.0).sqrt())
        .collect();
    let covariance = block9(&covariance_full, base);
    let sigma3: [f64; 9] = std::array::from_fn(|i| 3.0 * covariance[i][i].max(0.0).sqrt());
    let params = model.params;
    let b = params.b.map(|v| v * h0);
    let correction = linalg::mat_mul(&model.q, &params.correction());
    // Residual statistics from the sums: Σ r̃ r̃ᵀ = M S Mᵀ, body frame Q (M S Mᵀ) Qᵀ.
    let sensor = fit::product(&model.m, &sums.s, &model.m);
    let body = linalg::mat_mul(
        &linalg::mat_mul(&model.q, &sensor),
        &linalg::transpose(&model.q),
    );
    let count = used.max(1) as f64;
    let residual_rms_nt: [f64; 3] =
        std::array::from_fn(|i| (body[i][i].max(0.0) / count).sqrt() * h0);
    let raw = sensor[0][0] + sensor[1][1] + sensor[2][2];
    let before_rows: Rows = std::array::from_fn(|i| {
        let mut row = vec![0.0; layout.features()];
        row[i] = 1.0;
        row[4 + layout.aux + i] = -1.0;
        row
    });
    let before = fit::trace(&before_rows, &sums.s, &before_rows);
    let dof = (3 * used).saturating_sub(n);
    let noise_unknown = matches!(ctx.noise, NoiseMode::Unknown(_));
    let chi_square = match ctx.noise {
        NoiseMode::Known(s2) => Some(ChiSquare::new(raw / s2, dof)),
        NoiseMode::Unknown(_) => None,
    };
    let (condition_number, weakest) = dense::equilibrated_condition(&fit.information);
    let names = parameter_names(ctx, layout.time_shift);
    let theta_deg: [f64; 3] =
        std::array::from_fn(|i| fit.theta[layout.theta_at() + i].to_degrees());
    let theta_sigma3_deg: [f64; 3] = std::array::from_fn(|i| 3.0 * sigma_full[9 + i].to_degrees());
    let aux: Vec<AuxEstimate> = ctx
        .aux
        .iter()
        .enumerate()
        .map(|(j, term)| AuxEstimate {
            name: term.name.clone(),
            reference: term.reference,
            bias_nt_per_unit: model.c[j].map(|v| v * h0),
            sigma3: std::array::from_fn(|i| 3.0 * sigma_full[12 + 3 * j + i]),
        })
        .collect();
    let (time_shift_s, time_shift_sigma3_s) = if layout.time_shift {
        (Some(model.dt), Some(3.0 * sigma_full[12 + 3 * layout.aux]))
    } else {
        (None, None)
    };
    let rejected_indices: Vec<usize> = included
        .iter()
        .enumerate()
        .filter(|(_, inc)| !**inc)
        .map(|(k, _)| k)
        .collect();
    let bias_cov: Mat3 = std::array::from_fn(|i| std::array::from_fn(|j| covariance[i][j]));
    let (values, vectors) = linalg::symmetric_eigen(&bias_cov);
    let observability = Observability {
        weakest_bias_direction: [vectors[0][2], vectors[1][2], vectors[2][2]],
        weakest_bias_sigma3: 3.0 * values[2].max(0.0).sqrt(),
        ..ctx.scalar.observability.clone()
    };
    let white_nt = fit.levels.white.sqrt() * h0;
    let total_rms_nt = (raw / (3.0 * count)).sqrt() * h0;
    let diagnostics = Diagnostics {
        residual_lag1: serial.lag1,
        effective_samples: diagnostics::effective_samples(used, serial.lag1),
        correlated_threshold: serial.threshold,
        newey_west_lags: serial.lags,
        newey_west_rule: BandwidthRule::AndrewsAr1Bartlett,
        covariance_reported: if correlated {
            CovarianceSource::NeweyWest
        } else {
            CovarianceSource::Fisher
        },
        covariance_fisher: block9(&fisher_full, base),
        covariance_newey_west: block9(&covariance_full_newey_west, base),
        correlations: Vec::new(),
        repeated_samples: 0,
        halves: None,
    };
    let mut calibration = Calibration {
        method: Method::Vector,
        fit: ctx.options.fit,
        estimated: PARAMETER_NAMES[..base].to_vec(),
        bias: b,
        d: params.d,
        correction,
        covariance,
        sigma3,
        iterations: fit.iterations,
        eta_history: fit.eta_history.clone(),
        converged: fit.converged,
        condition_number,
        noise: NoiseReport {
            sigma: Some(white_nt),
            estimated: noise_unknown,
            method: Some(if noise_unknown {
                NoiseMethod::FirstDifferences
            } else {
                NoiseMethod::Given
            }),
            total_rms: Some(total_rms_nt),
        },
        residual_rms: ResidualRms {
            before: (before / count).sqrt() * h0,
            after: (raw / count).sqrt() * h0,
        },
        chi_square,
        samples: SampleCounts {
            total,
            used,
            rejected: rejected_indices.len(),
        },
        rejected_indices,
        centered_step: ctx.scalar.centered_step,
        direction_spread_deg: ctx.scalar.direction_spread_deg,
        observability,
        fit_selection: None,
        diagnostics,
        warnings: Vec::new(),
    };
    let mut warnings = Vec::new();
    if !fit.converged {
        warnings.push(Warning::not_converged(
            ctx.options.max_iterations,
            fit.eta_history.last().copied().unwrap_or(f64::NAN),
        ));
    }
    if condition_number > quality::ILL_CONDITIONED {
        let weak: Vec<&str> = (0..n)
            .filter(|&i| weakest.at(i, 0).abs() > 0.3)
            .map(|i| names[full_index(base, i)].as_str())
            .collect();
        warnings.push(Warning::ill_conditioned(condition_number, &weak));
    }
    let values = calibration.parameters();
    for i in 0..base {
        if calibration.sigma3[i] > values[i].abs() {
            warnings.push(Warning::not_significant(
                PARAMETER_NAMES[i],
                values[i],
                calibration.sigma3[i],
            ));
        }
    }
    if used < 10 * n {
        warnings.push(Warning::few_samples(used, n));
    }
    let (eig, _) = linalg::symmetric_eigen(&params.correction());
    if eig[0] < 0.1 {
        warnings.push(Warning::nearly_singular_correction(eig[0]));
    }
    if let Some(cs) = chi_square.filter(|cs| !cs.consistent) {
        warnings.push(Warning::poor_fit(&cs));
    }
    if noise_unknown && total_rms_nt > 3.0 * white_nt {
        warnings.push(Warning::misfit_dominates(white_nt, total_rms_nt));
    }
    let rejected = calibration.samples.rejected;
    if rejected * 20 > total {
        warnings.push(Warning::many_rejected(rejected, total));
    }
    if let Some(rounds) = unsettled {
        warnings.push(Warning::rejection_unsettled(rounds));
    }
    if correlated {
        warnings.push(diagnostics::correlated_warning(
            serial.lag1,
            used,
            serial.threshold,
        ));
    }
    calibration.warnings = warnings;
    let angle = linalg::norm3(&theta_deg);
    VectorCalibration {
        calibration,
        rotation: model.q,
        misalignment: Misalignment {
            rotation_vector_deg: theta_deg,
            sigma3_deg: theta_sigma3_deg,
            angle_deg: angle,
        },
        aux,
        time_shift_s,
        time_shift_sigma3_s,
        residual_rms_nt,
        scalar_check: None,
        parameter_names: names,
        covariance_full,
        covariance_full_newey_west,
    }
}
