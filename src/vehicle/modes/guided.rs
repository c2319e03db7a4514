//! GUIDED: drive to the ground station's position target and stop, or at
//! its velocity target until it lapses.

use super::ModeContext;
use crate::vehicle::cascade::Demand;

pub fn demand(ctx: &mut ModeContext<'_>) -> Demand {
    super::navigate(ctx)
}
