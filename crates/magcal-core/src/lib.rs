//! magcal-core: the math and the file formats of magcal, usable without the service.
//!
//! Everything here is synchronous and does no I/O beyond parsing the bytes it is given: no
//! database, no async runtime, no HTTP (the crate's dependency tree has no tokio, sqlx, axum,
//! tower or hyper, and a test checks it). The service (`magcal`: store, jobs, http) and the
//! simulation (`magcal-sim`) sit on top of it; the compiler keeps it that way.
//! See `docs/architecture.md` for how the crates fit together.
//!
//! | module | what it is for |
//! |---|---|
//! | [`attitude`] | attitude input (CCSDS AEM, CSV; MCAP in [`telemetry`]), SLERP, the reference field in the body frame |
//! | [`calibration`] | the centered, TWOSTEP and consistent estimators, covariance, diagnostics |
//! | [`geodesy`] | WGS84: geodetic <-> ECEF <-> geocentric spherical, the NED basis |
//! | [`geomag`] | geomagnetic reference field models behind the [`geomag::FieldModel`] trait |
//! | [`orbit`] | ephemerides (OEM, TLE/SGP4, state-vector CSV) → ITRF positions ([`orbit::Ephemeris`]) |
//! | [`reference`] | ephemeris + field model → the reference field R_k (ECEF, NED, \|R_k\|) per instant |
//! | [`tabular`] | the strict CSV table reader shared by every CSV input |
//! | [`telemetry`] | the telemetry sample type and its CSV / JSON / NDJSON / MCAP (ROS 2 CDR, JSON) readers |
//! | [`time`] | UTC instants ([`time::Epoch`]), RFC 3339 text, the IGRF decimal year |
//! | [`timescale`] | TAI, TT and GPS time and the leap-second table ([`timescale::TaiInstant`]) |
//! | [`uplink`] | export of an approved calibration version: canonical JSON, CSV, binary table with CRC-32, C header |

pub mod attitude;
pub mod calibration;
pub mod geodesy;
pub mod geomag;
pub mod orbit;
pub mod reference;
pub mod tabular;
pub mod telemetry;
pub mod time;
pub mod timescale;
pub mod uplink;
