//! Two- and three-line element sets: parsed and propagated to their own epoch.
#![no_main]

use libfuzzer_sys::fuzz_target;
use magcal::orbit::tle;

fuzz_target!(|text: &str| {
    let Ok(sets) = tle::parse(text) else {
        return;
    };
    for set in sets.iter().take(4) {
        let _ = set.propagate_teme(&[set.epoch]);
    }
});
