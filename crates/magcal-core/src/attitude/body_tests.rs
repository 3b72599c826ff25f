//! Tests of the reference field in the body frame (`body.rs`).

use super::*;
use crate::attitude::aem;
use crate::orbit::frames::rotation_to_itrf_exact;

const S: i64 = NANOS_PER_SECOND;

fn epoch(text: &str) -> Epoch {
    Epoch::parse_rfc3339(text).unwrap()
}

/// A 2.0 AEM with one record a second from 00:00 to 00:10 UTC, all the same quaternion
/// `(q1, q2, q3, qc)` as written, between `frame_a` and `frame_b` in direction `dir`.
fn constant_aem(frame_a: &str, frame_b: &str, dir: &str, q: [f64; 4]) -> String {
    let mut text = format!(
        "CCSDS_AEM_VERS = 2.0\nCREATION_DATE = 2026-06-01T00:00:00\nORIGINATOR = MAGCAL\n\
         META_START\nOBJECT_NAME = SAT\nOBJECT_ID = 2026-001A\nREF_FRAME_A = {frame_a}\n\
         REF_FRAME_B = {frame_b}\nATTITUDE_DIR = {dir}\nTIME_SYSTEM = UTC\n\
         START_TIME = 2026-06-01T00:00:00\nSTOP_TIME = 2026-06-01T00:10:00\n\
         ATTITUDE_TYPE = QUATERNION\nMETA_STOP\nDATA_START\n"
    );
    for k in 0..=600 {
        text.push_str(&format!(
            "2026-06-01T00:{:02}:{:02} {} {} {} {}\n",
            k / 60,
            k % 60,
            q[0],
            q[1],
            q[2],
            q[3]
        ));
    }
    text.push_str("DATA_STOP\n");
    text
}

fn close(a: [f64; 3], b: [f64; 3], tol: f64) -> bool {
    a.iter().zip(&b).all(|(x, y)| (x - y).abs() <= tol)
}

/// The rotation check: a field vector (1, 2, 3) µT in ITRF, an AEM of a 90° rotation about x,
/// then y, then z, in both directions and with the body frame on either side. The expected
/// body components are worked out by hand from the definition: with A2B from the reference to
/// the body, the body axes are the reference axes turned by +90°, so the components turn by
/// −90° (about z: x̂ → −ŷ); B2A is the opposite turn.
#[test]
fn ninety_degree_attitudes_about_each_axis_in_both_directions() {
    let s = std::f64::consts::FRAC_1_SQRT_2;
    let field = [1000.0, 2000.0, 3000.0];
    let cases = [
        // (axis quaternion as Q1 Q2 Q3 QC, body components for A2B, for B2A)
        (
            [s, 0.0, 0.0, s],
            [1000.0, 3000.0, -2000.0],
            [1000.0, -3000.0, 2000.0],
        ),
        (
            [0.0, s, 0.0, s],
            [-3000.0, 2000.0, 1000.0],
            [3000.0, 2000.0, -1000.0],
        ),
        (
            [0.0, 0.0, s, s],
            [2000.0, -1000.0, 3000.0],
            [-2000.0, 1000.0, 3000.0],
        ),
    ];
    let times = [
        epoch("2026-06-01T00:00:00Z"),
        epoch("2026-06-01T00:04:59.5Z"),
    ];
    let eop = EarthOrientation::none();
    for (q, a2b, b2a) in cases {
        for (a, b, dir, expected) in [
            ("ITRF", "SC_BODY_1", "A2B", a2b),
            ("ITRF", "SC_BODY_1", "B2A", b2a),
            ("SC_BODY_1", "ITRF", "B2A", a2b),
            ("SC_BODY_1", "ITRF", "A2B", b2a),
        ] {
            let h = aem::parse(&constant_aem(a, b, dir, q)).unwrap().history;
            let r =
                reference_to_body(&h, &eop, &times, &[field; 2], &BodyOptions::default()).unwrap();
            assert_eq!(r.used, 2);
            for got in &r.field_body_nt {
                let got = got.unwrap();
                assert!(
                    close(got, expected, 1e-9),
                    "{a}→{b} {dir} {q:?}: {got:?} vs {expected:?}"
                );
            }
        }
    }
}

#[test]
fn inertial_attitude_goes_through_the_frame_rotation() {
    // A GCRF attitude of 90° about z: R_body = A(q) · (ITRF → GCRF) · R_itrf.
    let s = std::f64::consts::FRAC_1_SQRT_2;
    let eop = EarthOrientation::none();
    for frame in ["GCRF", "EME2000", "ICRF"] {
        let h = aem::parse(&constant_aem(frame, "SC_BODY_1", "A2B", [0.0, 0.0, s, s]))
            .unwrap()
            .history;
        let t = epoch("2026-06-01T00:03:17.25Z");
        let field = [21_000.0, -4_000.0, 38_000.0];
        let r = reference_to_body(&h, &eop, &[t], &[field], &BodyOptions::default()).unwrap();
        let got = r.field_body_nt[0].unwrap();
        let m = rotation_to_itrf_exact(Frame::from_name(frame).unwrap(), t, &eop).unwrap();
        let inertial = m.transpose() * nalgebra::Vector3::from(field);
        // 90° about z, A2B: (x, y, z) → (y, −x, z).
        let expected = [inertial.y, -inertial.x, inertial.z];
        assert!(
            close(got, expected, 1e-6),
            "{frame}: {got:?} vs {expected:?}"
        );
        // And not the ITRF components turned alone (the Earth rotation matters).
        assert!(!close(got, [field[1], -field[0], field[2]], 100.0));
    }
}

/// The grid error: the SLERP of the 60 s grid against the rotation evaluated at the instant
/// (same Earth-orientation model), for GCRF and EME2000 over a day, and against the fully
/// direct satkit evaluation.
#[test]
fn grid_rotation_matches_the_direct_one() {
    let eop = EarthOrientation::none();
    let start = epoch("2026-03-20T00:00:00Z");
    let mut grid = FrameGrid::new(&eop, 60 * S);
    let mut worst: f64 = 0.0;
    let mut worst_exact: f64 = 0.0;
    let mut seed: u64 = 0x2545_f491_4f6c_dd1d;
    for frame in [Frame::Gcrf, Frame::Eme2000] {
        for k in 0..2000 {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            let offset = (seed % (86_400 * S as u64)) as i64;
            let t = start.checked_add_ns(offset).unwrap();
            let tai = TaiInstant::from_utc(t).unwrap();
            let q = grid.at(frame, tai);
            let direct = itrf_to_frame(frame, t, &eop).unwrap();
            worst = worst.max(q.angle_to(direct));
            if k % 20 == 0 {
                let m = rotation_to_itrf_exact(frame, t, &eop).unwrap();
                let to_frame = [0, 1, 2].map(|i| [0, 1, 2].map(|j| m[(j, i)]));
                worst_exact = worst_exact.max(q.angle_to(Quaternion::from_frame_matrix(&to_frame)));
            }
        }
    }
    println!("grid vs per-instant: {worst:e} rad; vs direct satkit: {worst_exact:e} rad");
    assert!(worst < 5e-12, "grid interpolation error {worst:e} rad");
    assert!(worst_exact < 2e-10, "grid vs direct {worst_exact:e} rad");
}

#[test]
fn gap_and_span_exclusions_are_counted() {
    // Records at 0, 1 and 60 s only: with a 10 s gap limit, samples 11 to 49 s are in the gap.
    let text = "time,qw,qx,qy,qz\n2026-06-01T00:00:00Z,1,0,0,0\n\
                2026-06-01T00:00:01Z,1,0,0,0\n2026-06-01T00:01:00Z,1,0,0,0\n";
    let h = crate::attitude::csv::parse(text, Frame::Itrf).unwrap();
    let start = epoch("2026-05-31T23:59:58Z");
    let times: Vec<Epoch> = (0..70)
        .map(|k| start.checked_add_ns(k * S).unwrap())
        .collect();
    let fields = vec![[1.0, 2.0, 3.0]; times.len()];
    let r = reference_to_body(
        &h,
        &EarthOrientation::none(),
        &times,
        &fields,
        &BodyOptions::default(),
    )
    .unwrap();
    // Samples at −2 s, −1 s and 61 … 67 s are outside; 12 … 49 s (38 samples) in the gap.
    assert_eq!((r.outside_span, r.in_gap, r.used), (2 + 7, 38, 70 - 9 - 38));
    assert_eq!(r.field_body_nt[2], Some([1.0, 2.0, 3.0]));
    assert_eq!(r.field_body_nt[13], Some([1.0, 2.0, 3.0]));
    assert_eq!(r.field_body_nt[14], None);
    let tight = BodyOptions {
        max_gap_s: 0.0,
        ..BodyOptions::default()
    };
    let r = reference_to_body(&h, &EarthOrientation::none(), &times, &fields, &tight).unwrap();
    assert_eq!(r.used, 3, "only the samples on a record");
}

#[test]
fn parallel_batches_equal_the_sequential_pass_and_bad_calls_are_refused() {
    let s = std::f64::consts::FRAC_1_SQRT_2;
    let h = aem::parse(&constant_aem("GCRF", "SC_BODY_1", "A2B", [0.0, s, 0.0, s]))
        .unwrap()
        .history;
    let eop = EarthOrientation::none();
    let start = epoch("2026-05-31T23:59:59Z");
    let n = PARALLEL_MIN + 1000;
    let times: Vec<Epoch> = (0..n as i64)
        .map(|k| start.checked_add_ns(k * 9_000_000).unwrap())
        .collect();
    let fields: Vec<[f64; 3]> = (0..n).map(|k| [k as f64, 1.0, -2.0]).collect();
    let all = reference_to_body(&h, &eop, &times, &fields, &BodyOptions::default()).unwrap();
    let mut one = vec![None; n];
    let counts = chunk(&h, &eop, &times, &fields, 10 * S, 60 * S, &mut one);
    assert_eq!(all.field_body_nt, one);
    assert_eq!((all.used, all.outside_span, all.in_gap), counts);
    assert!(all.outside_span > 0 && all.used > 0);
    assert!(matches!(
        reference_to_body(&h, &eop, &times, &fields[1..], &BodyOptions::default()),
        Err(AttitudeError::LengthMismatch { .. })
    ));
    for bad in [
        BodyOptions {
            max_gap_s: -1.0,
            ..BodyOptions::default()
        },
        BodyOptions {
            max_gap_s: f64::NAN,
            ..BodyOptions::default()
        },
        BodyOptions {
            grid_step_s: 0.5,
            ..BodyOptions::default()
        },
    ] {
        assert!(matches!(
            reference_to_body(&h, &eop, &times[..1], &fields[..1], &bad),
            Err(AttitudeError::Option(_))
        ));
    }
}
