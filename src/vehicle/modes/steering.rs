//! STEERING: the operator's sticks become speed (full stick: CRUISE_SPEED)
//! and curvature (full stick: the tightest the speed allows) references for
//! the closed loops; standing still without fresh input.

use super::ModeContext;
use crate::vehicle::cascade::Demand;

pub fn demand(ctx: &mut ModeContext<'_>) -> Demand {
    match ctx.operator {
        Some(o) => {
            let speed = o.throttle * ctx.speeds.steering_max_mps.max(0.1);
            let k_max = ctx.cascade.curvature.max_curvature(speed);
            Demand::Track {
                speed_mps: speed,
                curvature_1pm: o.steering * k_max,
            }
        }
        None => super::stop(),
    }
}
