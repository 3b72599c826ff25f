//! magcal's leap-second table (`timescale::LEAP_SECONDS`) against satkit's, which the frame
//! rotations also read: TAI − UTC at each leap second since 1972, just before and after it,
//! and in between; and the TAI → UTC direction, including inside the inserted second.

use magcal::time::{Epoch, NANOS_PER_SECOND, days_from_civil};
use magcal::timescale::{LEAP_SECONDS, TaiInstant, tai_minus_utc_s};

const DAY_NS: i64 = 86_400 * NANOS_PER_SECOND;

/// TAI − UTC in microseconds by satkit at the UTC instant `utc` (not inside a leap second).
fn satkit_tai_minus_utc_us(utc: Epoch) -> i64 {
    let us = utc.unix_ns().div_euclid(1_000);
    satkit::Instant::from_unixtime_microseconds(us).raw - us
}

/// The UTC instants the comparison runs at: each table date's midnight, 1 µs and 1 s before
/// it, 1 µs after it, and every 10 days from 1972-01-01 to 2030 (the gaps between).
fn instants() -> Vec<Epoch> {
    let mut out = Vec::new();
    for &((y, m, d), _) in &LEAP_SECONDS {
        let midnight = days_from_civil(y, m, d) * DAY_NS;
        for offset in [-NANOS_PER_SECOND, -1_000, 0, 1_000, DAY_NS / 2] {
            out.push(Epoch::from_unix_ns(midnight + offset));
        }
    }
    let first = days_from_civil(1972, 1, 1);
    let last = days_from_civil(2030, 1, 1);
    out.extend(
        (first..last)
            .step_by(10)
            .map(|day| Epoch::from_unix_ns(day * DAY_NS + 1_234)),
    );
    out.retain(|e| e.unix_ns() >= first * DAY_NS);
    out
}

#[test]
fn tai_minus_utc_agrees_with_satkit_since_1972() {
    let instants = instants();
    assert!(instants.len() > 2_000);
    for utc in instants {
        let ours = tai_minus_utc_s(utc).unwrap();
        assert_eq!(
            ours * 1_000_000,
            satkit_tai_minus_utc_us(utc),
            "TAI − UTC at {utc}"
        );
        // The same instant on the TAI scale, to the microsecond.
        let tai = TaiInstant::from_utc(utc).unwrap();
        let satkit_raw = satkit::Instant::from_unixtime_microseconds(utc.unix_ns() / 1_000).raw;
        assert_eq!(tai.tai_ns().div_euclid(1_000), satkit_raw, "TAI at {utc}");
    }
}

#[test]
fn every_step_is_one_second_as_in_satkit() {
    for pair in LEAP_SECONDS.windows(2) {
        let [(_, before), ((y, m, d), after)] = pair else {
            unreachable!()
        };
        assert_eq!(after - before, 1, "{y}-{m}-{d}");
        let midnight = Epoch::from_unix_ns(days_from_civil(*y, *m, *d) * DAY_NS);
        let just_before = Epoch::from_unix_ns(midnight.unix_ns() - 1_000);
        assert_eq!(
            satkit_tai_minus_utc_us(midnight) - satkit_tai_minus_utc_us(just_before),
            1_000_000,
            "satkit's step at {midnight}"
        );
    }
    // After the last entry nothing changes (no leap second announced since 2017).
    let late = Epoch::parse_rfc3339("2029-12-31T00:00:00Z").unwrap();
    assert_eq!(
        tai_minus_utc_s(late).unwrap() * 1_000_000,
        satkit_tai_minus_utc_us(late)
    );
}

#[test]
fn tai_to_utc_agrees_with_satkit_around_each_leap_second() {
    for &((y, m, d), offset_s) in LEAP_SECONDS.iter().skip(1) {
        let midnight_ns = days_from_civil(y, m, d) * DAY_NS;
        // TAI of the new day's first instant; the inserted second is the second before it.
        let tai_midnight_ns = midnight_ns + offset_s * NANOS_PER_SECOND;
        for tai_offset_ns in [
            -1_500_000_000,
            -1_000_000_000,
            -500_000_000,
            -1_000,
            0,
            1_000,
            500_000_000,
        ] {
            let tai_ns = tai_midnight_ns + tai_offset_ns;
            let ours = TaiInstant::from_tai_ns(tai_ns).to_utc().unwrap();
            let theirs = satkit::Instant::new(tai_ns / 1_000).as_unixtime_microseconds();
            let inside = (-NANOS_PER_SECOND..0).contains(&tai_offset_ns);
            if inside {
                // In the leap second: magcal names the first instant after it, satkit repeats
                // 23:59:59.x; both leave the leap second itself unnamed.
                assert_eq!(ours.unix_ns(), midnight_ns, "{y}-{m}-{d} {tai_offset_ns}");
                assert_eq!(
                    theirs,
                    (midnight_ns + tai_offset_ns) / 1_000,
                    "{y}-{m}-{d} {tai_offset_ns}"
                );
            } else {
                assert_eq!(
                    ours.unix_ns() / 1_000,
                    theirs,
                    "{y}-{m}-{d} {tai_offset_ns}"
                );
            }
        }
    }
}
