//! `magcal reference`: the IGRF-14 reference field along an orbit.
//!
//! Inputs: an ephemeris (`--ephemeris`: CCSDS OEM in KVN form, TLE, state-vector CSV or a CSV
//! of WGS84 geodetic positions `time,lat_deg,lon_deg,alt_km`; the form is detected unless
//! `--kind` says it; a state-vector CSV needs `--frame`, which is never guessed),
//! and a CSV of instants (`--times`, a file or `-` for standard input) with a `time` column in
//! RFC 3339 UTC, usually the telemetry itself. Optionally an IERS `finals2000A.all` or C04 file (`--eop` or `MAGCAL_EOP_FILE`) for
//! UT1 − UTC and polar motion; without it UT1 = UTC, an ITRF position error below 0.5 km.
//!
//! Output (stdout): CSV, the columns of the times file as they are (so the output of
//! `--times telemetry.csv` is calibration input), then `x_km,y_km,z_km,lat_deg,lon_deg,alt_km,
//! rx_nt,ry_nt,rz_nt,r_nt` (ITRF/ECEF position, WGS84 geodetic coordinates, field in ECEF axes
//! and its magnitude); formatted in parallel and written as it is formatted. The field is
//! computed along the track as a job computes it (`docs/architecture.md#along-the-track`):
//! for sorted, dense instants (10 Hz telemetry) the ephemeris and IGRF-14 are evaluated
//! exactly at nodes at most 10 s apart and interpolated between them, within 10⁻⁵ nT and
//! 10⁻⁸ km of the exact values (below the printed precision); other instants exactly. Or
//! with `--format json` the same plus the NED components and the inputs' description. Notes
//! about the ephemeris (e.g. a declared interpolation degree the data cannot support) go to
//! stderr as `magcal: note: …`.

use std::io::Write as _;
use std::path::PathBuf;

use rayon::prelude::*;
use serde::Serialize;

use crate::geomag::FieldModel;
use crate::geomag::igrf::Igrf14;
use crate::orbit::{EarthOrientation, Ephemeris, EphemerisKind, Frame, OrbitError};
use crate::reference::{self, ReferenceError, ReferenceSample};
use crate::tabular::CsvError;

use super::columns::{self, Selection};
use super::fixed::push_fixed;
use super::{CliError, input_name, output_error, read_input, read_text};

/// The ephemeris forms on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Kind {
    /// CCSDS OEM, KVN form.
    Oem,
    /// Two- or three-line element sets (SGP4).
    Tle,
    /// State-vector CSV `time,x_km,y_km,z_km[,vx_km_s,vy_km_s,vz_km_s]`, or geodetic
    /// positions `time,lat_deg,lon_deg,alt_km`.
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
    /// Ephemeris file: CCSDS OEM (KVN), TLE (2- or 3-line), state-vector CSV or a CSV of WGS84
    /// geodetic positions `time,lat_deg,lon_deg,alt_km`.
    #[arg(long)]
    pub ephemeris: PathBuf,
    /// Form of the ephemeris; detected from its first lines when omitted.
    #[arg(long, value_enum)]
    pub kind: Option<Kind>,
    /// Frame of a state-vector CSV: EME2000, GCRF, ICRF, ITRF or TEME (CSV only; a CSV of
    /// geodetic positions time,lat_deg,lon_deg,alt_km is ITRF and needs none).
    #[arg(long)]
    pub frame: Option<String>,
    /// CSV with a `time` column (RFC 3339 UTC), or `-` for standard input; its other columns
    /// are copied to the output (so telemetry in, calibration input out).
    #[arg(long)]
    pub times: PathBuf,
    /// IERS finals2000A.all file (UT1 − UTC, polar motion); without it UT1 = UTC.
    #[arg(long, env = "MAGCAL_EOP_FILE")]
    pub eop: Option<PathBuf>,
    /// Output format.
    #[arg(long, value_enum, default_value = "csv")]
    pub format: Format,
    /// Attitude file (CCSDS AEM, or the attitude CSV time,qw,qx,qy,qz with
    /// --attitude-frame): adds the reference field in the body frame, rbx_nt,rby_nt,rbz_nt;
    /// instants without attitude (outside its span, or in a gap) are left out and counted on
    /// stderr.
    #[arg(long)]
    pub attitude: Option<PathBuf>,
    /// Reference frame of an attitude CSV: EME2000, GCRF, ICRF or ITRF (an AEM names its own).
    #[arg(long, requires = "attitude")]
    pub attitude_frame: Option<String>,
    /// Largest distance of an instant from the nearest attitude record, s (default 10).
    #[arg(long, requires = "attitude", default_value_t = crate::attitude::body::DEFAULT_MAX_GAP_S)]
    pub max_attitude_gap_s: f64,
}

/// Runs `magcal reference`.
pub fn run(args: &Args) -> Result<(), CliError> {
    let ephemeris = load_ephemeris(args)?;
    for note in ephemeris.notes() {
        eprintln!("magcal: note: {}: {note}", args.ephemeris.display());
    }
    let times_file = input_name(&args.times);
    let text = read_text(&args.times)?;
    let segments = text.segments();
    let bad = |e: CsvError| CliError::BadInput(format!("{times_file}: {e}"));
    let (header, body) = columns::header(text.first()).map_err(bad)?;
    let time = header.require("time").map_err(bad)?;
    if let Some(clash) = OUTPUT_COLUMNS
        .iter()
        .chain(&BODY_COLUMNS)
        .find(|c| header.position(c).is_some())
    {
        return Err(bad(CsvError::at_cell(
            0,
            clash,
            "the times file already has this output column",
        )));
    }
    let selection = Selection {
        numbers: &[],
        time: Some(time),
        keep_rows: args.format == Format::Csv,
    };
    let read = columns::read(&segments, &header, body, selection).map_err(bad)?;
    if read.is_empty() {
        return Err(bad(CsvError::at_line(
            1,
            "no instants: the file has a header but no rows",
        )));
    }
    let model = Igrf14::get();
    // Along the track, as a job computes it: exact nodes at most 10 s apart, interpolated
    // between them for dense sorted instants (within 10⁻⁵ nT and 10⁻⁸ km of the exact values).
    if args.format == Format::Csv && args.attitude.is_none() {
        let track = reference::track::Track::new(&ephemeris, model, &read.times);
        if track.evaluation() != reference::track::Evaluation::Exact {
            let head = csv_head(&header, false);
            return stream_csv(&head, &read.rows, &track)
                .map_err(|e| e.into_cli(&times_file, &read.lines));
        }
    }
    let (mut samples, _) = reference::track::reference_samples(&ephemeris, model, &read.times)
        .map_err(|e| map_error(&times_file, &read.lines, e))?;
    let mut rows = read.rows;
    let body = match &args.attitude {
        None => None,
        Some(path) => {
            let (kept, body) = body_reference(args, path, &ephemeris, &samples)?;
            samples = keep(samples, &kept);
            rows = keep(rows, &kept);
            Some(body)
        }
    };
    match args.format {
        Format::Csv => {
            let mut stdout = std::io::stdout().lock();
            let head = csv_head(&header, body.is_some());
            stdout.write_all(head.as_bytes()).map_err(output_error)?;
            let starts: Vec<usize> = (0..samples.len()).step_by(PIECE_ROWS).collect();
            // Pieces are formatted in parallel, a window of them at a time, and written in order.
            for window in starts.chunks(4 * rayon::current_num_threads()) {
                let pieces: Vec<Vec<u8>> = window
                    .par_iter()
                    .map(|&start| {
                        let end = (start + PIECE_ROWS).min(samples.len());
                        let body = body.as_ref().map(|b| &b[start..end]);
                        csv_rows(&rows[start..end], &samples[start..end], body)
                    })
                    .collect();
                for piece in pieces {
                    stdout.write_all(&piece).map_err(output_error)?;
                }
            }
            stdout.flush().map_err(output_error)
        }
        Format::Json => {
            let out = json(args, &ephemeris, model, &samples, body.as_deref())?;
            super::write_stdout(out.as_bytes())
        }
    }
}

/// The CSV header line: the times file's columns, then the output columns.
fn csv_head(header: &crate::tabular::Header, with_body: bool) -> String {
    let mut head = header.names().join(",");
    for c in OUTPUT_COLUMNS.iter().chain(if with_body {
        &BODY_COLUMNS[..]
    } else {
        &[][..]
    }) {
        head.push(',');
        head.push_str(c);
    }
    head.push('\n');
    head
}

/// Why streaming the track stopped.
enum StreamError {
    /// Writing to standard output failed.
    Output(std::io::Error),
    /// The reference at an instant failed after some rows were written.
    Reference(ReferenceError),
}

impl StreamError {
    fn into_cli(self, file: &str, lines: &[usize]) -> CliError {
        match self {
            Self::Output(e) => output_error(e),
            Self::Reference(e) => map_error(file, lines, e),
        }
    }
}

/// Writes the CSV of an interpolated track piece by piece, as it is computed: pieces of
/// [`PIECE_ROWS`] instants are interpolated and formatted in parallel, a window of them at a
/// time, and written in order, so no table of the whole track is ever held and a reader at
/// the other end of a pipe works while later pieces are computed. An interpolated point
/// cannot fail except in its geodetic coordinates (a position at the centre of the Earth);
/// should that happen after rows were written, the output ends in an incomplete last line
/// (`incomplete`, no line end), which every CSV reader of magcal refuses.
fn stream_csv(
    head: &str,
    rows: &[std::borrow::Cow<'_, str>],
    track: &reference::track::Track<'_>,
) -> Result<(), StreamError> {
    super::widen_pipe(libc::STDOUT_FILENO);
    let (send, pieces) = std::sync::mpsc::sync_channel::<Vec<u8>>(PIECES_AHEAD);
    std::thread::scope(|scope| {
        // The writer empties the channel while the next window is computed, so the reader at
        // the other end of a pipe is never kept waiting for a whole window.
        let writer = scope.spawn(move || -> std::io::Result<()> {
            let mut stdout = std::io::stdout().lock();
            for piece in pieces {
                stdout.write_all(&piece)?;
            }
            stdout.flush()
        });
        let computed = compute_pieces(head, rows, track, &send);
        drop(send);
        let written = writer
            .join()
            .unwrap_or_else(|_| Err(std::io::Error::other("the output thread panicked")));
        match (written, computed) {
            (Err(e), _) => Err(StreamError::Output(e)),
            (Ok(()), Err(e)) => Err(StreamError::Reference(e)),
            (Ok(()), Ok(())) => Ok(()),
        }
    })
}

/// Pieces the computation may be ahead of the output (about 1.4 MB each). Few: on two cores
/// the reader at the other end of the pipe needs the processor time that running ahead would
/// take, and every piece held is memory that had to be faulted in fresh.
const PIECES_AHEAD: usize = 4;

/// Computes the pieces of [`stream_csv`] window by window and hands them to the output in
/// order; stops when the output has stopped (its error is the writer's to tell). A failed
/// point ends the output with `incomplete` and is the error.
fn compute_pieces(
    head: &str,
    rows: &[std::borrow::Cow<'_, str>],
    track: &reference::track::Track<'_>,
    output: &std::sync::mpsc::SyncSender<Vec<u8>>,
) -> Result<(), ReferenceError> {
    if output.send(head.as_bytes().to_vec()).is_err() {
        return Ok(());
    }
    let starts: Vec<usize> = (0..track.len()).step_by(PIECE_ROWS).collect();
    for window in starts.chunks(4 * rayon::current_num_threads()) {
        let pieces: Vec<Result<Vec<u8>, ReferenceError>> = window
            .par_iter()
            .map(|&start| {
                let end = (start + PIECE_ROWS).min(track.len());
                let points = track.points(start..end)?;
                track_rows(
                    &rows[start..end],
                    &track.times()[start..end],
                    &points,
                    start,
                )
            })
            .collect();
        for piece in pieces {
            let sent = match piece {
                Ok(text) => output.send(text),
                Err(e) => {
                    let _ = output.send(b"incomplete".to_vec());
                    return Err(e);
                }
            };
            if sent.is_err() {
                return Ok(());
            }
        }
    }
    Ok(())
}

/// The CSV lines of the track points of the instants from `first` on: the rows of the times
/// file with the output columns appended (as [`csv_rows`] writes them).
fn track_rows(
    rows: &[std::borrow::Cow<'_, str>],
    times: &[crate::time::Epoch],
    points: &[reference::track::TrackPoint],
    first: usize,
) -> Result<Vec<u8>, ReferenceError> {
    let mut out = Vec::with_capacity(points.len() * (150 + rows.first().map_or(0, |r| r.len())));
    let positions: Vec<[f64; 3]> = points.iter().map(|p| p.position_itrf_km).collect();
    let geodetics = crate::geodesy::ecef_to_geodetic_many(&positions);
    let rows = rows.iter().zip(points).zip(times).zip(geodetics);
    for (k, (((row, p), &instant), geodetic)) in rows.enumerate() {
        let geodetic = geodetic.map_err(|source| ReferenceError::Geodesy {
            index: first + k,
            instant,
            source,
        })?;
        push_row(
            &mut out,
            row,
            p.position_itrf_km,
            &geodetic,
            p.field_ecef_nt,
            p.magnitude_nt(),
        );
        out.push(b'\n');
    }
    Ok(out)
}

/// Appends a row of the times file and the ten output columns (km to 1 mm, degrees to 1e-8,
/// nT to 0.001), without the line end.
fn push_row(
    out: &mut Vec<u8>,
    row: &str,
    position_km: [f64; 3],
    geodetic: &crate::geodesy::Geodetic,
    field_nt: [f64; 3],
    magnitude_nt: f64,
) {
    out.extend_from_slice(row.as_bytes());
    for v in position_km {
        push_fixed::<6>(out, v);
    }
    push_fixed::<8>(out, geodetic.lat_deg);
    push_fixed::<8>(out, geodetic.lon_deg);
    push_fixed::<6>(out, geodetic.alt_km);
    for v in field_nt {
        push_fixed::<3>(out, v);
    }
    push_fixed::<3>(out, magnitude_nt);
}

/// Rows per piece of the parallel formatting.
const PIECE_ROWS: usize = 8192;

fn load_ephemeris(args: &Args) -> Result<Ephemeris, CliError> {
    let file = input_name(&args.ephemeris);
    let text = read_input(&args.ephemeris)?;
    let kind = match args.kind {
        Some(k) => EphemerisKind::from(k),
        None => EphemerisKind::detect(&text).ok_or_else(|| {
            CliError::BadInput(format!(
                "{file}: cannot tell the ephemeris form (not an OEM, a TLE, a CSV with time,x_km,... or one with time,lat_deg,lon_deg,alt_km); give --kind oem|tle|csv"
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
        (EphemerisKind::Csv, None) if Ephemeris::csv_needs_frame(&text) => {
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

/// The CSV columns appended to the columns of the times file
/// (`docs/formats.md#reference-and-field-csv`).
pub const OUTPUT_COLUMNS: [&str; 10] = [
    "x_km", "y_km", "z_km", "lat_deg", "lon_deg", "alt_km", "rx_nt", "ry_nt", "rz_nt", "r_nt",
];

/// The columns `--attitude` adds: the reference field in the body frame, nT.
pub const BODY_COLUMNS: [&str; 3] = ["rbx_nt", "rby_nt", "rbz_nt"];

/// The elements of `v` whose `kept` flag is set.
fn keep<T>(v: Vec<T>, kept: &[bool]) -> Vec<T> {
    v.into_iter()
        .zip(kept)
        .filter(|(_, k)| **k)
        .map(|(x, _)| x)
        .collect()
}

/// The body-frame reference of `samples` through the attitude file at `path`: which samples
/// have attitude, and their body-frame fields in order. Counts of those left out go to stderr.
fn body_reference(
    args: &Args,
    path: &std::path::Path,
    ephemeris: &Ephemeris,
    samples: &[ReferenceSample],
) -> Result<(Vec<bool>, Vec<[f64; 3]>), CliError> {
    use crate::attitude::body::{BodyOptions, reference_samples_to_body};
    let file = input_name(path);
    let text = read_input(path)?;
    let frame = match &args.attitude_frame {
        None => None,
        Some(name) => Some(crate::attitude::supported_frame(name).ok_or_else(|| {
            CliError::BadInput(format!(
                "--attitude-frame {name:?}: unknown frame (expected EME2000, GCRF, ICRF or ITRF)"
            ))
        })?),
    };
    let history = crate::attitude::parse_attitude(&text, frame)
        .map_err(|e| CliError::BadInput(format!("{file}: {e}")))?;
    let options = BodyOptions {
        max_gap_s: args.max_attitude_gap_s,
        ..BodyOptions::default()
    };
    let body =
        reference_samples_to_body(&history, ephemeris.earth_orientation(), samples, &options)
            .map_err(|e| CliError::BadInput(format!("{file}: {e}")))?;
    if body.outside_span + body.in_gap > 0 {
        eprintln!(
            "magcal: note: {file}: {} instants outside the attitude span and {} farther than {} s from an attitude record are left out",
            body.outside_span, body.in_gap, options.max_gap_s
        );
    }
    if body.used == 0 {
        return Err(CliError::BadInput(format!(
            "{file}: no instant of the times file has attitude"
        )));
    }
    let kept: Vec<bool> = body.field_body_nt.iter().map(Option::is_some).collect();
    let fields = body.field_body_nt.into_iter().flatten().collect();
    Ok((kept, fields))
}

/// The CSV header when the times file has only the `time` column.
pub const CSV_HEADER: &str = "time,x_km,y_km,z_km,lat_deg,lon_deg,alt_km,rx_nt,ry_nt,rz_nt,r_nt";

/// The CSV lines of `samples`: each the row of the times file, then the output columns (km to
/// 1 mm, degrees to 1e-8, nT to 0.001).
fn csv_rows(
    rows: &[std::borrow::Cow<'_, str>],
    samples: &[ReferenceSample],
    body: Option<&[[f64; 3]]>,
) -> Vec<u8> {
    let mut out = Vec::with_capacity(samples.len() * (180 + rows.first().map_or(0, |r| r.len())));
    for (k, (row, s)) in rows.iter().zip(samples).enumerate() {
        push_row(
            &mut out,
            row,
            s.position_itrf_km,
            &s.geodetic,
            s.field_ecef_nt,
            s.magnitude_nt,
        );
        if let Some(b) = body.and_then(|b| b.get(k)) {
            for v in b {
                push_fixed::<3>(&mut out, *v);
            }
        }
        out.push(b'\n');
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
    #[serde(skip_serializing_if = "Option::is_none")]
    field_body_nt: Option<[f64; 3]>,
}

fn json(
    args: &Args,
    ephemeris: &Ephemeris,
    model: &dyn FieldModel,
    samples: &[ReferenceSample],
    body: Option<&[[f64; 3]]>,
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
            .enumerate()
            .map(|(k, s)| JsonSample {
                time: s.time.to_rfc3339(),
                position_itrf_km: s.position_itrf_km,
                lat_deg: s.geodetic.lat_deg,
                lon_deg: s.geodetic.lon_deg,
                alt_km: s.geodetic.alt_km,
                field_ecef_nt: s.field_ecef_nt,
                field_ned_nt: s.field_ned_nt,
                r_nt: s.magnitude_nt,
                field_body_nt: body.and_then(|b| b.get(k).copied()),
            })
            .collect(),
    };
    let mut text =
        serde_json::to_string_pretty(&doc).map_err(|e| CliError::Failed(e.to_string()))?;
    text.push('\n');
    Ok(text)
}
