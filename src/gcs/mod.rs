//! MAVLink protocols as sans-IO state machines.

pub mod frame;
pub mod streams;
