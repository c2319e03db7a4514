//! Navigation: geodesy around home, and (with missions) the path follower.

pub mod geo;
