//! GNSS receivers, sans-IO: UBX and NMEA decoders on the `ublox` and
//! `nmea` crates, protocol and baud detection, reassembly of RTCM
//! corrections (the MAVLink layer feeds it), and the receiver endpoint
//! ([`GnssDriver`]) that ties them together. All of it
//! produces [`crate::interfaces::GnssFix`]; the serial port itself lives in
//! `io::gnss_port`.

pub mod detect;
pub mod driver;
pub mod nmea;
pub mod rtcm;
pub mod status;
pub mod ubx;

pub use detect::{DetectConfig, DetectEvent, Detector, Protocol, AUTO_BAUDS};
pub use driver::{DriverConfig, DriverStats, GnssDriver, GnssHealth, GnssProblem, GpsType};
pub use rtcm::{RtcmReassembler, RtcmStats};
pub use status::GnssInputs;
