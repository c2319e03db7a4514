//! What the vehicle keeps of its GNSS receiver between ticks: the latest
//! fix (for `GPS_RAW_INT` and the estimator) and the receiver link's
//! health (for `SYS_STATUS` and STATUSTEXT on its transitions).
//! Corrections and `GPS_INPUT` fixes from the ground station do not pass
//! through here: the MAVLink layer hands them to the receiver's driver.

use super::GnssProblem;
use crate::interfaces::GnssFix;

#[derive(Debug, Default)]
pub struct GnssInputs {
    present: bool,
    healthy: bool,
    problem: Option<GnssProblem>,
    latest: Option<GnssFix>,
}

impl GnssInputs {
    /// The latest fix from the receiver.
    pub fn set_fix(&mut self, fix: GnssFix) {
        self.present = true;
        self.latest = Some(fix);
    }

    pub fn latest(&self) -> Option<&GnssFix> {
        self.latest.as_ref()
    }

    /// The receiver link's health, once per tick. Returns `Some(healthy)`
    /// when it changed (the vehicle announces it).
    pub fn set_status(&mut self, healthy: bool, problem: Option<GnssProblem>) -> Option<bool> {
        let first = !self.present;
        self.present = true;
        let changed = healthy != self.healthy || (first && !healthy);
        self.healthy = healthy;
        self.problem = problem;
        if !changed {
            return None;
        }
        Some(healthy)
    }

    /// A receiver is configured (it has reported at least once).
    pub fn present(&self) -> bool {
        self.present
    }

    pub fn healthy(&self) -> bool {
        self.healthy
    }

    pub fn problem(&self) -> Option<GnssProblem> {
        self.problem
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn transitions_are_announced_once() {
        let mut g = GnssInputs::default();
        assert!(!g.present());
        assert_eq!(
            g.set_status(false, Some(GnssProblem::NoReceiver)),
            Some(false)
        );
        assert_eq!(g.set_status(false, Some(GnssProblem::NoReceiver)), None);
        assert_eq!(g.set_status(true, None), Some(true));
        assert_eq!(g.set_status(true, None), None);
        assert_eq!(g.set_status(false, Some(GnssProblem::FixLost)), Some(false));
    }
}
