//! Missions: items (no MAVLink types), validation, the QGC WPL 110 file
//! format, and the sequencer that runs them (DO_JUMP counters, delays).
//! Item 0 is home, as in ArduPilot.

pub mod item;
pub mod plan;
pub mod sequencer;
pub mod wpl;

pub use item::{mission_warnings, Command, ItemError, MissionItem, MAX_ITEMS};
pub use sequencer::{NavTarget, Sequencer, SequencerEvent};
