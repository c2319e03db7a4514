//! State estimation from the rover's own sensors.

pub mod drive_scale;
pub mod ekf;
pub mod health;
pub mod odometry;

pub use ekf::{Ekf, EkfConfig, EkfStatus, FixRejection};
pub use health::{EstimateHealth, PositionSource};
