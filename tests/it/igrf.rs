//! IGRF-14 against the published check values and the 50 development vectors, plus time
//! limits, epoch continuity, poles, bad input and the trait/batch interfaces.

use magcal::geodesy::{Geodetic, Spherical};
use magcal::geomag::{FieldError, FieldModel, Igrf14};
use magcal::tabular::{Record, Table};
use magcal::time::Epoch;

const OFFICIAL: &str = include_str!("../data/igrf/official_testvalues.csv");
const VECTORS: &str = include_str!("../data/igrf/vectors_dev.csv");

/// Rows of a CSV as (record accessor by column name).
fn rows(text: &str) -> Vec<Vec<(String, String)>> {
    let table = Table::parse(text).unwrap();
    let names = table.header().names().to_vec();
    table
        .records()
        .map(|r| {
            let r: Record<'_> = r.unwrap();
            names
                .iter()
                .cloned()
                .zip(r.fields().iter().map(|s| s.to_string()))
                .collect()
        })
        .collect()
}

fn get<'a>(row: &'a [(String, String)], name: &str) -> &'a str {
    &row.iter().find(|(n, _)| n == name).unwrap().1
}

fn num(row: &[(String, String)], name: &str) -> f64 {
    get(row, name).parse().unwrap()
}

fn assert_close(what: &str, got: f64, expected: f64, tol: f64) {
    assert!(
        (got - expected).abs() <= tol,
        "{what}: got {got}, expected {expected} (diff {:e}, tolerance {tol:e})",
        got - expected
    );
}

#[test]
fn official_check_values() {
    let igrf = Igrf14::get();
    let rows = rows(OFFICIAL);
    assert_eq!(rows.len(), 12);
    for row in &rows {
        let year = num(row, "decimal_year");
        let f = igrf
            .field_geocentric(
                year,
                num(row, "r_km"),
                num(row, "colat_gc_deg").to_radians(),
                num(row, "lon_deg").to_radians(),
            )
            .unwrap();
        let [x, y, z] = f.geocentric_ned_nt();
        for (c, got) in [("X", x), ("Y", y), ("Z", z)] {
            let what = format!("{year} {c}");
            assert_close(&what, got, num(row, &format!("{c}_nT")), 0.01);
            assert_close(&what, got, num(row, &format!("oracle_{c}_nT")), 1e-3);
        }
    }
}

fn vector_rows() -> Vec<Vec<(String, String)>> {
    let rows = rows(VECTORS);
    assert_eq!(rows.len(), 50);
    rows
}

fn position(row: &[(String, String)]) -> Geodetic {
    Geodetic::new(num(row, "lat_deg"), num(row, "lon_deg"), num(row, "alt_km")).unwrap()
}

#[test]
fn development_vectors_time_and_position() {
    for row in &vector_rows() {
        let epoch = Epoch::parse_rfc3339(get(row, "time")).unwrap();
        assert_close(
            "decimal year",
            epoch.decimal_year(),
            num(row, "decimal_year"),
            1e-9,
        );
        let p = position(row);
        let ecef = p.to_ecef_km();
        for (i, c) in ["x_ecef_km", "y_ecef_km", "z_ecef_km"].iter().enumerate() {
            assert_close(c, ecef[i], num(row, c), 1e-6);
        }
        let s = Spherical::from_ecef_km(ecef);
        assert_close("r_km", s.r_km, num(row, "r_km"), 1e-6);
        assert_close("colat", s.colat_deg(), num(row, "colat_gc_deg"), 1e-9);
    }
}

/// Every component from geodetic input, both with the instant and with the decimal year.
#[test]
fn development_vectors_geodetic_input() {
    let igrf = Igrf14::get();
    for row in &vector_rows() {
        let time = get(row, "time");
        let epoch = Epoch::parse_rfc3339(time).unwrap();
        let p = position(row);
        let f = igrf.field_geodetic(epoch, &p).unwrap();
        let by_year = igrf.field_geodetic(num(row, "decimal_year"), &p).unwrap();
        let checks = [
            ("B_north_nT", f.north_nt, by_year.north_nt),
            ("B_east_nT", f.east_nt, by_year.east_nt),
            ("B_down_nT", f.down_nt, by_year.down_nt),
            ("B_r_nT", f.r_nt, by_year.r_nt),
            ("B_theta_nT", f.theta_nt, by_year.theta_nt),
            ("B_phi_nT", f.phi_nt, by_year.phi_nt),
            ("B_x_ecef_nT", f.ecef_nt[0], by_year.ecef_nt[0]),
            ("B_y_ecef_nT", f.ecef_nt[1], by_year.ecef_nt[1]),
            ("B_z_ecef_nT", f.ecef_nt[2], by_year.ecef_nt[2]),
            ("F_nT", f.total_nt(), by_year.total_nt()),
            ("H_nT", f.horizontal_nt(), by_year.horizontal_nt()),
        ];
        for (column, got, got_by_year) in checks {
            let what = format!("{time} ({}, {}) {column}", p.lat_deg, p.lon_deg);
            assert_close(&what, got, num(row, column), 1e-3);
            assert_close(&what, got_by_year, num(row, column), 1e-3);
        }
        assert_close("D_deg", f.declination_deg(), num(row, "D_deg"), 1e-4);
        assert_close("I_deg", f.inclination_deg(), num(row, "I_deg"), 1e-4);
        // The geodetic route to ECEF agrees with the spherical one.
        let via_ned = p.ned_basis().ned_to_ecef(f.ned_nt());
        for (a, b) in via_ned.iter().zip(f.ecef_nt) {
            assert_close("NED→ECEF", *a, b, 1e-9);
        }
    }
}

/// ECEF positions in, ECEF field out (the trait path) and the full components from ECEF.
#[test]
fn development_vectors_ecef_input() {
    let igrf = Igrf14::get();
    let model: &dyn FieldModel = igrf;
    for row in &vector_rows() {
        let epoch = Epoch::parse_rfc3339(get(row, "time")).unwrap();
        let pos = [
            num(row, "x_ecef_km"),
            num(row, "y_ecef_km"),
            num(row, "z_ecef_km"),
        ];
        let b = model.field_ecef_nt(epoch, pos).unwrap();
        let full = igrf.field_ecef(epoch, pos).unwrap();
        for (i, c) in ["B_x_ecef_nT", "B_y_ecef_nT", "B_z_ecef_nT"]
            .iter()
            .enumerate()
        {
            // Positions are printed to 1e-9 km: about 1e-8 nT of field.
            assert_close(c, b[i], num(row, c), 1e-3);
            assert_close(c, full.ecef_nt[i], num(row, c), 1e-3);
        }
        assert_close("down from ECEF", full.down_nt, num(row, "B_down_nT"), 1e-3);
        assert_close("F from ECEF", full.total_nt(), num(row, "F_nT"), 1e-3);
        // North and East from ECEF input: off the polar axis the geodetic axes are those of
        // the geodetic input. The file's positions are rounded to 1e-9 km, which turns the
        // horizontal axes by up to 1e-9 km / ρ near a pole, so use the unrounded position.
        if num(row, "lat_deg").abs() < 90.0 {
            let exact = igrf.field_ecef(epoch, position(row).to_ecef_km()).unwrap();
            assert_close(
                "north from ECEF",
                exact.north_nt,
                num(row, "B_north_nT"),
                1e-3,
            );
            assert_close("east from ECEF", exact.east_nt, num(row, "B_east_nT"), 1e-3);
            assert_close(
                "D from ECEF",
                exact.declination_deg(),
                num(row, "D_deg"),
                1e-4,
            );
        }
    }
}

#[test]
fn validity_limits_of_time() {
    let igrf = Igrf14::get();
    let p = Geodetic::new(45.0, 10.0, 0.0).unwrap();
    let at = |text: &str| igrf.field_geodetic(Epoch::parse_rfc3339(text).unwrap(), &p);
    assert!(at("2030-01-01T00:00:00Z").is_ok());
    assert!(at("1900-01-01T00:00:00Z").is_ok());
    assert!(at("2029-12-31T23:59:59.999999999Z").is_ok());
    for text in [
        "2030-01-02T00:00:00Z",
        "1899-12-31T00:00:00Z",
        "2030-01-01T00:00:00.000000001Z",
        "1899-12-31T23:59:59.999999999Z",
    ] {
        let e = at(text).unwrap_err();
        assert!(matches!(e, FieldError::OutsideValidity { .. }), "{text}");
        let message = e.to_string();
        assert!(
            message.contains(&text[..10]) && message.contains("outside the validity of IGRF-14"),
            "{message}"
        );
    }
    let e = igrf.field_geodetic(1899.99, &p).unwrap_err();
    assert!(e.to_string().contains("1899.99"), "{e}");
    assert!(igrf.field_geodetic(f64::NAN, &p).is_err());
    assert!(igrf.coefficients_at(2030.000001).is_err());
}

/// The field is continuous at every 5-year epoch and at the start of the SV interval; at an
/// epoch the coefficients are exactly those of the table.
#[test]
fn continuity_across_epochs() {
    let igrf = Igrf14::get();
    let points = [
        Geodetic::new(-33.0, 151.0, 0.0).unwrap(),
        Geodetic::new(78.0, -20.0, 800.0).unwrap(),
    ];
    for k in 1..=25 {
        let epoch = 1900.0 + 5.0 * f64::from(k);
        let set = igrf.coefficients_at(epoch).unwrap();
        let column = &igrf.table().epochs[k as usize];
        assert_eq!(set.gauss(), column, "epoch {epoch}");
        for p in &points {
            let before = igrf.field_geodetic(epoch - 1e-9, p).unwrap();
            let after = igrf.field_geodetic(epoch + 1e-9, p).unwrap();
            let at = igrf.field_geodetic(epoch, p).unwrap();
            for (a, b) in [(before, at), (at, after)] {
                for (x, y) in a.ned_nt().iter().zip(b.ned_nt()) {
                    assert!((x - y).abs() < 1e-6, "jump at {epoch}: {x} vs {y}");
                }
            }
        }
    }
    // One nanosecond either side of 2025-01-01 as instants.
    let e2025 = Epoch::parse_rfc3339("2025-01-01T00:00:00Z").unwrap();
    let p = &points[0];
    let a = igrf
        .field_geodetic(e2025.checked_add_ns(-1).unwrap(), p)
        .unwrap();
    let b = igrf.field_geodetic(e2025, p).unwrap();
    assert!((a.total_nt() - b.total_nt()).abs() < 1e-6);
}

#[test]
fn poles_are_finite_and_continuous() {
    let igrf = Igrf14::get();
    let year = 2026.5;
    for (pole, sign) in [(90.0, 1.0), (-90.0, -1.0)] {
        for lon in [-180.0, -45.0, 0.0, 120.0] {
            let exact = igrf
                .field_geodetic(year, &Geodetic::new(pole, lon, 300.0).unwrap())
                .unwrap();
            let near = igrf
                .field_geodetic(
                    year,
                    &Geodetic::new(pole - sign * 1e-7, lon, 300.0).unwrap(),
                )
                .unwrap();
            let values = exact.ned_nt().into_iter().chain(exact.ecef_nt);
            assert!(values.into_iter().all(f64::is_finite), "{exact:?}");
            // 1e-7 deg is about 0.01 m: the field changes by far less than 1e-3 nT.
            for (a, b) in exact.ned_nt().iter().zip(near.ned_nt()) {
                assert!((a - b).abs() < 1e-3, "{pole} {lon}: {a} vs {b}");
            }
            for (a, b) in exact.ecef_nt.iter().zip(near.ecef_nt) {
                assert!((a - b).abs() < 1e-3, "{pole} {lon}: {a} vs {b}");
            }
            // The ECEF vector at the pole does not depend on the longitude.
            let reference = igrf
                .field_geodetic(year, &Geodetic::new(pole, 0.0, 300.0).unwrap())
                .unwrap();
            for (a, b) in exact.ecef_nt.iter().zip(reference.ecef_nt) {
                assert!((a - b).abs() < 1e-9);
            }
        }
        // Geocentric input exactly on the axis and 1e-9 rad off it.
        let colat = if sign > 0.0 {
            0.0
        } else {
            std::f64::consts::PI
        };
        let on = igrf.field_geocentric(year, 6900.0, colat, 0.3).unwrap();
        let off = igrf
            .field_geocentric(year, 6900.0, colat + sign * 1e-9, 0.3)
            .unwrap();
        for (a, b) in [
            (on.r_nt, off.r_nt),
            (on.theta_nt, off.theta_nt),
            (on.phi_nt, off.phi_nt),
        ] {
            assert!(a.is_finite() && (a - b).abs() < 1e-3, "{a} vs {b}");
        }
        // ECEF input on the axis.
        let b = igrf.field_ecef_nt_batch(&[(year, [0.0, 0.0, sign * 6900.0])]);
        assert!(b[0].as_ref().unwrap().iter().all(|v| v.is_finite()));
    }
}

#[test]
fn bad_input_is_an_error_value() {
    let igrf = Igrf14::get();
    let p = |lat, lon, alt| Geodetic {
        lat_deg: lat,
        lon_deg: lon,
        alt_km: alt,
    };
    for bad in [
        p(90.000_001, 0.0, 0.0),
        p(-91.0, 0.0, 0.0),
        p(f64::NAN, 0.0, 0.0),
        p(0.0, f64::NAN, 0.0),
        p(0.0, f64::INFINITY, 0.0),
        p(0.0, 0.0, f64::NAN),
        p(0.0, 0.0, -1000.001),
        p(0.0, 0.0, 100_000.001),
    ] {
        assert!(igrf.field_geodetic(2020.0, &bad).is_err(), "{bad:?}");
    }
    assert!(matches!(
        igrf.field_geodetic(2020.0, &p(0.0, 0.0, -1500.0)),
        Err(FieldError::AltitudeOutOfRange { .. })
    ));
    for ok in [
        p(0.0, 0.0, -1000.0),
        p(0.0, 0.0, 100_000.0),
        p(-90.0, 720.0, 0.0),
    ] {
        assert!(igrf.field_geodetic(2020.0, &ok).is_ok(), "{ok:?}");
    }
    let e = Epoch::parse_rfc3339("2020-01-01T00:00:00Z").unwrap();
    for bad in [
        [0.0, 0.0, 0.0],
        [f64::NAN, 0.0, 7000.0],
        [7000.0, f64::INFINITY, 0.0],
        [1000.0, 0.0, 0.0],
        [200_000.0, 0.0, 0.0],
    ] {
        assert!(igrf.field_ecef_nt(e, bad).is_err(), "{bad:?}");
        assert!(igrf.field_ecef(e, bad).is_err(), "{bad:?}");
    }
    assert!(igrf.field_geocentric(2020.0, 7000.0, -0.1, 0.0).is_err());
    assert!(igrf.field_geocentric(2020.0, 7000.0, 3.2, 0.0).is_err());
    assert!(igrf.field_geocentric(2020.0, f64::NAN, 1.0, 0.0).is_err());
}

/// The BGS web service value for Boulder reported in `docs/architecture.md#igrf-validation` (printed to 1 nT and
/// 0.001°): an external check of the geodetic route.
#[test]
fn bgs_web_service_boulder() {
    let epoch = Epoch::parse_rfc3339("2026-09-06T00:00:00Z").unwrap();
    let f = Igrf14::get()
        .field_geodetic(epoch, &Geodetic::new(40.137, -105.237, 1.682).unwrap())
        .unwrap();
    assert_close("X", f.north_nt, 20519.0, 1.0);
    assert_close("Y", f.east_nt, 2758.0, 1.0);
    assert_close("Z", f.down_nt, 46764.0, 1.0);
    assert_close("F", f.total_nt(), 51142.0, 1.0);
    assert_close("D", f.declination_deg(), 7.656, 1e-3);
    assert_close("I", f.inclination_deg(), 66.120, 1e-3);
}

/// The batch results are those of single evaluations, with mixed and repeated times and an
/// invalid point in the middle; the trait object's batch agrees too.
#[test]
fn batch_matches_single_evaluations() {
    let igrf = Igrf14::get();
    let t1 = Epoch::parse_rfc3339("2027-03-01T00:00:00Z").unwrap();
    let t2 = Epoch::parse_rfc3339("1950-07-01T12:00:00Z").unwrap();
    let bad_time = Epoch::parse_rfc3339("2031-01-01T00:00:00Z").unwrap();
    let geo = [
        (t1, Geodetic::new(10.0, 20.0, 400.0).unwrap()),
        (t1, Geodetic::new(-60.0, 170.0, 0.0).unwrap()),
        (
            t1,
            Geodetic {
                lat_deg: 95.0,
                lon_deg: 0.0,
                alt_km: 0.0,
            },
        ),
        (bad_time, Geodetic::new(0.0, 0.0, 0.0).unwrap()),
        (t2, Geodetic::new(0.0, 0.0, 0.0).unwrap()),
        (t1, Geodetic::new(89.0, -10.0, 2000.0).unwrap()),
    ];
    let batch = igrf.field_geodetic_batch(&geo);
    assert_eq!(batch.len(), geo.len());
    for ((t, p), got) in geo.iter().zip(&batch) {
        assert_eq!(got, &igrf.field_geodetic(*t, p));
    }
    assert!(batch[2].is_err() && batch[3].is_err());
    // Two instants with the same decimal year (2030.0): only the first is valid.
    let end = Igrf14::VALID_TO_EPOCH;
    let p = Geodetic::new(0.0, 0.0, 0.0).unwrap();
    let after = end.checked_add_ns(1_000).unwrap();
    assert_eq!(end.decimal_year(), after.decimal_year());
    let ends = igrf.field_geodetic_batch(&[(end, p), (after, p), (end, p)]);
    assert!(
        ends[0].is_ok() && ends[1].is_err() && ends[2].is_ok(),
        "{ends:?}"
    );
    let ecef: Vec<(Epoch, [f64; 3])> = geo
        .iter()
        .filter(|(_, p)| p.lat_deg.abs() <= 90.0)
        .map(|(t, p)| (*t, p.to_ecef_km()))
        .collect();
    let model: &dyn FieldModel = igrf;
    assert_eq!(model.name(), "IGRF-14");
    for ((t, pos), got) in ecef.iter().zip(model.field_ecef_nt_batch(&ecef)) {
        assert_eq!(got, model.field_ecef_nt(*t, *pos));
    }
}
