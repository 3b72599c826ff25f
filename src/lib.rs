//! magcal: the calibration service for spacecraft magnetometers.
//!
//! A Cargo workspace of three crates, layered so that the compiler enforces it
//! (see `docs/architecture.md`):
//!
//! - `magcal-core` (`crates/magcal-core`): the math and the file formats, synchronous, no I/O,
//!   no async runtime. Its modules are re-exported here under their own names
//!   ([`calibration`], [`geomag`], [`orbit`], …), so `magcal::calibration::…` works.
//! - `magcal-sim` (`crates/magcal-sim`): simulated data with known truth and the Monte Carlo
//!   experiment, re-exported as [`simulation`].
//! - this package: the service layers on top of them, and the `magcal` binary.
//!
//! | module | what it is for |
//! |---|---|
//! | [`store`] | the SQLite store (sqlx): telemetry, ephemerides, jobs, versions, schedules, tokens |
//! | [`jobs`] | the calibration job pipeline, its worker pool and the scheduler |
//! | [`http`] | the HTTP API (axum), one module per resource |
//! | [`metrics`] | counters and histograms in the Prometheus text format |
//! | [`server`] | the service assembled: store + workers + HTTP, clean shutdown |
//! | [`task`] | the one helper that runs CPU-bound work on the blocking pool |
//! | [`cli`] | one module per subcommand of the `magcal` binary |

pub mod cli;
pub mod http;
pub mod jobs;
pub mod metrics;
pub mod server;
pub mod store;
pub mod task;

pub use magcal_core::{
    attitude, calibration, geodesy, geomag, orbit, reference, tabular, telemetry, time, timescale,
    uplink,
};
pub use magcal_sim::simulation;
