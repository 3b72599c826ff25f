//! Telemetry JSON arrays (`telemetry::json::parse_array`).
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = magcal::telemetry::json::parse_array(data);
});
