//! AUTO: the mission, sequenced by the navigator (DO_JUMP counters, delays,
//! speed changes) and followed leg by leg.

use super::ModeContext;
use crate::vehicle::cascade::Demand;

pub fn demand(ctx: &mut ModeContext<'_>) -> Demand {
    super::navigate(ctx)
}
