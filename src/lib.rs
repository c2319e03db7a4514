//! trikepilot: an autopilot for a tricycle rover whose single front wheel is
//! both steered and driven, with two free rear wheels carrying encoders.
//!
//! The crate is layered so that everything below `app`/`io` is a plain,
//! synchronous, deterministic core driven by an explicit time step:
//! `control`, `estimation`, `sim` ← `navigation` ← `mission` ← `vehicle` ←
//! `gcs` ← `app` → `io`.

pub mod app;
pub mod board;
pub mod control;
pub mod endpoint;
pub mod estimation;
pub mod gcs;
pub mod gnss;
pub mod ident;
pub mod interfaces;
pub mod io;
pub mod mission;
pub mod navigation;
pub mod params;
pub mod sim;
pub mod vehicle;
