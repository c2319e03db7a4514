//! The position estimate's health as the rest of the vehicle and the ground
//! station see it: which source the vehicle navigates on, whether it is good
//! enough, and how the last GNSS measurements compared with the prediction.

/// Where the navigated position comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PositionSource {
    /// Wheel odometry dead-reckoned from home (`EK3_ENABLE` 0): a relative
    /// position only, whose error grows with the distance driven.
    Odometry,
    /// The GNSS + odometry filter (`EK3_ENABLE` 1).
    Fused,
}

/// A snapshot of the estimate's health, typed at the seam; the MAVLink
/// layer turns it into `EKF_STATUS_REPORT` and the `SYS_STATUS` AHRS bit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EstimateHealth {
    pub source: PositionSource,
    /// The filter has fused a GNSS position (always false on odometry).
    pub aligned: bool,
    /// Good enough for AUTO, GUIDED and RTL.
    pub usable: bool,
    /// The last GNSS position was refused by the innovation gate.
    pub glitching: bool,
    /// Innovation over gate of the last GNSS position and velocity (1: at
    /// the gate), as ArduPilot reports its test ratios.
    pub pos_test_ratio: f64,
    pub vel_test_ratio: f64,
    /// Horizontal position error, 1σ (m).
    pub pos_sd_m: f64,
}

impl EstimateHealth {
    /// Odometry alone: usable for relative navigation from home, never absolute.
    pub fn odometry() -> Self {
        EstimateHealth {
            source: PositionSource::Odometry,
            aligned: false,
            usable: true,
            glitching: false,
            pos_test_ratio: 0.0,
            vel_test_ratio: 0.0,
            pos_sd_m: f64::NAN,
        }
    }

    /// Healthy as the `SYS_STATUS` AHRS bit means it: the position the
    /// vehicle navigates on can be trusted.
    pub fn healthy(&self) -> bool {
        self.usable && !self.glitching
    }
}
