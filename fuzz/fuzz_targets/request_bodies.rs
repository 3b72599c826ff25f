//! The JSON request bodies of the HTTP API, deserialized from arbitrary bytes (as the handlers
//! do), each accepted value read once more through the checks the handlers apply to times.
#![no_main]

use libfuzzer_sys::fuzz_target;
use magcal::http::calibrations::Transition;
use magcal::http::jobs::SubmitJob;
use magcal::http::satellites::{NewSatellite, NewSensor};
use magcal::http::schedules::CreateSchedule;
use magcal::http::tokens::NewToken;
use magcal::time::Epoch;

fuzz_target!(|data: &[u8]| {
    if let Ok(job) = serde_json::from_slice::<SubmitJob>(data) {
        let _ = Epoch::parse_rfc3339(&job.start);
        let _ = Epoch::parse_rfc3339(&job.end);
        if let Some(model) = &job.model {
            let _ = model.check();
            let _ = model.options();
        }
    }
    let _ = serde_json::from_slice::<NewSatellite>(data);
    let _ = serde_json::from_slice::<NewSensor>(data);
    if let Ok(schedule) = serde_json::from_slice::<CreateSchedule>(data) {
        let _ = schedule.cron.parse::<magcal::jobs::cron::CronSchedule>();
    }
    let _ = serde_json::from_slice::<NewToken>(data);
    let _ = serde_json::from_slice::<Option<Transition>>(data);
});
