//! What the ground station is told about the vehicle's health and
//! progress, gathered in one typed value: the MAVLink layer builds its
//! HEARTBEAT, SYS_STATUS, FENCE_STATUS, EKF_STATUS_REPORT and
//! NAV_CONTROLLER_OUTPUT from it (and the pose from its `Snapshot`),
//! instead of asking the autopilot a question per field.

use super::autopilot::{Autopilot, Snapshot};
use crate::estimation::EstimateHealth;
use crate::navigation::follower::NavOutput;

/// The geofence as FENCE_STATUS and SYS_STATUS report it.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FenceStatus {
    /// The fence is enforced (enabled, with a radius).
    pub enforced: bool,
    /// The rover is outside it now.
    pub breached: bool,
    /// Breaches since boot.
    pub breaches: u16,
    /// Vehicle time of the last breach (s).
    pub last_breach_s: Option<f64>,
}

/// The vehicle's state for telemetry, read once.
#[derive(Debug, Clone, PartialEq)]
pub struct StatusReport {
    pub snapshot: Snapshot,
    /// A failsafe is active (HEARTBEAT: CRITICAL).
    pub failsafe_active: bool,
    /// The motor board reports, fresh and healthy.
    pub board_healthy: bool,
    pub estimate: EstimateHealth,
    pub fence: FenceStatus,
    /// Operator input arrived within FS_THR_TIMEOUT.
    pub operator_input_fresh: bool,
    /// The last save of the vehicle's state succeeded.
    pub state_saved: bool,
    /// A GNSS receiver is configured / and its fixes are usable.
    pub gnss_present: bool,
    pub gnss_healthy: bool,
    /// Armed, or every pre-arm check passes.
    pub prearm_ok: bool,
    pub nav: NavOutput,
}

impl Autopilot {
    /// The state the ground station is told, at the current tick.
    pub fn status_report(&self) -> StatusReport {
        let gnss = self.gnss_inputs();
        StatusReport {
            snapshot: self.snapshot(),
            failsafe_active: !self.failsafes_active().is_empty(),
            board_healthy: self.board_healthy(),
            estimate: self.estimate_health(),
            fence: self.fence_status(),
            operator_input_fresh: self.operator_input_fresh(),
            state_saved: self.state_save_problem().is_none(),
            gnss_present: gnss.present(),
            gnss_healthy: gnss.healthy(),
            prearm_ok: self.armed() || self.prearm_failures().is_empty(),
            nav: *self.nav_output(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::navigation::geo::GeoPoint;
    use crate::params::{ParamStore, P};

    /// The report says what the accessors say: a fresh vehicle has no
    /// board, so it fails its pre-arm checks; the fence is enforced only
    /// when enabled.
    #[test]
    fn a_fresh_vehicle_reports_no_board_and_failing_prearm() {
        let mut p = ParamStore::new();
        let ap = Autopilot::new(p.clone(), GeoPoint::new(22.319, 87.3091, 40.0), 0.0);
        let r = ap.status_report();
        assert!(!r.board_healthy);
        assert!(!r.prearm_ok);
        assert!(!r.snapshot.armed);
        assert!(r.state_saved);
        assert!(!r.fence.enforced);
        assert_eq!(r.fence.breaches, 0);
        assert_eq!(r.nav, *ap.nav_output());
        p.set(P::FENCE_ENABLE, 1.0).unwrap();
        let ap = Autopilot::new(p, GeoPoint::new(22.319, 87.3091, 40.0), 0.0);
        assert!(ap.status_report().fence.enforced, "FENCE_ENABLE 1");
    }
}
