//! GNSS data from the ground station, translated for the receiver's
//! driver: RTCM corrections arrive as `GPS_RTCM_DATA` fragments (reassembled
//! here into whole messages), fixes from a companion computer as
//! `GPS_INPUT` (checked and converted here). The vehicle endpoint hands the
//! results to the driver, which bounds its own queues; nothing of it passes
//! through the autopilot.

use super::gps_input::{from_gps_input, GpsInputError};
use super::mav::{GPS_INPUT_DATA, GPS_RTCM_DATA_DATA};
use crate::gnss::rtcm::{RtcmReassembler, RtcmStats, FRAGMENT_LEN};
use crate::interfaces::GnssFix;

#[derive(Debug, Default)]
pub struct GnssInjection {
    rtcm: RtcmReassembler,
    gps_input_refused: u64,
}

impl GnssInjection {
    /// One `GPS_RTCM_DATA`: the whole correction once its last fragment is
    /// in. A `len` beyond the payload is cut to it.
    pub fn on_rtcm_data(&mut self, d: &GPS_RTCM_DATA_DATA) -> Option<Vec<u8>> {
        let n = usize::from(d.len).min(FRAGMENT_LEN).min(d.data.len());
        d.data
            .get(..n)
            .and_then(|bytes| self.rtcm.on_fragment(d.flags, bytes))
    }

    /// One `GPS_INPUT` received at vehicle time `now_s`; a malformed one is
    /// counted and refused.
    pub fn on_gps_input(
        &mut self,
        now_s: f64,
        d: &GPS_INPUT_DATA,
    ) -> Result<GnssFix, GpsInputError> {
        from_gps_input(now_s, d).inspect_err(|_| self.gps_input_refused += 1)
    }

    /// `GPS_INPUT` messages refused as malformed.
    pub fn gps_input_refused(&self) -> u64 {
        self.gps_input_refused
    }

    pub fn rtcm_stats(&self) -> RtcmStats {
        self.rtcm.stats()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gnss::rtcm::fragment;

    fn rtcm_msg(flags: u8, data: &[u8], len: u8) -> GPS_RTCM_DATA_DATA {
        let mut buf = [0u8; 180];
        let n = data.len().min(180);
        buf[..n].copy_from_slice(&data[..n]);
        GPS_RTCM_DATA_DATA {
            flags,
            len,
            data: buf,
        }
    }

    #[test]
    fn corrections_are_reassembled_whole() {
        let mut g = GnssInjection::default();
        let msg: Vec<u8> = (0..400u32).map(|i| i as u8).collect();
        let mut whole = Vec::new();
        for (f, d) in fragment(&msg, 1).unwrap() {
            whole.extend(g.on_rtcm_data(&rtcm_msg(f, &d, d.len() as u8)));
        }
        assert_eq!(whole, vec![msg]);
        // A len beyond the payload is cut, never a panic.
        assert_eq!(
            g.on_rtcm_data(&rtcm_msg(0, &[1u8; 180], 255))
                .map(|m| m.len()),
            Some(180)
        );
        assert_eq!(g.on_rtcm_data(&rtcm_msg(0, &[7], 1)), Some(vec![7]));
    }

    #[test]
    fn a_malformed_gps_input_is_counted_and_refused() {
        let mut g = GnssInjection::default();
        let bad = GPS_INPUT_DATA {
            fix_type: crate::gcs::mav::GpsFixType::GPS_FIX_TYPE_3D_FIX,
            lat: 950_000_000,
            ..Default::default()
        };
        assert!(g.on_gps_input(1.0, &bad).is_err());
        assert!(g.on_gps_input(1.0, &bad).is_err());
        assert_eq!(g.gps_input_refused(), 2);
        let good = GPS_INPUT_DATA {
            lat: 223_190_000,
            ..bad
        };
        assert_eq!(g.on_gps_input(2.0, &good).map(|f| f.time_s), Ok(2.0));
        assert_eq!(g.gps_input_refused(), 2);
    }
}
