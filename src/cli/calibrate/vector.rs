//! `magcal calibrate --method vector`: the attitude-aided vector fit.
//!
//! Columns: `bx_nt,by_nt,bz_nt` (sensor frame), `rbx_nt,rby_nt,rbz_nt` (the reference field
//! in the body frame, as `magcal reference --attitude` writes it), the channels named by
//! `--aux`, and `time` (RFC 3339) when `--time-shift` is given. Other columns are ignored.

use crate::calibration::flight::{FlightError, ModelOptions};
use crate::calibration::{
    CalibrationError, Noise, VectorCalibration, VectorData, VectorError, VectorOptions,
    VectorSample, calibrate_vector,
};
use crate::tabular::CsvError;

use super::super::columns::{self, Selection};
use super::super::{CliError, TextOrJson, input_name, read_text};
use super::{Args, check_enough, map_error, options, report};

/// The body-frame reference columns.
pub const BODY_COLUMNS: [&str; 3] = ["rbx_nt", "rby_nt", "rbz_nt"];

fn read(segments: &[&str], vector: &VectorOptions) -> Result<(VectorData, Vec<usize>), CsvError> {
    let (header, body) = columns::header(segments.first().copied().unwrap_or_default())?;
    let mut numbers = vec![
        header.require("bx_nt")?,
        header.require("by_nt")?,
        header.require("bz_nt")?,
    ];
    for name in BODY_COLUMNS {
        numbers.push(header.position(name).ok_or_else(|| {
            CsvError::at_cell(
                0,
                name,
                "missing: the vector method needs the body-frame reference rbx_nt,rby_nt,rbz_nt (magcal reference --attitude writes it)",
            )
        })?);
    }
    for a in &vector.aux {
        numbers.push(header.position(&a.name).ok_or_else(|| {
            CsvError::at_cell(0, &a.name, "missing: the channel is named by --aux")
        })?);
    }
    let time = if vector.time_shift {
        Some(header.position("time").ok_or_else(|| {
            CsvError::at_cell(0, "time", "missing: --time-shift needs the time tags")
        })?)
    } else {
        None
    };
    let selection = Selection {
        numbers: &numbers,
        time,
        keep_rows: false,
    };
    let mut c = columns::read(segments, &header, body, selection)?;
    let n = c.len();
    if n == 0 {
        return Err(CsvError::at_line(0, "no data rows after the header"));
    }
    let mut samples = Vec::with_capacity(n);
    for k in 0..n {
        let at = |i: usize| c.numbers[i][k];
        let reference_body = [at(3), at(4), at(5)];
        if reference_body == [0.0; 3] {
            return Err(CsvError::at_line(
                c.lines[k],
                "body-frame reference is zero",
            ));
        }
        samples.push(VectorSample {
            measured: [at(0), at(1), at(2)],
            reference_body,
        });
    }
    let channels = vector
        .aux
        .iter()
        .enumerate()
        .map(|(j, a)| crate::calibration::flight::Channel {
            name: a.name.clone(),
            values: std::mem::take(&mut c.numbers[6 + j]),
        })
        .collect();
    let mut time_s = Vec::new();
    if vector.time_shift {
        let t0 = c.times[0];
        time_s = c.times.iter().map(|t| t.seconds_since(t0)).collect();
    }
    Ok((
        VectorData {
            samples,
            time_s,
            channels,
        },
        c.lines,
    ))
}

/// Runs the vector fit of `magcal calibrate`.
pub(super) fn run(args: &Args, model: &ModelOptions) -> Result<(), CliError> {
    if !model.aux_scale.is_empty()
        || model.external != crate::calibration::flight::ExternalModel::None
        || model.max_magnetic_latitude_deg.is_some()
        || model.mask_channel.is_some()
    {
        return Err(CliError::BadInput(
            "--method vector takes --aux and --time-shift; --aux-scale, --external, --max-magnetic-latitude-deg and --mask-channel need --method consistent".into(),
        ));
    }
    let vector = VectorOptions {
        aux: model.aux.clone(),
        time_shift: args.time_shift,
    };
    let file = input_name(&args.input);
    let text = read_text(&args.input)?;
    let (data, lines) =
        read(&text.segments(), &vector).map_err(|e| CliError::BadInput(format!("{file}: {e}")))?;
    check_enough(&file, data.samples.len(), args.fit)?;
    let opts = options(args)?;
    let noise = match args.sigma_nt {
        Some(sigma) => Noise::Isotropic { sigma },
        None => Noise::Unknown,
    };
    let result = calibrate_vector(&data, noise, &opts, &vector)
        .map_err(|e| map_vector_error(&file, &lines, e))?;
    let out = match args.format {
        TextOrJson::Json => {
            serde_json::to_string_pretty(&result).map_err(|e| CliError::Failed(e.to_string()))?
        }
        TextOrJson::Text => text_report(&result),
    };
    super::super::print_line(&out)
}

fn map_vector_error(file: &str, lines: &[usize], e: VectorError) -> CliError {
    let line = |index: usize| lines.get(index).copied().unwrap_or(0);
    match e {
        VectorError::Calibration(
            c @ (CalibrationError::NotConverged { .. }
            | CalibrationError::NotPositiveDefinite { .. }
            | CalibrationError::SingularInformation { .. }
            | CalibrationError::Degenerate { .. }),
        ) => CliError::Failed(format!("{file}: {c}")),
        VectorError::Calibration(c) | VectorError::Scalar(FlightError::Calibration(c)) => {
            map_error(file, lines, c)
        }
        VectorError::NonFinite { what, index } => CliError::BadInput(format!(
            "{file}: line {}: {what} is not finite",
            line(index)
        )),
        VectorError::TimeNotIncreasing { index } => CliError::BadInput(format!(
            "{file}: line {}, column \"time\": the time tags must increase for --time-shift",
            line(index)
        )),
        VectorError::NoRotation { .. } => CliError::Failed(format!("{file}: {e}")),
        other => CliError::BadInput(format!("{file}: {other}")),
    }
}

fn text_report(v: &VectorCalibration) -> String {
    use std::fmt::Write as _;
    let mut s = report(&v.calibration);
    let m = &v.misalignment;
    let _ = write!(
        s,
        "\nmisalignment (sensor to body): angle {:.6} deg, rotation vector [{:.6}, {:.6}, {:.6}] deg, 3-sigma [{:.2e}, {:.2e}, {:.2e}] deg",
        m.angle_deg,
        m.rotation_vector_deg[0],
        m.rotation_vector_deg[1],
        m.rotation_vector_deg[2],
        m.sigma3_deg[0],
        m.sigma3_deg[1],
        m.sigma3_deg[2]
    );
    for a in &v.aux {
        let _ = write!(
            s,
            "\naux {} (reference {}): coupling {:?} nT/unit (sensor axes), 3-sigma {:?}",
            a.name, a.reference, a.bias_nt_per_unit, a.sigma3
        );
    }
    if let (Some(dt), Some(s3)) = (v.time_shift_s, v.time_shift_sigma3_s) {
        let _ = write!(s, "\ntime shift: {dt:.6} s (3-sigma {s3:.2e} s)");
    }
    let r = v.residual_rms_nt;
    let _ = write!(
        s,
        "\nresidual rms per body axis: [{:.3}, {:.3}, {:.3}] nT",
        r[0], r[1], r[2]
    );
    if let Some(c) = &v.scalar_check {
        let _ = write!(
            s,
            "\nscalar check: largest difference from the consistent scalar fit {:.2} sigma ({})",
            c.max_abs_z, c.parameter
        );
    }
    s
}
