//! magcal: attitude-independent calibration of spacecraft magnetometers.
//!
//! The crate is a library with a thin command-line front end (`src/main.rs`, [`cli`]).
//! Layering (DESIGN.md §2): the math modules are synchronous, do no I/O beyond parsing bytes
//! they are given, and never depend on the service layers.
//!
//! | module | what it is for |
//! |---|---|
//! | [`calibration`] | the centered, TWOSTEP and consistent estimators, covariance, diagnostics |
//! | [`geodesy`] | WGS84: geodetic <-> ECEF <-> geocentric spherical, the NED basis |
//! | [`geomag`] | geomagnetic reference field models behind the [`geomag::FieldModel`] trait |
//! | [`telemetry`] | the telemetry sample type and its CSV / JSON / NDJSON / MCAP (ROS 2 CDR, JSON) readers |
//! | [`store`] | service layer: the SQLite store (sqlx) |
//! | [`jobs`] | service layer: the calibration job pipeline and its worker pool |
//! | [`http`] | service layer: the HTTP API (axum), one module per resource |
//! | [`metrics`] | service layer: counters and histograms in the Prometheus text format |
//! | [`server`] | the service assembled: store + workers + HTTP, clean shutdown |
//! | [`orbit`] | ephemerides (OEM, TLE/SGP4, state-vector CSV) → ITRF positions ([`orbit::Ephemeris`]) |
//! | [`reference`] | ephemeris + field model → the reference field R_k (ECEF, NED, \|R_k\|) per instant |
//! | [`simulation`] | the paper's Monte Carlo experiment: orbit and spherical profiles, reports, plots |
//! | [`time`] | UTC instants ([`time::Epoch`]), RFC 3339 text, the IGRF decimal year |
//! | [`timescale`] | TAI, TT and GPS time and the leap-second table ([`timescale::TaiInstant`]) |
//! | [`tabular`] | the strict CSV table reader shared by every CSV input |
//! | [`uplink`] | export of an approved calibration version: canonical JSON, CSV, binary table with CRC-32, C header |
//! | [`cli`] | one module per subcommand of the `magcal` binary |

pub mod calibration;
pub mod cli;
pub mod geodesy;
pub mod geomag;
pub mod http;
pub mod jobs;
pub mod metrics;
pub mod orbit;
pub mod reference;
pub mod server;
pub mod simulation;
pub mod store;
pub mod tabular;
pub mod telemetry;
pub mod time;
pub mod timescale;
pub mod uplink;
