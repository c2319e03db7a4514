//! The autopilot proper: the control cascade, modes, arming and failsafes,
//! stepped by the caller with an explicit time.

pub mod announce;
pub mod autopilot;
pub mod cascade;
pub mod command;
pub mod config;
pub mod experiment;
pub mod failsafe;
pub mod geofence;
pub mod modes;
pub mod nav;
pub mod refusal;
pub mod report;
pub mod route;

pub use announce::{Announcement, StateFile};
pub use autopilot::{Autopilot, BoardStatus, Severity, Snapshot};
pub use cascade::{Cascade, CascadeConfig, CascadeOutput, Demand};
pub use command::{Applied, HomeAt, VehicleCommand};
pub use config::VehicleConfig;
pub use modes::Mode;
pub use refusal::{ParamValueRefused, PrearmFailure, Refusal, RefusalReason};
pub use report::{FenceStatus, StatusReport};
