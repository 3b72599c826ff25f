//! `magcal calibrate` with the flight model (the `consistent` method): channels, reference
//! vector, position, index series.
//!
//! Columns: `bx_nt,by_nt,bz_nt`; the reference field, `r_nt` or `total_nt`, or the ECEF
//! vector `rx_nt,ry_nt,rz_nt` or `x_ecef_nt,y_ecef_nt,z_ecef_nt`; `time` (RFC 3339); a position
//! `x_km,y_km,z_km` (ECEF) or `lat_deg,lon_deg,alt_km` (WGS84; the ECEF columns win when both
//! are present). Every other column is a channel (a finite number per row), except those of
//! [`NOT_CHANNELS`] (the reference field in any of its forms, positions, velocities).

use std::path::Path;

use crate::calibration::flight::{
    self, Channel, ExternalModel, FlightCalibration, FlightData, FlightError, ModelOptions,
};
use crate::calibration::{CalibrationError, Noise, Sample};
use crate::geodesy::Geodetic;
use crate::tabular::{CsvError, Header};
use crate::time::Epoch;

use super::super::columns::{self, Columns, Selection};
use super::super::{
    CliError, StdinBlocks, TextOrJson, input_name, is_stdin, read_input, read_text,
};
use super::{
    Args, NO_REFERENCE, NOT_CHANNELS, check_enough, magnitude_column, map_error, options, report,
    vector_columns,
};

/// The parsed input.
struct Input {
    data: FlightData,
    times: Option<Vec<Epoch>>,
    lines: Vec<usize>,
}

fn missing(column: &str, option: &str) -> CliError {
    CliError::BadInput(format!("missing column {column:?}: needed by {option}"))
}

/// Where the position is in a header.
#[derive(Clone, Copy)]
enum Position {
    Ecef([usize; 3]),
    Geodetic([usize; 3]),
}

/// Reads the input, a text in consecutive segments of whole lines (see [`columns::read`]).
/// The calibration input of a CSV whose header is in `first` (the whole text, or its first
/// block), its columns read by `columns_of` (given the header, the body's start in `first`
/// and the columns wanted) in consecutive parts of rows.
fn read<'c>(
    first: &str,
    columns_of: impl FnOnce(
        &Header,
        usize,
        Selection<'_>,
    ) -> Result<Vec<Columns<'c>>, Result<CsvError, CliError>>,
    model: &ModelOptions,
) -> Result<Input, Result<CsvError, CliError>> {
    let (header, body) = columns::header(first).map_err(Ok)?;
    let col = |name: &str| header.position(name);
    let b = [
        header.require("bx_nt").map_err(Ok)?,
        header.require("by_nt").map_err(Ok)?,
        header.require("bz_nt").map_err(Ok)?,
    ];
    let rvec = vector_columns(&header);
    let rmag = magnitude_column(&header);
    if rmag.is_none() && rvec.is_none() {
        return Err(Err(CliError::BadInput(NO_REFERENCE.into())));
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
        (Some(x), Some(y), Some(z)) => Some(Position::Ecef([x, y, z])),
        _ => None,
    };
    let geodetic = match (col("lat_deg"), col("lon_deg"), col("alt_km")) {
        (Some(a), Some(o), Some(h)) => Some(Position::Geodetic([a, o, h])),
        _ => None,
    };
    let position = ecef.or(geodetic);
    let time = col("time");
    let needs_position = model.max_magnetic_latitude_deg.is_some();
    if needs_position && position.is_none() {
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
        .filter(|(_, n)| !NOT_CHANNELS.contains(&n.as_str()))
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
            let why = if NOT_CHANNELS.contains(&name.as_str()) {
                "a channel option (the reference field, the position and the time are never channels)"
            } else {
                "a channel option"
            };
            return Err(Err(missing(name, why)));
        }
    }
    // The number columns, in this order: field, reference vector, magnitude, position,
    // channels.
    let mut numbers: Vec<usize> = b.to_vec();
    let vector_at = numbers.len();
    numbers.extend(rvec.into_iter().flatten());
    let magnitude_at = numbers.len();
    numbers.extend(rmag.map(|(i, _)| i));
    let position_at = numbers.len();
    match position {
        Some(Position::Ecef(p) | Position::Geodetic(p)) => numbers.extend(p),
        None => {}
    }
    let channels_at = numbers.len();
    numbers.extend(channel_cols.iter().map(|(i, _)| *i));
    let selection = Selection {
        numbers: &numbers,
        time,
        keep_rows: false,
    };
    let mut parts = columns_of(&header, body, selection)?;
    let n: usize = parts.iter().map(Columns::len).sum();
    if n == 0 {
        return Err(Ok(CsvError::at_line(0, "no data rows after the header")));
    }
    let lens: Vec<usize> = parts.iter().map(Columns::len).collect();
    let lines = joined(&mut parts, |p| std::mem::take(&mut p.lines));
    // Row `r` of the input is row `k` of part `p`.
    let rows = || {
        parts
            .iter()
            .zip(&lens)
            .flat_map(|(p, &len)| (0..len).map(move |k| (p, k)))
            .enumerate()
    };
    let mut samples = Vec::with_capacity(n);
    let mut dirs = rvec.map(|_| Vec::with_capacity(n));
    for (r, (p, k)) in rows() {
        let at = |i: usize| p.numbers[i][k];
        let measured = [at(0), at(1), at(2)];
        let vector = rvec.map(|_| [at(vector_at), at(vector_at + 1), at(vector_at + 2)]);
        let magnitude = match (rmag, vector) {
            (Some(_), _) => at(magnitude_at),
            (None, Some(v)) => (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt(),
            (None, None) => 0.0,
        };
        if magnitude <= 0.0 || magnitude.is_nan() {
            return Err(Ok(match rmag {
                Some((_, name)) => {
                    CsvError::at_cell(lines[r], name, "reference magnitude must be positive")
                }
                None => CsvError::at_line(lines[r], "reference vector is zero"),
            }));
        }
        if let (Some(d), Some(v)) = (dirs.as_mut(), vector) {
            d.push(v.map(|x| x / magnitude.max(f64::MIN_POSITIVE)));
        }
        samples.push(Sample {
            measured,
            reference_magnitude: magnitude,
        });
    }
    let positions: Option<Vec<[f64; 3]>> = match position {
        None => None,
        Some(Position::Ecef(_)) => Some(
            rows()
                .map(|(_, (p, k))| {
                    let at = |i: usize| p.numbers[position_at + i][k];
                    [at(0), at(1), at(2)]
                })
                .collect(),
        ),
        Some(Position::Geodetic(_)) => {
            let mut out = Vec::with_capacity(n);
            for (r, (p, k)) in rows() {
                let at = |i: usize| p.numbers[position_at + i][k];
                let geo = Geodetic::new(at(0), at(1), at(2))
                    .map_err(|e| Ok(CsvError::at_line(lines[r], e.to_string())))?;
                out.push(geo.to_ecef_km());
            }
            Some(out)
        }
    };
    let mut data = FlightData {
        samples,
        ..FlightData::default()
    };
    for (j, (_, name)) in channel_cols.iter().enumerate() {
        data.channels.push(Channel {
            name: name.clone(),
            values: joined(&mut parts, |p| {
                std::mem::take(&mut p.numbers[channels_at + j])
            }),
        });
    }
    let times = time.map(|_| joined(&mut parts, |p| std::mem::take(&mut p.times)));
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
    let file = input_name(&args.input);
    let input = if is_stdin(&args.input) {
        // Standard input is parsed block by block as it arrives (see `columns::read_stream`).
        let mut blocks = StdinBlocks::start();
        let first = blocks.first()?;
        read(
            &first,
            |header, body, selection| {
                let spare = blocks.spare();
                let batches = std::iter::from_fn(|| blocks.next_batch());
                let give_back = |batch| spare.give_back(batch);
                columns::read_stream(&first, header, body, batches, selection, give_back)
            },
            model,
        )
    } else {
        let text = read_text(&args.input)?;
        let segments = text.segments();
        let first = segments.first().copied().unwrap_or_default();
        let input = read(
            first,
            |header, body, selection| {
                columns::read(&segments, header, body, selection)
                    .map(|c| vec![c])
                    .map_err(Ok)
            },
            model,
        );
        // The text is given back before the fit, whose tables can then reuse its memory.
        drop(text);
        input
    };
    let mut input = input.map_err(|e| match e {
        Ok(csv) => CliError::BadInput(format!("{file}: {csv}")),
        Err(cli) => match cli {
            CliError::BadInput(m) => CliError::BadInput(format!("{file}: {m}")),
            other => other,
        },
    })?;
    check_enough(&file, input.data.samples.len(), args.fit)?;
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
    super::super::print_line(&out)
}

/// One column of every part, taken out by `take` and joined in order (the one part's own
/// vector when there is one).
fn joined<T: Clone>(
    parts: &mut [Columns<'_>],
    take: impl Fn(&mut Columns<'_>) -> Vec<T>,
) -> Vec<T> {
    match parts {
        [one] => take(one),
        _ => {
            let mut out = Vec::new();
            for part in parts {
                out.extend_from_slice(&take(part));
            }
            out
        }
    }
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

#[cfg(test)]
mod tests {
    use super::*;

    /// [`read`] of one whole text.
    fn read_whole(text: &str, model: &ModelOptions) -> Result<Input, Result<CsvError, CliError>> {
        read(
            text,
            |header, body, selection| {
                columns::read(&[text], header, body, selection)
                    .map(|c| vec![c])
                    .map_err(Ok)
            },
            model,
        )
    }
    use crate::cli::field::{CsvOrJson, field_table};

    const ASTROPI: &str =
        include_str!("../../../tests/data/real/astropi_mk2/astropi_mk2_points.csv");

    /// The output of `magcal field` on the Astro Pi file: its only channel is the
    /// temperature; the reference field (NED, total, ECEF) and the position are not channels.
    #[test]
    fn the_astro_pi_channels_are_the_telemetry_only() {
        let head: Vec<&str> = ASTROPI.lines().take(301).collect();
        let points = head.join("\n") + "\n";
        let field = field_table(&points, "astropi.csv", CsvOrJson::Csv).unwrap();
        let input =
            read_whole(&field, &ModelOptions::default()).unwrap_or_else(|e| panic!("{e:?}"));
        let names: Vec<&str> = input
            .data
            .channels
            .iter()
            .map(|c| c.name.as_str())
            .collect();
        assert_eq!(names, ["temp_c"]);
        assert_eq!(input.data.samples.len(), 300);
        // total_nt is the reference magnitude, x_ecef_nt.. the direction; lat/lon/alt the
        // position.
        let first = input.data.samples[0];
        assert_eq!(first.measured, [-5400.0, -10600.0, -4400.0]);
        assert!((first.reference_magnitude - 29_304.456_192_257_425).abs() < 1e-9);
        assert!(input.data.reference_direction.is_some());
        assert!(input.data.magnetic_latitude_deg.is_some());
        assert_eq!(input.lines[0], 2);
    }

    #[test]
    fn a_channel_option_on_a_reference_column_is_refused() {
        let text = "time,bx_nt,by_nt,bz_nt,r_nt,north_nt\n2026-01-01T00:00:00Z,1,2,3,4,5\n";
        let model = ModelOptions {
            aux: vec![flight::AuxTerm {
                name: "north_nt".into(),
                reference: 0.0,
            }],
            ..ModelOptions::default()
        };
        match read_whole(text, &model) {
            Err(Err(CliError::BadInput(m))) => assert!(m.contains("never"), "{m}"),
            Err(other) => panic!("{other:?}"),
            Ok(_) => panic!("accepted"),
        }
    }
}
