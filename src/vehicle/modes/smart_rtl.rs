//! SmartRTL (ArduPilot Rover's mode 12): drive back along the path driven
//! since arming (`navigation::srtl`: simplified, loops cut out), through
//! each point without stopping, and stop where the path began. The way is
//! taken when the mode starts; the autopilot refuses the mode when the path
//! is unusable, and a failsafe asking for SmartRTL then falls back to RTL.

use super::{Entry, EntryContext, ModeContext, ModeState};
use crate::navigation::path::Vec2;
use crate::vehicle::cascade::Demand;
use crate::vehicle::refusal::ModeBlock;

/// The way back (local x East, y North) and the point being driven to.
#[derive(Debug, Clone, PartialEq)]
pub struct WayBack {
    pub points: Vec<Vec2>,
    pub next: usize,
}

/// Refused when the recorded path is unusable (the caller of a failsafe
/// then falls back to RTL).
pub fn enter(ctx: &mut EntryContext<'_>) -> Result<Entry, ModeBlock> {
    let points = ctx
        .srtl
        .way_back(ctx.pose.pos)
        .ok_or(ModeBlock::NoSmartRtlPath)?;
    ctx.nav.restart_from(&ctx.pose);
    Ok(Entry {
        state: ModeState::WayBack(WayBack { points, next: 0 }),
        say: None,
    })
}

pub fn demand(ctx: &mut ModeContext<'_>) -> Demand {
    let ModeState::WayBack(w) = ctx.state else {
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
