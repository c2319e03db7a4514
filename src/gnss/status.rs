//! What the vehicle keeps of its GNSS receiver between ticks: the latest
//! fix (for `GPS_RAW_INT` and the estimator), the receiver link's health
//! (for `SYS_STATUS` and STATUSTEXT on its transitions), and the RTCM
//! corrections from the ground station on their way to the receiver.

use std::collections::VecDeque;

use super::rtcm::{RtcmReassembler, RtcmStats, FRAGMENT_LEN};
use crate::interfaces::GnssFix;

/// Complete corrections waiting for the receiver's port; older ones are
/// dropped beyond this (they would be stale by the time they are sent).
const MAX_OUTBOX: usize = 16;

#[derive(Debug, Default)]
pub struct GnssInputs {
    present: bool,
    healthy: bool,
    problem: Option<String>,
    latest: Option<GnssFix>,
    rtcm: RtcmReassembler,
    outbox: VecDeque<Vec<u8>>,
    outbox_dropped: u64,
    /// Fixes from MAVLink `GPS_INPUT`, for the driver (`GPS_TYPE` 14).
    gps_input: VecDeque<GnssFix>,
    gps_input_refused: u64,
}

/// `GPS_INPUT` fixes held between ticks (a companion sends 5–10 a second).
const MAX_GPS_INPUT: usize = 8;

impl GnssInputs {
    /// The latest fix from the receiver.
    pub fn set_fix(&mut self, fix: GnssFix) {
        self.present = true;
        self.latest = Some(fix);
    }

    pub fn latest(&self) -> Option<&GnssFix> {
        self.latest.as_ref()
    }

    /// The receiver link's health, once per tick. Returns `Some(healthy)`
    /// when it changed (the vehicle announces it).
    pub fn set_status(&mut self, healthy: bool, problem: Option<String>) -> Option<bool> {
        let first = !self.present;
        self.present = true;
        let changed = healthy != self.healthy || (first && !healthy);
        self.healthy = healthy;
        self.problem = problem;
        if !changed {
            return None;
        }
        Some(healthy)
    }

    /// A receiver is configured (it has reported at least once).
    pub fn present(&self) -> bool {
        self.present
    }

    pub fn healthy(&self) -> bool {
        self.healthy
    }

    pub fn problem(&self) -> Option<&str> {
        self.problem.as_deref()
    }

    /// One `GPS_RTCM_DATA`: its `flags`, `len` and `data`.
    pub fn on_rtcm_data(&mut self, flags: u8, len: u8, data: &[u8]) {
        let n = usize::from(len).min(FRAGMENT_LEN).min(data.len());
        if let Some(msg) = data.get(..n).and_then(|d| self.rtcm.on_fragment(flags, d)) {
            if self.outbox.len() >= MAX_OUTBOX {
                self.outbox.pop_front();
                self.outbox_dropped += 1;
            }
            self.outbox.push_back(msg);
        }
    }

    /// One `GPS_INPUT` at `now_s`; a malformed one is counted and dropped.
    pub fn on_gps_input(
        &mut self,
        now_s: f64,
        m: &mavlink::dialects::ardupilotmega::GPS_INPUT_DATA,
    ) -> Result<(), super::GpsInputError> {
        match super::from_gps_input(now_s, m) {
            Ok(fix) => {
                if self.gps_input.len() >= MAX_GPS_INPUT {
                    self.gps_input.pop_front();
                }
                self.gps_input.push_back(fix);
                Ok(())
            }
            Err(e) => {
                self.gps_input_refused += 1;
                Err(e)
            }
        }
    }

    /// Next `GPS_INPUT` fix for the driver.
    pub fn take_gps_input(&mut self) -> Option<GnssFix> {
        self.gps_input.pop_front()
    }

    /// `GPS_INPUT` messages refused as malformed.
    pub fn gps_input_refused(&self) -> u64 {
        self.gps_input_refused
    }

    /// Next complete correction for the receiver.
    pub fn take_rtcm(&mut self) -> Option<Vec<u8>> {
        self.outbox.pop_front()
    }

    pub fn rtcm_stats(&self) -> RtcmStats {
        self.rtcm.stats()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gnss::rtcm::fragment;

    #[test]
    fn transitions_are_announced_once() {
        let mut g = GnssInputs::default();
        assert!(!g.present());
        assert_eq!(
            g.set_status(false, Some("GNSS: no receiver found".into())),
            Some(false)
        );
        assert_eq!(
            g.set_status(false, Some("GNSS: no receiver found".into())),
            None
        );
        assert_eq!(g.set_status(true, None), Some(true));
        assert_eq!(g.set_status(true, None), None);
        assert_eq!(
            g.set_status(false, Some("GNSS: fix lost".into())),
            Some(false)
        );
    }

    #[test]
    fn corrections_are_reassembled_and_bounded() {
        let mut g = GnssInputs::default();
        let msg: Vec<u8> = (0..400u32).map(|i| i as u8).collect();
        for (f, d) in fragment(&msg, 1).unwrap() {
            let mut buf = [0u8; 180];
            buf[..d.len()].copy_from_slice(&d);
            g.on_rtcm_data(f, d.len() as u8, &buf);
        }
        assert_eq!(g.take_rtcm(), Some(msg));
        assert_eq!(g.take_rtcm(), None);
        // len beyond the buffer is cut, never a panic.
        g.on_rtcm_data(0, 255, &[1u8; 180]);
        assert_eq!(g.take_rtcm().map(|m| m.len()), Some(180));
        for i in 0..40u8 {
            g.on_rtcm_data(0, 1, &[i]);
        }
        assert_eq!(std::iter::from_fn(|| g.take_rtcm()).count(), MAX_OUTBOX);
    }
}
