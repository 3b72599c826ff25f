//! `magcal calibrate` with the flight model (the `consistent` method): channels, reference
//! vector, position, index series.
//!
//! Columns: `bx_nt,by_nt,bz_nt`; `r_nt` or `rx_nt,ry_nt,rz_nt` (ECEF); `time` (RFC 3339);
//! a position `x_km,y_km,z_km` (ECEF) or `lat_deg,lon_deg,alt_km` (WGS84; the ECEF columns win
//! when both are present). Every other column is a channel (a finite number per row).

use std::path::Path;

use crate::calibration::flight::{
    self, Channel, ExternalModel, FlightCalibration, FlightData, FlightError, ModelOptions,
};
use crate::calibration::{CalibrationError, Noise, Sample};
use crate::geodesy::Geodetic;
use crate::tabular::{CsvError, Table};
use crate::time::Epoch;

use super::super::{CliError, TextOrJson, read_input};
use super::{Args, map_error, options, report};

const KNOWN: [&str; 14] = [
    "time", "bx_nt", "by_nt", "bz_nt", "r_nt", "rx_nt", "ry_nt", "rz_nt", "x_km", "y_km", "z_km",
    "lat_deg", "lon_deg", "alt_km",
];

/// The parsed input.
struct Input {
    data: FlightData,
    times: Option<Vec<Epoch>>,
    lines: Vec<usize>,
}

fn missing(column: &str, option: &str) -> CliError {
    CliError::BadInput(format!("missing column {column:?}: needed by {option}"))
}

fn read(text: &str, model: &ModelOptions) -> Result<Input, Result<CsvError, CliError>> {
    let table = Table::parse(text).map_err(Ok)?;
    let header = table.header();
    let col = |name: &str| header.position(name);
    let b = [
        header.require("bx_nt").map_err(Ok)?,
        header.require("by_nt").map_err(Ok)?,
        header.require("bz_nt").map_err(Ok)?,
    ];
    let rvec = match (col("rx_nt"), col("ry_nt"), col("rz_nt")) {
        (Some(x), Some(y), Some(z)) => Some([x, y, z]),
        _ => None,
    };
    let rmag = col("r_nt");
    if rmag.is_none() && rvec.is_none() {
        return Err(Err(CliError::BadInput(
            "missing column \"r_nt\" (or \"rx_nt\",\"ry_nt\",\"rz_nt\"): the reference field"
                .into(),
        )));
    }
    let needs_vector = model.external != ExternalModel::None;
    if needs_vector && rvec.is_none() {
        let name = ["rx_nt", "ry_nt", "rz_nt"]
            .into_iter()
            .find(|c| col(c).is_none())
            .unwrap_or("rx_nt");
        return Err(Err(missing(name, "--external")));
    }
    let ecef = match (col("x_km"), col("y_km"), col("z_km")) {
        (Some(x), Some(y), Some(z)) => Some([x, y, z]),
        _ => None,
    };
    let geodetic = match (col("lat_deg"), col("lon_deg"), col("alt_km")) {
        (Some(a), Some(o), Some(h)) => Some([a, o, h]),
        _ => None,
    };
    let time = col("time");
    let needs_position = model.max_magnetic_latitude_deg.is_some();
    if needs_position && ecef.is_none() && geodetic.is_none() {
        let name = ["x_km", "y_km", "z_km"]
            .into_iter()
            .find(|c| col(c).is_none())
            .unwrap_or("x_km");
        return Err(Err(missing(
            name,
            "--max-magnetic-latitude-deg (or lat_deg,lon_deg,alt_km)",
        )));
    }
    if (needs_position || model.external == ExternalModel::Index) && time.is_none() {
        return Err(Err(missing(
            "time",
            "--external index and --max-magnetic-latitude-deg",
        )));
    }
    let channel_cols: Vec<(usize, String)> = header
        .names()
        .iter()
        .enumerate()
        .filter(|(_, n)| !KNOWN.contains(&n.as_str()))
        .map(|(i, n)| (i, n.clone()))
        .collect();
    for name in model
        .aux
        .iter()
        .map(|a| &a.name)
        .chain(&model.aux_scale)
        .chain(&model.mask_channel)
    {
        if !channel_cols.iter().any(|(_, n)| n == name) {
            return Err(Err(missing(name, "a channel option")));
        }
    }
    let mut data = FlightData {
        channels: channel_cols
            .iter()
            .map(|(_, n)| Channel {
                name: n.clone(),
                values: Vec::with_capacity(table.len()),
            })
            .collect(),
        ..FlightData::default()
    };
    let mut times = time.map(|_| Vec::with_capacity(table.len()));
    let mut dirs = rvec.map(|_| Vec::with_capacity(table.len()));
    let mut positions: Option<Vec<[f64; 3]>> =
        (ecef.is_some() || geodetic.is_some()).then(|| Vec::with_capacity(table.len()));
    let mut lines = Vec::with_capacity(table.len());
    for record in table.records() {
        let record = record.map_err(Ok)?;
        let f = |i: usize| record.finite(i);
        let measured = [
            f(b[0]).map_err(Ok)?,
            f(b[1]).map_err(Ok)?,
            f(b[2]).map_err(Ok)?,
        ];
        let vector = match rvec {
            Some(r) => Some([
                f(r[0]).map_err(Ok)?,
                f(r[1]).map_err(Ok)?,
                f(r[2]).map_err(Ok)?,
            ]),
            None => None,
        };
        let magnitude = match (rmag, vector) {
            (Some(r), _) => f(r).map_err(Ok)?,
            (None, Some(v)) => (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt(),
            (None, None) => 0.0,
        };
        if magnitude <= 0.0 || magnitude.is_nan() {
            return Err(Ok(match rmag {
                Some(_) => CsvError::at_cell(
                    record.line(),
                    "r_nt",
                    "reference magnitude must be positive",
                ),
                None => CsvError::at_line(record.line(), "reference vector is zero"),
            }));
        }
        if let (Some(d), Some(v)) = (dirs.as_mut(), vector) {
            d.push(v.map(|x| x / magnitude.max(f64::MIN_POSITIVE)));
        }
        if let (Some(t), Some(c)) = (times.as_mut(), time) {
            t.push(record.epoch(c).map_err(Ok)?);
        }
        if let Some(p) = positions.as_mut() {
            let pos = match (ecef, geodetic) {
                (Some(e), _) => [
                    f(e[0]).map_err(Ok)?,
                    f(e[1]).map_err(Ok)?,
                    f(e[2]).map_err(Ok)?,
                ],
                (None, Some(g)) => {
                    let geo = Geodetic::new(
                        f(g[0]).map_err(Ok)?,
                        f(g[1]).map_err(Ok)?,
                        f(g[2]).map_err(Ok)?,
                    )
                    .map_err(|e| Ok(CsvError::at_line(record.line(), e.to_string())))?;
                    geo.to_ecef_km()
                }
                (None, None) => [0.0; 3],
            };
            p.push(pos);
        }
        for ((i, _), ch) in channel_cols.iter().zip(data.channels.iter_mut()) {
            ch.values.push(f(*i).map_err(Ok)?);
        }
        data.samples.push(Sample {
            measured,
            reference_magnitude: magnitude,
        });
        lines.push(record.line());
    }
    if data.samples.is_empty() {
        return Err(Ok(CsvError::at_line(0, "no data rows after the header")));
    }
    if let Some(t) = &times {
        let t0 = t[0];
        data.time_s = t.iter().map(|x| x.seconds_since(t0)).collect();
        let axis = flight::dipole_axis_ecef(t0)
            .map_err(|e| Err(CliError::BadInput(format!("dipole axis at {t0}: {e}"))))?;
        data.dipole_axis = Some(axis);
        if let Some(p) = &positions {
            data.magnetic_latitude_deg = Some(
                p.iter()
                    .map(|x| flight::magnetic_latitude_deg(x, &axis))
                    .collect(),
            );
        }
    }
    data.reference_direction = dirs;
    Ok(Input { data, times, lines })
}

/// Runs the flight calibration of `magcal calibrate`.
pub(super) fn run(args: &Args, model: &ModelOptions, index: Option<&Path>) -> Result<(), CliError> {
    let file = args.input.display().to_string();
    let text = read_input(&args.input)?;
    let mut input = read(&text, model).map_err(|e| match e {
        Ok(csv) => CliError::BadInput(format!("{file}: {csv}")),
        Err(cli) => match cli {
            CliError::BadInput(m) => CliError::BadInput(format!("{file}: {m}")),
            other => other,
        },
    })?;
    if let Some(path) = index {
        let name = path.display().to_string();
        let text = read_input(path)?;
        let series = flight::parse_index_csv(&text)
            .map_err(|e| CliError::BadInput(format!("{name}: {e}")))?;
        let times = input.times.as_deref().unwrap_or(&[]);
        let values = series
            .values_at(times)
            .map_err(|e| CliError::BadInput(format!("{name}: {e}")))?;
        input.data.index_nt = Some(values);
    }
    let opts = options(args)?;
    let noise = match args.sigma_nt {
        Some(sigma) => Noise::Isotropic { sigma },
        None => Noise::Unknown,
    };
    let result = flight::calibrate_flight(&input.data, noise, &opts, model)
        .map_err(|e| map_flight_error(&file, &input.lines, e))?;
    let out = match args.format {
        TextOrJson::Json => {
            serde_json::to_string_pretty(&result).map_err(|e| CliError::Failed(e.to_string()))?
        }
        TextOrJson::Text => text_report(&result),
    };
    println!("{out}");
    Ok(())
}

fn map_flight_error(file: &str, lines: &[usize], e: FlightError) -> CliError {
    match e {
        FlightError::Calibration(
            c @ (CalibrationError::NotConverged { .. }
            | CalibrationError::NotPositiveDefinite { .. }
            | CalibrationError::SingularInformation { .. }
            | CalibrationError::Degenerate { .. }),
        ) => CliError::Failed(format!("{file}: {c}")),
        FlightError::Calibration(c) => map_error(file, lines, c),
        FlightError::NonFinite { what, index } => {
            let line = lines.get(index).copied().unwrap_or(0);
            CliError::BadInput(format!("{file}: line {line}: {what} is not finite"))
        }
        other => CliError::BadInput(format!("{file}: {other}")),
    }
}

fn text_report(c: &FlightCalibration) -> String {
    use std::fmt::Write as _;
    let mut s = report(&c.calibration);
    for a in &c.aux {
        let _ = write!(
            s,
            "\naux {} (reference {}): bias {:?} nT/unit, 3-sigma {:?}",
            a.name, a.reference, a.bias_nt_per_unit, a.sigma3
        );
    }
    for a in &c.aux_scale {
        let _ = write!(
            s,
            "\naux scale {} (reference {}): {:?} /unit, 3-sigma {:?}",
            a.name, a.reference, a.scale_per_unit, a.sigma3
        );
    }
    match (c.external.scale, c.external.vector_nt) {
        (Some(q), _) => {
            let _ = write!(s, "\nexternal index scale q = {q:.6}");
        }
        (_, Some(v)) => {
            let _ = write!(s, "\nexternal constant field {v:?} nT (ECEF)");
        }
        _ => {}
    }
    let d = &c.calibration.diagnostics;
    let _ = write!(
        s,
        "\nselection: {} used, {} excluded by latitude, {} by mask\nresiduals: lag-1 autocorrelation {:.3}, {:.0} effective samples, covariance reported: {:?}",
        c.selection.used,
        c.selection.excluded_latitude,
        c.selection.excluded_mask,
        d.residual_lag1,
        d.effective_samples,
        d.covariance_reported
    );
    s
}
