//! State estimation from the rover's own sensors.

pub mod ekf;
pub mod odometry;

pub use ekf::{Ekf, EkfConfig, EkfStatus, FixRejection};
