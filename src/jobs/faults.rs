//! Fault injection for the service's own tests, read from the environment by the job pipeline
//! only (each job reads it when it starts). Unset, as in production, nothing happens.
//!
//! - `MAGCAL_TEST_STAGE_DELAY_MS=N`: each blocking stage (reference field, calibration) sleeps
//!   N ms first, so a job runs long enough to outlive leases and shutdowns.
//! - `MAGCAL_TEST_PANIC_SENSOR=ID`: a job of sensor `ID` panics in its calibration stage.
//! - `MAGCAL_TEST_ABORT_SENSOR=ID`: a job of sensor `ID` aborts the whole process in its
//!   reference-field stage, as an allocation failure under a memory limit does.

use std::time::Duration;

/// The faults a job was asked to show.
#[derive(Debug, Clone, Default)]
pub(crate) struct Faults {
    stage_delay: Option<Duration>,
    panic: bool,
    abort: bool,
}

impl Faults {
    /// The faults the environment asks of a job of sensor `sensor`.
    pub(crate) fn for_sensor(sensor: &str) -> Self {
        let var = |name: &str| std::env::var(name).ok().filter(|v| !v.is_empty());
        Self {
            stage_delay: var("MAGCAL_TEST_STAGE_DELAY_MS")
                .and_then(|v| v.parse::<u64>().ok())
                .map(Duration::from_millis),
            panic: var("MAGCAL_TEST_PANIC_SENSOR").is_some_and(|v| v == sensor),
            abort: var("MAGCAL_TEST_ABORT_SENSOR").is_some_and(|v| v == sensor),
        }
    }

    /// At the start of a blocking stage: the delay, if any.
    pub(crate) fn blocking_stage(&self) {
        if let Some(delay) = self.stage_delay {
            std::thread::sleep(delay);
        }
    }

    /// In the reference-field stage: abort the process if asked.
    pub(crate) fn reference_stage(&self) {
        if self.abort {
            eprintln!("magcal: MAGCAL_TEST_ABORT_SENSOR: aborting the process in a job");
            std::process::abort();
        }
    }

    /// In the calibration stage: panic if asked.
    pub(crate) fn calibration_stage(&self) {
        if self.panic {
            panic!("MAGCAL_TEST_PANIC_SENSOR: a panic injected into the calibration stage");
        }
    }
}
