//! RFC 3339 instants (`Epoch::parse_rfc3339`): never panics; an accepted text round-trips.
#![no_main]

use libfuzzer_sys::fuzz_target;
use magcal::time::Epoch;

fuzz_target!(|text: &str| {
    if let Ok(epoch) = Epoch::parse_rfc3339(text) {
        let again = Epoch::parse_rfc3339(&epoch.to_rfc3339());
        assert_eq!(again, Ok(epoch), "{text:?} does not round-trip");
    }
});
