//! The Monte Carlo experiment: R runs of fresh sensor noise on one field profile, every run
//! calibrated by the three methods, and the statistics of the estimates against the truth and
//! against each run's predicted (Fisher) 3σ.
//!
//! Determinism: run i draws its noise from a `StdRng` seeded with a hash of (seed, i), so the
//! runs can execute in parallel (rayon, over all cores) in any order and the results, which are
//! collected in run order and reduced sequentially, are the same bytes for the same seed (with
//! the locked `rand` version). A failed calibration is recorded with its error, never a panic.

use std::sync::atomic::{AtomicUsize, Ordering};

use rand::SeedableRng;
use rand::rngs::StdRng;
use rayon::prelude::*;

use crate::calibration::linalg::{self, EquilibratedCholesky, Mat, Vec3};
use crate::calibration::{
    self, Calibration, CalibrationError, Fit, Method, Noise, Options, PARAMETER_NAMES, Params,
    Robust,
};

use super::SimulationError;
use super::sensor::SensorModel;

/// The methods every run is calibrated with, in report order.
pub const METHODS: [Method; 3] = [Method::Centered, Method::TwoStep, Method::Consistent];

/// Settings of the Monte Carlo loop and of the estimators it runs.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct MonteCarloSettings {
    /// Number of runs (default 100).
    pub runs: usize,
    /// Seed of the whole experiment.
    pub seed: u64,
    /// Parameters estimated (default symmetric, 9).
    pub fit: Fit,
    /// Whether the estimators' outlier rejection is on (default off: the simulated noise is
    /// Gaussian, rejection would only trim its tails).
    pub robust: bool,
    /// Convergence tolerance on η (the library default 1e-10).
    pub tolerance: f64,
    /// Iteration cap of each iterative step (the library default 50).
    pub max_iterations: usize,
}

impl Default for MonteCarloSettings {
    fn default() -> Self {
        let library = Options::default();
        Self {
            runs: 100,
            seed: 1,
            fit: Fit::Symmetric,
            robust: false,
            tolerance: library.tolerance,
            max_iterations: library.max_iterations,
        }
    }
}

impl MonteCarloSettings {
    /// Checks the settings: 2 to 100 000 runs, a positive tolerance, at least one iteration.
    pub fn validate(&self) -> Result<(), SimulationError> {
        if !(2..=100_000).contains(&self.runs) {
            return Err(SimulationError::Setting {
                name: "runs",
                reason: format!("must be in [2, 100000], got {}", self.runs),
            });
        }
        if !(self.tolerance > 0.0 && self.tolerance.is_finite()) || self.max_iterations == 0 {
            return Err(SimulationError::Setting {
                name: "tolerance",
                reason: "the tolerance must be positive and the iteration cap at least 1".into(),
            });
        }
        Ok(())
    }

    /// The calibration options of one method.
    pub fn options(&self, method: Method) -> Options {
        Options {
            method,
            fit: self.fit,
            tolerance: self.tolerance,
            max_iterations: self.max_iterations,
            robust: self.robust.then(Robust::default),
            ..Options::default()
        }
    }
}

/// SplitMix64 finaliser: a well-mixed 64-bit hash of `x`.
fn mix64(mut x: u64) -> u64 {
    x = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    x ^ (x >> 31)
}

/// The seed of random stream `stream` of the experiment `seed`: run i uses stream i; the
/// profile's own draws use [`PROFILE_STREAM`] and [`ATTITUDE_STREAM`].
pub fn stream_seed(seed: u64, stream: u64) -> u64 {
    mix64(seed ^ mix64(stream))
}

/// The random stream of the profile (random sphere directions).
pub const PROFILE_STREAM: u64 = u64::MAX;
/// The random stream of the attitude (the tumbling axis).
pub const ATTITUDE_STREAM: u64 = u64::MAX - 1;

/// The generator of random stream `stream` of the experiment `seed`.
pub fn stream_rng(seed: u64, stream: u64) -> StdRng {
    StdRng::seed_from_u64(stream_seed(seed, stream))
}

/// A warning of one calibration: its code and text.
#[derive(Debug, Clone, PartialEq)]
pub struct WarningNote {
    /// Stable code, e.g. `ill_conditioned`.
    pub code: &'static str,
    /// The full message.
    pub message: String,
}

/// What one method gave on one run.
#[derive(Debug, Clone, PartialEq)]
pub struct RunEstimate {
    /// The nine parameters (zeros where the fit does not estimate them); b in nT.
    pub estimate: [f64; 9],
    /// The predicted 3σ of each parameter (from the Fisher information).
    pub sigma3: [f64; 9],
    /// (p̂ − p)ᵀ P⁻¹ (p̂ − p) over the estimated parameters; `None` if P is singular.
    pub nees: Option<f64>,
    /// Equilibrated condition number of the Fisher information.
    pub condition_number: f64,
    /// Iterations of the final step.
    pub iterations: usize,
    /// The calibration's warnings.
    pub warnings: Vec<WarningNote>,
}

/// Why one method gave no estimate on one run.
#[derive(Debug, Clone, PartialEq)]
pub struct RunFailure {
    /// Stable code of the error, e.g. `degenerate`, `not_converged`.
    pub code: &'static str,
    /// The error message.
    pub message: String,
}

/// One method on one run.
pub type RunOutcome = Result<RunEstimate, RunFailure>;

/// The raw Monte Carlo result: per run, the outcome of each of [`METHODS`].
#[derive(Debug, Clone)]
pub struct MonteCarlo {
    /// The true sensor parameters.
    pub truth: Params,
    /// The settings used.
    pub settings: MonteCarloSettings,
    /// `runs[i][m]`: run i, method `METHODS[m]`.
    pub runs: Vec<[RunOutcome; 3]>,
}

/// Runs the experiment on the true body-frame fields `fields_body_nt`. `progress` is called
/// with the number of runs completed so far after each run (from worker threads).
pub fn run(
    fields_body_nt: &[Vec3],
    sensor: &SensorModel,
    settings: &MonteCarloSettings,
    progress: &(dyn Fn(usize) + Sync),
) -> Result<MonteCarlo, SimulationError> {
    settings.validate()?;
    sensor.validate()?;
    let done = AtomicUsize::new(0);
    let runs = (0..settings.runs)
        .into_par_iter()
        .map(|i| {
            let outcome = one_run(fields_body_nt, sensor, settings, i);
            progress(done.fetch_add(1, Ordering::Relaxed) + 1);
            outcome
        })
        .collect();
    Ok(MonteCarlo {
        truth: sensor.truth,
        settings: *settings,
        runs,
    })
}

/// Run `index`: fresh noise, then each method.
pub fn one_run(
    fields_body_nt: &[Vec3],
    sensor: &SensorModel,
    settings: &MonteCarloSettings,
    index: usize,
) -> [RunOutcome; 3] {
    let mut rng = stream_rng(settings.seed, index as u64);
    let samples = sensor.measure(fields_body_nt, &mut rng);
    let noise = Noise::Isotropic {
        sigma: sensor.noise_sigma_nt,
    };
    METHODS.map(|method| {
        calibration::calibrate(&samples, noise, &settings.options(method))
            .map_err(|e| RunFailure {
                code: error_code(&e),
                message: e.to_string(),
            })
            .and_then(|c| estimate(&c, &sensor.truth))
    })
}

fn estimate(c: &Calibration, truth: &Params) -> Result<RunEstimate, RunFailure> {
    let n = c.estimated.len();
    let p = c.parameters();
    if !p.iter().chain(&c.sigma3).all(|x| x.is_finite()) {
        return Err(RunFailure {
            code: "non_finite",
            message: "the estimate or its covariance is not finite".into(),
        });
    }
    Ok(RunEstimate {
        estimate: p,
        sigma3: c.sigma3,
        nees: nees(&c.covariance, &p, &truth.to_p9(), n),
        condition_number: c.condition_number,
        iterations: c.iterations,
        warnings: c
            .warnings
            .iter()
            .map(|w| WarningNote {
                code: w.code(),
                message: w.to_string(),
            })
            .collect(),
    })
}

/// (p̂ − p)ᵀ P⁻¹ (p̂ − p) over the first `n` parameters (identity padding for the rest).
fn nees(covariance: &Mat<9>, p: &[f64; 9], truth: &[f64; 9], n: usize) -> Option<f64> {
    let cov: Mat<9> = std::array::from_fn(|i| {
        std::array::from_fn(|j| match (i < n && j < n, i == j) {
            (true, _) => covariance[i][j],
            (false, true) => 1.0,
            (false, false) => 0.0,
        })
    });
    let e: [f64; 9] = std::array::from_fn(|i| if i < n { p[i] - truth[i] } else { 0.0 });
    let chol = EquilibratedCholesky::factor(&cov)?;
    let value = linalg::dot(&e, &chol.solve(&e));
    value.is_finite().then_some(value)
}

/// The stable code of a calibration error.
pub fn error_code(e: &CalibrationError) -> &'static str {
    match e {
        CalibrationError::TooFewSamples { .. } => "too_few_samples",
        CalibrationError::InvalidSample { .. } => "invalid_sample",
        CalibrationError::InvalidNoise(_) => "invalid_noise",
        CalibrationError::InvalidInput(_) => "invalid_input",
        CalibrationError::SingularInformation { .. } => "singular_information",
        CalibrationError::Degenerate { .. } => "degenerate",
        CalibrationError::NotPositiveDefinite { .. } => "not_positive_definite",
        CalibrationError::NotConverged { .. } => "not_converged",
        CalibrationError::NotPhysical { .. } => "not_physical",
    }
}

/// How a method fared over the runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum MethodStatus {
    /// Every run gave an estimate.
    Ok,
    /// Some runs failed; the statistics are over the others.
    Partial,
    /// The method cannot work on this profile (e.g. centered with constant |R|): fewer than
    /// two runs gave an estimate, each failure being a degenerate or singular problem.
    Degenerate,
    /// Fewer than two runs gave an estimate, for other reasons.
    Failed,
}

impl MethodStatus {
    /// The lower-case name.
    pub fn as_str(self) -> &'static str {
        match self {
            MethodStatus::Ok => "ok",
            MethodStatus::Partial => "partial",
            MethodStatus::Degenerate => "degenerate",
            MethodStatus::Failed => "failed",
        }
    }
}

/// Statistics of one parameter of one method over the successful runs.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct ParameterStats {
    /// The parameter's name (b1 … D23).
    #[serde(skip)]
    pub name: &'static str,
    /// True value (nT for b).
    pub truth: f64,
    /// Mean of the estimates.
    pub mean: f64,
    /// Standard deviation of the estimates (n − 1 normalisation).
    pub std: f64,
    /// The Monte Carlo 3σ: 3 · std.
    pub sigma3: f64,
    /// Root-mean-square error against the truth.
    pub rmse: f64,
    /// The mean over the runs of the predicted (Fisher) 3σ.
    pub predicted_sigma3: f64,
    /// (mean − truth) / std: the bias in units of the Monte Carlo σ.
    pub bias_std: f64,
}

/// Occurrences of one failure or warning code over the runs.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct CodeCount {
    /// The code.
    pub code: &'static str,
    /// Runs in which it occurred.
    pub runs: usize,
    /// The message of its first occurrence.
    pub example: String,
}

/// Smallest, median and largest of a quantity over the runs.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Spread {
    /// Smallest value.
    pub min: f64,
    /// Median.
    pub median: f64,
    /// Largest value.
    pub max: f64,
}

impl Spread {
    fn of(mut values: Vec<f64>) -> Option<Self> {
        values.sort_by(f64::total_cmp);
        let n = values.len();
        let median = match n {
            0 => return None,
            _ if n % 2 == 1 => values[n / 2],
            _ => 0.5 * (values[n / 2 - 1] + values[n / 2]),
        };
        Some(Self {
            min: values[0],
            median,
            max: values[n - 1],
        })
    }
}

/// The summary of one method over the runs.
#[derive(Debug, Clone, PartialEq)]
pub struct MethodSummary {
    /// The method.
    pub method: Method,
    /// Overall status.
    pub status: MethodStatus,
    /// Runs that gave an estimate.
    pub succeeded: usize,
    /// Runs that failed.
    pub failed: usize,
    /// Failures by error code.
    pub failures: Vec<CodeCount>,
    /// Per estimated parameter; empty unless at least two runs succeeded.
    pub parameters: Vec<ParameterStats>,
    /// Mean NEES over the successful runs (expected: the number of estimated parameters).
    pub mean_nees: Option<f64>,
    /// Equilibrated condition number of the Fisher information over the successful runs.
    pub condition_number: Option<Spread>,
    /// Mean number of iterations of the final step.
    pub mean_iterations: Option<f64>,
    /// Calibration warnings by code.
    pub warnings: Vec<CodeCount>,
}

impl MonteCarlo {
    /// The outcomes of method `METHODS[m]`, in run order.
    pub fn outcomes(&self, m: usize) -> impl Iterator<Item = &RunOutcome> {
        self.runs.iter().map(move |r| &r[m])
    }

    /// The summaries of the three methods, in [`METHODS`] order.
    pub fn summaries(&self) -> [MethodSummary; 3] {
        std::array::from_fn(|m| self.summary(m))
    }

    /// The summary of method `METHODS[m]`.
    pub fn summary(&self, m: usize) -> MethodSummary {
        let ok: Vec<&RunEstimate> = self.outcomes(m).filter_map(|o| o.as_ref().ok()).collect();
        let failures = count_codes(
            self.outcomes(m)
                .filter_map(|o| o.as_ref().err())
                .map(|f| (f.code, f.message.as_str())),
        );
        let warnings = count_codes(ok.iter().flat_map(|r| {
            let mut seen: Vec<&'static str> = Vec::new();
            r.warnings
                .iter()
                .filter(move |w| {
                    let new = !seen.contains(&w.code);
                    seen.push(w.code);
                    new
                })
                .map(|w| (w.code, w.message.as_str()))
        }));
        let succeeded = ok.len();
        let failed = self.runs.len() - succeeded;
        let status = match (succeeded, failed) {
            (_, 0) if succeeded >= 2 => MethodStatus::Ok,
            (s, _) if s >= 2 => MethodStatus::Partial,
            _ if failures
                .iter()
                .all(|f| matches!(f.code, "degenerate" | "singular_information")) =>
            {
                MethodStatus::Degenerate
            }
            _ => MethodStatus::Failed,
        };
        let n_params = self.settings.fit.parameter_count();
        let parameters = if succeeded >= 2 {
            let truth = self.truth.to_p9();
            (0..n_params)
                .map(|i| parameter_stats(PARAMETER_NAMES[i], truth[i], &ok, i))
                .collect()
        } else {
            Vec::new()
        };
        let nees: Vec<f64> = ok.iter().filter_map(|r| r.nees).collect();
        let mean = |v: &[f64]| (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64);
        let iterations: Vec<f64> = ok.iter().map(|r| r.iterations as f64).collect();
        MethodSummary {
            method: METHODS[m],
            status,
            succeeded,
            failed,
            failures,
            parameters: if succeeded >= 2 {
                parameters
            } else {
                Vec::new()
            },
            mean_nees: if succeeded >= 2 { mean(&nees) } else { None },
            condition_number: Spread::of(ok.iter().map(|r| r.condition_number).collect()),
            mean_iterations: mean(&iterations),
            warnings,
        }
    }
}

fn parameter_stats(
    name: &'static str,
    truth: f64,
    runs: &[&RunEstimate],
    i: usize,
) -> ParameterStats {
    let n = runs.len() as f64;
    let mean = runs.iter().map(|r| r.estimate[i]).sum::<f64>() / n;
    let var = runs
        .iter()
        .map(|r| (r.estimate[i] - mean).powi(2))
        .sum::<f64>()
        / (n - 1.0);
    let mse = runs
        .iter()
        .map(|r| (r.estimate[i] - truth).powi(2))
        .sum::<f64>()
        / n;
    let std = var.sqrt();
    ParameterStats {
        name,
        truth,
        mean,
        std,
        sigma3: 3.0 * std,
        rmse: mse.sqrt(),
        predicted_sigma3: runs.iter().map(|r| r.sigma3[i]).sum::<f64>() / n,
        bias_std: if std > 0.0 { (mean - truth) / std } else { 0.0 },
    }
}

/// Counts codes in order of first occurrence, keeping the first message of each.
fn count_codes<'a>(items: impl Iterator<Item = (&'static str, &'a str)>) -> Vec<CodeCount> {
    let mut out: Vec<CodeCount> = Vec::new();
    for (code, message) in items {
        match out.iter_mut().find(|c| c.code == code) {
            Some(c) => c.runs += 1,
            None => out.push(CodeCount {
                code,
                runs: 1,
                example: message.to_string(),
            }),
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stream_seeds_differ_and_are_stable() {
        assert_ne!(stream_seed(1, 0), stream_seed(1, 1));
        assert_ne!(stream_seed(1, 0), stream_seed(2, 0));
        assert_eq!(stream_seed(7, 3), stream_seed(7, 3));
        // SplitMix64 of 0 (the reference value of the generator).
        assert_eq!(mix64(0), 0xE220_A839_7B1D_CDAF);
    }

    #[test]
    fn spread_and_counts() {
        let s = Spread::of(vec![3.0, 1.0, 2.0, 10.0]).unwrap();
        assert_eq!((s.min, s.median, s.max), (1.0, 2.5, 10.0));
        assert!(Spread::of(Vec::new()).is_none());
        let c = count_codes([("a", "x"), ("b", "y"), ("a", "z")].into_iter());
        assert_eq!(c.len(), 2);
        assert_eq!((c[0].code, c[0].runs, c[0].example.as_str()), ("a", 2, "x"));
    }
}
