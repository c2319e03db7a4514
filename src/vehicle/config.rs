//! Every stage's configuration, built from the parameters in one place and
//! handed to the stages whenever a parameter changes (as PX4's rover
//! modules refresh on a parameter update): the control cascade, the path
//! follower, the failsafes, the estimator. A stage never reads the parameter store itself,
//! so a live parameter cannot be forgotten by one of them.

use super::cascade::CascadeConfig;
use crate::navigation::follower::FollowerConfig;
use crate::params::{ParamStore, P};
use crate::vehicle::failsafe::{Action as FsAction, Config as FsConfig};

/// The configuration of every stage of the vehicle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VehicleConfig {
    pub cascade: CascadeConfig,
    pub follower: FollowerConfig,
    /// The mission corridor under the follower, and what to do on a breach.
    pub corridor: crate::navigation::corridor::CorridorConfig,
    pub corridor_action: CorridorAction,
    pub failsafe: FsConfig,
    /// The GNSS + odometry filter's tuning.
    pub ekf: crate::estimation::EkfConfig,
    /// The GNSS receiver driver's settings (the port's baud is the
    /// runtime's, so it is left open here).
    pub gnss: crate::gnss::DriverConfig,
    /// A `GPS_TYPE` this autopilot has no driver for (refuses arming).
    pub gps_type_unsupported: Option<i64>,
    /// The driven front wheel's radius (m): the board's Hall wheel speed
    /// times it is the rim speed the stall check and the filter compare
    /// with the rear wheels.
    pub drive_wheel_radius_m: f64,
    /// Where RTL may go instead of home.
    pub rally: RallyConfig,
    /// LOITER's radius (m).
    pub loiter_radius_m: f64,
    /// Route around the fence's zones (`OA_TYPE` 2) instead of refusing.
    pub avoid_routes: bool,
}

/// How RTL chooses among the rally points (ArduPilot's `RALLY_*`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RallyConfig {
    /// A rally point further than this is not used (m; 0: no limit).
    pub limit_m: f64,
    /// Home counts as a rally point.
    pub include_home: bool,
}

impl VehicleConfig {
    pub fn from_params(p: &ParamStore) -> Self {
        let cascade = CascadeConfig::from_params(p);
        VehicleConfig {
            follower: follower_config(p, &cascade),
            corridor: crate::navigation::corridor::CorridorConfig {
                max_dev_m: p.get(P::NAV_CORR_DIST),
                dev_time_s: p.get(P::NAV_CORR_TIME),
                stall_time_s: p.get(P::NAV_CORR_STALL),
            },
            corridor_action: CorridorAction::from_param(p.get(P::NAV_CORR_ACT)),
            failsafe: failsafe_config(p),
            ekf: crate::estimation::EkfConfig::from_params(p),
            gnss: crate::gnss::DriverConfig::from_params(p, None).unwrap_or_default(),
            gps_type_unsupported: crate::gnss::DriverConfig::from_params(p, None).err(),
            drive_wheel_radius_m: p.get(P::WHL_DRV_RADIUS),
            loiter_radius_m: p.get(P::LOIT_RADIUS),
            avoid_routes: p.get(P::OA_TYPE) == 2.0,
            rally: RallyConfig {
                limit_m: p.get(P::RALLY_LIMIT_KM) * 1000.0,
                include_home: p.get(P::RALLY_INCL_HOME) != 0.0,
            },
            cascade,
        }
    }
}

impl VehicleConfig {
    /// The same for the motor board connected (`CascadeConfig::for_board`);
    /// a rover that can brake plans its stops with half the speed
    /// reference's deceleration limit, leaving the loop's lag room.
    pub fn for_board(mut self, can_reverse: bool) -> Self {
        self.cascade = self.cascade.for_board(can_reverse);
        let v = &self.cascade.velocity;
        self.follower.stop_decel_mps2 = if v.duty_min < 0.0 {
            0.5 * v.decel_max_mps2
        } else {
            0.0
        };
        self
    }
}

/// Whether a `NAV_ALGO`-style enum parameter selects pure pursuit (decoded
/// once here, not compared as a float where it is used).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NavAlgorithm {
    /// Fillets, curvature feed-forward and the approach-angle law.
    Fillets = 0,
    /// Pure pursuit (a baseline for comparison).
    PurePursuit = 1,
}

impl NavAlgorithm {
    pub fn from_param(v: f64) -> Self {
        if v == 1.0 {
            NavAlgorithm::PurePursuit
        } else {
            NavAlgorithm::Fillets
        }
    }
}

fn failsafe_config(p: &ParamStore) -> FsConfig {
    FsConfig {
        gcs_enable: super::failsafe::GcsFailsafe::from_param(p.get(P::FS_GCS_ENABLE)),
        gcs_timeout_s: p.get(P::FS_GCS_TIMEOUT),
        action: FsAction::from_param(p.get(P::FS_ACTION)),
        encoder_enable: p.get(P::FS_ENC_ENABLE) != 0.0,
        encoder_max_speed_mps: p.get(P::ENC_MAX_SPEED),
        stall_enable: p.get(P::FS_CRASH_CHECK) != 0.0,
        stall_time_s: p.get(P::FS_CRASH_TIME),
        batt_low_v: p.get(P::BATT_LOW_VOLT),
        batt_crit_v: p.get(P::BATT_CRT_VOLT),
        batt_low_action: FsAction::from_param(p.get(P::BATT_FS_LOW_ACT)),
        batt_crit_action: FsAction::from_param(p.get(P::BATT_FS_CRT_ACT)),
        batt_time_s: p.get(P::BATT_LOW_TIMER),
        operator_timeout_s: p.get(P::FS_THR_TIMEOUT),
        track_m: p.get(P::VEH_TRACK),
        wheelbase_m: p.get(P::VEH_WHEELBASE),
        fence_enable: p.get(P::FENCE_ENABLE) != 0.0,
        fence_type: p.get(P::FENCE_TYPE) as u8,
        fence_radius_m: p.get(P::FENCE_RADIUS),
        fence_margin_m: p.get(P::FENCE_MARGIN),
        fence_action: fence_action(p.get(P::FENCE_ACTION)),
        ekf_enable: p.get(P::EK3_ENABLE) != 0.0 && p.get(P::FS_EKF_ACTION) != 0.0,
        // FS_EKF_ACTION: ArduPilot Rover's numbers, 1 HOLD, 2 report
        // only; 3 (trikepilot's) HOLD, then on again once usable.
        ekf_action: match p.get(P::FS_EKF_ACTION) as i64 {
            1 => FsAction::Hold,
            3 => FsAction::HoldThenResume,
            _ => FsAction::None,
        },
    }
}

/// What AUTO does when the rover leaves the mission corridor (`NAV_CORR_ACT`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CorridorAction {
    /// Tell the operator and drive on.
    Report,
    /// Brake to HOLD.
    Hold,
    /// Return to launch (HOLD if that is refused).
    Rtl,
}

impl CorridorAction {
    pub fn from_param(v: f64) -> Self {
        match v as i64 {
            0 => CorridorAction::Report,
            2 => CorridorAction::Rtl,
            _ => CorridorAction::Hold,
        }
    }
}

fn follower_config(p: &ParamStore, c: &CascadeConfig) -> FollowerConfig {
    FollowerConfig {
        lookahead_min_m: p.get(P::NAV_LOOKAHEAD),
        look_time_s: p.get(P::NAV_LOOK_TIME),
        max_lat_accel_mps2: c.curvature.max_lat_accel_mps2,
        max_curvature_1pm: c.curvature.max_curvature(0.0),
        stop_time_s: p.get(P::NAV_STOP_TIME),
        stop_decel_mps2: 0.0,
        preview_s: p.get(P::NAV_PREVIEW),
        pure_pursuit: NavAlgorithm::from_param(p.get(P::NAV_ALGO)) == NavAlgorithm::PurePursuit,
        wp_radius_m: p.get(P::WP_RADIUS),
        turn_speed_mps: p.get(P::NAV_TURN_SPEED),
    }
}

/// `FENCE_ACTION` with ArduPilot Rover's numbers: 0 report only, 1 RTL,
/// 2 HOLD, 3 SmartRTL, 4 SmartRTL or HOLD (there is no 5 for the fence).
pub fn fence_action(v: f64) -> FsAction {
    match v as i64 {
        1 => FsAction::Rtl,
        2 => FsAction::Hold,
        3 => FsAction::SmartRtl,
        4 => FsAction::SmartRtlOrHold,
        _ => FsAction::None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nav_algo_is_decoded_once() {
        let mut p = ParamStore::new();
        assert!(!VehicleConfig::from_params(&p).follower.pure_pursuit);
        p.set(P::NAV_ALGO, 1.0).unwrap();
        assert!(VehicleConfig::from_params(&p).follower.pure_pursuit);
    }
}
