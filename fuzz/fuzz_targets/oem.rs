//! CCSDS OEM (KVN) ephemerides: parsed, turned into interpolation segments, and asked for a
//! position at the start of their span.
#![no_main]

use libfuzzer_sys::fuzz_target;
use magcal::orbit::{Ephemeris, Span};

fuzz_target!(|text: &str| {
    let Ok(ephemeris) = Ephemeris::from_oem(text) else {
        return;
    };
    if let Span::Intervals(intervals) = ephemeris.span() {
        if let Some(first) = intervals.first() {
            let _ = ephemeris.position_itrf_km(first.start);
        }
    }
});
