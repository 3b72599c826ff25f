//! magcal-sim: simulated magnetometer data with known truth, and the seed paper's Monte Carlo
//! experiment (orbits, attitudes, sensor error models, reports and SVG plots).
//!
//! It depends on `magcal-core` for the estimators and the field model, and on nothing of the
//! service: no I/O, no clock, deterministic for a given seed. The `magcal simulate` command
//! and the tests write its outputs to files.

pub mod simulation;

// The simulation modules name the core modules as `crate::calibration`, `crate::geomag`, …
use magcal_core::{calibration, geodesy, geomag, time};
