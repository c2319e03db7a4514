//! Finding a receiver's protocol (UBX or NMEA) and baud rate, as
//! ArduPilot's `GPS_TYPE 1` does: listen at one baud for a while; a frame
//! with a good UBX checksum, or a few NMEA sentences with good checksums,
//! decide; otherwise ask for the next baud. At a wrong baud the bytes are
//! garbage, and garbage practically never carries a good checksum.
//!
//! Sans-IO: bytes in with the time ([`Detector::on_bytes`]), the clock
//! advanced with [`Detector::update`], and "switch the port to this baud"
//! or "found it" out ([`Detector::poll_event`]).

use std::collections::VecDeque;

use super::nmea::{Line, SentenceSplitter};
use super::ubx::UbxDecoder;

/// ArduPilot's search order of baud rates.
pub const AUTO_BAUDS: [u32; 8] = [
    9600, 115_200, 4800, 19_200, 38_400, 57_600, 230_400, 460_800,
];

/// The receiver's protocol.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Protocol {
    Ubx,
    Nmea,
}

impl std::fmt::Display for Protocol {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Protocol::Ubx => "UBX",
            Protocol::Nmea => "NMEA",
        })
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct DetectConfig {
    /// Baud rates to try, in order (one entry: a fixed baud).
    pub bauds: Vec<u32>,
    /// Listening time per baud (s).
    pub dwell_s: f64,
    /// Protocols accepted (`GPS_TYPE` 2 or 5 restrict to one).
    pub ubx: bool,
    pub nmea: bool,
    /// Valid NMEA sentences needed to decide for NMEA (one bad-checksum
    /// byte pattern in 256 passes the 8-bit XOR, so one is not enough).
    pub nmea_needed: u32,
}

impl Default for DetectConfig {
    fn default() -> Self {
        DetectConfig {
            bauds: AUTO_BAUDS.to_vec(),
            dwell_s: 1.2,
            ubx: true,
            nmea: true,
            nmea_needed: 2,
        }
    }
}

/// What the detector asks of its caller.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DetectEvent {
    /// Set the port to this baud (and keep feeding bytes).
    TryBaud(u32),
    /// The receiver speaks `protocol` at `baud`.
    Detected { protocol: Protocol, baud: u32 },
}

pub struct Detector {
    cfg: DetectConfig,
    idx: usize,
    since_s: Option<f64>,
    ubx: UbxDecoder,
    nmea: SentenceSplitter,
    nmea_ok: u32,
    result: Option<(Protocol, u32)>,
    events: VecDeque<DetectEvent>,
    /// Bauds tried since the last restart.
    tries: u64,
}

impl Detector {
    /// A detector at the first baud of `cfg` (the port is expected to be
    /// open at that baud; [`Detector::baud`] tells which).
    pub fn new(mut cfg: DetectConfig) -> Self {
        cfg.bauds.retain(|&b| b > 0);
        if cfg.bauds.is_empty() {
            cfg.bauds = AUTO_BAUDS.to_vec();
        }
        if !(cfg.dwell_s.is_finite() && cfg.dwell_s > 0.0) {
            cfg.dwell_s = DetectConfig::default().dwell_s;
        }
        if !cfg.ubx && !cfg.nmea {
            cfg.ubx = true;
            cfg.nmea = true;
        }
        Detector {
            cfg,
            idx: 0,
            since_s: None,
            ubx: UbxDecoder::new(),
            nmea: SentenceSplitter::default(),
            nmea_ok: 0,
            result: None,
            events: VecDeque::new(),
            tries: 0,
        }
    }

    /// Start over at the current baud (the port was reopened).
    pub fn restart(&mut self) {
        self.since_s = None;
        self.result = None;
        self.reset_decoders();
    }

    fn reset_decoders(&mut self) {
        self.ubx = UbxDecoder::new();
        self.nmea = SentenceSplitter::default();
        self.nmea_ok = 0;
    }

    /// The baud the port should be at now.
    pub fn baud(&self) -> u32 {
        self.cfg
            .bauds
            .get(self.idx)
            .copied()
            .unwrap_or(AUTO_BAUDS[0])
    }

    /// Protocol and baud once detected.
    pub fn detected(&self) -> Option<(Protocol, u32)> {
        self.result
    }

    /// Bauds switched to since the last restart.
    pub fn tries(&self) -> u64 {
        self.tries
    }

    pub fn on_bytes(&mut self, now_s: f64, bytes: &[u8]) {
        if self.result.is_some() {
            return;
        }
        self.since_s.get_or_insert(now_s);
        if self.cfg.ubx {
            let before = self.ubx.stats().frames_ok;
            let mut sink = Vec::new();
            self.ubx.on_bytes(bytes, &mut sink);
            if self.ubx.stats().frames_ok > before {
                return self.found(Protocol::Ubx);
            }
        }
        if self.cfg.nmea {
            let mut ok = 0;
            self.nmea.on_bytes(bytes, |_, l| {
                if l == Line::Valid {
                    ok += 1;
                }
            });
            self.nmea_ok += ok;
            if self.nmea_ok >= self.cfg.nmea_needed {
                self.found(Protocol::Nmea);
            }
        }
    }

    fn found(&mut self, protocol: Protocol) {
        let baud = self.baud();
        self.result = Some((protocol, baud));
        self.events
            .push_back(DetectEvent::Detected { protocol, baud });
    }

    /// Advance the clock: after the dwell time without a decision, ask for
    /// the next baud.
    pub fn update(&mut self, now_s: f64) {
        if self.result.is_some() {
            return;
        }
        let since = *self.since_s.get_or_insert(now_s);
        if now_s - since < self.cfg.dwell_s {
            return;
        }
        self.since_s = Some(now_s);
        self.reset_decoders();
        if self.cfg.bauds.len() > 1 {
            self.idx = (self.idx + 1) % self.cfg.bauds.len();
            self.tries += 1;
            self.events.push_back(DetectEvent::TryBaud(self.baud()));
        }
    }

    pub fn poll_event(&mut self) -> Option<DetectEvent> {
        self.events.pop_front()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gnss::nmea::encode_epoch;
    use crate::gnss::ubx::{encode_nav_pvt, UtcTime};
    use crate::interfaces::{FixType, GnssFix};
    use proptest::prelude::*;
    use rand::{Rng, SeedableRng};

    fn fix() -> GnssFix {
        GnssFix {
            fix_type: FixType::Fix3d,
            satellites: 9,
            h_acc_m: Some(1.5),
            ..GnssFix::default()
        }
    }

    /// What a receiver at `true_baud` sends looks like at `port_baud`: the
    /// same bytes when they agree, noise otherwise.
    fn on_the_wire(bytes: &[u8], true_baud: u32, port_baud: u32, rng: &mut impl Rng) -> Vec<u8> {
        if true_baud == port_baud {
            bytes.to_vec()
        } else {
            let n = (bytes.len() as u64 * u64::from(port_baud) / u64::from(true_baud)).max(1);
            (0..n).map(|_| rng.gen()).collect()
        }
    }

    /// Run the detector against a receiver sending `epoch` at 5 Hz.
    fn run(
        mut d: Detector,
        epoch: &[u8],
        true_baud: u32,
        seconds: f64,
    ) -> (Detector, Vec<DetectEvent>) {
        let mut rng = rand::rngs::SmallRng::seed_from_u64(1);
        let mut events = Vec::new();
        let mut t = 0.0;
        while t < seconds {
            let wire = on_the_wire(epoch, true_baud, d.baud(), &mut rng);
            d.on_bytes(t, &wire);
            d.update(t);
            while let Some(e) = d.poll_event() {
                events.push(e);
            }
            if d.detected().is_some() {
                break;
            }
            t += 0.2;
        }
        (d, events)
    }

    #[test]
    fn finds_ubx_at_its_baud_after_trying_others() {
        let epoch = encode_nav_pvt(&fix(), 0, UtcTime::default());
        let (d, ev) = run(Detector::new(DetectConfig::default()), &epoch, 38_400, 30.0);
        assert_eq!(d.detected(), Some((Protocol::Ubx, 38_400)));
        // 9600 → 115200 → 4800 → 19200 → 38400.
        let tried: Vec<u32> = ev
            .iter()
            .filter_map(|e| match e {
                DetectEvent::TryBaud(b) => Some(*b),
                _ => None,
            })
            .collect();
        assert_eq!(tried, vec![115_200, 4800, 19_200, 38_400]);
        assert_eq!(
            ev.last(),
            Some(&DetectEvent::Detected {
                protocol: Protocol::Ubx,
                baud: 38_400
            })
        );
    }

    #[test]
    fn finds_nmea_and_wraps_around_the_list() {
        let epoch = encode_epoch(&fix(), 100.0, "171226");
        let mut d = Detector::new(DetectConfig::default());
        // Start past 4800: the search wraps to the beginning.
        for i in 0..4 {
            d.update(f64::from(i) * 10.0);
        }
        assert_eq!(d.baud(), 19_200);
        let (d, _) = run(d, epoch.as_bytes(), 4800, 60.0);
        assert_eq!(d.detected(), Some((Protocol::Nmea, 4800)));
    }

    #[test]
    fn garbage_alone_is_never_detected() {
        let mut rng = rand::rngs::SmallRng::seed_from_u64(7);
        let mut d = Detector::new(DetectConfig::default());
        let mut t = 0.0;
        let mut tries = 0;
        while t < 120.0 {
            let bytes: Vec<u8> = (0..200).map(|_| rng.gen()).collect();
            d.on_bytes(t, &bytes);
            d.update(t);
            while let Some(e) = d.poll_event() {
                assert!(matches!(e, DetectEvent::TryBaud(_)), "{e:?}");
                tries += 1;
            }
            t += 0.1;
        }
        assert_eq!(d.detected(), None);
        assert!(tries >= 90, "{tries} baud switches in 120 s");
    }

    #[test]
    fn a_fixed_baud_never_switches_and_a_restricted_protocol_ignores_the_other() {
        let cfg = DetectConfig {
            bauds: vec![115_200],
            ubx: false,
            ..DetectConfig::default()
        };
        let ubx = encode_nav_pvt(&fix(), 0, UtcTime::default());
        let (d, ev) = run(Detector::new(cfg), &ubx, 115_200, 10.0);
        assert!(ev.is_empty(), "{ev:?}");
        assert_eq!(d.detected(), None);
    }

    #[test]
    fn restart_detects_again() {
        let epoch = encode_nav_pvt(&fix(), 0, UtcTime::default());
        let mut d = Detector::new(DetectConfig::default());
        d.on_bytes(0.0, &epoch);
        assert_eq!(d.detected(), Some((Protocol::Ubx, 9600)));
        d.restart();
        assert_eq!(d.detected(), None);
        d.on_bytes(1.0, &epoch);
        assert_eq!(d.detected(), Some((Protocol::Ubx, 9600)));
    }

    proptest! {
        #[test]
        fn never_panics(chunks in proptest::collection::vec((0.0f64..5.0, proptest::collection::vec(any::<u8>(), 0..200)), 0..20)) {
            let mut d = Detector::new(DetectConfig::default());
            let mut t = 0.0;
            for (dt, c) in &chunks {
                t += dt;
                d.on_bytes(t, c);
                d.update(t);
                while d.poll_event().is_some() {}
            }
        }
    }
}
