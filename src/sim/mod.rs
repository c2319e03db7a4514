//! The simulator (the SITL plant): the paper's identified velocity plant in
//! a Hammerstein form, a rate-limited steering actuator, the kinematics of a
//! front-steered, front-driven tricycle and the rear-wheel encoders.
//! The real world's errors are there too, each a `SIM_*` parameter: slip
//! that varies along the ground, lateral slip in turns, a wheel-radius
//! mismatch, road undulation, and a GNSS receiver with noise, bias wander,
//! latency, outages and glitches (`gnss.rs`).
//! Deterministic and seeded: the same seed and inputs give the same run.

pub mod gnss;
pub mod gnss_receiver;
pub mod motor;
pub mod rover;
pub mod scenario;
pub mod steering;

pub use gnss::{GnssConfig, SimGnss};
pub use motor::{MotorMap, VelocityPlant};
pub use rover::{Actuation, RoverSim, SensorSample, SimConfig, SimFaults, Truth};
pub use steering::SteeringActuator;
