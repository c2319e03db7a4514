//! The simulator (the SITL plant): the paper's identified velocity plant in
//! a Hammerstein form, a rate-limited steering actuator, the kinematics of a
//! front-steered, front-driven tricycle and the rear-wheel encoders.
//! Deterministic and seeded: the same seed and inputs give the same run.

pub mod gnss_receiver;
pub mod motor;
pub mod rover;
pub mod steering;

pub use motor::{MotorMap, VelocityPlant};
pub use rover::{Actuation, RoverSim, SensorSample, SimConfig, SimFaults, Truth};
pub use steering::SteeringActuator;
