//! The simulator's ground truth as the vehicle publishes it in SITL
//! (`SIMSTATE`, `SIM_STATE`, as ArduPilot's SITL does), so that any ground
//! station tool can compare the estimate with where the rover really is.
//! On the rover there is none.

use crate::navigation::geo::GeoPoint;

#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct GroundTruth {
    pub position: GeoPoint,
    /// Heading, clockwise from North (rad).
    pub yaw_rad: f64,
    /// Rear-axle speed over the ground (m/s).
    pub speed_mps: f64,
    /// Yaw rate, clockwise positive as MAVLink's z gyro (rad/s).
    pub yaw_rate_cw_rps: f64,
}
