//! The Monte Carlo of the flight profile: the full flight model against the plain 9-parameter
//! fit on the same data, with NEES and the warnings that flag over-confidence.

use rayon::prelude::*;

use crate::calibration::flight::{AuxTerm, ExternalModel, FlightCalibration, ModelOptions};
use crate::calibration::{Noise, Options, calibrate_flight};

use super::flight::{self, FlightEffects};
use super::montecarlo::stream_rng;
use super::{SensorModel, Settings, SimulationError};

/// The full model of the flight profile: bias linear in `temp_c` (reference 20 °C), the
/// index-driven external field, |magnetic latitude| ≤ 55°.
pub fn full_model(effects: &FlightEffects) -> ModelOptions {
    ModelOptions {
        aux: vec![AuxTerm {
            name: "temp_c".into(),
            reference: effects.temperature_reference_c,
        }],
        external: ExternalModel::Index,
        max_magnetic_latitude_deg: Some(55.0),
        ..ModelOptions::default()
    }
}

/// Summary of one model over the runs.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ModelSummary {
    /// Runs that succeeded.
    pub succeeded: usize,
    /// Mean NEES of (b, D) (9 expected when the bounds are honest).
    pub mean_nees_bd: f64,
    /// Mean NEES of the extra parameters, and their number.
    pub mean_nees_extra: Option<(f64, usize)>,
    /// Largest |mean error| over the parameters, in units of the reported σ.
    pub worst_mean_error_sigma: f64,
    /// Mean lag-1 autocorrelation of the residuals.
    pub mean_residual_lag1: f64,
    /// Runs with `correlated_residuals` or `poor_fit`.
    pub flagged: usize,
}

/// The flight Monte Carlo report.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct FlightReport {
    /// Always `flight`.
    pub profile: &'static str,
    /// Runs.
    pub runs: usize,
    /// Seed.
    pub seed: u64,
    /// Samples per run.
    pub samples: usize,
    /// The effects simulated.
    pub effects: FlightEffects,
    /// Full model, σ known.
    pub full_model: ModelSummary,
    /// Plain 9-parameter fit, σ known.
    pub model_off_sigma_known: ModelSummary,
    /// Plain 9-parameter fit, σ estimated.
    pub model_off_sigma_estimated: ModelSummary,
}

fn nees(c: &FlightCalibration, truth: &[f64], range: std::ops::Range<usize>) -> f64 {
    let p = c.parameters_full();
    let idx: Vec<usize> = range.filter(|&i| i < p.len()).collect();
    let n = idx.len();
    // [P | d] reduced by Gauss–Jordan elimination with partial pivoting: dᵀ P⁻¹ d.
    let mut rows: Vec<Vec<f64>> = idx
        .iter()
        .map(|&i| {
            let mut row: Vec<f64> = idx.iter().map(|&j| c.covariance_full[i][j]).collect();
            row.push(p[i] - truth[i]);
            row
        })
        .collect();
    let d: Vec<f64> = rows.iter().map(|r| r[n]).collect();
    for col in 0..n {
        let pivot = (col..n)
            .max_by(|&a, &b| rows[a][col].abs().total_cmp(&rows[b][col].abs()))
            .unwrap_or(col);
        rows.swap(col, pivot);
        let lead = rows[col][col];
        if lead == 0.0 || lead.is_nan() {
            return f64::NAN;
        }
        let pivot_row = rows[col].clone();
        for (r, row) in rows.iter_mut().enumerate() {
            if r != col {
                let f = row[col] / lead;
                for (x, y) in row.iter_mut().zip(&pivot_row).skip(col) {
                    *x -= f * y;
                }
            }
        }
    }
    (0..n).map(|i| d[i] * rows[i][n] / rows[i][i]).sum()
}

fn summarize(results: &[FlightCalibration], truth: &[f64]) -> ModelSummary {
    let runs = results.len().max(1) as f64;
    let n = results.first().map_or(0, |r| r.parameters_full().len());
    let mean = |f: &dyn Fn(&FlightCalibration) -> f64| results.iter().map(f).sum::<f64>() / runs;
    let worst = (0..n)
        .map(|i| {
            mean(&|r| (r.parameters_full()[i] - truth[i]) / r.covariance_full[i][i].sqrt()).abs()
        })
        .fold(0.0, f64::max);
    ModelSummary {
        succeeded: results.len(),
        mean_nees_bd: mean(&|r| nees(r, truth, 0..9)),
        mean_nees_extra: (n > 9).then(|| (mean(&|r| nees(r, truth, 9..n)), n - 9)),
        worst_mean_error_sigma: worst,
        mean_residual_lag1: mean(&|r| r.calibration.diagnostics.residual_lag1),
        flagged: results
            .iter()
            .filter(|r| {
                r.calibration
                    .warnings
                    .iter()
                    .any(|w| matches!(w.code(), "correlated_residuals" | "poor_fit"))
            })
            .count(),
    }
}

/// Runs `runs` noise draws of the flight pass of `settings` and calibrates each with the full
/// model (σ known) and the plain fit (σ known and estimated). `progress` is called per run.
pub fn run(
    settings: &Settings,
    sensor: &SensorModel,
    effects: &FlightEffects,
    progress: &(dyn Fn(usize) + Sync),
) -> Result<FlightReport, SimulationError> {
    let pass = flight::flight_pass(settings, effects)?;
    let runs = settings.monte_carlo.runs;
    let seed = settings.monte_carlo.seed;
    let done = std::sync::atomic::AtomicUsize::new(0);
    let model = full_model(effects);
    let sigma = Noise::Isotropic {
        sigma: sensor.noise_sigma_nt,
    };
    let options = Options::default();
    let results: Vec<_> = (0..runs)
        .into_par_iter()
        .map(|run| {
            let mut rng = stream_rng(seed, run as u64);
            let data = flight::flight_data(&pass, flight::measure(&pass, sensor, &mut rng));
            let plain = ModelOptions::default();
            let out = (
                calibrate_flight(&data, sigma, &options, &model).ok(),
                calibrate_flight(&data, sigma, &options, &plain).ok(),
                calibrate_flight(&data, Noise::Unknown, &options, &plain).ok(),
            );
            progress(done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1);
            out
        })
        .collect();
    let mut truth = sensor.truth.to_p9().to_vec();
    truth.extend(effects.bias_nt_per_c);
    truth.push(effects.ring_scale);
    let pick = |which: usize| -> Vec<FlightCalibration> {
        results
            .iter()
            .filter_map(|r| match which {
                0 => r.0.clone(),
                1 => r.1.clone(),
                _ => r.2.clone(),
            })
            .collect()
    };
    Ok(FlightReport {
        profile: "flight",
        runs,
        seed,
        samples: pass.epochs.len(),
        effects: *effects,
        full_model: summarize(&pick(0), &truth),
        model_off_sigma_known: summarize(&pick(1), &truth),
        model_off_sigma_estimated: summarize(&pick(2), &truth),
    })
}

impl FlightReport {
    /// A markdown table of the three fits.
    pub fn to_markdown(&self) -> String {
        let mut s = format!(
            "## Flight profile: {} runs, {} samples, seed {}\n\n| model | runs | NEES (b, D) (expect 9) | NEES extra | worst \\|mean error\\| (σ) | lag-1 | flagged |\n|---|---:|---:|---:|---:|---:|---:|\n",
            self.runs, self.samples, self.seed
        );
        for (name, m) in [
            (
                "full model (temp_c, index, \\|λ\\| ≤ 55°), σ known",
                &self.full_model,
            ),
            ("9-parameter fit, σ known", &self.model_off_sigma_known),
            (
                "9-parameter fit, σ estimated",
                &self.model_off_sigma_estimated,
            ),
        ] {
            let extra = m
                .mean_nees_extra
                .map_or("-".to_string(), |(v, n)| format!("{v:.2} (expect {n})"));
            s.push_str(&format!(
                "| {name} | {} | {:.2} | {extra} | {:.2} | {:.3} | {} |\n",
                m.succeeded,
                m.mean_nees_bd,
                m.worst_mean_error_sigma,
                m.mean_residual_lag1,
                m.flagged
            ));
        }
        s.push_str("\nflagged: runs with a `correlated_residuals` or `poor_fit` warning.\n");
        s
    }
}
