//! trikepilot: an autopilot for a tricycle rover whose single front wheel is
//! both steered and driven, with two free rear wheels carrying encoders.
//!
//! The crate is layered so that everything below `app`/`io` is a plain,
//! synchronous, deterministic core driven by an explicit time step:
//! `control`, `estimation`, `sim` ← `navigation` ← `mission` ← `vehicle` ←
//! `gcs` ← `app` → `io`.

// NaN-safe range checks are written `!(x > 0.0)` on purpose: they refuse
// NaN, which `x <= 0.0` would let through.
#![allow(clippy::neg_cmp_op_on_partial_ord)]
// A guard instead of an inner `if` changes which arm a value that fails it
// falls to; the inner `if`s are kept where that matters.
#![allow(clippy::collapsible_match)]
// The sans-IO handlers take their inputs and outputs explicitly (time,
// link, sender, message, vehicle, texts, replies) rather than bundled.
#![allow(clippy::too_many_arguments)]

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
pub mod maths;
pub mod mission;
pub mod navigation;
pub mod params;
pub mod sim;
pub mod sweep;
pub mod vehicle;
