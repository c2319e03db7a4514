//! GNSS receivers, sans-IO: UBX and NMEA decoders on the `ublox` and
//! `nmea` crates, protocol and baud detection, reassembly of RTCM
//! corrections from MAVLink, `GPS_INPUT` from a companion computer, and the
//! receiver endpoint ([`GnssDriver`]) that ties them together. All of it
//! produces [`crate::interfaces::GnssFix`]; the serial port itself lives in
//! `io::gnss_port`.

pub mod detect;
pub mod driver;
pub mod input;
pub mod nmea;
pub mod rtcm;
pub mod status;
pub mod ubx;

pub use detect::{DetectConfig, DetectEvent, Detector, Protocol, AUTO_BAUDS};
pub use driver::{DriverConfig, DriverStats, GnssDriver, GnssHealth, GpsType};
pub use input::{from_gps_input, GpsInputError};
pub use rtcm::{RtcmReassembler, RtcmStats};
pub use status::GnssInputs;
