//! SmartRTL (ArduPilot Rover's mode 12): drive back along the path driven
//! since arming (`navigation::srtl`: simplified, loops cut out), through
//! each point without stopping, and stop where the path began. The way is
//! taken when the mode starts; the autopilot refuses the mode when the path
//! is unusable, and a failsafe asking for SmartRTL then falls back to RTL.

use super::ModeContext;
use crate::navigation::path::Vec2;
use crate::vehicle::cascade::Demand;

/// The way back (local x East, y North) and the point being driven to.
#[derive(Debug, Clone, PartialEq)]
pub struct WayBack {
    pub points: Vec<Vec2>,
    pub next: usize,
}

pub fn demand(ctx: &mut ModeContext<'_>) -> Demand {
    let Some(w) = ctx.way_back.as_mut() else {
        return super::stop();
    };
    let out = ctx.nav.follow_path(
        &w.points,
        &mut w.next,
        &ctx.pose,
        ctx.speeds.rtl_mps,
        ctx.speeds.wp_radius_m,
    );
    Demand::Track {
        speed_mps: out.speed_mps,
        curvature_1pm: out.curvature_1pm,
    }
}
