//! State estimation from the rover's own sensors.

pub mod odometry;
