//! Cron expressions of schedules: parsed, and asked for due times around 2026.
#![no_main]

use libfuzzer_sys::fuzz_target;
use magcal::jobs::cron::CronSchedule;
use magcal::time::Epoch;

fuzz_target!(|text: &str| {
    let Ok(schedule) = text.parse::<CronSchedule>() else {
        return;
    };
    let after = Epoch::from_unix_ns(1_780_000_000_000_000_000);
    let until = Epoch::from_unix_ns(1_780_086_400_000_000_000);
    let _ = schedule.next_after(after);
    let _ = schedule.latest_at_or_before(until);
    let _ = schedule.due_between(after, until, 16);
});
