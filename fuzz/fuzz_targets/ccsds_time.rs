//! CCSDS ASCII times (the OEM epoch form, `Epoch::parse_ccsds`): never panics.
#![no_main]

use libfuzzer_sys::fuzz_target;
use magcal::time::Epoch;
use magcal::timescale::{TaiInstant, TimeScale};

fuzz_target!(|text: &str| {
    if let Ok(reading) = Epoch::parse_ccsds(text) {
        for scale in [
            TimeScale::Utc,
            TimeScale::Tai,
            TimeScale::Tt,
            TimeScale::Gps,
        ] {
            if let Ok(tai) = TaiInstant::from_reading(scale, reading) {
                let _ = tai.to_utc();
            }
        }
    }
});
