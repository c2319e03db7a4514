//! MAVLink protocols as sans-IO state machines.

pub mod command;
pub mod frame;
pub mod guided;
pub mod link;
pub mod mission;
pub mod server;
pub mod signing;
pub mod telemetry;
pub mod undecoded;

/// The MAVLink dialect used everywhere (ardupilotmega includes common).
pub use mavlink::dialects::ardupilotmega as mav;
pub mod streams;
