//! Interpolation accuracy on an analytic Keplerian orbit sampled every 60 s.

use magcal::orbit::frames::{self, Frame};
use magcal::orbit::{EarthOrientation, Ephemeris, Method, OemRecord, OemWriter, write_kvn};
use magcal::time::Epoch;

const MU_KM3_S2: f64 = 398600.4418;

/// A Keplerian orbit: a = 6878 km, e = 0.02, i = 51.6°, Ω = 30°, ω = 60°, M₀ = 10°.
struct Kepler {
    a: f64,
    e: f64,
    rotation: [[f64; 3]; 3],
    m0: f64,
}

impl Kepler {
    fn new() -> Self {
        let (i, raan, argp) = (51.6f64.to_radians(), 30f64.to_radians(), 60f64.to_radians());
        let (si, ci) = i.sin_cos();
        let (so, co) = raan.sin_cos();
        let (sw, cw) = argp.sin_cos();
        // Perifocal → inertial.
        let rotation = [
            [co * cw - so * sw * ci, -co * sw - so * cw * ci, so * si],
            [so * cw + co * sw * ci, -so * sw + co * cw * ci, -co * si],
            [sw * si, cw * si, ci],
        ];
        Self {
            a: 6878.0,
            e: 0.02,
            rotation,
            m0: 10f64.to_radians(),
        }
    }

    /// Position (km) and velocity (km/s) `t` seconds after the reference epoch.
    fn state(&self, t: f64) -> ([f64; 3], [f64; 3]) {
        let n = (MU_KM3_S2 / self.a.powi(3)).sqrt();
        let m = self.m0 + n * t;
        let mut ea = m;
        for _ in 0..30 {
            ea -= (ea - self.e * ea.sin() - m) / (1.0 - self.e * ea.cos());
        }
        let (se, ce) = ea.sin_cos();
        let b = self.a * (1.0 - self.e * self.e).sqrt();
        let pf = [self.a * (ce - self.e), b * se, 0.0];
        let edot = n / (1.0 - self.e * ce);
        let vf = [-self.a * se * edot, b * ce * edot, 0.0];
        let rot = |v: [f64; 3]| {
            let r = &self.rotation;
            [0, 1, 2].map(|k| r[k][0] * v[0] + r[k][1] * v[1] + r[k][2] * v[2])
        };
        (rot(pf), rot(vf))
    }
}

fn t0() -> Epoch {
    Epoch::parse_rfc3339("2026-04-01T00:00:00Z").unwrap()
}

fn at(seconds: f64) -> Epoch {
    t0().checked_add_ns((seconds * 1e9).round() as i64).unwrap()
}

/// An OEM of the orbit: 121 states, 60 s apart (2 h), in GCRF.
fn oem(interpolation: Method) -> String {
    let k = Kepler::new();
    let states: Vec<OemRecord> = (0..=120)
        .map(|i| {
            let t = 60.0 * f64::from(i);
            let (position_km, velocity_km_s) = k.state(t);
            OemRecord {
                epoch: at(t),
                position_km,
                velocity_km_s,
            }
        })
        .collect();
    write_kvn(&OemWriter {
        comments: &[],
        creation_date: t0(),
        originator: "MAGCAL-TESTS",
        object_name: "KEPLER",
        object_id: "2026-100A",
        frame: Frame::Gcrf,
        interpolation,
        states: &states,
        time_decimals: 3,
        position_decimals: 9,
        velocity_decimals: 12,
    })
    .unwrap()
}

/// Largest distance (km) between the interpolated ITRF position and the analytic orbit rotated
/// to ITRF, over off-grid instants including the first and last intervals.
fn max_error_km(text: &str) -> f64 {
    let k = Kepler::new();
    let eph = Ephemeris::from_oem(text).unwrap();
    assert!(eph.notes().is_empty(), "{:?}", eph.notes());
    let offsets: Vec<f64> = (0..717)
        .map(|i| 7.0 + 10.0 * f64::from(i))
        .chain([0.4, 7199.3])
        .collect();
    let instants: Vec<Epoch> = offsets.iter().map(|&s| at(s)).collect();
    let got = eph.positions_itrf_km(&instants).unwrap();
    let eop = EarthOrientation::none();
    offsets
        .iter()
        .zip(&instants)
        .zip(&got)
        .map(|((&s, &t), g)| {
            let want = frames::to_itrf_km(Frame::Gcrf, t, k.state(s).0, &eop).unwrap();
            ((g[0] - want[0]).powi(2) + (g[1] - want[1]).powi(2) + (g[2] - want[2]).powi(2)).sqrt()
        })
        .fold(0.0, f64::max)
}

#[test]
fn lagrange_degree_7_is_within_a_metre() {
    let e = max_error_km(&oem(Method::Lagrange { degree: 7 }));
    assert!(e < 1e-3, "Lagrange 7: {e} km");
}

#[test]
fn hermite_is_within_a_metre() {
    for degree in [5, 7] {
        let e = max_error_km(&oem(Method::Hermite { degree }));
        assert!(e < 1e-3, "Hermite {degree}: {e} km");
    }
}

#[test]
fn low_degrees_are_measurably_worse() {
    // A check that the comparison can fail: linear interpolation of a LEO orbit at 60 s spacing
    // is kilometres off, Lagrange 3 is metres off.
    let linear = max_error_km(&oem(Method::Linear));
    assert!(linear > 1.0, "linear: {linear} km");
    let cubic = max_error_km(&oem(Method::Lagrange { degree: 3 }));
    assert!(cubic > 1e-3 && cubic < 0.1, "Lagrange 3: {cubic} km");
}

#[test]
fn tabulated_states_are_reproduced_and_batches_agree_with_single_calls() {
    let text = oem(Method::Lagrange { degree: 7 });
    let eph = Ephemeris::from_oem(&text).unwrap();
    let k = Kepler::new();
    let eop = EarthOrientation::none();
    for s in [0.0, 60.0, 3600.0, 7200.0] {
        let got = eph.position_itrf_km(at(s)).unwrap();
        let want = frames::to_itrf_km(Frame::Gcrf, at(s), k.state(s).0, &eop).unwrap();
        for c in 0..3 {
            assert!(
                (got[c] - want[c]).abs() < 1e-8,
                "t={s}: {got:?} vs {want:?}"
            );
        }
    }
    // Unsorted batch = the same values as one call per instant.
    let instants: Vec<Epoch> = [5000.5, 10.0, 7100.0, 3.0, 3600.25].map(at).to_vec();
    let batch = eph.positions_itrf_km(&instants).unwrap();
    for (t, b) in instants.iter().zip(&batch) {
        assert_eq!(eph.position_itrf_km(*t).unwrap(), *b);
    }
}

#[test]
fn state_vector_csv_matches_the_oem() {
    let k = Kepler::new();
    let mut with_v = String::from("time,x_km,y_km,z_km,vx_km_s,vy_km_s,vz_km_s\n");
    let mut without_v = String::from("time,x_km,y_km,z_km\n");
    for i in 0..=120 {
        let t = 60.0 * f64::from(i);
        let (p, v) = k.state(t);
        let time = at(t).to_rfc3339();
        with_v.push_str(&format!(
            "{time},{},{},{},{},{},{}\n",
            p[0], p[1], p[2], v[0], v[1], v[2]
        ));
        without_v.push_str(&format!("{time},{},{},{}\n", p[0], p[1], p[2]));
    }
    let eop = EarthOrientation::none();
    for text in [&with_v, &without_v] {
        let eph = Ephemeris::from_state_vectors_csv(text, Frame::Gcrf).unwrap();
        for s in [31.0, 3333.3, 7170.0] {
            let got = eph.position_itrf_km(at(s)).unwrap();
            let want = frames::to_itrf_km(Frame::Gcrf, at(s), k.state(s).0, &eop).unwrap();
            let d = ((got[0] - want[0]).powi(2)
                + (got[1] - want[1]).powi(2)
                + (got[2] - want[2]).powi(2))
            .sqrt();
            assert!(d < 1e-3, "{d} km");
        }
    }
    // The same numbers declared ITRF are not rotated: the frame is the caller's statement.
    let itrf = Ephemeris::from_state_vectors_csv(&with_v, Frame::Itrf).unwrap();
    let p = itrf.position_itrf_km(at(60.0)).unwrap();
    let want = k.state(60.0).0;
    assert!((p[0] - want[0]).abs() < 1e-9 && (p[2] - want[2]).abs() < 1e-9);
}
