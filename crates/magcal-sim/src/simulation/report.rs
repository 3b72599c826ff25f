//! The report of one profile's Monte Carlo: JSON (the contract of `magcal simulate --format
//! json`) and markdown with the paper's Tables 2 and 3 beside magcal's values.
//!
//! JSON: `{profile, runs, seed, settings, methods: {centered: {b1: {truth, mean, std, sigma3,
//! rmse, predicted_sigma3, bias_std}, …, D23: {…}, status, succeeded, failed, failures,
//! mean_nees, condition_number, mean_iterations, warnings}, twostep: {…}, consistent: {…}},
//! nees: {centered, twostep, consistent}}`. A method that gave fewer than two estimates has no
//! parameter entries and `status` `degenerate` or `failed`; its NEES is `null`. Units: nT for
//! b, D dimensionless. The markdown prints b in µT, the paper's unit, to compare.

use std::fmt::Write as _;

use serde::ser::{Serialize, SerializeMap, Serializer};

use crate::calibration::linalg::{Mat3, Vec3};
use crate::calibration::{Fit, Method};

use super::montecarlo::{CodeCount, MethodStatus, MethodSummary, MonteCarlo, Spread};
use super::orbit::CircularOrbit;
use super::{AttitudeKind, Directions, PreparedProfile, ProfileKind, Settings};

/// The paper's Tables 2 and 3: mean and 3σ per parameter, b in µT, for (orbital centered,
/// orbital two-step, spherical centered, spherical two-step).
pub const PAPER_TABLES: [[(f64, f64); 4]; 9] = [
    [
        (6.9953, 0.0457),
        (7.0013, 0.0335),
        (6.9905, 0.0217),
        (7.0058, 0.0163),
    ],
    [
        (4.8239, 0.6020),
        (4.9295, 0.1363),
        (5.0002, 0.0079),
        (5.0045, 0.0129),
    ],
    [
        (8.8948, 0.3557),
        (8.9627, 0.1016),
        (8.9968, 0.0105),
        (9.0075, 0.0182),
    ],
    [
        (0.7995, 0.0011),
        (0.7989, 0.0043),
        (0.7985, 0.0034),
        (0.7985, 0.0034),
    ],
    [
        (0.1933, 0.0216),
        (0.1940, 0.0176),
        (0.1990, 0.0022),
        (0.1990, 0.0022),
    ],
    [
        (0.4966, 0.0101),
        (0.4965, 0.0108),
        (0.4988, 0.0028),
        (0.4988, 0.0028),
    ],
    [
        (0.0696, 0.0023),
        (0.0702, 0.0020),
        (0.0699, 0.0003),
        (0.0699, 0.0003),
    ],
    [
        (0.0797, 0.0017),
        (0.0802, 0.0019),
        (0.0799, 0.0003),
        (0.0799, 0.0003),
    ],
    [
        (0.0456, 0.0140),
        (0.0481, 0.0040),
        (0.0499, 0.0003),
        (0.0499, 0.0003),
    ],
];

/// The summary of one profile's experiment.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Report {
    /// Which profile.
    pub profile: ProfileKind,
    /// Number of Monte Carlo runs.
    pub runs: usize,
    /// The seed.
    pub seed: u64,
    /// Everything the result depends on.
    pub settings: SettingsReport,
    /// Per method (centered, twostep, consistent).
    pub methods: MethodsReport,
    /// Mean NEES per method (`null` when a method gave fewer than two estimates).
    pub nees: NeesReport,
}

/// The settings as reported.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SettingsReport {
    /// The reference field model.
    pub field_model: &'static str,
    /// Samples per run.
    pub samples: usize,
    /// Smallest and largest |R| of the profile, nT.
    pub field_magnitude_nt: [f64; 2],
    /// The orbit (for the spherical profile: the orbit whose maximum field it uses).
    pub orbit: OrbitReport,
    /// The body attitude along the orbit.
    pub attitude: AttitudeReport,
    /// The spherical profile's settings (spherical profile only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub spherical: Option<SphericalReport>,
    /// The simulated sensor.
    pub sensor: SensorReport,
    /// The estimators' settings.
    pub estimation: EstimationReport,
    /// How the random numbers are drawn.
    pub random: &'static str,
}

/// The orbit settings.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct OrbitReport {
    /// The orbit as configured.
    #[serde(flatten)]
    pub orbit: CircularOrbit,
    /// Orbit radius, km.
    pub radius_km: f64,
    /// Orbital period, s.
    pub period_s: f64,
    /// Number of orbit samples.
    pub samples: usize,
    /// How the trajectory is made.
    pub model: &'static str,
}

/// The attitude settings.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct AttitudeReport {
    /// ecef, nadir, inertial or tumbling.
    pub kind: AttitudeKind,
    /// Tumbling rate, deg/s (tumbling only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tumble_rate_deg_s: Option<f64>,
    /// Tumbling axis in ECI, drawn from the seed (tumbling only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tumble_axis_eci: Option<Vec3>,
}

/// The spherical profile's settings.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SphericalReport {
    /// Number of directions.
    pub samples: usize,
    /// fibonacci or random.
    pub directions: Directions,
    /// The constant |R|, nT.
    pub magnitude_nt: f64,
    /// Where the magnitude comes from: `orbit maximum` or `given`.
    pub magnitude_from: &'static str,
}

/// The simulated sensor.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SensorReport {
    /// True bias, nT.
    pub b_nt: Vec3,
    /// True D (symmetric, dimensionless).
    pub d: Mat3,
    /// White noise per axis, nT.
    pub noise_sigma_nt: f64,
    /// The error model.
    pub model: &'static str,
}

/// The estimators' settings.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct EstimationReport {
    /// The fit kind.
    pub fit: Fit,
    /// Whether outlier rejection was on.
    pub robust: bool,
    /// Convergence tolerance on η.
    pub tolerance: f64,
    /// Iteration cap.
    pub max_iterations: usize,
    /// The noise model given to the estimators.
    pub noise: &'static str,
}

/// The three methods' summaries, serialised under their names.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct MethodsReport {
    /// The centered estimator.
    pub centered: MethodSummary,
    /// TWOSTEP.
    pub twostep: MethodSummary,
    /// The consistent estimator.
    pub consistent: MethodSummary,
}

/// Mean NEES per method.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct NeesReport {
    /// The centered estimator.
    pub centered: Option<f64>,
    /// TWOSTEP.
    pub twostep: Option<f64>,
    /// The consistent estimator.
    pub consistent: Option<f64>,
}

impl Serialize for MethodSummary {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut map = s.serialize_map(None)?;
        for p in &self.parameters {
            map.serialize_entry(p.name, p)?;
        }
        map.serialize_entry("status", &self.status)?;
        map.serialize_entry("succeeded", &self.succeeded)?;
        map.serialize_entry("failed", &self.failed)?;
        map.serialize_entry("failures", &self.failures)?;
        map.serialize_entry("mean_nees", &self.mean_nees)?;
        map.serialize_entry("condition_number", &self.condition_number)?;
        map.serialize_entry("mean_iterations", &self.mean_iterations)?;
        map.serialize_entry("warnings", &self.warnings)?;
        map.end()
    }
}

impl Report {
    /// The report of `mc`, run on `profile` with `settings`.
    pub fn new(profile: &PreparedProfile, settings: &Settings, mc: &MonteCarlo) -> Self {
        let [centered, twostep, consistent] = mc.summaries();
        let magnitudes = profile
            .fields_body_nt
            .iter()
            .map(crate::calibration::linalg::norm3);
        let (lo, hi) = magnitudes.fold((f64::INFINITY, 0.0_f64), |(lo, hi), m| {
            (lo.min(m), hi.max(m))
        });
        let attitude = profile.orbit.attitude;
        let (rate, axis) = match attitude {
            super::Attitude::Tumbling {
                rate_deg_s,
                axis_eci,
            } => (Some(rate_deg_s), Some(axis_eci)),
            _ => (None, None),
        };
        let spherical = (profile.kind == ProfileKind::Spherical).then(|| SphericalReport {
            samples: profile.fields_body_nt.len(),
            directions: settings.directions,
            magnitude_nt: profile.sphere_magnitude_nt.unwrap_or(hi),
            magnitude_from: if settings.sphere_magnitude_nt.is_some() {
                "given"
            } else {
                "orbit maximum"
            },
        });
        let orbit = &profile.orbit.orbit;
        let mcs = &settings.monte_carlo;
        Self {
            profile: profile.kind,
            runs: mcs.runs,
            seed: mcs.seed,
            settings: SettingsReport {
                field_model: "IGRF-14",
                samples: profile.fields_body_nt.len(),
                field_magnitude_nt: [lo, hi],
                orbit: OrbitReport {
                    orbit: *orbit,
                    radius_km: orbit.radius_km(),
                    period_s: orbit.period_s(),
                    samples: orbit.sample_count(),
                    model: "two-body circle in ECI; ECEF by the Earth rotation angle only (UT1 = UTC, no precession, nutation or polar motion)",
                },
                attitude: AttitudeReport {
                    kind: settings.attitude,
                    tumble_rate_deg_s: rate,
                    tumble_axis_eci: axis,
                },
                spherical,
                sensor: SensorReport {
                    b_nt: settings.sensor.truth.b,
                    d: settings.sensor.truth.d,
                    noise_sigma_nt: settings.sensor.noise_sigma_nt,
                    model: "B = (I+D)^-1 (h + b + e), e ~ N(0, sigma^2 I), h the true field in body axes",
                },
                estimation: EstimationReport {
                    fit: mcs.fit,
                    robust: mcs.robust,
                    tolerance: mcs.tolerance,
                    max_iterations: mcs.max_iterations,
                    noise: "isotropic, sigma known (the simulated value)",
                },
                random: "per run a StdRng (ChaCha12) seeded with SplitMix64(seed ^ SplitMix64(run index))",
            },
            nees: NeesReport {
                centered: centered.mean_nees,
                twostep: twostep.mean_nees,
                consistent: consistent.mean_nees,
            },
            methods: MethodsReport {
                centered,
                twostep,
                consistent,
            },
        }
    }

    /// The three summaries in report order.
    pub fn methods(&self) -> [&MethodSummary; 3] {
        [
            &self.methods.centered,
            &self.methods.twostep,
            &self.methods.consistent,
        ]
    }

    /// The summary of `method`.
    pub fn method(&self, method: Method) -> &MethodSummary {
        match method {
            Method::Centered => &self.methods.centered,
            Method::TwoStep => &self.methods.twostep,
            // The scalar Monte Carlo does not run the vector fit; its sensor part is the
            // consistent estimator's.
            Method::Consistent | Method::Vector => &self.methods.consistent,
        }
    }

    /// The markdown report: settings, the table of mean ± 3σ beside the paper's, the table of
    /// bias and Monte Carlo against predicted 3σ, NEES, failures and warnings.
    pub fn to_markdown(&self) -> String {
        let mut out = String::new();
        let s = &self.settings;
        let o = &s.orbit.orbit;
        let (title, paper_cols) = match self.profile {
            ProfileKind::Orbit => ("Orbital profile", [0, 1]),
            ProfileKind::Spherical => ("Spherical profile", [2, 3]),
        };
        let _ = writeln!(out, "## {title}\n");
        let orbit_text = format!(
            "{} km circular orbit, inclination {}°, RAAN {}°, from {} for {} h at {} s",
            o.altitude_km,
            o.inclination_deg,
            o.raan_deg,
            o.start.to_rfc3339(),
            o.duration_s / 3600.0,
            o.step_s
        );
        let attitude = match s.attitude.kind {
            AttitudeKind::Ecef => "body frame = ECEF (as in the paper)".to_string(),
            AttitudeKind::Nadir => "body frame = LVLH (Earth pointing)".to_string(),
            AttitudeKind::Inertial => "body frame = ECI (inertially fixed)".to_string(),
            AttitudeKind::Tumbling => format!(
                "tumbling at {} deg/s about a random axis",
                s.attitude.tumble_rate_deg_s.unwrap_or(0.0)
            ),
        };
        match &s.spherical {
            None => {
                let _ = writeln!(
                    out,
                    "IGRF-14 along a {orbit_text}: {} samples, |R| {:.1} to {:.1} µT; {attitude}.",
                    s.samples,
                    s.field_magnitude_nt[0] / 1000.0,
                    s.field_magnitude_nt[1] / 1000.0
                );
            }
            Some(sp) => {
                let _ = writeln!(
                    out,
                    "{} {} directions over the sphere at |R| = {:.1} µT ({}; orbit: {orbit_text}).",
                    sp.samples,
                    sp.directions,
                    sp.magnitude_nt / 1000.0,
                    sp.magnitude_from
                );
            }
        }
        let b = s.sensor.b_nt.map(|x| x / 1000.0);
        let _ = writeln!(
            out,
            "Sensor: b = [{}, {}, {}] µT, D of the paper's Table 1, white noise {} µT. {} runs, seed {}, fit {}, robust {}.\n",
            b[0],
            b[1],
            b[2],
            s.sensor.noise_sigma_nt / 1000.0,
            self.runs,
            self.seed,
            s.estimation.fit,
            if s.estimation.robust { "on" } else { "off" }
        );
        let _ = writeln!(
            out,
            "Mean ± 3σ over the runs (3σ: three Monte Carlo standard deviations). b in µT to compare with the paper (nT everywhere else in magcal); D dimensionless.\n"
        );
        self.main_table(&mut out, paper_cols);
        out.push('\n');
        self.prediction_table(&mut out);
        out.push('\n');
        self.notes(&mut out);
        out
    }

    fn main_table(&self, out: &mut String, paper_cols: [usize; 2]) {
        let _ = writeln!(
            out,
            "| parameter | truth | paper centered | centered | paper two-step | twostep | consistent |"
        );
        let _ = writeln!(out, "|---|---:|---:|---:|---:|---:|---:|");
        let [ce, ts, cs] = self.methods();
        let truth = self.truth();
        for (i, name) in self.parameter_names().iter().enumerate() {
            let unit = if i < 3 { " [µT]" } else { "" };
            let paper = |col: usize| {
                let (m, s) = PAPER_TABLES[i][col];
                format!("{m:.4} ± {s:.4}")
            };
            let _ = writeln!(
                out,
                "| {name}{unit} | {} | {} | {} | {} | {} | {} |",
                fmt_value(i, truth[i]),
                paper(paper_cols[0]),
                mean_pm(ce, i),
                paper(paper_cols[1]),
                mean_pm(ts, i),
                mean_pm(cs, i)
            );
        }
    }

    fn prediction_table(&self, out: &mut String) {
        let _ = writeln!(
            out,
            "Against the prediction: bias = (mean − truth) / σ_MC; MC / pred. = Monte Carlo 3σ / mean predicted (Fisher) 3σ.\n"
        );
        let _ = writeln!(
            out,
            "| parameter | centered bias [σ] | centered MC / pred. 3σ | twostep bias [σ] | twostep MC / pred. 3σ | consistent bias [σ] | consistent MC / pred. 3σ |"
        );
        let _ = writeln!(out, "|---|---:|---:|---:|---:|---:|---:|");
        for (i, name) in self.parameter_names().iter().enumerate() {
            let unit = if i < 3 { " [µT]" } else { "" };
            let mut row = format!("| {name}{unit} |");
            for m in self.methods() {
                match m.parameters.get(i) {
                    Some(p) => {
                        let scale = if i < 3 { 1e-3 } else { 1.0 };
                        let _ = write!(
                            row,
                            " {:+.2} | {} / {} |",
                            p.bias_std,
                            sig3(p.sigma3 * scale),
                            sig3(p.predicted_sigma3 * scale)
                        );
                    }
                    None => row.push_str(&format!(" {0} | {0} |", m.status.as_str())),
                }
            }
            let _ = writeln!(out, "{row}");
        }
    }

    fn notes(&self, out: &mut String) {
        let n = self.settings.estimation.fit.parameter_count() as f64;
        let half = 3.0 * (2.0 * n / self.runs as f64).sqrt();
        let nees: Vec<String> = self
            .methods()
            .iter()
            .map(|m| match m.mean_nees {
                Some(v) => format!("{} {v:.2}", m.method),
                None => format!("{} — ({})", m.method, m.status.as_str()),
            })
            .collect();
        let _ = writeln!(
            out,
            "Mean NEES (expected {n}; {:.1} to {:.1} covers 3σ of the Monte Carlo mean over {} runs): {}.\n",
            n - half,
            n + half,
            self.runs,
            nees.join(", ")
        );
        let fixed: Vec<&str> = crate::calibration::PARAMETER_NAMES
            .iter()
            .zip(self.truth())
            .skip(self.parameter_names().len())
            .filter(|(_, t)| *t != 0.0)
            .map(|(n, _)| *n)
            .collect();
        if !fixed.is_empty() {
            let _ = writeln!(
                out,
                "Note: the {} fit holds {} at zero while the simulated sensor has them non-zero: the model is misspecified, so the estimates are biased and the NEES is not expected to be {n}.\n",
                self.settings.estimation.fit,
                fixed.join(", ")
            );
        }
        for m in self.methods() {
            let _ = write!(
                out,
                "- {}: {} ({}/{} runs gave an estimate",
                m.method,
                m.status.as_str(),
                m.succeeded,
                self.runs
            );
            if let Some(c) = m.condition_number {
                let _ = write!(out, "; condition number {}", spread(&c));
            }
            out.push(')');
            if !m.failures.is_empty() {
                let _ = write!(out, ". Failures: {}", codes(&m.failures));
            }
            if !m.warnings.is_empty() {
                let _ = write!(out, ". Warnings: {}", codes(&m.warnings));
            }
            out.push_str(".\n");
        }
    }

    fn truth(&self) -> [f64; 9] {
        let b = self.settings.sensor.b_nt;
        let d = self.settings.sensor.d;
        [
            b[0], b[1], b[2], d[0][0], d[1][1], d[2][2], d[0][1], d[0][2], d[1][2],
        ]
    }

    fn parameter_names(&self) -> &'static [&'static str] {
        let n = self.settings.estimation.fit.parameter_count();
        &crate::calibration::PARAMETER_NAMES[..n]
    }

    /// Whether every estimated parameter's status is usable: at least two estimates.
    pub fn has_statistics(&self, method: Method) -> bool {
        !matches!(
            self.method(method).status,
            MethodStatus::Degenerate | MethodStatus::Failed
        )
    }
}

/// A value in the table's unit: b in µT with 4 decimals, D with 5.
fn fmt_value(i: usize, v: f64) -> String {
    if i < 3 {
        format!("{:.4}", v / 1000.0)
    } else {
        format!("{v:.5}")
    }
}

fn mean_pm(m: &MethodSummary, i: usize) -> String {
    match m.parameters.get(i) {
        Some(p) => {
            let scale = if i < 3 { 1e-3 } else { 1.0 };
            format!("{} ± {}", fmt_value(i, p.mean), sig3(p.sigma3 * scale))
        }
        None => m.status.as_str().to_string(),
    }
}

/// Three significant digits, plain notation.
fn sig3(x: f64) -> String {
    if x == 0.0 || !x.is_finite() {
        return format!("{x}");
    }
    let digits = (2 - x.abs().log10().floor() as i32).max(0) as usize;
    format!("{x:.digits$}")
}

fn spread(s: &Spread) -> String {
    format!(
        "median {:.3e}, range {:.3e} to {:.3e}",
        s.median, s.min, s.max
    )
}

fn codes(c: &[CodeCount]) -> String {
    c.iter()
        .map(|c| format!("{} in {} runs (e.g. \"{}\")", c.code, c.runs, c.example))
        .collect::<Vec<_>>()
        .join("; ")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn significant_digits() {
        assert_eq!(sig3(0.016_34), "0.0163");
        assert_eq!(sig3(0.000_312_9), "0.000313");
        assert_eq!(sig3(0.602), "0.602");
        assert_eq!(sig3(123.4), "123");
        assert_eq!(fmt_value(0, 7000.0), "7.0000");
        assert_eq!(fmt_value(3, 0.8), "0.80000");
    }
}
