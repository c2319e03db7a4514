//! AUTO: the mission, sequenced by the navigator (DO_JUMP counters, delays,
//! speed changes) and followed leg by leg.

use super::{Entry, EntryContext, ModeContext};
use crate::vehicle::cascade::Demand;
use crate::vehicle::geofence::mission_conflict;
use crate::vehicle::nav::Navigator;
use crate::vehicle::refusal::ModeBlock;

/// AUTO asked for after its mission completed drives it again.
pub fn starts_again(nav: &Navigator) -> bool {
    nav.mission_complete()
}

/// A mission is needed, drivable in the local plane, and clear of the
/// fence (or routable round it).
pub fn enter(ctx: &mut EntryContext<'_>) -> Result<Entry, ModeBlock> {
    if !ctx.nav.has_mission() {
        return Err(ModeBlock::NoMission);
    }
    if let Some(leg) = crate::mission::leg_near_pole(&ctx.nav.mission) {
        return Err(ModeBlock::NearPole(leg));
    }
    if let Some(fence) = &ctx.fence {
        if let Some(c) = mission_conflict(
            &ctx.nav.mission,
            fence,
            ctx.frame,
            ctx.home,
            ctx.fence_margin_m,
            ctx.avoid_routes,
        ) {
            return Err(ModeBlock::Fence(c));
        }
    }
    let from = if ctx.nav.mission_complete() { 1 } else { 0 };
    ctx.nav.start_auto(ctx.time_s, &ctx.pose, from);
    Ok(Entry::default())
}

pub fn demand(ctx: &mut ModeContext<'_>) -> Demand {
    super::navigate(ctx)
}
