//! Navigation: geodesy around home, and (with missions) the path follower.

pub mod corridor;
pub mod fence;
pub mod follower;
pub mod geo;
pub mod path;
pub mod srtl;
