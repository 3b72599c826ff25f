//! Frame rotations to ITRF: Vallado's worked example (Fundamentals of Astrodynamics, 4th ed.,
//! Example 3-15; also AIAA 2006-6753), agreement with satkit's per-instant rotations, the
//! accuracy of the one-hour grid, and EOP files.

use magcal::orbit::frames::{self, Frame, Matrix3};
use magcal::orbit::{EarthOrientation, EopRow};
use magcal::time::Epoch;
use satkit::earth_orientation_params::{self as satkit_eop, EopRecord};
use satkit::{Instant, Vector3};

/// The example's instant, 2004-04-06 07:51:28.386009 UTC (TAI − UTC = 32 s).
fn vallado_instant() -> Epoch {
    Epoch::parse_rfc3339("2004-04-06T07:51:28.386009Z").unwrap()
}

/// The example's Earth orientation: UT1 − UTC = −0.4399619 s, xp = −0.140682″,
/// yp = 0.333309″, dX = −0.205 mas, dY = −0.136 mas, held over the day.
fn vallado_eop() -> EarthOrientation {
    let row = |mjd_utc| EopRow {
        mjd_utc,
        ut1_minus_utc_s: -0.439_961_9,
        xp_arcsec: -0.140_682,
        yp_arcsec: 0.333_309,
        dx_mas: -0.205,
        dy_mas: -0.136,
    };
    EarthOrientation::from_rows(&[row(53_101.0), row(53_102.0)]).unwrap()
}

const R_ITRF: [f64; 3] = [-1033.4793830, 7901.2952754, 6380.3565958];
const R_GCRF: [f64; 3] = [5102.508958, 6123.011401, 6378.136928];
const R_TEME: [f64; 3] = [5094.18016210, 6127.64465950, 6380.34453270];
/// The example's J2000 (mean equator and equinox of J2000, IAU-76/FK5) vector, 0.1 m digits.
const R_J2000: [f64; 3] = [5102.5096, 6123.01152, 6378.1363];

fn distance(a: [f64; 3], b: [f64; 3]) -> f64 {
    (0..3).map(|c| (a[c] - b[c]).powi(2)).sum::<f64>().sqrt()
}

#[test]
fn vallado_gcrf_and_teme_to_itrf_with_eop() {
    let t = vallado_instant();
    let eop = vallado_eop();
    let gcrf = frames::to_itrf_km(Frame::Gcrf, t, R_GCRF, &eop).unwrap();
    // The example's GCRF vector comes from its IAU-76/FK5 reduction with EOP corrections;
    // the IAU 2006/2000A chain lands about 1 cm away.
    assert!(
        distance(gcrf, R_ITRF) < 5e-5,
        "GCRF: {} km",
        distance(gcrf, R_ITRF)
    );
    // TEME -> ITRF is the same model (GMST82, polar motion) as the example: centimetres.
    let teme = frames::to_itrf_km(Frame::Teme, t, R_TEME, &eop).unwrap();
    assert!(
        distance(teme, R_ITRF) < 1e-4,
        "TEME: {} km",
        distance(teme, R_ITRF)
    );
    // EME2000 goes through the frame bias; the example's J2000 vector lands within ~1 m.
    let eme = frames::to_itrf_km(Frame::Eme2000, t, R_J2000, &eop).unwrap();
    assert!(
        distance(eme, R_ITRF) < 2e-3,
        "EME2000: {} km",
        distance(eme, R_ITRF)
    );
    // The bias is applied: the same numbers read as GCRF land about 0.7 m elsewhere.
    let as_gcrf = frames::to_itrf_km(Frame::Gcrf, t, R_J2000, &eop).unwrap();
    assert!(distance(as_gcrf, eme) > 3e-4, "{}", distance(as_gcrf, eme));
}

#[test]
fn vallado_without_eop_is_within_the_documented_half_kilometre() {
    let t = vallado_instant();
    let none = EarthOrientation::none();
    for (frame, r) in [
        (Frame::Gcrf, R_GCRF),
        (Frame::Teme, R_TEME),
        (Frame::Eme2000, R_J2000),
    ] {
        let got = frames::to_itrf_km(frame, t, r, &none).unwrap();
        let d = distance(got, R_ITRF);
        // UT1 − UTC = −0.44 s is 6.6″ of Earth rotation: about 0.26 km at this radius.
        assert!(d < 0.5, "{frame}: {d} km");
        assert!(
            d > 0.1,
            "{frame}: {d} km (the no-EOP error should be visible here)"
        );
    }
}

fn apply_quaternion(q: &satkit::Quaternion, r: [f64; 3]) -> [f64; 3] {
    let v = *q * Vector3::from_array(r);
    [v[0], v[1], v[2]]
}

fn rotate(m: &Matrix3, r: [f64; 3]) -> [f64; 3] {
    std::array::from_fn(|i| (0..3).map(|j| m[(i, j)] * r[j]).sum())
}

/// Instants over 2026-03-10 .. 2026-03-13 at whole microseconds.
fn instants() -> Vec<Epoch> {
    let start = Epoch::parse_rfc3339("2026-03-10T00:00:00Z").unwrap();
    (0..240)
        .map(|k| start.checked_add_ns(k * 1_117_001_003_000).unwrap())
        .collect()
}

/// satkit's own EOP table is process-wide; everything that sets it is in this one test.
#[test]
fn rotations_match_satkit_per_instant_with_and_without_eop() {
    satkit_eop::disable_eop_time_warning();
    let r = [6500.0, -2100.0, 1800.0];
    let check = |ours: &EarthOrientation, label: &str| {
        let mut worst = [0.0f64; 2];
        for t in instants() {
            let inst = Instant::from_unixtime_microseconds(t.unix_ns() / 1_000);
            let gcrf = rotate(&frames::rotation_to_itrf(Frame::Gcrf, t, ours).unwrap(), r);
            let teme = rotate(&frames::rotation_to_itrf(Frame::Teme, t, ours).unwrap(), r);
            let sat_gcrf = apply_quaternion(&satkit::frametransform::qgcrf2itrf(&inst), r);
            let sat_teme = apply_quaternion(&satkit::frametransform::qteme2itrf(&inst), r);
            worst[0] = worst[0].max(distance(gcrf, sat_gcrf));
            worst[1] = worst[1].max(distance(teme, sat_teme));
        }
        assert!(worst[0] < 1e-6, "{label} GCRF: {} km", worst[0]);
        assert!(worst[1] < 1e-6, "{label} TEME: {} km", worst[1]);
    };

    // No EOP on our side = a table of zeros on satkit's side. Daily rows: satkit (like magcal)
    // interpolates UT1 − TAI between rows, so rows years apart would not mean UT1 = UTC.
    let zero = |mjd_utc| EopRecord {
        mjd_utc,
        dut1: 0.0,
        xp: 0.0,
        yp: 0.0,
        lod: 0.0,
        dx: 0.0,
        dy: 0.0,
        observed: true,
    };
    let zeros: Vec<EopRecord> = (61_100..61_120).map(|d| zero(f64::from(d))).collect();
    satkit_eop::set_table(&zeros).unwrap();
    check(&EarthOrientation::none(), "no EOP");

    // A varying table, the same rows on both sides (values of the size IERS publishes).
    let rows: Vec<EopRow> = (0..6)
        .map(|d| {
            let d = f64::from(d);
            EopRow {
                mjd_utc: 61_108.0 + d,
                ut1_minus_utc_s: 0.071 - 0.0011 * d,
                xp_arcsec: 0.152 + 0.0013 * d,
                yp_arcsec: 0.401 - 0.0009 * d,
                dx_mas: 0.21 + 0.01 * d,
                dy_mas: -0.12 + 0.02 * d,
            }
        })
        .collect();
    let records: Vec<EopRecord> = rows
        .iter()
        .map(|r| EopRecord {
            mjd_utc: r.mjd_utc,
            dut1: r.ut1_minus_utc_s,
            xp: r.xp_arcsec,
            yp: r.yp_arcsec,
            lod: 0.0011,
            dx: r.dx_mas,
            dy: r.dy_mas,
            observed: true,
        })
        .collect();
    satkit_eop::set_table(&records).unwrap();
    let ours = EarthOrientation::from_rows(&rows).unwrap();
    check(&ours, "EOP table");

    // The same table as a finals2000A file: our column reader and satkit's agree.
    let text: String = rows.iter().map(finals_line).collect::<Vec<_>>().join("\n");
    let from_file = EarthOrientation::from_finals2000a(&text).unwrap();
    satkit_eop::init_from_bytes(text.as_bytes()).unwrap();
    check(&from_file, "finals2000A");
    for t in instants().iter().step_by(17) {
        let tai_utc = 37;
        let mine = from_file.at(*t, tai_utc);
        let inst = Instant::from_unixtime_microseconds(t.unix_ns() / 1_000);
        let theirs = satkit_eop::get(&inst).unwrap();
        assert!((mine.ut1_minus_utc_s - theirs[0]).abs() < 1e-9);
        assert!((mine.xp_arcsec - theirs[1]).abs() < 1e-9);
        assert!((mine.yp_arcsec - theirs[2]).abs() < 1e-9);
        assert!((mine.dx_mas - theirs[4]).abs() < 1e-9);
        assert!((mine.dy_mas - theirs[5]).abs() < 1e-9);
    }
}

/// A `finals2000A.all` line (columns per the IERS readme) for one row.
fn finals_line(r: &EopRow) -> String {
    let mjd = r.mjd_utc;
    // Calendar columns 1-6 (YYMMDD) from the MJD.
    let days = mjd as i64 - 40_587;
    let (y, m, d) = magcal::time::civil_from_days(days);
    let e = 0.0001;
    format!(
        "{:02}{:2}{:2} {mjd:8.2} I {:9.6}{e:9.6} {:9.6}{e:9.6}  I{:10.7}{e:10.7} {:7.4}{e:7.4}  I {:9.3}{e:9.3} {:9.3}{e:9.3}",
        y % 100,
        m,
        d,
        r.xp_arcsec,
        r.yp_arcsec,
        r.ut1_minus_utc_s,
        1.1,
        r.dx_mas,
        r.dy_mas
    )
}

#[test]
fn the_hourly_grid_costs_less_than_a_millimetre() {
    let r = [6500.0, -2100.0, 1800.0];
    let eop = vallado_eop();
    let none = EarthOrientation::none();
    let mut worst = 0.0f64;
    for t in instants() {
        for frame in [Frame::Gcrf, Frame::Eme2000, Frame::Teme, Frame::Icrf] {
            for e in [&eop, &none] {
                let grid = rotate(&frames::rotation_to_itrf(frame, t, e).unwrap(), r);
                let exact = rotate(&frames::rotation_to_itrf_exact(frame, t, e).unwrap(), r);
                worst = worst.max(distance(grid, exact));
            }
        }
    }
    assert!(worst < 1e-6, "{worst} km");
    // ITRF is not rotated.
    let t = vallado_instant();
    assert_eq!(
        frames::to_itrf_km(Frame::Itrf, t, R_ITRF, &eop).unwrap(),
        R_ITRF
    );
}
