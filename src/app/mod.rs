//! Wiring: headless scenarios, SITL and the rover run mode.

pub mod plot;
pub mod scenario;
pub mod service;
pub mod sitl;
