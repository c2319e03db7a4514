//! MAVLink protocols as sans-IO state machines.

pub mod frame;
pub mod guided;
pub mod mission;
pub mod server;
pub mod telemetry;

/// The MAVLink dialect used everywhere (ardupilotmega includes common).
pub use mavlink::dialects::ardupilotmega as mav;
pub mod streams;
