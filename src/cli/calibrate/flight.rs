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
    /// The instants, kept only when an index series is interpolated to them.
    times: Option<Vec<Epoch>>,
    lines: Vec<usize>,
}

/// An error of the read: a CSV problem (named by its line) or another failure.
type ReadError = Result<CsvError, CliError>;

/// Receives the parsed rows, part after part, in input order.
type Consume<'f, 'c> = dyn FnMut(Columns<'c>) -> Result<(), ReadError> + 'f;

fn missing(column: &str, option: &str) -> CliError {
    CliError::BadInput(format!("missing column {column:?}: needed by {option}"))
}

/// Where the position is in a header.
#[derive(Clone, Copy)]
enum Position {
    Ecef([usize; 3]),
    Geodetic([usize; 3]),
}

/// Where each quantity is in the parsed number columns (see [`Selection::numbers`]): the
/// field at 0..3, then whichever of these the input has and the model needs.
#[derive(Clone, Copy)]
struct Layout {
    /// The reference vector (read when it gives the magnitude or the direction).
    vector: Option<usize>,
    /// The reference magnitude, with its column's name.
    magnitude: Option<(usize, &'static str)>,
    /// The position (ECEF km, or WGS84 geodetic).
    position: Option<(usize, Position)>,
    /// The first channel.
    channels: usize,
    /// Whether the unit reference direction is kept (the external models need it).
    directions: bool,
    /// Whether the time column is read (then each row's seconds from the first row are).
    time: bool,
    /// Whether the instants are kept (for the index series).
    times: bool,
}

/// Rows the assembly of a stream (whose length is not known before its end) makes room for
/// at the start. Room costs address space only: a page of it costs memory when it is written.
/// Growing a large vector, on the other hand, copies it into fresh pages, and fresh pages are
/// the dearest memory there is on a virtual machine (their zeroing took a quarter of a
/// 10⁶-sample pipeline's time); beyond this many rows the vectors grow as usual.
const STREAM_ROWS: usize = 1 << 21;

/// The calibration input, assembled part by part as the parts are parsed (each part's columns
/// are let go at once, so the columns of the whole input are never held next to the result).
struct Assembly {
    layout: Layout,
    data: FlightData,
    directions: Vec<[f64; 3]>,
    latitudes: Vec<f64>,
    times: Vec<Epoch>,
    lines: Vec<usize>,
    /// The first instant and the dipole axis at it, from the first row.
    origin: Option<(Epoch, [f64; 3])>,
}

impl Assembly {
    /// An empty assembly with room for `rows` rows (see [`STREAM_ROWS`]).
    fn new(layout: Layout, channels: &[(usize, String)], rows: usize) -> Self {
        let room = |wanted: bool| if wanted { rows } else { 0 };
        let data = FlightData {
            samples: Vec::with_capacity(rows),
            time_s: Vec::with_capacity(room(layout.time)),
            channels: channels
                .iter()
                .map(|(_, name)| Channel {
                    name: name.clone(),
                    values: Vec::with_capacity(rows),
                })
                .collect(),
            ..FlightData::default()
        };
        Self {
            layout,
            data,
            directions: Vec::with_capacity(room(layout.directions)),
            latitudes: Vec::with_capacity(room(layout.position.is_some())),
            times: Vec::with_capacity(room(layout.times)),
            lines: Vec::with_capacity(rows),
            origin: None,
        }
    }

    /// Appends the rows of one parsed part.
    fn add(&mut self, part: Columns<'_>) -> Result<(), ReadError> {
        let layout = self.layout;
        let column = |i: usize| part.numbers.get(i).map_or(&[][..], Vec::as_slice);
        let b = [column(0), column(1), column(2)];
        let vector = layout
            .vector
            .map(|at| [column(at), column(at + 1), column(at + 2)]);
        let magnitude = layout.magnitude.map(|(at, name)| (column(at), name));
        self.data.samples.reserve(part.len());
        for k in 0..part.len() {
            let v = vector.map(|v| [v[0][k], v[1][k], v[2][k]]);
            let r = match (magnitude, v) {
                (Some((m, _)), _) => m[k],
                (None, Some(v)) => (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt(),
                (None, None) => 0.0,
            };
            if r <= 0.0 || r.is_nan() {
                let line = part.lines[k];
                return Err(Ok(match magnitude {
                    Some((_, name)) => {
                        CsvError::at_cell(line, name, "reference magnitude must be positive")
                    }
                    None => CsvError::at_line(line, "reference vector is zero"),
                }));
            }
            if let (true, Some(v)) = (layout.directions, v) {
                self.directions
                    .push(v.map(|x| x / r.max(f64::MIN_POSITIVE)));
            }
            self.data.samples.push(Sample {
                measured: [b[0][k], b[1][k], b[2][k]],
                reference_magnitude: r,
            });
        }
        if let (Some(&t0), None) = (part.times.first(), self.origin) {
            let axis = flight::dipole_axis_ecef(t0)
                .map_err(|e| Err(CliError::BadInput(format!("dipole axis at {t0}: {e}"))))?;
            self.origin = Some((t0, axis));
        }
        if let Some((t0, axis)) = self.origin {
            self.data
                .time_s
                .extend(part.times.iter().map(|t| t.seconds_since(t0)));
            if let Some((at, position)) = layout.position {
                self.add_latitudes(&part, at, position, &axis)?;
            }
        }
        if layout.times {
            self.times.extend_from_slice(&part.times);
        }
        for (j, channel) in self.data.channels.iter_mut().enumerate() {
            channel
                .values
                .extend_from_slice(column(layout.channels + j));
        }
        self.lines.extend_from_slice(&part.lines);
        Ok(())
    }

    /// Appends the dipole latitude of each row's position.
    fn add_latitudes(
        &mut self,
        part: &Columns<'_>,
        at: usize,
        position: Position,
        axis: &[f64; 3],
    ) -> Result<(), ReadError> {
        let column = |i: usize| part.numbers.get(at + i).map_or(&[][..], Vec::as_slice);
        let (p0, p1, p2) = (column(0), column(1), column(2));
        self.latitudes.reserve(part.len());
        for k in 0..part.len() {
            let ecef = match position {
                Position::Ecef(_) => [p0[k], p1[k], p2[k]],
                Position::Geodetic(_) => Geodetic::new(p0[k], p1[k], p2[k])
                    .map_err(|e| Ok(CsvError::at_line(part.lines[k], e.to_string())))?
                    .to_ecef_km(),
            };
            self.latitudes
                .push(flight::magnetic_latitude_deg(&ecef, axis));
        }
        Ok(())
    }

    fn finish(self) -> Result<Input, ReadError> {
        if self.data.samples.is_empty() {
            return Err(Ok(CsvError::at_line(0, "no data rows after the header")));
        }
        let mut data = self.data;
        data.dipole_axis = self.origin.map(|(_, axis)| axis);
        data.reference_direction = self.layout.directions.then_some(self.directions);
        data.magnetic_latitude_deg =
            (self.origin.is_some() && self.layout.position.is_some()).then_some(self.latitudes);
        Ok(Input {
            data,
            times: self.layout.times.then_some(self.times),
            lines: self.lines,
        })
    }
}

/// The calibration input of a CSV whose header is in `first` (the whole text, or its first
/// block), with room for `rows` rows from the start, its columns read by `columns_of` (given the header, the body's start in `first`,
/// the columns wanted and where to hand each parsed part of rows, in order).
fn read<'c>(
    first: &str,
    rows: usize,
    columns_of: impl FnOnce(
        &Header,
        usize,
        Selection<'_>,
        &mut Consume<'_, 'c>,
    ) -> Result<(), ReadError>,
    model: &ModelOptions,
) -> Result<Input, ReadError> {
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
    // The number columns, in this order: field, reference vector (when it gives the
    // magnitude or the direction the model needs), magnitude, position (only with a time,
    // which gives the dipole axis), channels.
    let mut numbers: Vec<usize> = b.to_vec();
    let vector = rvec.filter(|_| needs_vector || rmag.is_none()).map(|v| {
        numbers.extend(v);
        numbers.len() - 3
    });
    let magnitude = rmag.map(|(i, name)| {
        numbers.push(i);
        (numbers.len() - 1, name)
    });
    let position = position.filter(|_| time.is_some()).map(|p| {
        let (Position::Ecef(c) | Position::Geodetic(c)) = p;
        numbers.extend(c);
        (numbers.len() - 3, p)
    });
    let layout = Layout {
        vector,
        magnitude,
        position,
        channels: numbers.len(),
        directions: needs_vector,
        time: time.is_some(),
        times: model.external == ExternalModel::Index,
    };
    numbers.extend(channel_cols.iter().map(|(i, _)| *i));
    let selection = Selection {
        numbers: &numbers,
        time,
        keep_rows: false,
    };
    let mut assembly = Assembly::new(layout, &channel_cols, rows);
    columns_of(&header, body, selection, &mut |part| assembly.add(part))?;
    assembly.finish()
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
            STREAM_ROWS,
            |header, body, selection, consume| {
                let spare = blocks.spare();
                let batches = std::iter::from_fn(|| blocks.next_batch());
                let give_back = |batch| spare.give_back(batch);
                columns::read_stream(&first, header, body, batches, selection, give_back, consume)
            },
            model,
        )
    } else {
        let text = read_text(&args.input)?;
        let segments = text.segments();
        let first = segments.first().copied().unwrap_or_default();
        let input = read(
            first,
            0,
            |header, body, selection, consume| {
                consume(columns::read(&segments, header, body, selection).map_err(Ok)?)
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
    fn read_whole(text: &str, model: &ModelOptions) -> Result<Input, ReadError> {
        read(
            text,
            0,
            |header, body, selection, consume| {
                consume(columns::read(&[text], header, body, selection).map_err(Ok)?)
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
        // The direction is kept for the external models only.
        assert!(input.data.reference_direction.is_none());
        let external = ModelOptions {
            external: ExternalModel::Constant,
            ..ModelOptions::default()
        };
        let with_external = read_whole(&field, &external).unwrap_or_else(|e| panic!("{e:?}"));
        let direction = with_external.data.reference_direction.unwrap()[0];
        assert!((direction.iter().map(|x| x * x).sum::<f64>() - 1.0).abs() < 1e-12);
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
