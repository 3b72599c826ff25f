//! `magcal simulate`: the seed paper's Monte Carlo experiment (`docs/estimators.md#paper-experiment`), and simulated
//! data sets.
//!
//! Runs the orbital and/or the spherical profile, R seeded runs each (parallel over the cores,
//! with a progress bar on stderr when it is a terminal), calibrates every run with the
//! centered, TWOSTEP and consistent estimators and prints the report: markdown tables with the
//! paper's values beside ours (default), or JSON. `--plots DIR` writes SVG figures;
//! `--write-dataset DIR` writes one simulated pass as service inputs instead of running the
//! Monte Carlo.

use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};

use crate::calibration::{Fit, Params};
use crate::simulation::{
    self, AttitudeKind, CircularOrbit, Directions, MonteCarloSettings, ProfileKind, Report,
    SensorModel, Settings, dataset, flight, flight_report, plots,
};
use crate::time::Epoch;

use super::CliError;

/// Arguments of `magcal simulate`.
#[derive(Debug, clap::Args)]
#[command(after_help = AFTER_HELP)]
pub struct SimulateArgs {
    /// Profile: orbit, spherical or both. Default: both (JSON: an array of the two reports);
    /// with --write-dataset: orbit.
    #[arg(long, value_enum)]
    pub profile: Option<ProfileChoice>,
    /// Monte Carlo runs per profile (2 to 100000).
    #[arg(long, default_value_t = MonteCarloSettings::default().runs)]
    pub runs: usize,
    /// Seed: the same seed gives the same bytes of output.
    #[arg(long, default_value_t = MonteCarloSettings::default().seed)]
    pub seed: u64,
    /// Output format.
    #[arg(long, value_enum, default_value_t = MarkdownOrJson::Markdown)]
    pub format: MarkdownOrJson,
    /// Write SVG figures (estimate versus run, truth, predicted ±3σ) into this directory:
    /// PROFILE-bias.svg, PROFILE-scale.svg, PROFILE-nonorthogonality.svg.
    #[arg(long, value_name = "DIR")]
    pub plots: Option<PathBuf>,
    /// Instead of the Monte Carlo, write one simulated pass of the orbit into this directory:
    /// telemetry.csv, orbit.oem, calibration.csv and truth.json.
    #[arg(long, value_name = "DIR")]
    pub write_dataset: Option<PathBuf>,
    /// Orbit altitude above the WGS84 equatorial radius, km.
    #[arg(long, default_value_t = CircularOrbit::paper_default().altitude_km)]
    pub altitude_km: f64,
    /// Orbit inclination, degrees.
    #[arg(long, default_value_t = CircularOrbit::paper_default().inclination_deg)]
    pub inclination_deg: f64,
    /// Right ascension of the ascending node, degrees.
    #[arg(long, default_value_t = CircularOrbit::paper_default().raan_deg)]
    pub raan_deg: f64,
    /// First sample instant (RFC 3339 UTC); the orbit starts at its ascending node.
    #[arg(long, default_value_t = CircularOrbit::paper_default().start.to_rfc3339())]
    pub start: String,
    /// Length of the sampled span, hours.
    #[arg(long, default_value_t = CircularOrbit::paper_default().duration_s / 3600.0)]
    pub duration_h: f64,
    /// Sampling interval, seconds.
    #[arg(long, default_value_t = CircularOrbit::paper_default().step_s)]
    pub step_s: f64,
    /// Body attitude along the orbit: ecef (as in the paper), nadir (LVLH), inertial or
    /// tumbling.
    #[arg(long, default_value_t = AttitudeKind::Ecef)]
    pub attitude: AttitudeKind,
    /// Rate of the tumbling attitude, deg/s (about an axis drawn from the seed).
    #[arg(long, default_value_t = Settings::default().tumble_rate_deg_s)]
    pub tumble_rate_deg_s: f64,
    /// Samples of the spherical profile (default: as many as the orbit has).
    #[arg(long)]
    pub samples: Option<usize>,
    /// Directions of the spherical profile: fibonacci (a lattice) or random.
    #[arg(long, default_value_t = Directions::Fibonacci)]
    pub directions: Directions,
    /// Field magnitude of the spherical profile, nT (default: the orbit's maximum).
    #[arg(long)]
    pub sphere_magnitude_nt: Option<f64>,
    /// Sensor bias b1,b2,b3 in nT (default: the paper's Table 1).
    #[arg(long, default_value = "7000,5000,9000", value_name = "B1,B2,B3")]
    pub bias_nt: String,
    /// Sensor D as D11,D22,D33,D12,D13,D23 (default: the paper's Table 1).
    #[arg(
        long,
        default_value = "0.8,0.2,0.5,0.07,0.08,0.05",
        value_name = "D11,D22,D33,D12,D13,D23"
    )]
    pub d: String,
    /// White sensor noise per axis, nT.
    #[arg(long, default_value_t = SensorModel::paper_table1().noise_sigma_nt)]
    pub sigma_nt: f64,
    /// Parameters to estimate: symmetric (9), diagonal (6) or bias (3).
    #[arg(long, default_value = "symmetric")]
    pub fit: Fit,
    /// Turn the estimators' outlier rejection on (off by default: the noise is Gaussian).
    #[arg(long)]
    pub robust: bool,
    /// What --write-dataset simulates: scalar (the sensor alone, default) or vector (the
    /// sensor misaligned by 1 deg to the body, two magnetorquer currents coupling into it, and
    /// an attitude AEM with star-tracker noise: telemetry.csv, orbit.oem, attitude.aem,
    /// truth.json).
    #[arg(long, value_enum, default_value_t = Case::Scalar)]
    pub case: Case,
    /// Star-tracker noise of the vector case, arcsec (1 sigma per axis).
    #[arg(long, default_value_t = simulation::vector::VectorCase::default().star_tracker_sigma_arcsec)]
    pub star_tracker_sigma_arcsec: f64,
}

/// The data set `--write-dataset` writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Case {
    /// The sensor alone (b, D, noise).
    Scalar,
    /// The attitude-aided case: misalignment, magnetorquer coupling, attitude file.
    Vector,
}

const AFTER_HELP: &str = "\
Defaults (the paper states none of the orbit's settings): 500 km circular orbit, inclination \
51.6 deg, RAAN 0, from the ascending node at 2026-06-01T00:00:00Z for 6 h at 2 s (10801 samples), \
body frame = ECEF; spherical profile: as many Fibonacci directions at the orbit's maximum |R|; \
sensor of the paper's Table 1 (b = [7, 5, 9] uT, D11..D33 = 0.8, 0.2, 0.5, D12, D13, D23 = 0.07, \
0.08, 0.05, noise 0.3 uT), B = (I+D)^-1 (h + b + e); 100 runs, seed 1, fit symmetric, estimators \
given the true sigma, outlier rejection off.\n\
The orbit is a two-body circle; ECEF follows from ECI by the Earth rotation angle only (UT1 = UTC): \
a simulation, not the ephemeris path. Units: nT (the markdown tables print b in uT, the paper's unit).";

/// Which profiles to run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ProfileChoice {
    /// IGRF-14 along the orbit.
    Orbit,
    /// Directions over the sphere at constant |R|.
    Spherical,
    /// Both, orbit first.
    Both,
    /// The flight profile: temperature with bias coefficients, an index-driven ring current
    /// and auroral disturbances; the full flight model against the plain fit.
    Flight,
}

/// Output format of `magcal simulate`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum MarkdownOrJson {
    /// Markdown tables.
    Markdown,
    /// JSON.
    Json,
}

/// Runs `magcal simulate`.
pub fn run(args: &SimulateArgs) -> Result<(), CliError> {
    let settings = settings(args)?;
    if args.profile == Some(ProfileChoice::Flight) {
        return run_flight(args, flight_settings(args, settings));
    }
    if args.case == Case::Vector {
        let Some(dir) = &args.write_dataset else {
            return Err(CliError::BadInput(
                "--case vector writes a data set: give --write-dataset DIR".into(),
            ));
        };
        if args.profile.is_some_and(|p| p != ProfileChoice::Orbit) {
            return Err(CliError::BadInput(
                "--case vector writes an orbital pass; it cannot be combined with another --profile".into(),
            ));
        }
        let case = simulation::vector::VectorCase {
            star_tracker_sigma_arcsec: args.star_tracker_sigma_arcsec,
            ..simulation::vector::VectorCase::default()
        };
        return write_vector_dataset(dir, &settings, &case, args.format);
    }
    if let Some(dir) = &args.write_dataset {
        if args.profile == Some(ProfileChoice::Spherical) {
            return Err(CliError::BadInput(
                "--write-dataset writes an orbital pass; it cannot be combined with --profile spherical"
                    .into(),
            ));
        }
        return write_dataset(dir, &settings, args.format);
    }
    let kinds: &[ProfileKind] = match args.profile.unwrap_or(ProfileChoice::Both) {
        ProfileChoice::Orbit | ProfileChoice::Flight => &[ProfileKind::Orbit],
        ProfileChoice::Spherical => &[ProfileKind::Spherical],
        ProfileChoice::Both => &[ProfileKind::Orbit, ProfileKind::Spherical],
    };
    let mut reports: Vec<Report> = Vec::new();
    for &kind in kinds {
        let bar = ProgressBar::new(kind.as_str(), settings.monte_carlo.runs);
        let (report, mc) = simulation::simulate(kind, &settings, &|done| bar.update(done))
            .map_err(|e| CliError::BadInput(e.to_string()))?;
        bar.finish();
        if let Some(dir) = &args.plots {
            write_plots(dir, &report, &mc)?;
        }
        reports.push(report);
    }
    let out = match args.format {
        MarkdownOrJson::Json => {
            let text = match reports.as_slice() {
                [one] => serde_json::to_string_pretty(one),
                many => serde_json::to_string_pretty(many),
            };
            text.map_err(|e| CliError::Failed(e.to_string()))?
        }
        MarkdownOrJson::Markdown => reports
            .iter()
            .map(Report::to_markdown)
            .collect::<Vec<_>>()
            .join("\n"),
    };
    super::print_line(out.trim_end())
}

/// The simulation settings from the arguments; out-of-range values are bad input.
pub fn settings(args: &SimulateArgs) -> Result<Settings, CliError> {
    let bad = CliError::BadInput;
    let start = Epoch::parse_rfc3339(&args.start).map_err(|e| bad(format!("--start: {e}")))?;
    let b = numbers::<3>("--bias-nt", &args.bias_nt)?;
    let d = numbers::<6>("--d", &args.d)?;
    let mut p = [0.0; 9];
    p[..3].copy_from_slice(&b);
    p[3..].copy_from_slice(&d);
    if !(args.duration_h > 0.0 && args.duration_h.is_finite()) {
        return Err(bad(format!(
            "--duration-h must be positive, got {}",
            args.duration_h
        )));
    }
    let settings = Settings {
        orbit: CircularOrbit {
            altitude_km: args.altitude_km,
            inclination_deg: args.inclination_deg,
            raan_deg: args.raan_deg,
            start,
            duration_s: args.duration_h * 3600.0,
            step_s: args.step_s,
            ..CircularOrbit::paper_default()
        },
        attitude: args.attitude,
        tumble_rate_deg_s: args.tumble_rate_deg_s,
        sphere_samples: args.samples,
        directions: args.directions,
        sphere_magnitude_nt: args.sphere_magnitude_nt,
        sensor: SensorModel {
            truth: Params::from_p(&p),
            noise_sigma_nt: args.sigma_nt,
        },
        monte_carlo: MonteCarloSettings {
            runs: args.runs,
            seed: args.seed,
            fit: args.fit,
            robust: args.robust,
            ..MonteCarloSettings::default()
        },
    };
    let option = |name: &str| match name {
        "noise_sigma_nt" => "--sigma-nt".to_string(),
        "duration_s" => "--duration-h".to_string(),
        "sensor" => "--bias-nt/--d".to_string(),
        other => format!("--{}", other.replace('_', "-")),
    };
    let check = |r: Result<(), simulation::SimulationError>| {
        r.map_err(|e| match e {
            simulation::SimulationError::Setting { name, reason } => {
                bad(format!("{}: {reason}", option(name)))
            }
            other => bad(other.to_string()),
        })
    };
    check(settings.orbit.validate())?;
    check(settings.sensor.validate())?;
    check(settings.monte_carlo.validate())?;
    if !settings.tumble_rate_deg_s.is_finite() {
        return Err(bad("--tumble-rate-deg-s must be finite".into()));
    }
    if let Some(n) = args.samples.filter(|n| !(10..=10_000_000).contains(n)) {
        return Err(bad(format!("--samples must be in [10, 10000000], got {n}")));
    }
    if let Some(m) = args
        .sphere_magnitude_nt
        .filter(|m| !(*m > 0.0 && m.is_finite()))
    {
        return Err(bad(format!(
            "--sphere-magnitude-nt must be positive, got {m}"
        )));
    }
    Ok(settings)
}

/// The flight profile's settings: options left at their defaults take the flight defaults
/// (inclination 97.4°, 12 h at 10 s, tumbling at 0.5 deg/s, the flight sensor).
fn flight_settings(args: &SimulateArgs, mut s: Settings) -> Settings {
    let paper = CircularOrbit::paper_default();
    if args.inclination_deg == paper.inclination_deg {
        s.orbit.inclination_deg = 97.4;
    }
    if args.duration_h == paper.duration_s / 3600.0 {
        s.orbit.duration_s = 12.0 * 3600.0;
    }
    if args.step_s == paper.step_s {
        s.orbit.step_s = 10.0;
    }
    if args.attitude == AttitudeKind::Ecef {
        s.attitude = AttitudeKind::Tumbling;
        if args.tumble_rate_deg_s == Settings::default().tumble_rate_deg_s {
            s.tumble_rate_deg_s = 0.5;
        }
    }
    let flight = flight::flight_sensor();
    let table1 = SensorModel::paper_table1();
    if s.sensor.truth == table1.truth {
        s.sensor.truth = flight.truth;
    }
    if s.sensor.noise_sigma_nt == table1.noise_sigma_nt {
        s.sensor.noise_sigma_nt = flight.noise_sigma_nt;
    }
    s
}

fn run_flight(args: &SimulateArgs, settings: Settings) -> Result<(), CliError> {
    let effects = flight::FlightEffects::default();
    let bad = |e: simulation::SimulationError| CliError::BadInput(e.to_string());
    if let Some(dir) = &args.write_dataset {
        let pass = flight::flight_pass(&settings, &effects).map_err(bad)?;
        let mut rng = simulation::montecarlo::stream_rng(settings.monte_carlo.seed, 0);
        let samples = flight::measure(&pass, &settings.sensor, &mut rng);
        let (csv, index, mut truth) = flight::files(&pass, &samples, &settings.sensor);
        if let Some(map) = truth.as_object_mut() {
            map.insert("seed".into(), settings.monte_carlo.seed.into());
            map.insert("samples".into(), samples.len().into());
        }
        let (oem, states) = dataset::oem(&settings).map_err(bad)?;
        create_dir(dir)?;
        let truth_text = serde_json::to_string_pretty(&truth).unwrap_or_default() + "\n";
        let files = [
            ("calibration.csv", csv),
            ("index.csv", index),
            ("orbit.oem", oem),
            ("truth.json", truth_text),
        ];
        for (name, contents) in &files {
            write_file(&dir.join(name), contents)?;
        }
        let names: Vec<&str> = files.iter().map(|(n, _)| *n).collect();
        let out = match args.format {
            MarkdownOrJson::Json => serde_json::json!({
                "directory": dir.display().to_string(),
                "files": names,
                "samples": samples.len(),
                "oem_states": states,
            })
            .to_string(),
            MarkdownOrJson::Markdown => format!(
                "wrote {} ({} samples, {states} OEM states) to {}",
                names.join(", "),
                samples.len(),
                dir.display()
            ),
        };
        return super::print_line(&out);
    }
    let bar = ProgressBar::new("flight", settings.monte_carlo.runs);
    let report = flight_report::run(&settings, &settings.sensor, &effects, &|d| bar.update(d))
        .map_err(bad)?;
    bar.finish();
    let out = match args.format {
        MarkdownOrJson::Json => {
            serde_json::to_string_pretty(&report).map_err(|e| CliError::Failed(e.to_string()))?
        }
        MarkdownOrJson::Markdown => report.to_markdown(),
    };
    super::print_line(out.trim_end())
}

/// Exactly N comma-separated finite numbers.
fn numbers<const N: usize>(option: &str, text: &str) -> Result<[f64; N], CliError> {
    let values: Vec<&str> = text.split(',').map(str::trim).collect();
    if values.len() != N {
        return Err(CliError::BadInput(format!(
            "{option}: expected {N} comma-separated numbers, got {} in {text:?}",
            values.len()
        )));
    }
    let mut out = [0.0; N];
    for (i, v) in values.iter().enumerate() {
        out[i] = v
            .parse::<f64>()
            .ok()
            .filter(|x| x.is_finite())
            .ok_or_else(|| {
                CliError::BadInput(format!(
                    "{option}: value {} ({v:?}) is not a finite number",
                    i + 1
                ))
            })?;
    }
    Ok(out)
}

fn write_plots(dir: &Path, report: &Report, mc: &simulation::MonteCarlo) -> Result<(), CliError> {
    create_dir(dir)?;
    for figure in plots::figures(report, mc) {
        write_file(&dir.join(&figure.file_name), &figure.svg)?;
    }
    Ok(())
}

fn write_dataset(dir: &Path, settings: &Settings, format: MarkdownOrJson) -> Result<(), CliError> {
    let data = dataset::pass(settings).map_err(|e| CliError::BadInput(e.to_string()))?;
    create_dir(dir)?;
    for (name, contents) in data.files() {
        write_file(&dir.join(name), contents)?;
    }
    let names: Vec<&str> = data.files().iter().map(|(n, _)| *n).collect();
    let out = match format {
        MarkdownOrJson::Json => serde_json::json!({
            "directory": dir.display().to_string(),
            "files": names,
            "samples": data.samples,
            "oem_states": data.states,
        })
        .to_string(),
        MarkdownOrJson::Markdown => format!(
            "wrote {} ({} samples, {} OEM states) to {}",
            names.join(", "),
            data.samples,
            data.states,
            dir.display()
        ),
    };
    super::print_line(&out)
}

fn write_vector_dataset(
    dir: &Path,
    settings: &Settings,
    case: &simulation::vector::VectorCase,
    format: MarkdownOrJson,
) -> Result<(), CliError> {
    let data = simulation::vector::pass(settings, case).map_err(|e| match e {
        simulation::SimulationError::Setting { name, reason } => {
            CliError::BadInput(format!("--{}: {reason}", name.replace('_', "-")))
        }
        other => CliError::BadInput(other.to_string()),
    })?;
    create_dir(dir)?;
    for (name, contents) in data.files() {
        write_file(&dir.join(name), contents)?;
    }
    let names: Vec<&str> = data.files().iter().map(|(n, _)| *n).collect();
    let out = match format {
        MarkdownOrJson::Json => serde_json::json!({
            "directory": dir.display().to_string(),
            "files": names,
            "samples": data.samples,
        })
        .to_string(),
        MarkdownOrJson::Markdown => format!(
            "wrote {} ({} samples) to {}",
            names.join(", "),
            data.samples,
            dir.display()
        ),
    };
    super::print_line(&out)
}

fn create_dir(dir: &Path) -> Result<(), CliError> {
    std::fs::create_dir_all(dir)
        .map_err(|e| CliError::Failed(format!("{}: cannot create: {e}", dir.display())))
}

fn write_file(path: &Path, contents: &str) -> Result<(), CliError> {
    std::fs::write(path, contents)
        .map_err(|e| CliError::Failed(format!("{}: cannot write: {e}", path.display())))
}

/// A progress bar on stderr, drawn only when stderr is a terminal.
struct ProgressBar {
    label: &'static str,
    total: usize,
    enabled: bool,
}

impl ProgressBar {
    fn new(label: &'static str, total: usize) -> Self {
        Self {
            label,
            total,
            enabled: std::io::stderr().is_terminal(),
        }
    }

    fn update(&self, done: usize) {
        if !self.enabled {
            return;
        }
        let width = 40;
        let filled = (done * width / self.total.max(1)).min(width);
        let mut err = std::io::stderr().lock();
        let _ = write!(
            err,
            "\r{:<9} [{}{}] {done}/{}",
            self.label,
            "#".repeat(filled),
            ".".repeat(width - filled),
            self.total
        );
        let _ = err.flush();
    }

    fn finish(&self) {
        if self.enabled {
            let _ = writeln!(std::io::stderr().lock());
        }
    }
}
