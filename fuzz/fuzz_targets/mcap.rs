//! Whole MCAP files through `read_mcap`, with the time source chosen by the input's length
//! and tight record and decompression limits (the limits themselves are part of what is tested).
#![no_main]

use libfuzzer_sys::fuzz_target;
use magcal::telemetry::mcap::{McapOptions, TimeSource, read_mcap};

fuzz_target!(|data: &[u8]| {
    let options = McapOptions {
        time_source: if data.len() % 2 == 0 {
            TimeSource::HeaderStamp
        } else {
            TimeSource::LogTime
        },
        max_record_bytes: 4 << 20,
        max_decompressed_bytes: 16 << 20,
        ..McapOptions::default()
    };
    let _ = read_mcap(data, &options);
});
