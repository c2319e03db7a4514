//! LOITER (ArduPilot Rover's mode 5): hold a point, the spot where the
//! rover would have stopped when the mode began. Within `LOIT_RADIUS` of it
//! the rover stands still; pushed out (by a slope, or by the estimate
//! moving when a GNSS fix corrects it) it drives back to the point and
//! stops again, so it does not hunt around the edge of the circle.

use super::{Entry, EntryContext, ModeContext, ModeState};
use crate::navigation::geo::GeoPoint;
use crate::vehicle::cascade::Demand;
use crate::vehicle::geofence::stopping_distance_m;
use crate::vehicle::refusal::ModeBlock;

/// LOITER's point and whether the rover is on its way back to it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Loiter {
    pub target: GeoPoint,
    pub returning: bool,
}

/// ArduPilot's loiter point: where the rover would stop if it braked now.
pub fn enter(ctx: &mut EntryContext<'_>) -> Result<Entry, ModeBlock> {
    let pose = &ctx.pose;
    let ahead_m = pose.speed_mps.signum() * stopping_distance_m(pose.speed_mps, ctx.nav.config());
    let (x, y) = pose.pos;
    let (n, e) = (
        y + ahead_m * pose.heading_ccw.sin(),
        x + ahead_m * pose.heading_ccw.cos(),
    );
    let target = ctx.frame.offset(n, e);
    ctx.nav.restart_from(pose);
    Ok(Entry {
        state: ModeState::Loiter(Loiter {
            target,
            returning: false,
        }),
        say: None,
    })
}

pub fn demand(ctx: &mut ModeContext<'_>) -> Demand {
    let ModeState::Loiter(l) = ctx.state else {
        return super::stop();
    };
    let to = ctx.nav.local(&l.target);
    let d = (to.0 - ctx.pose.pos.0).hypot(to.1 - ctx.pose.pos.1);
    let radius_m = ctx.speeds.loiter_radius_m.max(0.0);
    if !l.returning && d > radius_m {
        l.returning = true;
        ctx.nav.restart_from(&ctx.pose);
    }
    // Back within the acceptance radius (or half the loiter radius, if
    // that is smaller): stop there.
    let arrive_m = ctx.speeds.wp_radius_m.min(0.5 * radius_m).max(0.1);
    if l.returning && d <= arrive_m {
        l.returning = false;
        ctx.nav.restart_from(&ctx.pose);
    }
    if !l.returning {
        return super::stop();
    }
    let target = l.target;
    let out = ctx
        .nav
        .drive_to(&target, &ctx.pose, ctx.speeds.cruise_mps, arrive_m);
    Demand::Track {
        speed_mps: out.speed_mps,
        curvature_1pm: out.curvature_1pm,
    }
}
