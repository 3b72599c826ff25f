//! `magcal field`: the IGRF-14 reference field at points listed in a CSV file (`docs/formats.md#reference-and-field-csv`).
//!
//! Input: a headed CSV with the columns `time` (RFC 3339 UTC), `lat_deg`, `lon_deg` (WGS84
//! geodetic degrees) and `alt_km` (km above the ellipsoid); other columns are passed through.
//! Output: the input columns, then `north_nt,east_nt,down_nt` (geodetic NED), `total_nt` and
//! `x_ecef_nt,y_ecef_nt,z_ecef_nt` (ECEF/ITRF axes), all nT at full `f64` precision; as CSV
//! (default) or as a JSON array of objects. Every row is checked before anything is written;
//! the first problem is reported with the file, line and column (exit code 2).

use std::collections::BTreeMap;
use std::io::Write;
use std::path::PathBuf;

use serde::Serialize;

use super::{CliError, read_input};
use crate::geodesy::{GeodesyError, Geodetic};
use crate::geomag::{FieldComponents, FieldError, Igrf14};
use crate::tabular::{CsvError, Table};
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
    /// above the ellipsoid). Other columns are copied to the output.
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

/// Runs `magcal field`: reads the file, evaluates IGRF-14 and prints the table to stdout.
pub fn run(args: &FieldArgs) -> Result<(), CliError> {
    let text = read_input(&args.input)?;
    let output = field_table(&text, &args.input.display().to_string(), args.format)?;
    let mut stdout = std::io::stdout().lock();
    stdout
        .write_all(output.as_bytes())
        .and_then(|()| stdout.flush())
        .map_err(|e| CliError::Failed(format!("cannot write the output: {e}")))
}

/// One checked input row.
struct Row<'a> {
    fields: Vec<&'a str>,
    epoch: Epoch,
    position: Geodetic,
}

/// The whole subcommand on text: `input` is the CSV, `source` names it in errors.
pub fn field_table(input: &str, source: &str, format: CsvOrJson) -> Result<String, CliError> {
    let bad = |e: CsvError| CliError::BadInput(format!("{source}: {e}"));
    let table = Table::parse(input).map_err(bad)?;
    let header = table.header();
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

    let igrf = Igrf14::get();
    let mut rows = Vec::with_capacity(table.len());
    for record in table.records() {
        let record = record.map_err(bad)?;
        let line = record.line();
        let epoch = record.epoch(columns[0]).map_err(bad)?;
        let position = Geodetic {
            lat_deg: record.finite(columns[1]).map_err(bad)?,
            lon_deg: record.finite(columns[2]).map_err(bad)?,
            alt_km: record.finite(columns[3]).map_err(bad)?,
        };
        let located = |e: FieldError| bad(locate(line, &e));
        igrf.check_time(epoch).map_err(located)?;
        Igrf14::check_geodetic(&position).map_err(located)?;
        rows.push(Row {
            fields: record.fields().to_vec(),
            epoch,
            position,
        });
    }

    let points: Vec<(Epoch, Geodetic)> = rows.iter().map(|r| (r.epoch, r.position)).collect();
    let mut fields = Vec::with_capacity(rows.len());
    for (row, result) in rows.iter().zip(igrf.field_geodetic_batch(&points)) {
        // Every row was checked above, so an error here is unexpected; report it all the same.
        let field = result.map_err(|e| CliError::Failed(format!("{source}: {e}")))?;
        fields.push((row, field));
    }
    match format {
        CsvOrJson::Csv => Ok(csv(header.names(), &fields)),
        CsvOrJson::Json => json(header.names(), columns, &fields),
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

fn csv(names: &[String], rows: &[(&Row<'_>, FieldComponents)]) -> String {
    let mut out = names.join(",");
    for c in OUTPUT_COLUMNS {
        out.push(',');
        out.push_str(c);
    }
    out.push('\n');
    for (row, field) in rows {
        out.push_str(&row.fields.join(","));
        for v in Outputs::new(field).values() {
            out.push_str(&format!(",{v}"));
        }
        out.push('\n');
    }
    out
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
    rows: &[(&Row<'_>, FieldComponents)],
) -> Result<String, CliError> {
    let objects: Vec<JsonRow<'_>> = rows
        .iter()
        .map(|(row, field)| JsonRow {
            time: row.fields.get(columns[0]).copied().unwrap_or_default(),
            lat_deg: row.position.lat_deg,
            lon_deg: row.position.lon_deg,
            alt_km: row.position.alt_km,
            other: names
                .iter()
                .zip(&row.fields)
                .enumerate()
                .filter(|(i, _)| !columns.contains(i))
                .map(|(_, (name, text))| (name.as_str(), *text))
                .collect(),
            outputs: Outputs::new(field),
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
