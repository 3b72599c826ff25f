//! CCSDS OEM reading: the sample OEM (wording only: it is `tests/data/ephemeris/sample_oem.txt`), malformed files, segments, gaps and time systems.

use magcal::orbit::oem;
use magcal::orbit::{Ephemeris, Frame, Method, OrbitError, Span};
use magcal::time::Epoch;
use magcal::timescale::{TaiInstant, TimeScale};

const SAMPLE: &str = include_str!("../data/ephemeris/sample_oem.txt");

fn utc(text: &str) -> Epoch {
    Epoch::parse_rfc3339(text).unwrap()
}

/// The line number and key of a parse error.
fn where_(e: &OrbitError) -> (usize, Option<&str>) {
    match e {
        OrbitError::Parse { line, key, .. } => (*line, key.as_deref()),
        other => panic!("expected a parse error, got {other}"),
    }
}

#[test]
fn the_shared_sample_parses() {
    let oem = oem::parse(SAMPLE).unwrap();
    assert_eq!(oem.version, "2.0");
    assert_eq!(oem.creation_date, "2026-01-01T00:00:00");
    assert_eq!(oem.originator, "EXAMPLE-ORIGINATOR");
    assert_eq!(oem.segments.len(), 1);
    let seg = &oem.segments[0];
    let m = &seg.metadata;
    assert_eq!(m.object_name, "TESTSAT");
    assert_eq!(m.object_id, "2026-001A");
    assert_eq!(m.ref_frame, Frame::Eme2000);
    assert_eq!(m.time_system, TimeScale::Utc);
    assert_eq!(m.method, Method::Lagrange { degree: 7 });
    assert_eq!(m.start_time.to_utc().unwrap(), utc("2026-01-01T00:00:00Z"));
    assert_eq!(m.stop_time.to_utc().unwrap(), utc("2026-01-01T00:02:00Z"));
    assert_eq!(seg.states.len(), 3);
    assert_eq!(seg.states[1].line, 18);
    assert_eq!(seg.states[1].position_km, [6766.0, 300.0, 348.0]);
    assert_eq!(seg.states[2].velocity_km_s, [-0.8, 4.96, 5.76]);
    assert_eq!(seg.states[0].acceleration_km_s2, None);

    // Degree 7 needs 8 states; the segment has 3: used as a quadratic, and said so.
    let eph = Ephemeris::from_oem(SAMPLE).unwrap();
    assert_eq!(eph.object(), Some("TESTSAT"));
    assert_eq!(eph.notes().len(), 1);
    assert!(
        eph.notes()[0]
            .contains("needs 8 states but the segment has 3: interpolating with all 3 (degree 2)"),
        "{}",
        eph.notes()[0]
    );
    assert_eq!(
        eph.span(),
        Span::Intervals(vec![magcal::orbit::Interval {
            start: utc("2026-01-01T00:00:00Z"),
            end: utc("2026-01-01T00:02:00Z"),
        }])
    );
    // At a tabulated epoch the interpolant returns the state (rotated to ITRF: same radius).
    let p = eph.position_itrf_km(utc("2026-01-01T00:01:00Z")).unwrap();
    let r = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
    let r0 = (6766.0f64.powi(2) + 300.0f64.powi(2) + 348.0f64.powi(2)).sqrt();
    assert!((r - r0).abs() < 1e-9, "{r} vs {r0}");
}

#[test]
fn malformed_oems_name_the_line_and_key() {
    // Line numbers refer to SAMPLE: META_START 5, REF_FRAME 9, START_TIME 11, META_STOP 15,
    // data lines 17-19.
    let no_stop = SAMPLE.replace("META_STOP\n", "");
    let e = oem::parse(&no_stop).unwrap_err();
    assert_eq!(where_(&e), (16, Some("META_STOP")), "{e}");
    assert!(e.to_string().contains("META_START at line 5"), "{e}");

    let bad_epoch = SAMPLE.replace(
        "2026-01-01T00:01:00.000 6766",
        "2026-01-01T00:61:00.000 6766",
    );
    let e = oem::parse(&bad_epoch).unwrap_err();
    assert_eq!(where_(&e), (18, Some("EPOCH")), "{e}");

    let five = SAMPLE.replace(
        "6730.000 598.000 694.000 -0.800 4.960 5.760",
        "6730.000 598.000 694.000 -0.800 4.960",
    );
    let e = oem::parse(&five).unwrap_err();
    assert_eq!(where_(&e).0, 19, "{e}");
    assert!(e.to_string().contains("found 5"), "{e}");

    let frame = SAMPLE.replace("REF_FRAME = EME2000", "REF_FRAME = TOD");
    let e = oem::parse(&frame).unwrap_err();
    assert_eq!(where_(&e), (9, Some("REF_FRAME")), "{e}");
    assert!(e.to_string().starts_with("line 9, REF_FRAME: "), "{e}");

    let cases = [
        (
            "CENTER_NAME = EARTH",
            "CENTER_NAME = MOON",
            8,
            "CENTER_NAME",
        ),
        ("TIME_SYSTEM = UTC", "TIME_SYSTEM = TDB", 10, "TIME_SYSTEM"),
        (
            "INTERPOLATION = LAGRANGE",
            "INTERPOLATION = SPLINE",
            13,
            "INTERPOLATION",
        ),
        (
            "INTERPOLATION_DEGREE = 7",
            "INTERPOLATION_DEGREE = seven",
            14,
            "INTERPOLATION_DEGREE",
        ),
        ("OBJECT_ID = 2026-001A\n", "", 14, "OBJECT_ID"),
        (
            "CCSDS_OEM_VERS = 2.0",
            "CCSDS_OEM_VERS = 1.0",
            1,
            "CCSDS_OEM_VERS",
        ),
        (
            "ORIGINATOR = EXAMPLE-ORIGINATOR",
            "ORIGINATOR = A\nFOO = 1",
            4,
            "FOO",
        ),
        (
            "STOP_TIME = 2026-01-01T00:02:00.000",
            "STOP_TIME = 2026-01-01T00:01:30.000",
            19,
            "EPOCH",
        ),
        ("6766.000 300.000 348.000", "6766.000 abc 348.000", 18, "Y"),
    ];
    for (from, to, line, key) in cases {
        let text = SAMPLE.replace(from, to);
        assert_ne!(text, SAMPLE, "{from}");
        let e = oem::parse(&text).unwrap_err();
        assert_eq!(where_(&e), (line, Some(key)), "{from} -> {to}: {e}");
    }
    // Epochs out of order, and a segment with no data.
    let swapped = SAMPLE.replace(
        "2026-01-01T00:02:00.000 6730",
        "2026-01-01T00:00:30.000 6730",
    );
    assert_eq!(
        where_(&oem::parse(&swapped).unwrap_err()),
        (19, Some("EPOCH"))
    );
    let empty = SAMPLE.split("\n\n2026").next().unwrap().to_string();
    assert!(
        oem::parse(&empty)
            .unwrap_err()
            .to_string()
            .contains("no data lines")
    );
    assert!(oem::parse("").is_err());
    assert!(Ephemeris::from_oem("META_START\n").is_err());
}

/// A segment's metadata block for a test OEM.
fn meta(frame: &str, time_system: &str, start: &str, stop: &str, extra: &str) -> String {
    format!(
        "META_START\nOBJECT_NAME = T\nOBJECT_ID = 2026-999Z\nCENTER_NAME = EARTH\nREF_FRAME = {frame}\n\
         TIME_SYSTEM = {time_system}\nSTART_TIME = {start}\nSTOP_TIME = {stop}\n{extra}META_STOP\n"
    )
}

/// States of a circular 7000 km equatorial orbit (GCRF-like), one every 60 s from `t0`.
fn circular_states(t0: Epoch, count: usize, shift_s: i64, accelerations: bool) -> String {
    let n = (398600.4418f64 / 7000.0f64.powi(3)).sqrt();
    let mut out = String::new();
    for k in 0..count {
        let t = 60.0 * k as f64;
        let (s, c) = (n * t).sin_cos();
        let label = t0
            .checked_add_ns((k as i64 * 60 + shift_s) * 1_000_000_000)
            .unwrap();
        let text = label.to_rfc3339();
        let text = text.trim_end_matches('Z');
        out.push_str(&format!(
            "{text} {:.9} {:.9} 0.0 {:.12} {:.12} 0.0",
            7000.0 * c,
            7000.0 * s,
            -7000.0 * n * s,
            7000.0 * n * c
        ));
        if accelerations {
            out.push_str(&format!(
                " {:.12} {:.12} 0.0",
                -7000.0 * n * n * c,
                -7000.0 * n * n * s
            ));
        }
        out.push('\n');
    }
    out
}

fn header() -> &'static str {
    "CCSDS_OEM_VERS = 3.0\nCOMMENT written by the magcal tests\nCREATION_DATE = 2026-001T00:00:00\n\
     ORIGINATOR = MAGCAL\nMESSAGE_ID = TEST-1\n"
}

#[test]
fn segments_gaps_comments_and_covariance() {
    let t0 = utc("2026-03-01T00:00:00Z");
    let t1 = utc("2026-03-01T01:00:00Z");
    let text = format!(
        "{}{}COMMENT first segment\n{}COVARIANCE_START\nEPOCH = 2026-03-01T00:00:00\nCOV_REF_FRAME = RTN\n\
         1.0e-3\n1.0e-5 1.0e-3\nCOVARIANCE_STOP\n{}{}",
        header(),
        meta(
            "GCRF",
            "UTC",
            "2026-03-01T00:00:00",
            "2026-03-01T00:10:00",
            "USEABLE_START_TIME = 2026-03-01T00:01:00\nUSEABLE_STOP_TIME = 2026-03-01T00:09:00\nINTERPOLATION = HERMITE\nINTERPOLATION_DEGREE = 5\n"
        ),
        circular_states(t0, 11, 0, true),
        meta(
            "ITRF2020",
            "UTC",
            "2026-03-01T01:00:00",
            "2026-03-01T01:10:00",
            "INTERPOLATION = LINEAR\nINTERPOLATION_DEGREE = 1\n"
        ),
        circular_states(t1, 11, 0, false),
    );
    let parsed = oem::parse(&text).unwrap();
    assert_eq!(parsed.message_id.as_deref(), Some("TEST-1"));
    assert_eq!(parsed.segments.len(), 2);
    assert!(parsed.segments[0].states[0].acceleration_km_s2.is_some());
    assert_eq!(parsed.segments[1].metadata.ref_frame_name, "ITRF2020");
    assert_eq!(parsed.segments[1].metadata.method, Method::Linear);

    let eph = Ephemeris::from_oem(&text).unwrap();
    assert_eq!(eph.source_frames(), vec![Frame::Gcrf, Frame::Itrf]);
    let span = eph.span();
    assert_eq!(span.first(), Some(utc("2026-03-01T00:01:00Z")));
    assert_eq!(span.last(), Some(utc("2026-03-01T01:10:00Z")));
    assert_eq!(span.gaps().len(), 1);
    assert_eq!(span.gaps()[0].start, utc("2026-03-01T00:09:00Z"));

    // Inside the ITRF segment, linear interpolation halfway between two states.
    let p = eph.position_itrf_km(utc("2026-03-01T01:00:30Z")).unwrap();
    let n = (398600.4418f64 / 7000.0f64.powi(3)).sqrt();
    let expected_x = 0.5 * 7000.0 * (1.0 + (60.0 * n).cos());
    assert!((p[0] - expected_x).abs() < 1e-6, "{p:?}");

    let e = eph
        .position_itrf_km(utc("2026-03-01T00:30:00Z"))
        .unwrap_err();
    assert_eq!(
        e.to_string(),
        "no ephemeris covers 2026-03-01T00:30:00Z: it falls in a gap between segments, \
         2026-03-01T00:09:00Z to 2026-03-01T01:00:00Z"
    );
    // Before USEABLE_START_TIME, although a state exists at 00:00.
    let e = eph
        .position_itrf_km(utc("2026-03-01T00:00:30Z"))
        .unwrap_err();
    assert_eq!(
        e.to_string(),
        "no ephemeris covers 2026-03-01T00:00:30Z: usable span 2026-03-01T00:01:00Z to 2026-03-01T01:10:00Z"
    );
    assert!(matches!(
        eph.positions_itrf_km(&[utc("2026-03-01T00:05:00Z"), utc("2026-03-02T00:00:00Z")]),
        Err(OrbitError::OutsideSpan { .. })
    ));
}

/// The same trajectory written in UTC, TAI, TT and GPS (epochs shifted by the offsets) gives
/// the same ITRF positions at the same UTC instants.
#[test]
fn time_systems_are_equivalent_after_the_offset_shift() {
    let t0 = utc("2026-05-01T00:00:00Z");
    let build = |system: &str, shift_s: i64, start: &str, stop: &str| {
        format!(
            "{}{}{}",
            header(),
            meta(
                "EME2000",
                system,
                start,
                stop,
                "INTERPOLATION = LAGRANGE\nINTERPOLATION_DEGREE = 7\n"
            ),
            circular_states(t0, 21, shift_s, false)
        )
    };
    let utc_oem = build("UTC", 0, "2026-05-01T00:00:00", "2026-05-01T00:20:00");
    // TAI = UTC + 37 s; TT = TAI + 32.184 s; GPS = TAI - 19 s.
    let tai_oem = build("TAI", 37, "2026-05-01T00:00:37", "2026-05-01T00:20:37");
    let gps_oem = build("GPS", 18, "2026-05-01T00:00:18", "2026-05-01T00:20:18");
    let tt_shifted = |s: &str| {
        // TT readings carry the .184 s fraction; write them explicitly.
        s.lines()
            .map(|l| match l.split_once(' ') {
                Some((epoch, rest)) if epoch.starts_with("2026-05-01T") => {
                    let reading = Epoch::parse_ccsds(epoch)
                        .unwrap()
                        .checked_add_ns(69_184_000_000)
                        .unwrap();
                    format!("{} {rest}", reading.to_rfc3339().trim_end_matches('Z'))
                }
                _ => l.to_string(),
            })
            .collect::<Vec<_>>()
            .join("\n")
    };
    let tt_oem = tt_shifted(&build(
        "TT",
        0,
        "2026-05-01T00:00:00",
        "2026-05-01T00:20:00",
    ))
    .replace(
        "START_TIME = 2026-05-01T00:00:00",
        "START_TIME = 2026-05-01T00:01:09.184",
    )
    .replace(
        "STOP_TIME = 2026-05-01T00:20:00",
        "STOP_TIME = 2026-05-01T00:21:09.184",
    );

    let instants: Vec<Epoch> = (0..40)
        .map(|k| t0.checked_add_ns(k * 29_500_000_000).unwrap())
        .collect();
    let reference = Ephemeris::from_oem(&utc_oem)
        .unwrap()
        .positions_itrf_km(&instants)
        .unwrap();
    for (name, text) in [("TAI", &tai_oem), ("GPS", &gps_oem), ("TT", &tt_oem)] {
        let eph = Ephemeris::from_oem(text).unwrap();
        assert_eq!(eph.span().first(), Some(t0), "{name}");
        let got = eph.positions_itrf_km(&instants).unwrap();
        for (a, b) in reference.iter().zip(&got) {
            let d = ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt();
            assert!(d < 1e-9, "{name}: {d} km");
        }
        // Reading the TAI file as if it were UTC would be 37 s (~280 km) off: the test can fail.
        if name == "TAI" {
            let wrong =
                Ephemeris::from_oem(&tai_oem.replace("TIME_SYSTEM = TAI", "TIME_SYSTEM = UTC"))
                    .unwrap();
            let p = wrong.position_itrf_km(instants[5]).unwrap();
            let q = reference[5];
            assert!((p[0] - q[0]).abs() + (p[1] - q[1]).abs() > 100.0);
        }
    }
    // The metadata times of the TAI file sit 37 s after their UTC instants.
    let m = &oem::parse(&tai_oem).unwrap().segments[0].metadata;
    assert_eq!(m.start_time, TaiInstant::from_utc(t0).unwrap());
}
