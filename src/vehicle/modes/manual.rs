//! MANUAL: the operator's throttle and steering straight to the actuators;
//! nothing without fresh input.

use super::ModeContext;
use crate::vehicle::cascade::Demand;

pub fn demand(ctx: &mut ModeContext<'_>) -> Demand {
    match ctx.operator {
        Some(o) => Demand::Direct {
            duty: o.throttle,
            steer_cmd: o.steering,
        },
        None => Demand::Off,
    }
}
