//! Telemetry NDJSON as ingested: bytes through `LineSplitter` and `NdjsonTelemetry`.
#![no_main]

use libfuzzer_sys::fuzz_target;
use magcal::telemetry::json::NdjsonTelemetry;
use magcal::telemetry::{LineSplitter, TelemetryError};

fuzz_target!(|data: &[u8]| {
    let mut splitter = LineSplitter::new();
    let mut reader = NdjsonTelemetry::new();
    let mut feed = |line: usize, text: &str| -> Result<(), TelemetryError> {
        reader.line(line, text)?;
        Ok(())
    };
    let _ = splitter
        .push(data, &mut feed)
        .and_then(|()| splitter.finish(&mut feed));
});
