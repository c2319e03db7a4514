//! The typed seams between the vehicle core and its hardware: what the
//! motor board reports and is told ([`SensorSample`], [`Actuation`]), and
//! what a GNSS receiver reports ([`GnssFix`]). The real rover's drivers
//! and the simulator both produce and consume exactly these types, so the
//! core never knows which one it is talking to.

pub mod board;
pub mod gnss;
pub mod truth;

pub use board::{Actuation, SensorSample};
pub use gnss::{FixType, GnssFix};
pub use truth::GroundTruth;
