//! GUIDED: drive to the ground station's position target and stop, or at
//! its velocity target until it lapses.

use super::{Entry, EntryContext, ModeContext};
use crate::vehicle::cascade::Demand;
use crate::vehicle::refusal::ModeBlock;

/// Stopped where it is until a target comes.
pub fn enter(ctx: &mut EntryContext<'_>) -> Result<Entry, ModeBlock> {
    ctx.nav.start_guided(&ctx.pose);
    Ok(Entry::default())
}

pub fn demand(ctx: &mut ModeContext<'_>) -> Demand {
    super::navigate(ctx)
}
