//! The integration tests of the `magcal` package, as one test binary (one link instead of forty:
//! it cuts CI's build time). One module per area; `support` (the in-process server, the real
//! binary as a child process, the simulated pass), `common` (golden data, seeded calibration
//! data) and `mcap_util` (MCAP fixtures) are shared by all. Run one area with
//! `cargo test --release --test it -- http_jobs::`.

mod common;
mod mcap_util;
mod support;

mod attitude_mcap;
mod calibration_golden;
mod calibration_statistics;
mod calibration_window;
mod cli_bad_input;
mod cli_calibrate;
mod cli_field;
mod cli_flight;
mod cli_pipeline;
mod cli_simulate;
mod cli_vector;
mod console;
mod ephemeris_stitching;
mod flight_calibration;
mod http_console;
mod http_earth_orientation;
mod http_fleet;
mod http_flight;
mod http_flow;
mod http_hardening;
mod http_ingest;
mod http_ingest_pieces;
mod http_jobs;
mod http_nul;
mod http_ops;
mod http_schedules;
mod http_telemetry_aux;
mod http_vector;
mod http_vector_residuals;
mod http_vector_time_shift;
mod igrf;
mod job_claims;
mod job_leases;
mod layering;
mod mcap_aux;
mod mcap_errors;
mod mcap_import;
mod mcap_property;
mod mcap_rosbag2;
mod openapi;
mod orbit_frames;
mod orbit_interpolation;
mod orbit_oem;
mod orbit_oem_xml;
mod orbit_reference_cli;
mod orbit_tle;
mod parsers_never_panic;
mod postgres_fleet;
mod postgres_outage;
mod retention;
mod scheduler;
mod service_crash;
mod simulation;
mod store_migration;
mod store_migration_blocks;
mod telemetry_blocks;
mod telemetry_readback;
mod timescale_satkit;
mod token_expiry;
mod uplink;
