//! A GNSS receiver's side of the seam: one position/velocity solution per
//! receiver epoch, already decoded from UBX, NMEA or MAVLink `GPS_INPUT`,
//! or produced by the simulated receiver.

use crate::navigation::geo::GeoPoint;

/// Fix quality, numbered as MAVLink's `GPS_FIX_TYPE` (and `GPS_RAW_INT`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Default)]
pub enum FixType {
    /// No receiver talking.
    #[default]
    NoGps = 0,
    /// Receiver talking, no position.
    NoFix = 1,
    Fix2d = 2,
    Fix3d = 3,
    /// Differential (SBAS/DGPS).
    Dgps = 4,
    /// RTK with float ambiguities (decimetres).
    RtkFloat = 5,
    /// RTK with fixed ambiguities (centimetres).
    RtkFixed = 6,
}

impl FixType {
    /// A fix good enough to navigate on (3D or better).
    pub fn has_position(self) -> bool {
        self >= FixType::Fix3d
    }

    /// The MAVLink `GPS_FIX_TYPE` number.
    pub fn mavlink(self) -> u8 {
        self as u8
    }
}

/// One receiver solution.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct GnssFix {
    /// When the solution is valid, on the vehicle's clock (s): the receiver's
    /// measurement epoch, i.e. the arrival time minus the receiver latency
    /// where that is known, else the arrival time.
    pub time_s: f64,
    pub fix_type: FixType,
    /// Position (WGS84); meaningful only when `fix_type.has_position()`.
    pub position: GeoPoint,
    /// Velocity North and East (m/s), when the receiver reports it.
    pub vel_ne_mps: Option<(f64, f64)>,
    /// Horizontal position accuracy, 1σ (m), when reported.
    pub h_acc_m: Option<f64>,
    /// Vertical position accuracy, 1σ (m), when reported.
    pub v_acc_m: Option<f64>,
    /// Speed accuracy, 1σ (m/s), when reported.
    pub speed_acc_mps: Option<f64>,
    /// Horizontal dilution of precision, when reported.
    pub hdop: Option<f64>,
    pub satellites: u8,
    /// Age of the RTK corrections used (s), when reported.
    pub correction_age_s: Option<f64>,
    /// Heading from a moving-base pair (rad, clockwise from North), when reported.
    pub heading_rad: Option<f64>,
}
