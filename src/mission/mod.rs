//! Missions: items (no MAVLink types), validation, the QGC WPL 110 file
//! format, and the sequencer that runs them (DO_JUMP counters, delays).
//! Item 0 is home, as in ArduPilot.

pub mod fence;
pub mod item;
pub mod plan;
pub mod sequencer;
pub mod wpl;

pub use item::{
    leg_near_pole, mission_warnings, Command, ItemError, MissionItem, PolarLeg, MAX_ITEMS,
    POLE_LIMIT_M,
};
pub use sequencer::{NavTarget, Sequencer, SequencerEvent};
