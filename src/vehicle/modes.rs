//! Flight modes, numbered as ArduPilot Rover numbers them so that pymavlink,
//! MAVProxy, MAVSDK and QGroundControl name and set them unchanged.

/// The vehicle's modes. `custom_mode` values are ArduPilot Rover's.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Mode {
    /// Operator throttle and steering straight to the actuators.
    Manual,
    /// Operator sticks become speed and curvature references for the closed loops.
    Steering,
    /// Stop and stay stopped.
    Hold,
    /// Drive the mission.
    Auto,
    /// Drive home.
    Rtl,
    /// Drive to targets given by the ground station.
    Guided,
}

impl Mode {
    pub const ALL: [Mode; 6] = [
        Mode::Manual,
        Mode::Steering,
        Mode::Hold,
        Mode::Auto,
        Mode::Rtl,
        Mode::Guided,
    ];

    pub fn custom_mode(self) -> u32 {
        match self {
            Mode::Manual => 0,
            Mode::Steering => 3,
            Mode::Hold => 4,
            Mode::Auto => 10,
            Mode::Rtl => 11,
            Mode::Guided => 15,
        }
    }

    pub fn from_custom_mode(n: u32) -> Option<Mode> {
        Mode::ALL.into_iter().find(|m| m.custom_mode() == n)
    }

    pub fn name(self) -> &'static str {
        match self {
            Mode::Manual => "MANUAL",
            Mode::Steering => "STEERING",
            Mode::Hold => "HOLD",
            Mode::Auto => "AUTO",
            Mode::Rtl => "RTL",
            Mode::Guided => "GUIDED",
        }
    }

    /// The mode takes operator stick input.
    pub fn uses_operator_input(self) -> bool {
        matches!(self, Mode::Manual | Mode::Steering)
    }

    /// The mode navigates by itself (needs a position estimate and home).
    pub fn is_autonomous(self) -> bool {
        matches!(self, Mode::Auto | Mode::Rtl | Mode::Guided)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_round_trip() {
        for m in Mode::ALL {
            assert_eq!(Mode::from_custom_mode(m.custom_mode()), Some(m));
        }
        assert_eq!(Mode::Hold.custom_mode(), 4);
        assert_eq!(Mode::from_custom_mode(99), None);
    }
}
