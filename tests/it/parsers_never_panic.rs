//! Every parser on hostile input: it never panics, and when it rejects the input the error
//! names the place (the line, the field or column, or the byte offset).
//!
//! Inputs are arbitrary text (multi-byte characters included, the cause of the `split_offset`
//! panic) and valid inputs with a stretch replaced by arbitrary text or bytes, so the parsers are
//! pushed past their first line. The fuzz targets in `fuzz/` explore the same entry points for
//! longer; these properties keep the guarantee in the stable test suite.

use std::io::Cursor;

use magcal::attitude::AttitudeError;
use magcal::jobs::cron::CronSchedule;
use magcal::orbit::eop::parse_iers;
use magcal::orbit::{EarthOrientation, Ephemeris, Frame, OrbitError};
use magcal::tabular::{CsvError, Table, content_lines};
use magcal::telemetry::cdr::{CdrError, decode_magnetic_field};
use magcal::telemetry::csv::CsvTelemetry;
use magcal::telemetry::json::{NdjsonTelemetry, parse_array};
use magcal::telemetry::mcap::{McapError, McapOptions, read_mcap};
use magcal::telemetry::{AuxColumns, LineSplitter, TelemetryError};
use magcal::time::{Epoch, TimeError};
use proptest::prelude::*;

/// Text with ASCII, punctuation the parsers split on, and multi-byte characters.
fn hostile_text(max: usize) -> impl Strategy<Value = String> {
    proptest::collection::vec(
        prop_oneof![
            4 => proptest::char::range(' ', '~'),
            2 => prop::sample::select(vec![
                ',', '\n', '\r', ':', '-', '+', '.', 'T', 'Z', '=', '#', '"', '[', ']', '{', '}',
            ]),
            1 => prop::sample::select(vec!['é', 'ñ', '€', '𝔸', '\u{0}', '\u{feff}', '٣']),
            1 => any::<char>(),
        ],
        0..max,
    )
    .prop_map(|chars| chars.into_iter().collect())
}

/// `seed` with the characters `start..start + len` (positions taken modulo its length)
/// replaced by `insert`.
fn splice(seed: &str, start: usize, len: usize, insert: &str) -> String {
    let chars: Vec<char> = seed.chars().collect();
    let start = start % (chars.len() + 1);
    let end = (start + len).min(chars.len());
    let mut out: String = chars[..start].iter().collect();
    out.push_str(insert);
    out.extend(&chars[end..]);
    out
}

/// A valid `seed` with a random stretch replaced by hostile text.
fn mutated(seed: &'static str) -> impl Strategy<Value = String> {
    (any::<usize>(), 0usize..12, hostile_text(12))
        .prop_map(move |(start, len, insert)| splice(seed, start, len, &insert))
}

/// A valid binary `seed` with up to 4 bytes overwritten and possibly truncated.
fn mutated_bytes(seed: Vec<u8>) -> impl Strategy<Value = Vec<u8>> {
    (
        proptest::collection::vec((any::<usize>(), any::<u8>()), 1..4),
        any::<usize>(),
        any::<bool>(),
    )
        .prop_map(move |(edits, cut, truncate)| {
            let mut bytes = seed.clone();
            for (at, value) in edits {
                let i = at % bytes.len();
                bytes[i] = value;
            }
            if truncate {
                bytes.truncate(cut % (bytes.len() + 1));
            }
            bytes
        })
}

fn names_a_line(text: &str) -> bool {
    text.contains("line ")
}

fn assert_time_error_names_text(e: &TimeError, text: &str) {
    let shown = e.to_string();
    assert!(shown.contains(&format!("{text:?}")), "{shown}");
}

fn assert_csv_error_located(e: &CsvError, input_has_lines: bool) {
    if input_has_lines {
        assert!(e.line >= 1, "{e:?}");
        assert!(
            e.to_string().starts_with(&format!("line {}", e.line)),
            "{e}"
        );
    }
}

fn assert_orbit_error_located(e: &OrbitError) {
    let shown = e.to_string();
    match e {
        OrbitError::Parse { line, .. } | OrbitError::Eop { line, .. } => {
            assert!(shown.contains(&format!("line {line}")), "{shown}")
        }
        OrbitError::Csv(c) => assert!(
            c.line >= 1 || c.column.is_some() || c.message.starts_with("empty input"),
            "{shown}"
        ),
        // Errors about instants name the instant, and the span it falls outside.
        OrbitError::OutsideSpan { .. }
        | OrbitError::InGap { .. }
        | OrbitError::Propagation { .. }
        | OrbitError::TimeScale(_) => {
            panic!("a parse error without a line: {shown}")
        }
    }
}

const OEM: &str = include_str!("../data/ephemeris/sample_oem.txt");
const AEM_V1: &str = "CCSDS_AEM_VERS = 1.0\nCREATION_DATE = 2026-06-01T00:00:00\nORIGINATOR = MAGCAL\n\
     META_START\nOBJECT_NAME = SAT\nOBJECT_ID = 2026-001A\nREF_FRAME_A = EME2000\nREF_FRAME_B = SC_BODY_1\n\
     ATTITUDE_DIR = B2A\nTIME_SYSTEM = TAI\nSTART_TIME = 2026-152T00:00:00\nUSEABLE_START_TIME = 2026-06-01T00:00:01\n\
     STOP_TIME = 2026-06-01T00:00:02\nATTITUDE_TYPE = QUATERNION/RATE\nQUATERNION_TYPE = FIRST\nMETA_STOP\n\
     DATA_START\n2026-06-01T00:00:00 1 0 0 0 0.1 0.2 0.3\n2026-06-01T00:00:02 0.7071067811865476 0 0.7071067811865476 0 0 0 0\nDATA_STOP\n";
const AEM_V2: &str = "CCSDS_AEM_VERS = 2.0\nCREATION_DATE = 2026-06-01T00:00:00\nORIGINATOR = MAGCAL\nMESSAGE_ID = X\n\
     META_START\nOBJECT_NAME = SAT\nOBJECT_ID = 2026-001A\nREF_FRAME_A = SC_BODY_1\nREF_FRAME_B = ITRF2014\n\
     TIME_SYSTEM = UTC\nSTART_TIME = 2026-06-01T00:00:00\nSTOP_TIME = 2026-06-01T00:00:02\n\
     ATTITUDE_TYPE = QUATERNION/DERIVATIVE\nMETA_STOP\nDATA_START\n\
     2026-06-01T00:00:00 0 0 0 1 0 0 0 0\n2026-06-01T00:00:02 0 0 0.6 0.8 0 0 0 0\nDATA_STOP\n\
     META_START\nOBJECT_NAME = SAT\nOBJECT_ID = 2026-001A\nREF_FRAME_A = GCRF\nREF_FRAME_B = SC_BODY_1\n\
     TIME_SYSTEM = UTC\nSTART_TIME = 2026-06-01T00:00:02\nSTOP_TIME = 2026-06-01T00:00:03\n\
     ATTITUDE_TYPE = QUATERNION\nMETA_STOP\nDATA_START\n2026-06-01T00:00:03 0 0 0 1\nDATA_STOP\n";
const ATTITUDE_CSV: &str = "time,qw,qx,qy,qz\n2026-06-01T00:00:00Z,1,0,0,0\n\
     2026-06-01T00:00:01.5Z,0.70710678,0,0,0.70710678\n";
const OEM_XML: &str = include_str!("../data/ephemeris/sample_oem.xml");
const TELEMETRY: &str = "time,bx_nt,by_nt,bz_nt\n2026-06-01T00:00:00Z,7269.016,2819.758,26588.308\n\
     2026-06-01T00:00:10Z,4667.759,5460.360,26774.553\n2026-06-01T00:00:20+01:00,1,2,3\n";
const NDJSON: &str = "{\"time\":\"2026-06-01T00:00:00Z\",\"b_nt\":[1,2,3]}\n\n\
     {\"time\":\"2026-06-01T00:00:10Z\",\"b_nt\":[4,5,6],\"x\":1}\n";
const JSON: &str = "[{\"time\":\"2026-06-01T00:00:00Z\",\"b_nt\":[1,2,3]},\n\
     {\"time\":\"2026-06-01T00:00:10.5Z\",\"b_nt\":[4,5,6]}]";
const TELEMETRY_AUX: &str = "time,bx_nt,by_nt,bz_nt,temp_c,mtq_on\n\
     2026-06-01T00:00:00Z,7269.016,2819.758,26588.308,21.5,0\n\
     2026-06-01T00:00:10Z,4667.759,5460.360,26774.553,,1\n";
const NDJSON_AUX: &str = "{\"time\":\"2026-06-01T00:00:00Z\",\"b_nt\":[1,2,3],\"aux\":{\"temp_c\":21.5}}\n\
     {\"time\":\"2026-06-01T00:00:10Z\",\"b_nt\":[4,5,6],\"aux\":{\"mtq_on\":1,\"temp_c\":-2e-3}}\n";
const JSON_AUX: &str = "[{\"time\":\"2026-06-01T00:00:00Z\",\"b_nt\":[1,2,3],\"aux\":{\"temp_c\":21.5}},\n\
     {\"time\":\"2026-06-01T00:00:10.5Z\",\"b_nt\":[4,5,6]}]";
const TLE: &str = "ISS (ZARYA)\n1 25544U 98067A   08264.51782528 -.00002182  00000-0 -11606-4 0  2927\n\
     2 25544  51.6416 247.4627 0006703 130.5360 325.0288 15.72125391563537\n";
const STATE_VECTORS: &str = "time,x_km,y_km,z_km,vx_km_s,vy_km_s,vz_km_s\n\
     2026-01-01T00:00:00Z,6778,0,0,0,5,5.8\n2026-01-01T00:01:00Z,6770,300,350,-0.4,5,5.8\n\
     2026-01-01T00:02:00Z,6740,600,690,-0.8,5,5.7\n";
const FINALS: &str = "161231 57753.00 I  0.017591 0.000100  0.283226 0.000100  I 0.5935430 0.0001000  1.0000 0.0001  I     0.160    0.000     0.201    0.000\n\
                      17 1 1 57754.00 I  0.017026 0.000100  0.283690 0.000100  I-0.4074680 0.0001000  1.0000 0.0001  I     0.166    0.000     0.220    0.000\n";

/// An EOP 14 C04 text: header lines, then two rows (values made up).
const C04_14: &str = " EOP (IERS) 14 C04 TIME SERIES  consistent with ITRF 2014 - sampled at 0h UTC\n\
 Reference Precession-Nutation Model: IAU 2000\n\
\n\
2016  12  31  57753   0.017591   0.283226   0.5935430   0.0012000   0.000160  -0.000050   0.000030   0.000030  0.0000100  0.0000100    0.000060    0.000060\n\
2017   1   1  57754   0.017026   0.283690  -0.4074680   0.0012000   0.000166  -0.000050   0.000030   0.000030  0.0000100  0.0000100    0.000060    0.000060\n";

/// An EOP 20 C04 text: `#` header lines, then two rows (values made up).
const C04_20: &str = "# EOP (IERS) 20 C04 TIME SERIES  consistent with ITRF 2020 - sampled at 0h UTC\n\
# Reference Precession-Nutation Model: IAU 2000\n\
2020   1   1   0  58849.00    0.076600    0.280000  -0.1771000    0.000100    0.000200    0.000000    0.000000   0.0010000    0.000030    0.000030   0.0000100    0.000030    0.000030    0.000030    0.000030   0.0000100\n\
2020   1   2   0  58850.00    0.075100    0.280000  -0.1776000    0.000100   -0.000300    0.000000    0.000000   0.0010000    0.000030    0.000030   0.0000100    0.000030    0.000030    0.000030    0.000030   0.0000100\n";

fn read_lines(
    text: &[u8],
    mut f: impl FnMut(usize, &str) -> Result<(), TelemetryError>,
) -> Result<(), TelemetryError> {
    let mut s = LineSplitter::new();
    let (a, b) = text.split_at(text.len() / 2);
    s.push(a, &mut f)?;
    s.push(b, &mut f)?;
    s.finish(&mut f)
}

fn assert_telemetry_error_located(e: &TelemetryError) {
    let shown = e.to_string();
    match e {
        TelemetryError::Empty => {}
        TelemetryError::Json { location, .. } => assert!(
            location.starts_with("line ") || location.starts_with("element "),
            "{shown}"
        ),
        _ => assert!(names_a_line(&shown), "{shown}"),
    }
}

/// The channels of `n` samples: one value per sample in every column, finite or NaN (absent).
fn assert_aux_consistent(aux: &AuxColumns, n: usize) {
    if aux.is_empty() {
        return;
    }
    assert_eq!(aux.rows(), n);
    for c in aux.channels() {
        assert_eq!(c.values.len(), n, "{}", c.name);
        assert!(
            c.values.iter().all(|v| v.is_finite() || v.is_nan()),
            "{}",
            c.name
        );
    }
}

fn assert_attitude_error_located(e: &AttitudeError, text: &str) {
    let shown = e.to_string();
    match e {
        AttitudeError::Parse { line, .. } => {
            assert!(shown.starts_with(&format!("line {line}")), "{shown}");
            assert!(*line <= text.split('\n').count(), "{shown}");
        }
        AttitudeError::Csv(c) => assert_csv_error_located(c, content_lines(text).next().is_some()),
        AttitudeError::LengthMismatch { .. } | AttitudeError::Option(_) => {
            panic!("a parse error without a line: {shown}")
        }
    }
}

/// An Imu (or QuaternionStamped) CDR message.
fn attitude_cdr_seed(imu: bool) -> Vec<u8> {
    use magcal::attitude::Quaternion;
    use magcal::telemetry::cdr_attitude::{OrientationMsg, encode_orientation};
    let msg = OrientationMsg {
        stamp_sec: 1_780_000_000,
        stamp_nanosec: 5,
        frame_id: "body".into(),
        orientation: Quaternion::new(0.5, 0.5, -0.5, 0.5),
        no_orientation: false,
    };
    encode_orientation(&msg, imu.then_some(0.0))
}

/// A small MCAP with a QuaternionStamped topic `/att` (lz4 chunks).
fn attitude_mcap_seed() -> Vec<u8> {
    use crate::mcap_util::{ChannelSpec, MsgSpec, ros2_options, write_mcap};
    let channel = ChannelSpec {
        topic: "/att",
        schema_name: "geometry_msgs/msg/QuaternionStamped",
        schema_encoding: "ros2msg",
        schema_data: b"std_msgs/Header header\ngeometry_msgs/Quaternion quaternion\n".to_vec(),
        message_encoding: "cdr",
    };
    let messages: Vec<MsgSpec> = (0..3)
        .map(|k| {
            let mut data = attitude_cdr_seed(false);
            data[4] = k as u8;
            MsgSpec {
                channel: 0,
                log_time: 1_780_000_000_000_000_000 + k,
                data,
            }
        })
        .collect();
    write_mcap(
        ros2_options(Some(mcap::Compression::Lz4)),
        &[channel],
        &messages,
    )
}

/// The attitude seeds are valid inputs, so their mutations reach past the first line.
#[test]
fn attitude_seeds_are_valid() {
    let v1 = magcal::attitude::aem::parse(AEM_V1).unwrap();
    assert_eq!(v1.history.record_count(), 2);
    let v2 = magcal::attitude::aem::parse(AEM_V2).unwrap();
    assert_eq!(v2.history.segments().len(), 2);
    magcal::attitude::csv::parse(ATTITUDE_CSV, Frame::Eme2000).unwrap();
    let options = magcal::telemetry::mcap::attitude::AttitudeMcapOptions::new("/att", Frame::Gcrf);
    let got = magcal::telemetry::mcap::attitude::read_mcap_attitude(
        Cursor::new(attitude_mcap_seed()),
        &options,
    )
    .unwrap();
    assert_eq!(got.messages, 3);
}

fn mcap_fixture(name: &str) -> Vec<u8> {
    std::fs::read(format!(
        "{}/tests/data/mcap/{name}",
        env!("CARGO_MANIFEST_DIR")
    ))
    .unwrap()
}

fn assert_mcap_error_located(e: &McapError) {
    let shown = e.to_string();
    match e {
        McapError::Format { .. }
        | McapError::Record { .. }
        | McapError::Io { .. }
        | McapError::UnknownChannel { .. }
        | McapError::AfterDataEnd { .. }
        | McapError::TooLarge { .. } => assert!(shown.contains("byte"), "{shown}"),
        McapError::Message { .. } => assert!(shown.contains("message "), "{shown}"),
        McapError::Channel { .. } => assert!(shown.contains("(id "), "{shown}"),
        McapError::StampsRepeat { .. } => assert!(shown.contains("on topic "), "{shown}"),
        // Whole-file verdicts: nothing more local to name.
        McapError::Statistics(_)
        | McapError::NoMagnetometer { .. }
        | McapError::SeveralTopics { .. }
        | McapError::TopicNotFound { .. }
        | McapError::TopicNotMagnetometer { .. }
        | McapError::Mapping(_) => {}
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn rfc3339_never_panics_and_names_the_text(
        text in prop_oneof![hostile_text(40), mutated("2026-06-01T00:00:00.125+02:30")]
    ) {
        match Epoch::parse_rfc3339(&text) {
            Ok(e) => prop_assert_eq!(Epoch::parse_rfc3339(&e.to_rfc3339()), Ok(e)),
            Err(e) => assert_time_error_names_text(&e, &text),
        }
    }

    #[test]
    fn ccsds_never_panics_and_names_the_text(
        text in prop_oneof![hostile_text(40), mutated("2026-152T00:00:00.000000001Z")]
    ) {
        if let Err(e) = Epoch::parse_ccsds(&text) {
            assert_time_error_names_text(&e, &text);
        }
    }

    #[test]
    fn tabular_csv_never_panics_and_names_line_and_column(
        text in prop_oneof![hostile_text(120), mutated(TELEMETRY)]
    ) {
        match Table::parse(&text) {
            Err(e) => assert_csv_error_located(&e, content_lines(&text).next().is_some()),
            Ok(table) => {
                for record in table.records() {
                    match record {
                        Err(e) => assert_csv_error_located(&e, true),
                        Ok(r) => {
                            for i in 0..r.fields().len() {
                                for e in [r.finite(i).err(), r.epoch(i).err()].into_iter().flatten() {
                                    prop_assert_eq!(e.line, r.line());
                                    prop_assert!(e.column.is_some(), "{}", e);
                                }
                            }
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn telemetry_csv_never_panics_and_names_the_line(
        text in prop_oneof![hostile_text(120), mutated(TELEMETRY)]
    ) {
        let mut reader = CsvTelemetry::new();
        let result = read_lines(text.as_bytes(), |n, line| {
            reader.line(n, line)?;
            Ok(())
        });
        if let Err(e) = result {
            assert_telemetry_error_located(&e);
        }
        if let Err(e) = magcal::telemetry::csv::parse(&text) {
            assert_csv_error_located(&e, content_lines(&text).next().is_some());
        }
    }

    #[test]
    fn ndjson_never_panics_and_names_the_line(
        text in prop_oneof![hostile_text(120), mutated(NDJSON)]
    ) {
        let mut reader = NdjsonTelemetry::new();
        let result = read_lines(text.as_bytes(), |n, line| {
            reader.line(n, line)?;
            Ok(())
        });
        if let Err(e) = result {
            assert_telemetry_error_located(&e);
        }
    }

    #[test]
    fn telemetry_channels_never_panic_and_stay_aligned(
        text in prop_oneof![hostile_text(120), mutated(TELEMETRY_AUX), mutated(NDJSON_AUX)]
    ) {
        let mut csv = CsvTelemetry::new();
        let mut n = 0;
        let result = read_lines(text.as_bytes(), |line, t| {
            n += usize::from(csv.line(line, t)?.is_some());
            Ok(())
        });
        match result {
            Err(e) => assert_telemetry_error_located(&e),
            Ok(()) => assert_aux_consistent(csv.aux(), n),
        }
        let mut ndjson = NdjsonTelemetry::new();
        let mut n = 0;
        let result = read_lines(text.as_bytes(), |line, t| {
            n += usize::from(ndjson.line(line, t)?.is_some());
            Ok(())
        });
        match result {
            Err(e) => assert_telemetry_error_located(&e),
            Ok(()) => assert_aux_consistent(ndjson.aux(), n),
        }
        match parse_array(text.as_bytes()) {
            Err(e) => assert_telemetry_error_located(&e),
            Ok(b) => assert_aux_consistent(&b.aux, b.samples.len()),
        }
    }

    #[test]
    fn json_array_with_channels_never_panics(text in mutated(JSON_AUX)) {
        match parse_array(text.as_bytes()) {
            Err(e) => assert_telemetry_error_located(&e),
            Ok(b) => assert_aux_consistent(&b.aux, b.samples.len()),
        }
    }

    #[test]
    fn channel_values_read_back_bit_for_bit(
        values in proptest::collection::vec(
            proptest::option::of(any::<f64>().prop_filter("finite", |v| v.is_finite())),
            1..20,
        )
    ) {
        let mut csv = String::from("time,bx_nt,by_nt,bz_nt,temp_c\n");
        let mut nd = String::new();
        for (k, v) in values.iter().enumerate() {
            let t = Epoch::from_unix_ns(1_780_000_000_000_000_000 + k as i64);
            let cell = v.map(|v| v.to_string()).unwrap_or_default();
            csv.push_str(&format!("{t},1,2,3,{cell}\n"));
            let aux = v.map(|v| serde_json::json!({"temp_c": v})).unwrap_or(serde_json::Value::Null);
            nd.push_str(&serde_json::json!({"time": t.to_rfc3339(), "b_nt": [1, 2, 3], "aux": aux}).to_string());
            nd.push('\n');
        }
        let from_csv = magcal::telemetry::csv::parse(&csv).unwrap();
        let mut reader = NdjsonTelemetry::new();
        read_lines(nd.as_bytes(), |n, line| {
            reader.line(n, line)?;
            Ok(())
        })
        .unwrap();
        let want: Vec<Option<u64>> = values.iter().map(|v| v.map(f64::to_bits)).collect();
        for aux in [&from_csv.aux, reader.aux()] {
            let got: Vec<Option<u64>> = (0..values.len())
                .map(|k| aux.row(k).next().map(|(_, v)| v.to_bits()))
                .collect();
            prop_assert_eq!(&got, &want);
        }
    }

    #[test]
    fn json_array_never_panics_and_names_line_or_element(
        text in prop_oneof![hostile_text(120), mutated(JSON)]
    ) {
        if let Err(e) = parse_array(text.as_bytes()) {
            assert_telemetry_error_located(&e);
        }
    }

    #[test]
    fn oem_never_panics_and_names_the_line(
        text in prop_oneof![hostile_text(200), mutated(OEM), mutated(OEM_XML)]
    ) {
        match Ephemeris::from_oem(&text) {
            Err(e) => assert_orbit_error_located(&e),
            Ok(eph) => {
                let _ = eph.position_itrf_km(Epoch::from_unix_ns(1_767_225_630_000_000_000));
            }
        }
    }

    #[test]
    fn aem_never_panics_and_names_the_line(
        text in prop_oneof![hostile_text(200), mutated(AEM_V1), mutated(AEM_V2)]
    ) {
        match magcal::attitude::aem::parse(&text) {
            Err(e) => assert_attitude_error_located(&e, &text),
            Ok(aem) => {
                let (start, _) = aem.history.span();
                let _ = aem.history.attitude_at(start, 1_000_000_000);
            }
        }
    }

    #[test]
    fn attitude_csv_never_panics_and_names_line_and_column(
        text in prop_oneof![hostile_text(120), mutated(ATTITUDE_CSV)]
    ) {
        if let Err(e) = magcal::attitude::csv::parse(&text, Frame::Eme2000) {
            assert_attitude_error_located(&e, &text);
        }
    }

    #[test]
    fn tle_never_panics_and_names_the_line(
        text in prop_oneof![hostile_text(200), mutated(TLE)]
    ) {
        match Ephemeris::from_tle(&text) {
            Err(e) => assert_orbit_error_located(&e),
            Ok(eph) => {
                let _ = eph.position_itrf_km(Epoch::from_unix_ns(1_222_000_000_000_000_000));
            }
        }
    }

    #[test]
    fn state_vectors_never_panic_and_name_line_and_column(
        text in prop_oneof![hostile_text(200), mutated(STATE_VECTORS)]
    ) {
        if let Err(e) = Ephemeris::from_state_vectors_csv(&text, Frame::Gcrf) {
            assert_orbit_error_located(&e);
        }
    }

    #[test]
    fn eop_never_panics_and_names_the_line(
        text in prop_oneof![hostile_text(200), mutated(FINALS)]
    ) {
        match EarthOrientation::from_finals2000a(&text) {
            Err(e) => assert_orbit_error_located(&e),
            Ok(eop) => {
                let _ = eop.at(Epoch::from_unix_ns(1_483_185_600_000_000_000), 36);
            }
        }
    }

    #[test]
    fn iers_eop_never_panics_and_names_the_line(
        text in prop_oneof![hostile_text(200), mutated(FINALS), mutated(C04_14), mutated(C04_20)]
    ) {
        match parse_iers(&text) {
            Err(e) => assert_orbit_error_located(&e),
            Ok((_, eop)) => {
                prop_assert!(eop.row_count() >= 1);
                let _ = eop.table_span();
                let _ = eop.at(Epoch::from_unix_ns(1_577_923_200_000_000_000), 37);
            }
        }
        if let Err(e) = EarthOrientation::from_c04(&text) {
            assert_orbit_error_located(&e);
        }
    }

    #[test]
    fn cron_never_panics_and_names_the_expression(
        text in prop_oneof![hostile_text(30), mutated("*/15 3-5 1,15 * MON-FRI")]
    ) {
        match text.parse::<CronSchedule>() {
            Err(e) => {
                let shown = e.to_string();
                prop_assert!(shown.contains(&format!("{:?}", text.trim())), "{}", shown);
            }
            Ok(s) => {
                let after = Epoch::from_unix_ns(1_780_000_000_000_000_000);
                let _ = s.next_after(after);
                let _ = s.due_between(after, Epoch::from_unix_ns(1_780_086_400_000_000_000), 8);
            }
        }
    }

    #[test]
    fn cdr_never_panics_and_names_the_field_or_offset(
        bytes in prop_oneof![
            proptest::collection::vec(any::<u8>(), 0..160),
            mutated_bytes(cdr_seed()),
        ]
    ) {
        if let Err(e) = decode_magnetic_field(&bytes) {
            let shown = e.to_string();
            match e {
                CdrError::NoEncapsulation { .. } | CdrError::UnknownEncapsulation { .. } => {
                    prop_assert!(shown.contains("encapsulation"), "{}", shown)
                }
                CdrError::Nanosec { .. } => prop_assert!(shown.contains("header.stamp.nanosec")),
                _ => prop_assert!(shown.contains("at byte"), "{}", shown),
            }
        }
    }

    #[test]
    fn mcap_never_panics_and_names_the_place(
        bytes in prop_oneof![
            mutated_bytes(mcap_fixture("ros2_magneticfield_lz4.mcap")),
            mutated_bytes(mcap_fixture("json_magnetometer_zstd.mcap")),
            proptest::collection::vec(any::<u8>(), 0..64).prop_map(|tail| {
                let mut b = b"\x89MCAP0\r\n".to_vec();
                b.extend(tail);
                b
            }),
        ]
    ) {
        let options = McapOptions { max_record_bytes: 1 << 20, ..McapOptions::default() };
        if let Err(e) = read_mcap(Cursor::new(&bytes), &options) {
            assert_mcap_error_located(&e);
        }
    }
    #[test]
    fn attitude_cdr_and_mcap_never_panic_and_name_the_place(
        cdr in prop_oneof![
            proptest::collection::vec(any::<u8>(), 0..400),
            mutated_bytes(attitude_cdr_seed(true)),
        ],
        bytes in prop_oneof![
            mutated_bytes(attitude_mcap_seed()),
            proptest::collection::vec(any::<u8>(), 0..64).prop_map(|tail| {
                let mut b = b"\x89MCAP0\r\n".to_vec();
                b.extend(tail);
                b
            }),
        ]
    ) {
        use magcal::telemetry::cdr_attitude::{decode_imu, decode_quaternion_stamped};
        for e in [decode_imu(&cdr).err(), decode_quaternion_stamped(&cdr).err()].into_iter().flatten() {
            let shown = e.to_string();
            prop_assert!(
                shown.contains("at byte") || shown.contains("encapsulation") || shown.contains("nanosec"),
                "{}", shown
            );
        }
        use magcal::telemetry::mcap::attitude::{AttitudeMcapOptions, read_mcap_attitude};
        let mut options = AttitudeMcapOptions::new("/att", Frame::Gcrf);
        options.max_record_bytes = 1 << 20;
        if let Err(e) = read_mcap_attitude(Cursor::new(&bytes), &options) {
            assert_mcap_error_located(&e);
        }
    }

    #[test]
    fn rosbag2_metadata_never_panics_and_names_the_line(
        text in prop_oneof![
            hostile_text(80),
            mutated("rosbag2_bagfile_information:\n  relative_file_paths:\n    - a_0.mcap\n    - 'a_1.mcap'\n  files: []\n"),
        ]
    ) {
        use magcal::telemetry::rosbag2::{Rosbag2Error, bag_files};
        match bag_files(&text) {
            Ok(files) => {
                let inside = |f: &String| {
                    !f.is_empty()
                        && !f.starts_with('/')
                        && f.split(['/', '\\']).all(|part| part != "..")
                };
                prop_assert!(files.iter().all(inside), "{:?}", files);
            }
            Err(Rosbag2Error::NoFileList) => prop_assert!(!text.contains("relative_file_paths:")
                || text.lines().all(|l| l.trim_start().strip_prefix("relative_file_paths:").is_none_or(|r| !r.trim().is_empty()))),
            Err(e) => prop_assert!(e.to_string().contains("line "), "{}", e),
        }
    }

}

fn cdr_seed() -> Vec<u8> {
    let msg = magcal::telemetry::cdr::MagneticFieldMsg {
        stamp_sec: 1_700_000_000,
        stamp_nanosec: 5,
        field_t: [2e-5, -1e-5, 4.5e-5],
    };
    magcal::telemetry::cdr::encode_magnetic_field(&msg, "mag_body", &[0.0; 9], false)
}

#[test]
fn the_panic_strings_of_the_issue_are_errors() {
    for text in [
        "é12345",
        "2026-06-01T00:00:ñ00000",
        "2026-06-01T00:00:00ñ0:00",
    ] {
        let e = Epoch::parse_rfc3339(text).unwrap_err();
        assert_time_error_names_text(&e, text);
    }
    let csv = "time,bx_nt,by_nt,bz_nt\n2026-06-01T00:00:ñ00000,1,2,3\n";
    let e = magcal::telemetry::csv::parse(csv).unwrap_err();
    assert_eq!((e.line, e.column.as_deref()), (2, Some("time")));
    let e = parse_array("[{\"time\":\"é12345\",\"b_nt\":[1,2,3]}]".as_bytes()).unwrap_err();
    assert!(
        e.to_string().starts_with("element 0, field \"time\""),
        "{e}"
    );
}

#[test]
fn a_duplicate_column_is_found_in_a_long_header() {
    let mut names: Vec<String> = (0..5_000).map(|i| format!("c{i}")).collect();
    names.push("c7".into());
    let e = Table::parse(&names.join(",")).unwrap_err();
    assert_eq!((e.line, e.column.as_deref()), (1, Some("c7")));
    assert!(e.message.contains("twice"), "{e}");
}

#[test]
fn lines_over_the_limit_name_their_line() {
    let long = format!(
        "time,bx_nt,by_nt,bz_nt\n2026-06-01T00:00:00Z,1,2,{}\n",
        "3".repeat(70_000)
    );
    let e = Table::parse(&long)
        .unwrap()
        .records()
        .next()
        .unwrap()
        .unwrap_err();
    assert_eq!(e.line, 2);
    assert!(e.message.contains("65536"), "{e}");
    let mut reader = CsvTelemetry::new();
    let e = read_lines(long.as_bytes(), |n, line| {
        reader.line(n, line)?;
        Ok(())
    })
    .unwrap_err();
    assert_eq!(
        e,
        TelemetryError::LineTooLong {
            line: 2,
            limit: 65_536
        }
    );
}

#[test]
fn decompressed_bytes_beyond_the_cap_are_an_error() {
    let bytes = mcap_fixture("ros2_magneticfield_lz4.mcap");
    let full = read_mcap(Cursor::new(&bytes), &McapOptions::default());
    assert!(full.is_ok(), "{:?}", full.err());
    let options = McapOptions {
        max_decompressed_bytes: 1_000,
        ..McapOptions::default()
    };
    let e = read_mcap(Cursor::new(&bytes), &options).unwrap_err();
    assert!(matches!(e, McapError::TooLarge { limit: 1_000, .. }), "{e}");
    assert!(e.to_string().contains("max_decompressed_bytes"), "{e}");
}

/// Found by the `mcap` fuzz target: an uncompressed chunk whose inner record declares more bytes
/// than the chunk has left. The `mcap` crate subtracts without a check (a panic with overflow
/// checks, a wrap-around and records read past the chunk without); the importer's guard rejects
/// it first, naming the byte.
#[test]
fn an_inner_record_longer_than_its_chunk_is_rejected_at_its_byte() {
    let bytes = mcap_fixture("fuzz_chunk_record_overflow.mcap");
    let e = read_mcap(Cursor::new(&bytes), &McapOptions::default()).unwrap_err();
    let shown = e.to_string();
    assert!(
        matches!(
            &e,
            McapError::Record {
                record: "chunk",
                ..
            }
        ),
        "{shown}"
    );
    assert!(
        shown.contains("runs past the end of its uncompressed chunk") && shown.contains("at byte "),
        "{shown}"
    );
}
