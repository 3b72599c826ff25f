//! The strict CSV table reader (`tabular::Table`): every cell read as a number and a time.
#![no_main]

use libfuzzer_sys::fuzz_target;
use magcal::tabular::Table;

fuzz_target!(|text: &str| {
    let Ok(table) = Table::parse(text) else {
        return;
    };
    let _ = table.header().require("time");
    for record in table.records() {
        let Ok(record) = record else { continue };
        for i in 0..record.fields().len() {
            let _ = record.finite(i);
            let _ = record.epoch(i);
        }
    }
});
