//! Telemetry CSV as ingested: a byte stream cut into two chunks, through `LineSplitter` and
//! `CsvTelemetry`; and the whole-text reader.
#![no_main]

use libfuzzer_sys::fuzz_target;
use magcal::telemetry::csv::{CsvTelemetry, parse};
use magcal::telemetry::{LineSplitter, TelemetryError};

fuzz_target!(|data: &[u8]| {
    let Some((&cut, body)) = data.split_first() else {
        return;
    };
    let cut = usize::from(cut).min(body.len());
    let (a, b) = body.split_at(cut);
    let mut splitter = LineSplitter::new();
    let mut reader = CsvTelemetry::new();
    let mut feed = |line: usize, text: &str| -> Result<(), TelemetryError> {
        reader.line(line, text)?;
        Ok(())
    };
    let _ = splitter
        .push(a, &mut feed)
        .and_then(|()| splitter.push(b, &mut feed))
        .and_then(|()| splitter.finish(&mut feed));
    if let Ok(text) = std::str::from_utf8(body) {
        let _ = parse(text);
    }
});
