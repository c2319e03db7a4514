//! RTL: drive to the rally point or home chosen when the mode started, at
//! RTL_SPEED, and stop there.

use super::ModeContext;
use crate::vehicle::cascade::Demand;

pub fn demand(ctx: &mut ModeContext<'_>) -> Demand {
    super::navigate(ctx)
}
