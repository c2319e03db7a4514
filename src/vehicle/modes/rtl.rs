//! RTL: drive to the rally point or home chosen when the mode started, at
//! RTL_SPEED, and stop there.

use super::{Entry, EntryContext, ModeContext};
use crate::vehicle::announce::Announcement;
use crate::vehicle::cascade::Demand;
use crate::vehicle::refusal::ModeBlock;

/// Needs a home; drives to the nearest rally point or home, as ArduPilot
/// chooses (`RALLY_LIMIT_KM`, `RALLY_INCL_HOME`), and says which when
/// rally points are loaded.
pub fn enter(ctx: &mut EntryContext<'_>) -> Result<Entry, ModeBlock> {
    if ctx.home.is_none() {
        return Err(ModeBlock::NoHome);
    }
    let here = ctx.pose.geo;
    let target = crate::mission::fence::rtl_destination(
        &here,
        ctx.rally,
        ctx.home,
        ctx.rally_cfg.limit_m,
        ctx.rally_cfg.include_home,
    );
    let say = (!ctx.rally.is_empty()).then(|| {
        let rally_point = target.and_then(|to| ctx.rally.iter().position(|p| *p == to));
        let distance_m = target.map_or(0.0, |to| {
            let (n, e) = here.ne_to(&to);
            n.hypot(e)
        });
        Announcement::ReturnTarget {
            rally_point,
            distance_m,
        }
    });
    ctx.nav.start_rtl(&ctx.pose, target);
    Ok(Entry {
        say,
        ..Entry::default()
    })
}

pub fn demand(ctx: &mut ModeContext<'_>) -> Demand {
    super::navigate(ctx)
}
