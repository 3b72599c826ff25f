//! `magcal reference`: the IGRF-14 reference field along an orbit.
//!
//! Inputs: an ephemeris (`--ephemeris`: CCSDS OEM in KVN form, TLE, or state-vector CSV; the
//! form is detected unless `--kind` says it; a CSV needs `--frame`, which is never guessed),
//! and a CSV of instants (`--times`) with a `time` column in RFC 3339 UTC (other columns are
//! ignored). Optionally an IERS `finals2000A.all` or C04 file (`--eop` or `MAGCAL_EOP_FILE`) for
//! UT1 − UTC and polar motion; without it UT1 = UTC, an ITRF position error below 0.5 km.
//!
//! Output (stdout): CSV `time,x_km,y_km,z_km,lat_deg,lon_deg,alt_km,rx_nt,ry_nt,rz_nt,r_nt`
//! (ITRF/ECEF position, WGS84 geodetic coordinates, field in ECEF axes and its magnitude), or
//! with `--format json` the same plus the NED components and the inputs' description. Notes
//! about the ephemeris (e.g. a declared interpolation degree the data cannot support) go to
//! stderr as `magcal: note: …`.

use std::fmt::Write as _;
use std::path::PathBuf;

use serde::Serialize;

use crate::geomag::FieldModel;
use crate::geomag::igrf::Igrf14;
use crate::orbit::{EarthOrientation, Ephemeris, EphemerisKind, Frame, OrbitError};
use crate::reference::{self, ReferenceError, ReferenceSample};
use crate::tabular::{CsvError, Table};
use crate::time::Epoch;

use super::{CliError, read_input};

/// The ephemeris forms on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Kind {
    /// CCSDS OEM, KVN form.
    Oem,
    /// Two- or three-line element sets (SGP4).
    Tle,
    /// State-vector CSV `time,x_km,y_km,z_km[,vx_km_s,vy_km_s,vz_km_s]`.
    Csv,
}

impl From<Kind> for EphemerisKind {
    fn from(k: Kind) -> Self {
        match k {
            Kind::Oem => Self::Oem,
            Kind::Tle => Self::Tle,
            Kind::Csv => Self::Csv,
        }
    }
}

/// Output formats of `magcal reference`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Format {
    /// CSV, one line per instant.
    Csv,
    /// JSON document.
    Json,
}

/// Arguments of `magcal reference`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Ephemeris file: CCSDS OEM (KVN), TLE (2- or 3-line) or state-vector CSV.
    #[arg(long)]
    pub ephemeris: PathBuf,
    /// Form of the ephemeris; detected from its first lines when omitted.
    #[arg(long, value_enum)]
    pub kind: Option<Kind>,
    /// Frame of a state-vector CSV: EME2000, GCRF, ICRF, ITRF or TEME (CSV only).
    #[arg(long)]
    pub frame: Option<String>,
    /// CSV with a `time` column (RFC 3339 UTC); other columns are ignored.
    #[arg(long)]
    pub times: PathBuf,
    /// IERS finals2000A.all file (UT1 − UTC, polar motion); without it UT1 = UTC.
    #[arg(long, env = "MAGCAL_EOP_FILE")]
    pub eop: Option<PathBuf>,
    /// Output format.
    #[arg(long, value_enum, default_value = "csv")]
    pub format: Format,
}

/// Runs `magcal reference`.
pub fn run(args: &Args) -> Result<(), CliError> {
    let ephemeris = load_ephemeris(args)?;
    for note in ephemeris.notes() {
        eprintln!("magcal: note: {}: {note}", args.ephemeris.display());
    }
    let times_file = args.times.display().to_string();
    let (times, lines) = read_times(&read_input(&args.times)?)
        .map_err(|e| CliError::BadInput(format!("{times_file}: {e}")))?;
    let model = Igrf14::get();
    let samples = reference::reference_field(&ephemeris, model, &times)
        .map_err(|e| map_error(&times_file, &lines, e))?;
    let out = match args.format {
        Format::Csv => csv(&samples),
        Format::Json => json(args, &ephemeris, model, &samples)?,
    };
    print!("{out}");
    Ok(())
}

fn load_ephemeris(args: &Args) -> Result<Ephemeris, CliError> {
    let file = args.ephemeris.display().to_string();
    let text = read_input(&args.ephemeris)?;
    let kind = match args.kind {
        Some(k) => EphemerisKind::from(k),
        None => EphemerisKind::detect(&text).ok_or_else(|| {
            CliError::BadInput(format!(
                "{file}: cannot tell the ephemeris form (not an OEM, a TLE or a CSV with time,x_km,...); give --kind oem|tle|csv"
            ))
        })?,
    };
    let frame = match &args.frame {
        None => None,
        Some(name) => Some(Frame::from_name(name).ok_or_else(|| {
            CliError::BadInput(format!(
                "--frame {name:?}: unknown frame (expected EME2000, GCRF, ICRF, ITRF or TEME)"
            ))
        })?),
    };
    let ephemeris = match (kind, frame) {
        (EphemerisKind::Csv, None) => {
            return Err(CliError::BadInput(format!(
                "{file}: a state-vector CSV does not state its frame: give --frame EME2000|GCRF|ICRF|ITRF|TEME"
            )));
        }
        (EphemerisKind::Oem | EphemerisKind::Tle, Some(_)) => {
            return Err(CliError::BadInput(format!(
                "--frame applies to CSV state vectors only: {file} is {} (an OEM states REF_FRAME, a TLE is TEME)",
                kind.name()
            )));
        }
        (kind, frame) => Ephemeris::parse(&text, kind, frame)
            .map_err(|e| CliError::BadInput(format!("{file}: {e}")))?,
    };
    let eop = match &args.eop {
        None => EarthOrientation::none(),
        Some(path) => crate::orbit::eop::parse_iers(&read_input(path)?)
            .map(|(_, table)| table)
            .map_err(|e| CliError::BadInput(format!("{}: {e}", path.display())))?,
    };
    Ok(ephemeris.with_earth_orientation(eop))
}

/// The instants of the `time` column and their line numbers.
fn read_times(text: &str) -> Result<(Vec<Epoch>, Vec<usize>), CsvError> {
    let table = Table::parse(text)?;
    let column = table.header().require("time")?;
    let mut times = Vec::with_capacity(table.len());
    let mut lines = Vec::with_capacity(table.len());
    for record in table.records() {
        let r = record?;
        times.push(r.epoch(column)?);
        lines.push(r.line());
    }
    if times.is_empty() {
        return Err(CsvError::at_line(
            1,
            "no instants: the file has a header but no rows",
        ));
    }
    Ok((times, lines))
}

fn map_error(file: &str, lines: &[usize], e: ReferenceError) -> CliError {
    let line = lines.get(e.index()).copied().unwrap_or(0);
    let message = format!("{file}: line {line}, column \"time\": {e}");
    match e {
        ReferenceError::Orbit {
            source: OrbitError::Propagation { .. },
            ..
        } => CliError::Failed(message),
        _ => CliError::BadInput(message),
    }
}

/// The CSV columns of `docs/formats.md#reference-and-field-csv`.
pub const CSV_HEADER: &str = "time,x_km,y_km,z_km,lat_deg,lon_deg,alt_km,rx_nt,ry_nt,rz_nt,r_nt";

fn csv(samples: &[ReferenceSample]) -> String {
    let mut out = String::with_capacity(samples.len() * 140 + 80);
    out.push_str(CSV_HEADER);
    out.push('\n');
    for s in samples {
        let [x, y, z] = s.position_itrf_km;
        let [bx, by, bz] = s.field_ecef_nt;
        let g = &s.geodetic;
        let _ = writeln!(
            out,
            "{},{x:.6},{y:.6},{z:.6},{:.8},{:.8},{:.6},{bx:.3},{by:.3},{bz:.3},{:.3}",
            s.time, g.lat_deg, g.lon_deg, g.alt_km, s.magnitude_nt
        );
    }
    out
}

#[derive(Serialize)]
struct JsonOut<'a> {
    model: &'static str,
    ephemeris: JsonEphemeris<'a>,
    samples: Vec<JsonSample>,
}

#[derive(Serialize)]
struct JsonEphemeris<'a> {
    file: String,
    kind: &'static str,
    object: Option<&'a str>,
    frames: Vec<&'static str>,
    earth_orientation: &'static str,
    notes: &'a [String],
}

#[derive(Serialize)]
struct JsonSample {
    time: String,
    position_itrf_km: [f64; 3],
    lat_deg: f64,
    lon_deg: f64,
    alt_km: f64,
    field_ecef_nt: [f64; 3],
    field_ned_nt: [f64; 3],
    r_nt: f64,
}

fn json(
    args: &Args,
    ephemeris: &Ephemeris,
    model: &dyn FieldModel,
    samples: &[ReferenceSample],
) -> Result<String, CliError> {
    let doc = JsonOut {
        model: model.name(),
        ephemeris: JsonEphemeris {
            file: args.ephemeris.display().to_string(),
            kind: ephemeris.kind().name(),
            object: ephemeris.object(),
            frames: ephemeris.source_frames().iter().map(|f| f.name()).collect(),
            earth_orientation: if ephemeris.earth_orientation().has_table() {
                "finals2000A"
            } else {
                "none (UT1 = UTC)"
            },
            notes: ephemeris.notes(),
        },
        samples: samples
            .iter()
            .map(|s| JsonSample {
                time: s.time.to_rfc3339(),
                position_itrf_km: s.position_itrf_km,
                lat_deg: s.geodetic.lat_deg,
                lon_deg: s.geodetic.lon_deg,
                alt_km: s.geodetic.alt_km,
                field_ecef_nt: s.field_ecef_nt,
                field_ned_nt: s.field_ned_nt,
                r_nt: s.magnitude_nt,
            })
            .collect(),
    };
    let mut text =
        serde_json::to_string_pretty(&doc).map_err(|e| CliError::Failed(e.to_string()))?;
    text.push('\n');
    Ok(text)
}
