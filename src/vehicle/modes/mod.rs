//! Flight modes, numbered as ArduPilot Rover numbers them so that pymavlink,
//! MAVProxy, MAVSDK and QGroundControl name and set them unchanged.
//!
//! Each mode has its own file that turns the vehicle's state (a
//! [`ModeContext`]) into a demand on the control cascade, as ArduPilot's
//! `mode_*.cpp` do over its libraries; the autopilot keeps arming, the
//! failsafes, the estimate and the cascade. A mode also starts itself
//! (`enter`): its own checks (AUTO's mission against the fence, RTL's
//! destination, SmartRTL's way back) and the state it keeps while it runs
//! ([`ModeState`]). A new mode is a file and a line in each table below.

mod auto;
mod guided;
mod hold;
mod loiter;
mod manual;
mod rtl;
mod smart_rtl;
mod steering;

pub use loiter::Loiter;
pub use smart_rtl::WayBack;

use super::announce::Announcement;
use super::autopilot::OperatorInput;
use super::cascade::{CascadeConfig, Demand};
use super::config::RallyConfig;
use super::geofence::Enforced;
use super::nav::{Navigator, Pose};
use super::refusal::ModeBlock;
use crate::navigation::geo::{GeoPoint, LocalFrame};
use crate::navigation::srtl::SmartRtlPath;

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
    /// Stay within `LOIT_RADIUS` of where the mode started, driving back
    /// when pushed out.
    Loiter,
    /// Drive back along the path driven since arming, loops cut out.
    SmartRtl,
}

impl Mode {
    pub const ALL: [Mode; 8] = [
        Mode::Manual,
        Mode::Steering,
        Mode::Hold,
        Mode::Loiter,
        Mode::Auto,
        Mode::Rtl,
        Mode::SmartRtl,
        Mode::Guided,
    ];

    pub fn custom_mode(self) -> u32 {
        match self {
            Mode::Manual => 0,
            Mode::Steering => 3,
            Mode::Hold => 4,
            Mode::Loiter => 5,
            Mode::Auto => 10,
            Mode::Rtl => 11,
            Mode::SmartRtl => 12,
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
            Mode::Loiter => "LOITER",
            Mode::Auto => "AUTO",
            Mode::Rtl => "RTL",
            Mode::SmartRtl => "SMART_RTL",
            Mode::Guided => "GUIDED",
        }
    }

    /// The mode takes operator stick input.
    pub fn uses_operator_input(self) -> bool {
        matches!(self, Mode::Manual | Mode::Steering)
    }

    /// The mode navigates by itself (needs a position estimate and home).
    pub fn is_autonomous(self) -> bool {
        matches!(
            self,
            Mode::Auto | Mode::Rtl | Mode::Guided | Mode::Loiter | Mode::SmartRtl
        )
    }

    /// Asked for while already in it, the mode starts again (AUTO after
    /// its mission completed: from the first item).
    pub fn starts_again(self, nav: &Navigator) -> bool {
        match self {
            Mode::Auto => auto::starts_again(nav),
            _ => false,
        }
    }

    /// Start the mode: its own checks, then its navigation and state. On
    /// a refusal nothing has changed.
    pub fn enter(self, ctx: &mut EntryContext<'_>) -> Result<Entry, ModeBlock> {
        match self {
            Mode::Manual | Mode::Steering | Mode::Hold => {
                ctx.nav.stop();
                Ok(Entry::default())
            }
            Mode::Loiter => loiter::enter(ctx),
            Mode::Auto => auto::enter(ctx),
            Mode::Rtl => rtl::enter(ctx),
            Mode::SmartRtl => smart_rtl::enter(ctx),
            Mode::Guided => guided::enter(ctx),
        }
    }

    /// The mode's demand on the cascade this tick.
    pub fn demand(self, ctx: &mut ModeContext<'_>) -> Demand {
        match self {
            Mode::Manual => manual::demand(ctx),
            Mode::Steering => steering::demand(ctx),
            Mode::Hold => hold::demand(ctx),
            Mode::Loiter => loiter::demand(ctx),
            Mode::Auto => auto::demand(ctx),
            Mode::Rtl => rtl::demand(ctx),
            Mode::SmartRtl => smart_rtl::demand(ctx),
            Mode::Guided => guided::demand(ctx),
        }
    }
}

/// Speeds the modes drive at (m/s) and the acceptance radius (m), from
/// the parameters and a DO_CHANGE_SPEED.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Speeds {
    /// AUTO and GUIDED (WP_SPEED, else CRUISE_SPEED, or DO_CHANGE_SPEED).
    pub cruise_mps: f64,
    /// RTL (RTL_SPEED, else the cruise speed).
    pub rtl_mps: f64,
    /// Full stick in STEERING (CRUISE_SPEED).
    pub steering_max_mps: f64,
    pub wp_radius_m: f64,
    /// LOITER's radius (LOIT_RADIUS).
    pub loiter_radius_m: f64,
}

/// What a mode keeps while it runs, set when it starts and dropped when
/// the vehicle leaves it.
#[derive(Debug, Clone, PartialEq, Default)]
pub enum ModeState {
    #[default]
    None,
    /// LOITER's point.
    Loiter(Loiter),
    /// SmartRTL's way back.
    WayBack(WayBack),
}

/// A mode that started: what it keeps, and what to tell the operator.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Entry {
    pub state: ModeState,
    pub say: Option<Announcement>,
}

/// What a mode sees of the vehicle when it is asked to start.
pub struct EntryContext<'a> {
    pub time_s: f64,
    pub pose: Pose,
    pub home: Option<GeoPoint>,
    /// The local frame the vehicle navigates in.
    pub frame: &'a LocalFrame,
    pub nav: &'a mut Navigator,
    /// The fence held to now (`None`: off or empty).
    pub fence: Option<Enforced<'a>>,
    pub fence_margin_m: f64,
    /// Legs across a zone may be routed round it (`OA_TYPE` 2).
    pub avoid_routes: bool,
    pub rally: &'a [GeoPoint],
    pub rally_cfg: RallyConfig,
    /// The path driven since arming.
    pub srtl: &'a mut SmartRtlPath,
}

/// What a mode sees of the vehicle in one tick, and the navigation it drives.
pub struct ModeContext<'a> {
    pub time_s: f64,
    /// The operator's sticks, if fresh (within FS_THR_TIMEOUT).
    pub operator: Option<OperatorInput>,
    pub pose: Pose,
    pub home: Option<GeoPoint>,
    pub speeds: Speeds,
    pub cascade: &'a CascadeConfig,
    pub nav: &'a mut Navigator,
    /// What the mode keeps, set when it started.
    pub state: &'a mut ModeState,
}

/// Standing still on the closed loops.
pub(crate) fn stop() -> Demand {
    Demand::Track {
        speed_mps: 0.0,
        curvature_1pm: 0.0,
    }
}

/// The navigator's step (AUTO, RTL, GUIDED) as a demand.
pub(crate) fn navigate(ctx: &mut ModeContext<'_>) -> Demand {
    let (speed, curvature) = ctx.nav.update(
        ctx.time_s,
        &ctx.pose,
        ctx.home,
        ctx.speeds.cruise_mps,
        ctx.speeds.rtl_mps,
        ctx.speeds.wp_radius_m,
    );
    Demand::Track {
        speed_mps: speed,
        curvature_1pm: curvature,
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
        assert_eq!(Mode::from_custom_mode(5), Some(Mode::Loiter));
        assert_eq!(Mode::from_custom_mode(12), Some(Mode::SmartRtl));
        assert_eq!(Mode::from_custom_mode(99), None);
    }
}
