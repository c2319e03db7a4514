//! The only asynchronous and operating-system code: MAVLink links (TCP,
//! UDP, serial), the motor board's and the GNSS receiver's serial ports,
//! crash-safe persistence off the control loop, and pacing.

pub mod board_port;
pub mod gnss_port;
pub mod links;
pub mod looplog;
pub mod param_files;
pub mod persist;
pub mod sched;
pub mod state_file;
pub mod tlog;
