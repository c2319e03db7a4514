//! Wiring: headless scenarios, SITL and the rover run mode.

pub mod board;
pub mod board_sim;
pub mod gnss;
pub mod gnss_sim;
pub mod pacing;
pub mod plot;
pub mod rover_config;
pub mod run;
pub mod runtime;
pub mod scenario;
pub mod service;
pub mod shutdown;
pub mod sitl;
pub mod speedup;
