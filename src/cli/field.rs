//! `magcal field`: the IGRF-14 reference field at points listed in a CSV file (`docs/formats.md#reference-and-field-csv`).
//!
//! Input: a headed CSV with the columns `time` (RFC 3339 UTC), `lat_deg`, `lon_deg` (WGS84
//! geodetic degrees) and `alt_km` (km above the ellipsoid); other columns are passed through.
//! Output: the input columns, then `north_nt,east_nt,down_nt` (geodetic NED), `total_nt` and
//! `x_ecef_nt,y_ecef_nt,z_ecef_nt` (ECEF/ITRF axes), all nT at full `f64` precision (the
//! shortest text that reads back to the same `f64`); as CSV (default) or as a JSON array of
//! objects. The CSV is calibration input as it is (`magcal calibrate` reads `total_nt` or the
//! ECEF columns as the reference field). Reading, synthesis and formatting run in parallel. Every row is checked before anything is written;
//! the first problem is reported with the file, line and column (exit code 2).

use std::collections::BTreeMap;
use std::io::Write;
use std::path::PathBuf;

use serde::Serialize;

use rayon::prelude::*;

use super::columns::{self, Columns, Selection};
use super::{CliError, input_name, output_error, read_input};
use crate::geodesy::{GeodesyError, Geodetic};
use crate::geomag::{FieldComponents, FieldError, Igrf14};
use crate::tabular::CsvError;
use crate::time::Epoch;

/// The output columns appended to the input columns, in order.
pub const OUTPUT_COLUMNS: [&str; 7] = [
    "north_nt",
    "east_nt",
    "down_nt",
    "total_nt",
    "x_ecef_nt",
    "y_ecef_nt",
    "z_ecef_nt",
];

/// Arguments of `magcal field`.
#[derive(Debug, clap::Args)]
pub struct FieldArgs {
    /// CSV with header `time,lat_deg,lon_deg,alt_km` (RFC 3339 UTC; WGS84 geodetic degrees; km
    /// above the ellipsoid), or `-` for standard input. Other columns are copied to the output.
    #[arg(long)]
    pub input: PathBuf,
    /// Output format.
    #[arg(long, value_enum, default_value_t = CsvOrJson::Csv)]
    pub format: CsvOrJson,
}

/// Output format of `magcal field`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum CsvOrJson {
    /// CSV: the input header plus the output columns.
    Csv,
    /// A JSON array of objects, one per input row.
    Json,
}

/// Runs `magcal field`: reads the file (or standard input), evaluates IGRF-14 and prints the
/// table to stdout.
pub fn run(args: &FieldArgs) -> Result<(), CliError> {
    let text = read_input(&args.input)?;
    let pieces = field_pieces(&text, &input_name(&args.input), args.format)?;
    let mut stdout = std::io::stdout().lock();
    for piece in &pieces {
        stdout.write_all(piece.as_bytes()).map_err(output_error)?;
    }
    stdout.flush().map_err(output_error)
}

/// Rows per piece of the parallel synthesis and formatting.
const PIECE_ROWS: usize = 4096;

/// The whole subcommand on text: `input` is the CSV, `source` names it in errors.
pub fn field_table(input: &str, source: &str, format: CsvOrJson) -> Result<String, CliError> {
    Ok(field_pieces(input, source, format)?.concat())
}

/// The output of the subcommand as consecutive pieces of text (formatted in parallel).
fn field_pieces(input: &str, source: &str, format: CsvOrJson) -> Result<Vec<String>, CliError> {
    let bad = |e: CsvError| CliError::BadInput(format!("{source}: {e}"));
    let (header, body) = columns::header(input).map_err(bad)?;
    let columns = [
        header.require("time").map_err(bad)?,
        header.require("lat_deg").map_err(bad)?,
        header.require("lon_deg").map_err(bad)?,
        header.require("alt_km").map_err(bad)?,
    ];
    if let Some(clash) = OUTPUT_COLUMNS.iter().find(|c| header.position(c).is_some()) {
        return Err(bad(CsvError::at_cell(
            0,
            clash,
            "the input already has this output column",
        )));
    }
    let selection = Selection {
        numbers: &columns[1..],
        time: Some(columns[0]),
        keep_rows: true,
    };
    let read = columns::read(&[input], &header, body, selection).map_err(bad)?;

    let igrf = Igrf14::get();
    let mut points = Vec::with_capacity(read.len());
    for k in 0..read.len() {
        let epoch = read.times[k];
        let position = Geodetic {
            lat_deg: read.numbers[0][k],
            lon_deg: read.numbers[1][k],
            alt_km: read.numbers[2][k],
        };
        let located = |e: FieldError| bad(locate(read.lines[k], &e));
        igrf.check_time(epoch).map_err(located)?;
        Igrf14::check_geodetic(&position).map_err(located)?;
        points.push((epoch, position));
    }

    // Every row was checked above, so an error here is unexpected; report it all the same.
    let failed = |e: FieldError| CliError::Failed(format!("{source}: {e}"));
    match format {
        CsvOrJson::Csv => {
            let mut head = header.names().join(",");
            for c in OUTPUT_COLUMNS {
                head.push(',');
                head.push_str(c);
            }
            head.push('\n');
            let starts: Vec<usize> = (0..points.len()).step_by(PIECE_ROWS).collect();
            let body: Result<Vec<String>, CliError> = starts
                .into_par_iter()
                .map(|start| {
                    let end = (start + PIECE_ROWS).min(points.len());
                    let fields = igrf.field_geodetic_batch(&points[start..end]);
                    let mut out = String::with_capacity((end - start) * 200);
                    let mut buffer = zmij::Buffer::new();
                    for (row, field) in read.rows[start..end].iter().zip(fields) {
                        out.push_str(row);
                        for v in Outputs::new(&field.map_err(failed)?).values() {
                            out.push(',');
                            out.push_str(buffer.format_finite(v));
                        }
                        out.push('\n');
                    }
                    Ok(out)
                })
                .collect();
            let mut pieces = vec![head];
            pieces.extend(body?);
            Ok(pieces)
        }
        CsvOrJson::Json => {
            let mut fields = Vec::with_capacity(points.len());
            for result in igrf.field_geodetic_batch(&points) {
                fields.push(result.map_err(failed)?);
            }
            Ok(vec![json(
                header.names(),
                columns,
                &read,
                &points,
                &fields,
            )?])
        }
    }
}

/// The error with the input column it concerns.
fn locate(line: usize, e: &FieldError) -> CsvError {
    let column = match e {
        FieldError::OutsideValidity { .. } | FieldError::DecimalYearOutsideValidity { .. } => {
            Some("time")
        }
        FieldError::Geodesy(GeodesyError::LatitudeOutOfRange { .. }) => Some("lat_deg"),
        FieldError::Geodesy(GeodesyError::NotFinite { quantity, .. }) => match *quantity {
            "latitude" => Some("lat_deg"),
            "longitude" => Some("lon_deg"),
            "altitude" => Some("alt_km"),
            _ => None,
        },
        FieldError::AltitudeOutOfRange { .. } => Some("alt_km"),
        _ => None,
    };
    match column {
        Some(c) => CsvError::at_cell(line, c, e.to_string()),
        None => CsvError::at_line(line, e.to_string()),
    }
}

/// The output columns of one row, in the order of [`OUTPUT_COLUMNS`].
#[derive(Serialize)]
struct Outputs {
    north_nt: f64,
    east_nt: f64,
    down_nt: f64,
    total_nt: f64,
    x_ecef_nt: f64,
    y_ecef_nt: f64,
    z_ecef_nt: f64,
}

impl Outputs {
    fn new(f: &FieldComponents) -> Self {
        let [x_ecef_nt, y_ecef_nt, z_ecef_nt] = f.ecef_nt;
        Self {
            north_nt: f.north_nt,
            east_nt: f.east_nt,
            down_nt: f.down_nt,
            total_nt: f.total_nt(),
            x_ecef_nt,
            y_ecef_nt,
            z_ecef_nt,
        }
    }

    fn values(&self) -> [f64; 7] {
        [
            self.north_nt,
            self.east_nt,
            self.down_nt,
            self.total_nt,
            self.x_ecef_nt,
            self.y_ecef_nt,
            self.z_ecef_nt,
        ]
    }
}

/// One JSON output object: the four input fields (typed), any other input columns as text,
/// and the field.
#[derive(Serialize)]
struct JsonRow<'a> {
    time: &'a str,
    lat_deg: f64,
    lon_deg: f64,
    alt_km: f64,
    #[serde(flatten)]
    other: BTreeMap<&'a str, &'a str>,
    #[serde(flatten)]
    outputs: Outputs,
}

fn json(
    names: &[String],
    columns: [usize; 4],
    read: &Columns<'_>,
    points: &[(Epoch, Geodetic)],
    fields: &[FieldComponents],
) -> Result<String, CliError> {
    let objects: Vec<JsonRow<'_>> = read
        .rows
        .iter()
        .zip(points.iter().zip(fields))
        .map(|(row, ((_, position), field))| {
            let cells: Vec<&str> = row.split(',').map(str::trim).collect();
            JsonRow {
                time: cells.get(columns[0]).copied().unwrap_or_default(),
                lat_deg: position.lat_deg,
                lon_deg: position.lon_deg,
                alt_km: position.alt_km,
                other: names
                    .iter()
                    .zip(&cells)
                    .enumerate()
                    .filter(|(i, _)| !columns.contains(i))
                    .map(|(_, (name, text))| (name.as_str(), *text))
                    .collect(),
                outputs: Outputs::new(field),
            }
        })
        .collect();
    let mut text = serde_json::to_string_pretty(&objects)
        .map_err(|e| CliError::Failed(format!("cannot encode the output as JSON: {e}")))?;
    text.push('\n');
    Ok(text)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csv_output_keeps_the_input_columns() {
        let input = "id,time,lat_deg,lon_deg,alt_km\n\
                     a,2026-06-15T00:00:00Z,90,0,0\n";
        let out = field_table(input, "t.csv", CsvOrJson::Csv).unwrap();
        let mut lines = out.lines();
        assert_eq!(
            lines.next().unwrap(),
            "id,time,lat_deg,lon_deg,alt_km,north_nt,east_nt,down_nt,total_nt,x_ecef_nt,y_ecef_nt,z_ecef_nt"
        );
        let values: Vec<&str> = lines.next().unwrap().split(',').collect();
        assert_eq!(&values[..5], ["a", "2026-06-15T00:00:00Z", "90", "0", "0"]);
        // vectors_dev.csv row 1: the north pole on 2026-06-15.
        let down: f64 = values[7].parse().unwrap();
        assert!((down - 56_884.296_147).abs() < 1e-3);
        assert_eq!(lines.next(), None);
    }

    #[test]
    fn errors_name_file_line_and_column() {
        let cases = [
            ("2026-06-15T00:00:00Z,91,0,0", "lat_deg"),
            ("2026-06-15T00:00:00Z,0,0,-1000.5", "alt_km"),
            ("2031-01-01T00:00:00Z,0,0,0", "time"),
            ("2026-06-15,0,0,0", "time"),
            ("2026-06-15T00:00:00Z,NaN,0,0", "lat_deg"),
            ("2026-06-15T00:00:00Z,0,inf,0", "lon_deg"),
        ];
        for (row, column) in cases {
            let input = format!("time,lat_deg,lon_deg,alt_km\n2026-01-01T00:00:00Z,0,0,0\n{row}\n");
            let e = field_table(&input, "p.csv", CsvOrJson::Csv).unwrap_err();
            assert!(matches!(e, CliError::BadInput(_)), "{row}");
            let expected = format!("p.csv: line 3, column \"{column}\"");
            assert!(e.to_string().starts_with(&expected), "{row}: {e}");
        }
        let e = field_table("time,lat_deg,lon_deg\n", "p.csv", CsvOrJson::Csv).unwrap_err();
        assert!(e.to_string().contains("alt_km"), "{e}");
    }
}
