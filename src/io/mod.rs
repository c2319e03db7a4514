//! The only asynchronous and operating-system code: MAVLink links (TCP,
//! UDP, serial), crash-safe persistence off the control loop, and pacing.

pub mod links;
pub mod looplog;
pub mod persist;
