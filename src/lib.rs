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
//! | [`simulation`] | the paper's Monte Carlo experiment: orbit and spherical profiles, reports, plots |
//! | [`time`] | UTC instants ([`time::Epoch`]), RFC 3339 text, the IGRF decimal year |
//! | [`tabular`] | the strict CSV table reader shared by every CSV input |
//! | [`cli`] | one module per subcommand of the `magcal` binary |

pub mod calibration;
pub mod cli;
pub mod geodesy;
pub mod geomag;
pub mod simulation;
pub mod tabular;
pub mod time;
