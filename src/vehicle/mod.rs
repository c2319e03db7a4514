//! The autopilot proper: the control cascade, modes, arming and failsafes,
//! stepped by the caller with an explicit time.

pub mod autopilot;
pub mod cascade;
pub mod config;
pub mod experiment;
pub mod failsafe;
pub mod modes;
pub mod nav;

pub use autopilot::{Autopilot, BoardStatus, Refusal, Severity, Snapshot, StatusText};
pub use cascade::{Cascade, CascadeConfig, CascadeOutput, Demand};
pub use config::VehicleConfig;
pub use modes::Mode;
