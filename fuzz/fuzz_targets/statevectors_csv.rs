//! State-vector CSV ephemerides, in a frame chosen by the first byte.
#![no_main]

use libfuzzer_sys::fuzz_target;
use magcal::orbit::{Ephemeris, Frame, Span};

const FRAMES: [Frame; 5] = [
    Frame::Eme2000,
    Frame::Gcrf,
    Frame::Icrf,
    Frame::Itrf,
    Frame::Teme,
];

fuzz_target!(|data: &[u8]| {
    let Some((&pick, body)) = data.split_first() else {
        return;
    };
    let Ok(text) = std::str::from_utf8(body) else {
        return;
    };
    let frame = FRAMES[usize::from(pick) % FRAMES.len()];
    let Ok(ephemeris) = Ephemeris::from_state_vectors_csv(text, frame) else {
        return;
    };
    if let Span::Intervals(intervals) = ephemeris.span() {
        if let Some(first) = intervals.first() {
            let _ = ephemeris.position_itrf_km(first.start);
        }
    }
});
