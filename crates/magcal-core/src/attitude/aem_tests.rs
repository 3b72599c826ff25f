//! Tests of the AEM reader (`aem.rs`).

use super::*;
use crate::attitude::history::Exclusion;
use crate::orbit::Frame;
use crate::time::Epoch;
use std::f64::consts::FRAC_1_SQRT_2;

/// The first example of the AEM 1.0 standard (504.0-B-1, the Mars Global Surveyor file),
/// reconstructed from its text: comments, `QUATERNION_TYPE = LAST`, records before the usable
/// span, a lower-case `CENTER_NAME` and interpolation keywords. Its omitted records are left
/// out.
const ANNEX_V1: &str = "CCSDS_AEM_VERS = 1.0
CREATION_DATE = 2002-11-04T17:22:31
ORIGINATOR = NASA/JPL

META_START
COMMENT This file was produced by M.R. Somebody, MSOO NAV/JPL, 2002 OCT 04.
COMMENT It is to be used for attitude reconstruction only. The relative accuracy of these
COMMENT attitudes is 0.1 degrees per axis.
OBJECT_NAME = MARS GLOBAL SURVEYOR
OBJECT_ID = 1996-062A
CENTER_NAME = mars barycenter
REF_FRAME_A = EME2000
REF_FRAME_B = SC_BODY_1
ATTITUDE_DIR = A2B
TIME_SYSTEM = UTC
START_TIME = 1996-11-28T21:29:07.2555
USEABLE_START_TIME = 1996-11-28T22:08:02.5555
USEABLE_STOP_TIME = 1996-11-30T01:18:02.5555
STOP_TIME = 1996-11-30T01:28:02.5555
ATTITUDE_TYPE = QUATERNION
QUATERNION_TYPE = LAST
INTERPOLATION_METHOD = hermite
INTERPOLATION_DEGREE = 7
META_STOP

DATA_START
1996-11-28T21:29:07.2555 0.56748 0.03146 0.45689 0.68427
1996-11-28T22:08:03.5555 0.42319 -0.45697 0.23784 0.74533
1996-11-28T22:08:04.5555 -0.84532 0.26974 -0.06532 0.45652
1996-11-30T01:28:02.5555 0.74563 -0.45375 0.36875 0.31964
DATA_STOP
";

/// The same records as a 2.0 message (scalar last by definition, no `ATTITUDE_DIR`), with a
/// `MESSAGE_ID`.
const ANNEX_V2: &str = "CCSDS_AEM_VERS = 2.0
CREATION_DATE = 2002-11-04T17:22:31
ORIGINATOR = NASA/JPL
MESSAGE_ID = MGS-2002-308
META_START
OBJECT_NAME = MARS GLOBAL SURVEYOR
OBJECT_ID = 1996-062A
REF_FRAME_A = EME2000
REF_FRAME_B = SC_BODY_1
TIME_SYSTEM = UTC
START_TIME = 1996-11-28T21:29:07.2555
USEABLE_START_TIME = 1996-11-28T22:08:02.5555
USEABLE_STOP_TIME = 1996-11-30T01:18:02.5555
STOP_TIME = 1996-11-30T01:28:02.5555
ATTITUDE_TYPE = QUATERNION
META_STOP
DATA_START
1996-11-28T21:29:07.2555 0.56748 0.03146 0.45689 0.68427
1996-11-28T22:08:03.5555 0.42319 -0.45697 0.23784 0.74533
1996-11-28T22:08:04.5555 -0.84532 0.26974 -0.06532 0.45652
1996-11-30T01:28:02.5555 0.74563 -0.45375 0.36875 0.31964
DATA_STOP
";

fn utc_tai(text: &str) -> TaiInstant {
    TaiInstant::from_utc(Epoch::parse_ccsds(text).unwrap()).unwrap()
}

fn unit(w: f64, x: f64, y: f64, z: f64) -> Quaternion {
    Quaternion::new(w, x, y, z).normalized().unwrap()
}

fn err(text: &str) -> AttitudeError {
    parse(text).expect_err("the input must be refused")
}

#[test]
fn annex_example_version_1() {
    let aem = parse(ANNEX_V1).unwrap();
    assert_eq!(aem.version, AemVersion::V1);
    assert_eq!(aem.originator, "NASA/JPL");
    assert_eq!(aem.metadata.len(), 1);
    let m = &aem.metadata[0];
    assert_eq!(m.object_id, "1996-062A");
    assert_eq!(m.direction, AttitudeDirection::A2B);
    assert!(m.body_is_b && !m.scalar_first);
    assert_eq!(m.meta_line, 5);
    let s = &aem.history.segments()[0];
    assert_eq!(
        (s.frame, s.body_name.as_str()),
        (Frame::Eme2000, "SC_BODY_1")
    );
    assert_eq!(s.usable_start, utc_tai("1996-11-28T22:08:02.5555"));
    assert_eq!(s.usable_stop, utc_tai("1996-11-30T01:18:02.5555"));
    assert_eq!(s.records.len(), 4);
    assert_eq!(s.records[0].tai, utc_tai("1996-11-28T21:29:07.2555"));
    assert_eq!(s.records[0].line, 27);
    // Scalar last: QC = 0.68427 is the scalar.
    let q = s.records[0].ref_to_body;
    assert!(q.angle_to(unit(0.68427, 0.56748, 0.03146, 0.45689)) < 1e-15);
    assert!((q.norm() - 1.0).abs() < 1e-15);
    // The first record is before the usable span: kept, but no sample there is served.
    assert_eq!(
        aem.history
            .attitude_at(utc_tai("1996-11-28T21:29:07.2555"), 10_000_000_000),
        Err(Exclusion::OutsideSpan)
    );
    let (_, at) = aem
        .history
        .attitude_at(utc_tai("1996-11-28T22:08:03.5555"), 0)
        .unwrap();
    assert!(at.angle_to(unit(0.74533, 0.42319, -0.45697, 0.23784)) < 1e-15);
}

#[test]
fn annex_example_version_2_reads_as_version_1() {
    let v1 = parse(ANNEX_V1).unwrap();
    let v2 = parse(ANNEX_V2).unwrap();
    assert_eq!(v2.version, AemVersion::V2);
    assert_eq!(v2.message_id.as_deref(), Some("MGS-2002-308"));
    assert_eq!(v2.metadata[0].direction, AttitudeDirection::A2B);
    let records = |a: &Aem| a.history.segments()[0].records.clone();
    for (a, b) in records(&v1).iter().zip(records(&v2).iter()) {
        assert_eq!(a.tai, b.tai);
        assert_eq!(a.ref_to_body, b.ref_to_body);
    }
}

/// A one-segment AEM with the given keyword lines and data lines.
fn aem(version: &str, meta: &str, data: &str) -> String {
    format!(
        "CCSDS_AEM_VERS = {version}\nCREATION_DATE = 2026-06-01T00:00:00\nORIGINATOR = MAGCAL\n\
         META_START\nOBJECT_NAME = SAT\nOBJECT_ID = 2026-001A\n{meta}\
         TIME_SYSTEM = UTC\nSTART_TIME = 2026-06-01T00:00:00\nSTOP_TIME = 2026-06-01T01:00:00\n\
         META_STOP\nDATA_START\n{data}DATA_STOP\n"
    )
}

const FRAMES: &str = "REF_FRAME_A = GCRF\nREF_FRAME_B = SC_BODY_1\n";

#[test]
fn both_scalar_positions_of_version_1_give_the_same_attitude() {
    let q = unit(0.9, 0.1, -0.3, 0.2);
    let last = aem(
        "1.0",
        &format!(
            "{FRAMES}ATTITUDE_DIR = A2B\nATTITUDE_TYPE = QUATERNION\nQUATERNION_TYPE = LAST\n"
        ),
        &format!("2026-06-01T00:00:00 {} {} {} {}\n", q.x, q.y, q.z, q.w),
    );
    let first = aem(
        "1.0",
        &format!(
            "{FRAMES}ATTITUDE_DIR = A2B\nATTITUDE_TYPE = QUATERNION\nQUATERNION_TYPE = FIRST\n"
        ),
        &format!("2026-06-01T00:00:00 {} {} {} {}\n", q.w, q.x, q.y, q.z),
    );
    for text in [last, first] {
        let a = parse(&text).unwrap();
        let r = a.history.segments()[0].records[0].ref_to_body;
        assert!(r.angle_to(q) < 1e-15, "{r:?}");
        assert!((r.w - q.w).abs() < 1e-15, "the scalar is QC: {r:?}");
    }
}

#[test]
fn directions_and_the_body_frame_on_either_side() {
    let q = unit(0.9, 0.1, -0.3, 0.2);
    let line = format!("2026-06-01T00:00:00 {} {} {} {}\n", q.x, q.y, q.z, q.w);
    let cases = [
        (
            "REF_FRAME_A = GCRF\nREF_FRAME_B = SC_BODY_1\nATTITUDE_DIR = A2B\n",
            q,
        ),
        (
            "REF_FRAME_A = GCRF\nREF_FRAME_B = SC_BODY_1\nATTITUDE_DIR = B2A\n",
            q.conjugate(),
        ),
        (
            "REF_FRAME_A = SC_BODY_1\nREF_FRAME_B = GCRF\nATTITUDE_DIR = A2B\n",
            q.conjugate(),
        ),
        (
            "REF_FRAME_A = SC_BODY_1\nREF_FRAME_B = GCRF\nATTITUDE_DIR = B2A\n",
            q,
        ),
    ];
    for (frames, expected) in cases {
        for version in ["1.0", "2.0"] {
            let scalar = if version == "1.0" {
                "QUATERNION_TYPE = LAST\n"
            } else {
                ""
            };
            let text = aem(
                version,
                &format!("{frames}ATTITUDE_TYPE = QUATERNION\n{scalar}"),
                &line,
            );
            let a = parse(&text).unwrap();
            let r = a.history.segments()[0].records[0].ref_to_body;
            assert!(r.angle_to(expected) < 1e-15, "{version} {frames}");
            assert_eq!(a.history.segments()[0].frame, Frame::Gcrf);
        }
    }
}

#[test]
fn types_with_derivatives_rates_and_angular_velocity() {
    let q = "0.1 0.2 0.3 0.9273618495495703";
    for (version, ty, extra) in [
        ("1.0", "QUATERNION/DERIVATIVE", " 0.001 0.002 0.003 -0.0007"),
        ("1.0", "QUATERNION/RATE", " 0.1 0.2 0.3"),
        ("2.0", "QUATERNION/DERIVATIVE", " 0.001 0.002 0.003 -0.0007"),
        ("2.0", "QUATERNION/ANGVEL", " 0.1 0.2 0.3"),
    ] {
        let scalar = if version == "1.0" {
            "QUATERNION_TYPE = LAST\n"
        } else {
            ""
        };
        let text = aem(
            version,
            &format!(
                "{FRAMES}ATTITUDE_DIR = A2B\nATTITUDE_TYPE = {ty}\n{scalar}ANGVEL_FRAME = SC_BODY_1\n"
            ),
            &format!("2026-06-01T00:00:00 {q}{extra}\n2026-06-01T00:00:01 {q}{extra}\n"),
        );
        let a = parse(&text).unwrap_or_else(|e| panic!("{version} {ty}: {e}"));
        assert_eq!(a.history.record_count(), 2);
        // The wrong number of columns names the line.
        let short = text.replace(
            &format!("2026-06-01T00:00:01 {q}{extra}"),
            "2026-06-01T00:00:01 0 0 0 1",
        );
        let line = if version == "1.0" { 19 } else { 18 };
        assert_eq!(err(&short).line(), Some(line), "{version} {ty}");
    }
    // A 1.0 type in a 2.0 message, and the other way round, are refused at ATTITUDE_TYPE.
    for (version, ty) in [
        ("2.0", "QUATERNION/RATE"),
        ("1.0", "QUATERNION/ANGVEL"),
        ("2.0", "EULER_ANGLE"),
    ] {
        let text = aem(
            version,
            &format!("{FRAMES}ATTITUDE_DIR = A2B\nATTITUDE_TYPE = {ty}\nQUATERNION_TYPE = LAST\n"),
            "",
        );
        let e = err(&text);
        assert!(
            matches!(&e, AttitudeError::Parse { line: 10, key: Some(k), .. } if k == "ATTITUDE_TYPE"),
            "{e}"
        );
    }
}

#[test]
fn time_systems_place_epochs_on_tai() {
    let data = |t: &str| format!("{t} 0 0 0 1\n");
    let utc = aem(
        "2.0",
        &format!("{FRAMES}ATTITUDE_TYPE = QUATERNION\n"),
        &data("2026-06-01T00:10:00"),
    );
    let tai = utc
        .replace("TIME_SYSTEM = UTC", "TIME_SYSTEM = TAI")
        .replace("2026-06-01T00:10:00 ", "2026-06-01T00:10:37 ");
    let gps = utc
        .replace("TIME_SYSTEM = UTC", "TIME_SYSTEM = GPS")
        .replace("2026-06-01T00:10:00 ", "2026-06-01T00:10:18 ");
    let tt = utc
        .replace("TIME_SYSTEM = UTC", "TIME_SYSTEM = TT")
        .replace("2026-06-01T00:10:00 ", "2026-06-01T00:11:09.184 ");
    let expected = utc_tai("2026-06-01T00:10:00");
    for text in [utc, tai, gps, tt] {
        let a = parse(&text).unwrap();
        assert_eq!(a.history.segments()[0].records[0].tai, expected);
    }
}

#[test]
fn segment_boundary_and_frames() {
    let text = "CCSDS_AEM_VERS = 2.0
CREATION_DATE = 2026-06-01T00:00:00
ORIGINATOR = MAGCAL
META_START
OBJECT_NAME = SAT
OBJECT_ID = 2026-001A
REF_FRAME_A = ITRF2014
REF_FRAME_B = SC_BODY_1
TIME_SYSTEM = UTC
START_TIME = 2026-06-01T00:00:00
STOP_TIME = 2026-06-01T00:00:10
ATTITUDE_TYPE = QUATERNION
META_STOP
DATA_START
2026-06-01T00:00:00 0 0 0 1
2026-06-01T00:00:10 0 0 0.08715574274765817 0.9961946980917455
DATA_STOP
COMMENT a slew: the next segment starts where this one stops
META_START
OBJECT_NAME = SAT
OBJECT_ID = 2026-001A
REF_FRAME_A = ICRF
REF_FRAME_B = SC_BODY_1
TIME_SYSTEM = UTC
START_TIME = 2026-06-01T00:00:10
STOP_TIME = 2026-06-01T00:00:20
ATTITUDE_TYPE = QUATERNION
META_STOP
DATA_START
2026-06-01T00:00:10 0.7071067811865476 0 0 0.7071067811865476
2026-06-01T00:00:20 0.7071067811865476 0 0 0.7071067811865476
DATA_STOP
";
    let a = parse(text).unwrap();
    let segs = a.history.segments();
    assert_eq!(segs.len(), 2);
    assert_eq!(
        (segs[0].frame, segs[0].frame_name.as_str()),
        (Frame::Itrf, "ITRF2014")
    );
    assert_eq!((segs[1].frame, segs[1].line), (Frame::Icrf, 19));
    let gap = 60_000_000_000;
    let (f, q) = a
        .history
        .attitude_at(utc_tai("2026-06-01T00:00:05"), gap)
        .unwrap();
    assert_eq!(f, Frame::Itrf);
    let expected = Quaternion::from_axis_angle([0.0, 0.0, 1.0], 5f64.to_radians()).unwrap();
    assert!(
        q.angle_to(expected) < 1e-12,
        "half-way through a 10° turn: {q:?}"
    );
    let (f, q) = a
        .history
        .attitude_at(utc_tai("2026-06-01T00:00:10"), gap)
        .unwrap();
    assert_eq!(f, Frame::Icrf);
    assert!(q.angle_to(unit(FRAC_1_SQRT_2, FRAC_1_SQRT_2, 0.0, 0.0)) < 1e-15);
}

/// Asserts that `text` is refused at `line` about `key`.
fn refused_at(text: &str, line: usize, key: &str) {
    match err(text) {
        AttitudeError::Parse {
            line: l,
            key: Some(k),
            message,
        } => {
            assert_eq!((l, k.as_str()), (line, key), "{message}");
        }
        other => panic!("expected line {line}, {key}; got {other}"),
    }
}

#[test]
fn bad_input_names_the_line() {
    let meta = format!("{FRAMES}ATTITUDE_TYPE = QUATERNION\n");
    let good = aem(
        "2.0",
        &meta,
        "2026-06-01T00:00:00 0 0 0 1\n2026-06-01T00:00:01 0 0 0 1\n",
    );
    assert!(parse(&good).is_ok());
    // Lines: 4 META_START, 7 REF_FRAME_A, 8 REF_FRAME_B, 9 ATTITUDE_TYPE, 13 META_STOP,
    // 15 and 16 the records.
    refused_at(
        &good.replace("REF_FRAME_B = SC_BODY_1\n", ""),
        12,
        "REF_FRAME_B",
    );
    refused_at(
        &good.replace("ATTITUDE_TYPE = QUATERNION\n", ""),
        12,
        "ATTITUDE_TYPE",
    );
    refused_at(
        &good.replace(
            "2026-06-01T00:00:01 0 0 0 1",
            "2026-06-01T00:00:01 0 0 0 1.1",
        ),
        16,
        "QUATERNION",
    );
    refused_at(
        &good.replace("2026-06-01T00:00:01 0 0 0 1", "2026-06-01T00:00:01 0 0 0 0"),
        16,
        "QUATERNION",
    );
    refused_at(
        &good.replace("2026-06-01T00:00:01 0 0 0 1", "2026-06-01T00:00:00 0 0 0 1"),
        16,
        "EPOCH",
    );
    refused_at(
        &good.replace("2026-06-01T00:00:01 0 0 0 1", "2026-05-31T23:59:59 0 0 0 1"),
        16,
        "EPOCH",
    );
    refused_at(
        &good.replace("2026-06-01T00:00:01 0 0 0 1", "2026-06-01T01:00:01 0 0 0 1"),
        16,
        "EPOCH",
    );
    refused_at(
        &good.replace("2026-06-01T00:00:01 0 0 0 1", "2026-06-01T00:00:01 0 0 x 1"),
        16,
        "Q3",
    );
    refused_at(
        &good.replace("REF_FRAME_B = SC_BODY_1", "REF_FRAME_B = ITRF"),
        8,
        "REF_FRAME_B",
    );
    refused_at(
        &good.replace("REF_FRAME_A = GCRF", "REF_FRAME_A = TEME"),
        7,
        "REF_FRAME_A",
    );
    refused_at(
        &good.replace("TIME_SYSTEM = UTC", "TIME_SYSTEM = TDB"),
        10,
        "TIME_SYSTEM",
    );
    refused_at(
        &good.replace("META_STOP", "META_STOP\nCOMMENT x\nOBJECT_NAME = X"),
        15,
        "DATA_START",
    );
    refused_at(&good.replace("DATA_STOP\n", ""), 16, "DATA_STOP");
    refused_at(&good.replace("ORIGINATOR = MAGCAL\n", ""), 3, "ORIGINATOR");
    refused_at(
        &good.replace("CCSDS_AEM_VERS = 2.0", "CCSDS_AEM_VERS = 3.0"),
        1,
        "CCSDS_AEM_VERS",
    );
    refused_at(
        &good.replace(&meta, &format!("{meta}QUATERNION_TYPE = FIRST\n")),
        10,
        "QUATERNION_TYPE",
    );
    refused_at(
        &good.replace(&meta, &format!("{meta}ATTITUDE_DIR = SIDEWAYS\n")),
        10,
        "ATTITUDE_DIR",
    );
    refused_at(
        &good.replace(
            "STOP_TIME = 2026-06-01T01:00:00",
            "STOP_TIME = 2026-06-01T01:00:00\nUSEABLE_STOP_TIME = 2026-06-01T02:00:00",
        ),
        13,
        "USEABLE_STOP_TIME",
    );
    // Version 1.0 needs ATTITUDE_DIR and QUATERNION_TYPE.
    let v1 = aem(
        "1.0",
        &format!("{FRAMES}ATTITUDE_TYPE = QUATERNION\nQUATERNION_TYPE = LAST\n"),
        "2026-06-01T00:00:00 0 0 0 1\n",
    );
    refused_at(&v1, 14, "ATTITUDE_DIR");
    let v1 = aem(
        "1.0",
        &format!("{FRAMES}ATTITUDE_DIR = A2B\nATTITUDE_TYPE = QUATERNION\n"),
        "2026-06-01T00:00:00 0 0 0 1\n",
    );
    refused_at(&v1, 14, "QUATERNION_TYPE");
    // Empty input, and a data block without records.
    assert_eq!(err("").line(), Some(0));
    assert_eq!(err("\n  \n").line(), Some(0));
    refused_at(&aem("2.0", &meta, ""), 15, "DATA_STOP");
}

#[test]
fn overlapping_segments_and_time_systems_must_agree() {
    let seg = |start: &str, stop: &str, ts: &str| {
        format!(
            "META_START\nOBJECT_NAME = SAT\nOBJECT_ID = X\nREF_FRAME_A = GCRF\nREF_FRAME_B = SC_BODY_1\n\
             TIME_SYSTEM = {ts}\nSTART_TIME = {start}\nSTOP_TIME = {stop}\nATTITUDE_TYPE = QUATERNION\n\
             META_STOP\nDATA_START\n{start} 0 0 0 1\n{stop} 0 0 0 1\nDATA_STOP\n"
        )
    };
    let head = "CCSDS_AEM_VERS = 2.0\nCREATION_DATE = 2026-06-01T00:00:00\nORIGINATOR = MAGCAL\n";
    let overlap = format!(
        "{head}{}{}",
        seg("2026-06-01T00:00:00", "2026-06-01T00:10:00", "UTC"),
        seg("2026-06-01T00:05:00", "2026-06-01T00:20:00", "UTC")
    );
    refused_at(&overlap, 18, "START_TIME");
    let mixed = format!(
        "{head}{}{}",
        seg("2026-06-01T00:00:00", "2026-06-01T00:10:00", "UTC"),
        seg("2026-06-01T00:10:00", "2026-06-01T00:20:00", "TAI")
    );
    refused_at(&mixed, 23, "TIME_SYSTEM");
}
