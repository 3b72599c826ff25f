//! TLE reading and SGP4: agreement with an independent implementation (the `sgp4` crate,
//! AFSPC compatibility mode) to 1e-6 km in TEME, and with Vallado's published vectors.

use magcal::orbit::frames::{self, Frame};
use magcal::orbit::tle;
use magcal::orbit::{EarthOrientation, Ephemeris, EphemerisKind, Span};
use magcal::time::Epoch;

/// Element sets from Vallado's SGP4 verification set (SGP4-VER.TLE): near-Earth with high
/// eccentricity, with drag, sun-synchronous, and deep-space (Molniya, GPS, 12 h resonant).
const SETS: [(&str, &str); 6] = [
    (
        "1 00005U 58002B   00179.78495062  .00000023  00000-0  28098-4 0  4753",
        "2 00005  34.2682 348.7242 1859667 331.7664  19.3264 10.82419157413667",
    ),
    (
        "1 06251U 62025E   06176.82412014  .00008885  00000-0  12808-3 0  3985",
        "2 06251  58.0579  54.0425 0030035 139.1568 221.1854 15.56387291  6774",
    ),
    (
        "1 28057U 03049A   06177.78615833  .00000060  00000-0  35940-4 0  1836",
        "2 28057  98.4283 247.6961 0000884  88.1964 271.9322 14.35478080140550",
    ),
    (
        "1 09880U 77021A   06176.56157475  .00000421  00000-0  10000-3 0  9814",
        "2 09880  64.5968 349.3786 7069051 270.0229  16.3320  2.00813614112380",
    ),
    (
        "1 22674U 93035D   06176.55909107  .00002121  00000-0  29868-3 0  6569",
        "2 22674  63.5035 354.4452 7541712 253.3264  18.7754  1.96679808 93877",
    ),
    (
        "1 28129U 03058A   06175.57071136 -.00000104  00000-0  10000-3 0   459",
        "2 28129  54.7298 324.8098 0048506 266.2640  93.1663  2.00562768 18443",
    ),
];

fn independent(line1: &str, line2: &str, minutes: f64) -> [f64; 3] {
    let elements = sgp4::Elements::from_tle(None, line1.as_bytes(), line2.as_bytes()).unwrap();
    let constants = sgp4::Constants::from_elements_afspc_compatibility_mode(&elements).unwrap();
    constants
        .propagate_afspc_compatibility_mode(sgp4::MinutesSinceEpoch(minutes))
        .unwrap()
        .position
}

fn after(epoch: Epoch, minutes: f64) -> Epoch {
    epoch
        .checked_add_ns((minutes * 60e9).round() as i64)
        .unwrap()
}

#[test]
fn sgp4_agrees_with_the_sgp4_crate_to_a_millimetre() {
    let minutes: Vec<f64> = (-12..=24).map(|k| 120.0 * f64::from(k) + 0.5).collect();
    for (l1, l2) in SETS {
        let sets = tle::parse(&format!("{l1}\n{l2}\n")).unwrap();
        let set = &sets[0];
        let times: Vec<Epoch> = minutes.iter().map(|&m| after(set.epoch, m)).collect();
        let ours = set.propagate_teme(&times).unwrap();
        let mut worst = 0.0f64;
        for (&m, s) in minutes.iter().zip(&ours) {
            let theirs = independent(l1, l2, m);
            for (a, b) in s.position_km.iter().zip(theirs) {
                worst = worst.max((a - b).abs());
            }
        }
        assert!(worst < 1e-6, "{}: {worst} km", &l1[2..7]);
    }
}

#[test]
fn sgp4_matches_vallados_published_vectors() {
    // SGP4-VER output for satellite 00005 (tcppver.out), km in TEME.
    let cases = [
        (0.0, [7022.46529266, -1400.08296755, 0.03995155]),
        (360.0, [-7154.03120202, -3783.17682504, -3536.19412294]),
        (720.0, [-7134.59340119, 6531.68641334, 3260.27186483]),
    ];
    let (l1, l2) = SETS[0];
    let set = &tle::parse(&format!("0 VANGUARD 1\n{l1}\n{l2}")).unwrap()[0];
    assert_eq!(set.name.as_deref(), Some("VANGUARD 1"));
    let times: Vec<Epoch> = cases.iter().map(|(m, _)| after(set.epoch, *m)).collect();
    for (s, (m, want)) in set.propagate_teme(&times).unwrap().iter().zip(cases) {
        for (a, b) in s.position_km.iter().zip(want) {
            assert!((a - b).abs() < 1e-6, "t={m}: {:?}", s.position_km);
        }
    }
}

/// Replaces the epoch of an element set and fixes the checksum of line 1.
fn with_epoch(line1: &str, epoch_field: &str) -> String {
    let mut l = format!("{}{}{}", &line1[..18], epoch_field, &line1[32..68]);
    let sum: u32 = l
        .bytes()
        .map(|b| match b {
            b'0'..=b'9' => u32::from(b - b'0'),
            b'-' => 1,
            _ => 0,
        })
        .sum();
    l.push(char::from(b'0' + (sum % 10) as u8));
    l
}

#[test]
fn propagation_time_counts_leap_seconds() {
    // ISS elements re-dated to 2016-12-31 12:00 UTC, half a day before the leap second.
    let (l1, l2) = (
        "1 25544U 98067A   08264.51782528 -.00002182  00000-0 -11606-4 0  2927",
        "2 25544  51.6416 247.4627 0006703 130.5360 325.0288 15.72125391563537",
    );
    let l1 = with_epoch(l1, "16366.50000000");
    let set = &tle::parse(&format!("{l1}\n{l2}")).unwrap()[0];
    assert_eq!(set.epoch.to_rfc3339(), "2016-12-31T12:00:00Z");
    // 2017-01-01T12:00:00Z is 86 401 SI seconds after the epoch.
    let t = Epoch::parse_rfc3339("2017-01-01T12:00:00Z").unwrap();
    let ours = set.propagate_teme(&[t]).unwrap()[0].position_km;
    let elapsed = independent(&l1, l2, 86_401.0 / 60.0);
    let labels = independent(&l1, l2, 86_400.0 / 60.0);
    let d = |a: [f64; 3], b: [f64; 3]| (0..3).map(|c| (a[c] - b[c]).powi(2)).sum::<f64>().sqrt();
    assert!(d(ours, elapsed) < 1e-6, "{} km", d(ours, elapsed));
    assert!(
        d(ours, labels) > 5.0,
        "the leap second moves the ISS ~7.6 km"
    );
}

#[test]
fn tle_ephemeris_gives_itrf_and_picks_the_nearest_set() {
    let (l1, l2) = SETS[2];
    let later = with_epoch(l1, "06179.78615833");
    let text = format!("SAT A\n{l1}\n{l2}\n\n0 SAT A\n{later}\n{l2}\n");
    assert_eq!(EphemerisKind::detect(&text), Some(EphemerisKind::Tle));
    let eph = Ephemeris::from_tle(&text).unwrap();
    assert_eq!(eph.span(), Span::Unbounded);
    assert_eq!(eph.source_frames(), vec![Frame::Teme]);
    let sets = tle::parse(&text).unwrap();
    assert_eq!(sets.len(), 2);
    // Half a day after the first epoch: first set; 1.9 days after: the second.
    let eop = EarthOrientation::none();
    for (minutes, index) in [(720.0, 0), (1.9 * 1440.0, 1)] {
        let t = after(sets[0].epoch, minutes);
        let teme = sets[index].propagate_teme(&[t]).unwrap()[0].position_km;
        let want = frames::to_itrf_km(Frame::Teme, t, teme, &eop).unwrap();
        let got = eph.position_itrf_km(t).unwrap();
        for c in 0..3 {
            assert!(
                (got[c] - want[c]).abs() < 1e-9,
                "{minutes}: {got:?} vs {want:?}"
            );
        }
    }
    // Two satellites in one input are rejected.
    let (m1, m2) = SETS[3];
    let e = Ephemeris::from_tle(&format!("{l1}\n{l2}\n{m1}\n{m2}")).unwrap_err();
    assert!(e.to_string().starts_with("line 3"), "{e}");
}
