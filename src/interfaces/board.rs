//! The motor board's side of the seam: one sensor sample per loop tick in,
//! one actuation command out.

/// What the autopilot commands.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Actuation {
    /// BLDC duty in [−1, 1].
    pub duty: f64,
    /// Steering motor command in [−1, 1].
    pub steer_cmd: f64,
}

/// What the motor board reports (or the simulator in its place).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SensorSample {
    /// Time of the sample on the vehicle's clock (s).
    pub time_s: f64,
    pub left_counts: i32,
    pub right_counts: i32,
    pub steer_angle_rad: f64,
    pub bus_voltage_v: f64,
    /// The driven front wheel's angular speed from the drive motor's Hall
    /// sensors (rad/s), when the board measures it: against the free rear
    /// wheels it shows slip.
    pub drive_wheel_rad_s: Option<f64>,
    /// Yaw rate, counter-clockwise (rad/s), the mean since the previous
    /// sample, when the board carries a gyro.
    pub yaw_rate_rad_s: Option<f64>,
    /// The gyro's temperature (°C).
    pub imu_temp_c: Option<f64>,
}
