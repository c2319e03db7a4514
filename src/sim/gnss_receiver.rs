//! A simulated GNSS receiver behind its serial protocol, sans-IO: the
//! simulated world's truth in, the bytes a real receiver would send out
//! (UBX NAV-PVT or NMEA GGA/RMC/VTG/GST, once per epoch), and the bytes the
//! autopilot writes to it in (CFG-VALSET is acknowledged, RTCM 3 frames
//! count as corrections and turn the fix into RTK).
//!
//! How truth becomes a solution is a [`ReceiverModel`], so that a model
//! with noise, latency and glitches can replace [`IdealReceiver`]. The
//! faults of `sim-gnss` (no fix, outage, glitch, garbage bytes) are applied
//! on top of the model.

use rand::rngs::SmallRng;
use rand::{Rng, SeedableRng};
use ublox::{FixedBuffer, Parser};

use crate::gnss::detect::Protocol;
use crate::gnss::{nmea, ubx};
use crate::interfaces::{FixType, GnssFix};
use crate::navigation::geo::GeoPoint;

/// What the receiver's antenna really does.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ReceiverTruth {
    pub position: GeoPoint,
    /// Velocity North, East (m/s).
    pub vel_ne_mps: (f64, f64),
}

/// Truth → the receiver's solution for one epoch.
pub trait ReceiverModel: Send {
    /// `corrections_age_s`: how long ago the last RTCM message reached the
    /// receiver, if ever.
    fn solution(
        &mut self,
        now_s: f64,
        truth: &ReceiverTruth,
        corrections_age_s: Option<f64>,
    ) -> GnssFix;
}

/// Corrections older than this no longer give RTK (s).
pub const RTK_MAX_AGE_S: f64 = 10.0;

/// Truth as measured, with the accuracy a receiver would claim: 1.5 m
/// stand-alone, 2 cm with fresh RTK corrections.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IdealReceiver {
    pub satellites: u8,
}

impl Default for IdealReceiver {
    fn default() -> Self {
        IdealReceiver { satellites: 16 }
    }
}

impl ReceiverModel for IdealReceiver {
    fn solution(&mut self, now_s: f64, truth: &ReceiverTruth, age: Option<f64>) -> GnssFix {
        let rtk = age.filter(|a| *a <= RTK_MAX_AGE_S);
        let (fix_type, h_acc) = match rtk {
            Some(_) => (FixType::RtkFixed, 0.02),
            None => (FixType::Fix3d, 1.5),
        };
        GnssFix {
            time_s: now_s,
            fix_type,
            position: truth.position,
            vel_ne_mps: Some(truth.vel_ne_mps),
            h_acc_m: Some(h_acc),
            v_acc_m: Some(h_acc * 1.5),
            speed_acc_mps: Some(0.1),
            hdop: Some(0.8),
            satellites: self.satellites,
            correction_age_s: rtk,
            heading_rad: None,
        }
    }
}

/// A window of time: from `at_s` for `for_s` (forever if `None`).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FaultWindow {
    pub at_s: Option<f64>,
    pub for_s: Option<f64>,
}

impl FaultWindow {
    pub fn active(&self, t: f64) -> bool {
        self.at_s
            .is_some_and(|a| t >= a && self.for_s.is_none_or(|d| t < a + d))
    }
}

/// Faults applied on top of the model.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ReceiverFaults {
    /// Never a fix (satellites not visible).
    pub no_fix: bool,
    /// No fix during this window (the receiver still talks).
    pub outage: FaultWindow,
    /// The position jumps this far North during this window (m).
    pub glitch: FaultWindow,
    pub glitch_m: f64,
    /// Random garbage bytes per second between messages.
    pub garbage_bytes_per_s: f64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimReceiverConfig {
    pub protocol: Protocol,
    /// Epochs per second.
    pub rate_hz: f64,
    /// The receiver's own baud (what the port must be set to).
    pub baud: u32,
    pub faults: ReceiverFaults,
    pub seed: u64,
}

impl Default for SimReceiverConfig {
    fn default() -> Self {
        SimReceiverConfig {
            protocol: Protocol::Ubx,
            rate_hz: 5.0,
            baud: 115_200,
            faults: ReceiverFaults::default(),
            seed: 1,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SimReceiverStats {
    pub epochs: u64,
    pub rtcm_messages: u64,
    pub rtcm_bytes: u64,
    pub config_acks: u64,
    pub garbage_bytes: u64,
}

/// GPS time of week at t = 0 (ms) and the UTC it stands for: Thursday
/// 2026-12-17 12:00:00.
const TOW0_MS: u32 = 4 * 86_400_000 + 12 * 3_600_000;
const UTC0_S_OF_DAY: f64 = 12.0 * 3600.0;
const DATE: &str = "171226";

/// What a receiver sends for one epoch at `epoch_s` of simulated time: a
/// UBX NAV-PVT, or NMEA GGA/RMC/VTG/GST.
pub fn epoch_bytes(protocol: Protocol, fix: &GnssFix, epoch_s: f64) -> Vec<u8> {
    match protocol {
        Protocol::Ubx => {
            let itow = TOW0_MS.wrapping_add((epoch_s.max(0.0) * 1000.0).round() as u32);
            let s_of_day = (UTC0_S_OF_DAY + epoch_s.max(0.0)) as u64;
            let utc = ubx::UtcTime {
                year: 2026,
                month: 12,
                day: 17,
                hour: (s_of_day / 3600 % 24) as u8,
                min: (s_of_day / 60 % 60) as u8,
                sec: (s_of_day % 60) as u8,
            };
            ubx::encode_nav_pvt(fix, itow, utc)
        }
        Protocol::Nmea => nmea::encode_epoch(fix, UTC0_S_OF_DAY + epoch_s, DATE).into_bytes(),
    }
}

pub struct SimReceiver {
    cfg: SimReceiverConfig,
    model: Box<dyn ReceiverModel>,
    next_epoch_s: f64,
    last_rtcm_s: Option<f64>,
    rx: Parser<FixedBuffer<2048>>,
    rtcm: Rtcm3Scanner,
    rng: SmallRng,
    garbage_debt: f64,
    last_s: Option<f64>,
    out: Vec<u8>,
    stats: SimReceiverStats,
    last_fix: Option<GnssFix>,
}

impl SimReceiver {
    pub fn new(mut cfg: SimReceiverConfig, model: Box<dyn ReceiverModel>) -> Self {
        if !(cfg.rate_hz.is_finite() && cfg.rate_hz > 0.0) {
            cfg.rate_hz = 5.0;
        }
        SimReceiver {
            rng: SmallRng::seed_from_u64(cfg.seed),
            cfg,
            model,
            next_epoch_s: 0.0,
            last_rtcm_s: None,
            rx: Parser::with_fixed_buffer(),
            rtcm: Rtcm3Scanner::default(),
            garbage_debt: 0.0,
            last_s: None,
            out: Vec::new(),
            stats: SimReceiverStats::default(),
            last_fix: None,
        }
    }

    pub fn config(&self) -> &SimReceiverConfig {
        &self.cfg
    }

    pub fn set_faults(&mut self, f: ReceiverFaults) {
        self.cfg.faults = f;
    }

    pub fn stats(&self) -> SimReceiverStats {
        self.stats
    }

    /// The solution of the last epoch sent.
    pub fn last_fix(&self) -> Option<&GnssFix> {
        self.last_fix.as_ref()
    }

    /// Bytes from the autopilot: CFG-VALSET is acknowledged (in UBX), RTCM
    /// 3 frames are corrections.
    pub fn on_bytes(&mut self, now_s: f64, bytes: &[u8]) {
        let mut it = self.rx.consume_ubx(bytes);
        let mut acks = 0u64;
        while let Some(p) = it.next() {
            if p.is_ok() {
                acks += 1;
            }
        }
        for n in self.rtcm.on_bytes(bytes) {
            self.stats.rtcm_messages += 1;
            self.stats.rtcm_bytes += n as u64;
            self.last_rtcm_s = Some(now_s);
        }
        if self.cfg.protocol == Protocol::Ubx {
            for _ in 0..acks {
                self.stats.config_acks += 1;
                self.out
                    .extend(ubx::encode_ack(ubx::CLASS_CFG, ubx::ID_CFG_VALSET, true));
            }
        }
    }

    /// Advance to `now_s` with the truth at that time; returns what the
    /// receiver sends by then (empty between epochs).
    pub fn step(&mut self, now_s: f64, truth: &ReceiverTruth) -> Vec<u8> {
        let f = self.cfg.faults;
        let dt = self.last_s.map_or(0.0, |t| (now_s - t).max(0.0));
        self.last_s = Some(now_s);
        if f.garbage_bytes_per_s > 0.0 {
            self.garbage_debt += f.garbage_bytes_per_s * dt;
            let n = self.garbage_debt.floor();
            self.garbage_debt -= n;
            for _ in 0..n as u64 {
                let b: u8 = self.rng.gen();
                self.out.push(b);
                self.stats.garbage_bytes += 1;
            }
        }
        if now_s >= self.next_epoch_s {
            let period = 1.0 / self.cfg.rate_hz;
            // Epochs on the receiver's grid, as a real one keeps.
            self.next_epoch_s = ((now_s / period).floor() + 1.0) * period;
            let epoch_s = (now_s / period).floor() * period;
            let mut t = *truth;
            if f.glitch.active(now_s) {
                t.position = t.position.offset(f.glitch_m, 0.0);
            }
            let age = self.last_rtcm_s.map(|r| now_s - r);
            let mut fix = self.model.solution(now_s, &t, age);
            if f.no_fix || f.outage.active(now_s) {
                fix.fix_type = FixType::NoFix;
                fix.satellites = fix.satellites.min(3);
                fix.correction_age_s = None;
            }
            let bytes = epoch_bytes(self.cfg.protocol, &fix, epoch_s);
            self.out.extend(bytes);
            self.stats.epochs += 1;
            self.last_fix = Some(fix);
        }
        std::mem::take(&mut self.out)
    }

    /// When the next epoch is due (s), for a caller that sleeps.
    pub fn next_epoch_s(&self) -> f64 {
        self.next_epoch_s
    }
}

/// RTCM 3 framing as a receiver checks it: 0xD3, 6 zero bits, a 10-bit
/// length, the payload and a CRC-24Q; only frames with a good CRC count
/// (garbage from a wrong baud contains 0xD3 bytes too).
#[derive(Debug, Default)]
struct Rtcm3Scanner {
    buf: Vec<u8>,
}

fn crc24q(data: &[u8]) -> u32 {
    let mut crc = 0u32;
    for &b in data {
        crc ^= u32::from(b) << 16;
        for _ in 0..8 {
            crc <<= 1;
            if crc & 0x0100_0000 != 0 {
                crc ^= 0x0186_4CFB;
            }
        }
    }
    crc & 0x00FF_FFFF
}

impl Rtcm3Scanner {
    /// Feed bytes; returns the lengths of the good frames completed.
    fn on_bytes(&mut self, bytes: &[u8]) -> Vec<usize> {
        let mut found = Vec::new();
        self.buf.extend_from_slice(bytes);
        loop {
            let Some(start) = self.buf.iter().position(|&b| b == 0xD3) else {
                self.buf.clear();
                break;
            };
            self.buf.drain(..start);
            let (Some(&h1), Some(&h2)) = (self.buf.get(1), self.buf.get(2)) else {
                break;
            };
            if h1 & 0xFC != 0 {
                self.buf.drain(..1);
                continue;
            }
            let len = (usize::from(h1 & 0x03) << 8) | usize::from(h2);
            let Some(frame) = self.buf.get(..len + 6) else {
                break;
            };
            let (body, crc) = frame.split_at(len + 3);
            let got = crc.iter().fold(0u32, |a, &b| (a << 8) | u32::from(b));
            if crc24q(body) == got {
                found.push(len + 6);
                self.buf.drain(..len + 6);
            } else {
                self.buf.drain(..1);
            }
        }
        // A frame is at most 1029 bytes.
        if self.buf.len() > 2048 {
            self.buf.clear();
        }
        found
    }
}

/// An RTCM 3 frame around `payload` (for tests and the end-to-end test's
/// injector): header, payload, CRC-24Q.
pub fn rtcm3_frame(payload: &[u8]) -> Vec<u8> {
    let len = payload.len().min(1023);
    let mut f = vec![0xD3, (len >> 8) as u8 & 0x03, (len & 0xFF) as u8];
    f.extend_from_slice(&payload[..len]);
    let crc = crc24q(&f);
    f.extend_from_slice(&[(crc >> 16) as u8, (crc >> 8) as u8, crc as u8]);
    f
}

/// What a byte stream sent at `true_baud` looks like to a port set to
/// `port_baud`: the same bytes when they agree, otherwise as many random
/// bytes as the port would frame in that time, as on a real wire.
pub fn at_wrong_baud(bytes: &[u8], true_baud: u32, port_baud: u32, rng: &mut impl Rng) -> Vec<u8> {
    if true_baud == port_baud || bytes.is_empty() {
        return bytes.to_vec();
    }
    let n = (bytes.len() as u64 * u64::from(port_baud) / u64::from(true_baud.max(1))).max(1);
    (0..n.min(1 << 16)).map(|_| rng.gen()).collect()
}

/// The simulated world's receiver ([`super::SimGnss`]: noise, bias wander,
/// latency, outages, glitches) speaking UBX on an in-memory wire, so that
/// SITL and the headless scenarios read it through the same driver as the
/// rover reads a real one. CFG-VALSET is acknowledged; RTCM is consumed
/// (the world's fix type is set by `SIM_GPS_TYPE`).
pub struct WiredGnss {
    gnss: super::SimGnss,
    rx: Parser<FixedBuffer<2048>>,
    acks: Vec<u8>,
}

impl std::fmt::Debug for WiredGnss {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("WiredGnss")
            .field("config", self.gnss.config())
            .finish_non_exhaustive()
    }
}

impl WiredGnss {
    pub fn new(cfg: super::GnssConfig, origin: GeoPoint) -> Self {
        WiredGnss {
            gnss: super::SimGnss::new(cfg, origin),
            rx: Parser::with_fixed_buffer(),
            acks: Vec::new(),
        }
    }

    /// A receiver is fitted in this world (`SIM_GPS_TYPE` not 0).
    pub fn present(&self) -> bool {
        self.gnss.config().fix_type != FixType::NoGps && self.gnss.config().rate_hz > 0.0
    }

    /// Advance to `now_s` with the truth then; what reaches the autopilot
    /// by now, each with the time it arrived: acknowledgements, and a
    /// NAV-PVT whose epoch is one latency before its arrival.
    pub fn step(&mut self, now_s: f64, truth: &super::Truth) -> Vec<(f64, Vec<u8>)> {
        let mut out = Vec::new();
        if !self.acks.is_empty() {
            out.push((now_s, std::mem::take(&mut self.acks)));
        }
        if let Some((arrive_s, fix)) = self.gnss.update_timed(now_s, truth) {
            out.push((
                arrive_s.min(now_s),
                epoch_bytes(Protocol::Ubx, &fix, fix.time_s),
            ));
        }
        out
    }

    /// Bytes the autopilot wrote to the receiver.
    pub fn on_bytes(&mut self, bytes: &[u8]) {
        let mut it = self.rx.consume_ubx(bytes);
        let mut n = 0;
        while let Some(p) = it.next() {
            if p.is_ok() {
                n += 1;
            }
        }
        for _ in 0..n {
            self.acks
                .extend(ubx::encode_ack(ubx::CLASS_CFG, ubx::ID_CFG_VALSET, true));
        }
    }

    /// The error of the most recently measured fix (N, E) (m).
    pub fn last_error_ne_m(&self) -> Option<(f64, f64)> {
        self.gnss.last_error_ne_m()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gnss::driver::{DriverConfig, GnssDriver};
    use crate::gnss::rtcm;

    fn truth() -> ReceiverTruth {
        ReceiverTruth {
            position: GeoPoint::new(22.3190, 87.3091, 40.0),
            vel_ne_mps: (1.0, 0.5),
        }
    }

    fn run(
        protocol: Protocol,
        faults: ReceiverFaults,
        seconds: f64,
    ) -> (GnssDriver, SimReceiver, Vec<GnssFix>) {
        let mut rx = SimReceiver::new(
            SimReceiverConfig {
                protocol,
                faults,
                ..SimReceiverConfig::default()
            },
            Box::new(IdealReceiver::default()),
        );
        let mut d = GnssDriver::new(DriverConfig {
            baud: Some(115_200),
            ..DriverConfig::default()
        });
        d.on_port_opened(0.0);
        let mut fixes = Vec::new();
        let mut t = 0.0;
        while t < seconds {
            while let Some(b) = d.poll_transmit(t) {
                rx.on_bytes(t, &b);
            }
            let bytes = rx.step(t, &truth());
            d.on_bytes(t, &bytes);
            d.update(t);
            while let Some(f) = d.poll_fix() {
                fixes.push(f);
            }
            t += 0.01;
        }
        (d, rx, fixes)
    }

    #[test]
    fn the_driver_reads_the_simulated_receiver_in_both_protocols() {
        for p in [Protocol::Ubx, Protocol::Nmea] {
            let (d, rx, fixes) = run(p, ReceiverFaults::default(), 3.0);
            assert_eq!(d.detected().map(|x| x.0), Some(p));
            assert!(fixes.len() >= 13, "{p:?}: {} fixes", fixes.len());
            let f = fixes.last().unwrap();
            assert_eq!(f.fix_type, FixType::Fix3d);
            let (n, e) = truth().position.ne_to(&f.position);
            assert!(n.hypot(e) < 0.05, "{p:?}: {n} {e}");
            if p == Protocol::Ubx {
                assert!(rx.stats().config_acks >= 1);
                assert!(d.stats().config_acked >= 1);
            }
        }
    }

    #[test]
    fn corrections_through_the_driver_give_rtk() {
        let mut rx = SimReceiver::new(
            SimReceiverConfig::default(),
            Box::new(IdealReceiver::default()),
        );
        let mut d = GnssDriver::new(DriverConfig::default());
        d.on_port_opened(0.0);
        // An RTCM 3 frame (the size of a 1005 station message).
        let frame = rtcm3_frame(&[
            0x3E, 0xD0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0,
        ]);
        // Garbage with 0xD3 bytes and a frame with a bad CRC do not count.
        let mut bad = frame.clone();
        bad[5] ^= 1;
        let mut sc = Rtcm3Scanner::default();
        assert!(sc.on_bytes(&[0xD3, 0x00, 0x01, 0xD3, 0x55]).is_empty());
        assert!(sc.on_bytes(&bad).is_empty());
        assert_eq!(sc.on_bytes(&frame), vec![25]);
        // Known CRC-24Q: "123456789" → 0xCDE703.
        assert_eq!(crc24q(b"123456789"), 0xCD_E703);
        let mut r = rtcm::RtcmReassembler::new();
        let m = r.on_fragment(0, &frame).unwrap();
        let mut last = None;
        let mut t = 0.0;
        while t < 2.0 {
            if (t * 100.0) as u32 % 50 == 0 {
                d.queue_rtcm(&m);
            }
            while let Some(b) = d.poll_transmit(t) {
                rx.on_bytes(t, &b);
            }
            d.on_bytes(t, &rx.step(t, &truth()));
            d.update(t);
            while let Some(f) = d.poll_fix() {
                last = Some(f);
            }
            t += 0.01;
        }
        assert!(rx.stats().rtcm_messages >= 1);
        let f = last.unwrap();
        assert_eq!(f.fix_type, FixType::RtkFixed);
        assert!(f.correction_age_s.is_some());
    }

    #[test]
    fn faults() {
        let outage = ReceiverFaults {
            outage: FaultWindow {
                at_s: Some(1.0),
                for_s: Some(1.0),
            },
            ..ReceiverFaults::default()
        };
        let (_, _, fixes) = run(Protocol::Ubx, outage, 3.0);
        let during: Vec<_> = fixes
            .iter()
            // The driver stamps each fix one UBX delay before it arrived.
            .map(|f| (f.time_s + crate::gnss::driver::UBX_DELAY_S, f))
            .filter(|(t, _)| *t > 1.05 && *t < 1.95)
            .map(|(_, f)| f)
            .collect();
        assert!(!during.is_empty() && during.iter().all(|f| f.fix_type == FixType::NoFix));
        assert_eq!(fixes.last().unwrap().fix_type, FixType::Fix3d);

        let glitch = ReceiverFaults {
            glitch: FaultWindow {
                at_s: Some(1.0),
                for_s: Some(0.5),
            },
            glitch_m: 25.0,
            ..ReceiverFaults::default()
        };
        let (_, _, fixes) = run(Protocol::Nmea, glitch, 2.0);
        let jumped = fixes
            .iter()
            .filter(|f| {
                let (n, _) = truth().position.ne_to(&f.position);
                (n - 25.0).abs() < 0.1
            })
            .count();
        assert!(jumped >= 2, "{jumped}");

        let garbage = ReceiverFaults {
            garbage_bytes_per_s: 2000.0,
            ..ReceiverFaults::default()
        };
        let (d, rx, fixes) = run(Protocol::Ubx, garbage, 3.0);
        assert!(rx.stats().garbage_bytes > 5000);
        assert!(fixes.len() >= 10, "{}", fixes.len());
        assert!(d.detected().is_some());

        let (_, _, fixes) = run(
            Protocol::Ubx,
            ReceiverFaults {
                no_fix: true,
                ..Default::default()
            },
            2.0,
        );
        assert!(fixes.iter().all(|f| f.fix_type == FixType::NoFix));
    }

    #[test]
    fn wrong_baud_is_garbage_and_the_search_finds_the_right_one() {
        let mut rng = SmallRng::seed_from_u64(3);
        assert_eq!(at_wrong_baud(b"abc", 9600, 9600, &mut rng), b"abc");
        assert_eq!(at_wrong_baud(&[0; 100], 9600, 19_200, &mut rng).len(), 200);
        let mut rx = SimReceiver::new(
            SimReceiverConfig {
                baud: 57_600,
                ..SimReceiverConfig::default()
            },
            Box::new(IdealReceiver::default()),
        );
        let mut d = GnssDriver::new(DriverConfig::default());
        d.on_port_opened(0.0);
        let mut port_baud = d.baud();
        let mut t = 0.0;
        while t < 20.0 && d.detected().is_none() {
            while let Some(b) = d.poll_transmit(t) {
                rx.on_bytes(t, &at_wrong_baud(&b, port_baud, 57_600, &mut rng));
            }
            let bytes = rx.step(t, &truth());
            d.on_bytes(t, &at_wrong_baud(&bytes, 57_600, port_baud, &mut rng));
            d.update(t);
            if let Some(b) = d.poll_baud() {
                port_baud = b;
            }
            t += 0.01;
        }
        assert_eq!(d.detected(), Some((Protocol::Ubx, 57_600)));
    }
}
