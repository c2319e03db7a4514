//! HOLD: stop and stay stopped.

use super::ModeContext;
use crate::vehicle::cascade::Demand;

pub fn demand(_ctx: &mut ModeContext<'_>) -> Demand {
    super::stop()
}
