//! The autopilot's end of a GNSS receiver's serial port, sans-IO like the
//! motor-board link (`board::link`): received bytes in with the time
//! ([`GnssDriver::on_bytes`]), the clock advanced with
//! [`GnssDriver::update`], bytes to write out ([`GnssDriver::poll_transmit`]:
//! configuration and RTCM corrections), the baud to switch the port to
//! ([`GnssDriver::poll_baud`]) and the decoded fixes
//! ([`GnssDriver::poll_fix`]).
//!
//! It finds the protocol and baud (or takes them from `GPS_TYPE` and the
//! port's baud), configures a u-blox receiver with CFG-VALSET until it
//! acknowledges, watches for stale fixes and a silent receiver (then
//! searches again: the receiver may have restarted at its default baud),
//! and keeps error counters. Nothing here blocks or allocates without
//! bound: the fix and transmit queues are capped.

use std::collections::VecDeque;

use super::detect::{DetectConfig, DetectEvent, Detector, Protocol, AUTO_BAUDS};
use super::nmea::{NmeaDecoder, NmeaStats};
use super::ubx::{self, UbxDecoder, UbxEvent, UbxStats};
use crate::interfaces::{FixType, GnssFix};

/// `GPS_TYPE`, with ArduPilot's numbers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GpsType {
    /// No receiver.
    None = 0,
    /// Detect UBX or NMEA and the baud.
    Auto = 1,
    /// u-blox (UBX).
    Ublox = 2,
    /// NMEA 0183.
    Nmea = 5,
    /// Fixes from MAVLink `GPS_INPUT`.
    Mav = 14,
}

impl GpsType {
    /// The type for a `GPS_TYPE` parameter value; `None` for numbers this
    /// autopilot does not support.
    pub fn from_param(v: f64) -> Option<Self> {
        match v.round() as i64 {
            0 => Some(GpsType::None),
            1 => Some(GpsType::Auto),
            2 => Some(GpsType::Ublox),
            5 => Some(GpsType::Nmea),
            14 => Some(GpsType::Mav),
            _ => None,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DriverConfig {
    pub gps_type: GpsType,
    /// The port's fixed baud; `None`: search [`AUTO_BAUDS`].
    pub baud: Option<u32>,
    /// Navigation rate asked of a u-blox receiver (Hz).
    pub rate_hz: f64,
    /// Configure a u-blox receiver (`GPS_AUTO_CONFIG`).
    pub auto_config: bool,
    /// A fix older than this is stale (s).
    pub stale_s: f64,
    /// No valid frame for this long: the receiver is lost and searched
    /// for again (s).
    pub lost_s: f64,
    /// Most bytes waiting for the port; older corrections are dropped
    /// beyond it (a correction that waited that long is useless anyway).
    pub tx_queue_bytes: usize,
    /// Measurement-to-arrival delay (s); `None`: the protocol's typical one.
    pub delay_s: Option<f64>,
}

/// Typical delay from a receiver's measurement epoch to its message on the
/// port (s), as ArduPilot assumes when `GPS_DELAY_MS` is 0.
pub const UBX_DELAY_S: f64 = 0.12;
pub const NMEA_DELAY_S: f64 = 0.2;

impl DriverConfig {
    /// The driver's configuration from `GPS_TYPE`, `GPS_AUTO_CONFIG`,
    /// `GPS_RATE_MS` and `GPS_DELAY_MS`, with the port's fixed baud (from
    /// the command line or the rover file). An unsupported `GPS_TYPE` is
    /// returned as the error (the vehicle refuses to arm on it).
    pub fn from_params(p: &crate::params::ParamStore, baud: Option<u32>) -> Result<Self, i64> {
        use crate::params::P;
        let gps_type =
            GpsType::from_param(p.get(P::GPS_TYPE)).ok_or(p.get(P::GPS_TYPE).round() as i64)?;
        let delay_ms = p.get(P::GPS_DELAY_MS);
        Ok(DriverConfig {
            gps_type,
            baud,
            rate_hz: 1000.0 / p.get(P::GPS_RATE_MS).max(1.0),
            auto_config: p.get(P::GPS_AUTO_CONFIG) != 0.0,
            delay_s: (delay_ms > 0.0).then_some(delay_ms / 1000.0),
            ..DriverConfig::default()
        })
    }
}

impl Default for DriverConfig {
    fn default() -> Self {
        DriverConfig {
            gps_type: GpsType::Auto,
            baud: None,
            rate_hz: 5.0,
            auto_config: true,
            stale_s: 1.0,
            lost_s: 2.0,
            tx_queue_bytes: 8192,
            delay_s: None,
        }
    }
}

/// Interval between CFG-VALSET retries until the receiver acknowledges (s).
const CONFIG_RETRY_S: f64 = 1.0;
const CONFIG_TRIES: u32 = 5;
/// Fixes kept for [`GnssDriver::poll_fix`] when nobody polls.
const MAX_QUEUED_FIXES: usize = 8;

/// Counters of the receiver link.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct DriverStats {
    pub ubx: UbxStats,
    pub nmea: NmeaStats,
    pub fixes: u64,
    /// Times the receiver was detected / lost (silent for `lost_s`).
    pub detections: u64,
    pub lost: u64,
    pub baud_switches: u64,
    pub config_sent: u64,
    pub config_acked: u64,
    pub config_refused: u64,
    pub rtcm_messages: u64,
    pub rtcm_bytes: u64,
    /// Corrections dropped: the queue was full or the port closed.
    pub rtcm_dropped: u64,
    pub port_closed: u64,
}

/// What the receiver link is doing, worst first.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum GnssHealth {
    /// `GPS_TYPE` 0.
    Disabled,
    /// The serial port is not open.
    NoPort,
    /// Searching for the receiver at this baud.
    Searching { baud: u32 },
    /// Receiver talking, no fix good enough to navigate.
    NoFix(FixType),
    /// The last fix is this old (s).
    Stale { age_s: f64 },
    /// A fresh fix of this type.
    Fix(FixType),
}

impl GnssHealth {
    /// A fresh 3D (or better) fix.
    pub fn is_healthy(&self) -> bool {
        matches!(self, GnssHealth::Fix(t) if t.has_position())
    }
}

/// The decoder of the protocol found; one per driver, so the size of the
/// larger variant costs nothing worth a box.
#[allow(clippy::large_enum_variant)]
enum Decoder {
    Ubx(UbxDecoder),
    Nmea(NmeaDecoder),
}

/// What keeps the receiver from giving a usable fix; its `Display` is what
/// the operator reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum GnssProblem {
    #[error("GNSS: serial port closed")]
    PortClosed,
    #[error("GNSS: no receiver found")]
    NoReceiver,
    #[error("GNSS: no 3D fix")]
    No3dFix,
    #[error("GNSS: fix lost")]
    FixLost,
}

pub struct GnssDriver {
    cfg: DriverConfig,
    detector: Option<Detector>,
    /// Protocol and baud in use, once detected.
    active: Option<(Protocol, u32)>,
    decoder: Option<Decoder>,
    port_open: bool,
    /// Last time a valid frame or sentence arrived.
    last_valid_s: Option<f64>,
    latest: Option<GnssFix>,
    fixes: VecDeque<GnssFix>,
    tx: VecDeque<(bool, Vec<u8>)>,
    tx_bytes: usize,
    pending_baud: Option<u32>,
    configured: bool,
    config_tries: u32,
    next_config_s: Option<f64>,
    /// Counters of decoders already replaced (after a loss).
    past_ubx: UbxStats,
    past_nmea: NmeaStats,
    stats: DriverStats,
    close_reason: Option<String>,
    /// The decoders' output, kept between reads so that a fix (5–10 Hz)
    /// costs no allocation.
    ubx_scratch: Vec<UbxEvent>,
    nmea_scratch: Vec<GnssFix>,
}

fn add_ubx(a: UbxStats, b: UbxStats) -> UbxStats {
    UbxStats {
        frames_ok: a.frames_ok + b.frames_ok,
        checksum_errors: a.checksum_errors + b.checksum_errors,
        malformed: a.malformed + b.malformed,
        oversized: a.oversized + b.oversized,
    }
}

fn add_nmea(a: NmeaStats, b: NmeaStats) -> NmeaStats {
    NmeaStats {
        sentences_ok: a.sentences_ok + b.sentences_ok,
        checksum_errors: a.checksum_errors + b.checksum_errors,
        garbage: a.garbage + b.garbage,
        parse_errors: a.parse_errors + b.parse_errors,
    }
}

impl GnssDriver {
    pub fn new(mut cfg: DriverConfig) -> Self {
        if !(cfg.stale_s.is_finite() && cfg.stale_s > 0.0) {
            cfg.stale_s = DriverConfig::default().stale_s;
        }
        if !(cfg.lost_s.is_finite() && cfg.lost_s > 0.0) {
            cfg.lost_s = DriverConfig::default().lost_s;
        }
        let detector = match cfg.gps_type {
            GpsType::None | GpsType::Mav => None,
            t => Some(Detector::new(DetectConfig {
                bauds: cfg.baud.map_or_else(|| AUTO_BAUDS.to_vec(), |b| vec![b]),
                ubx: t != GpsType::Nmea,
                nmea: t != GpsType::Ublox,
                ..DetectConfig::default()
            })),
        };
        GnssDriver {
            cfg,
            detector,
            active: None,
            decoder: None,
            port_open: false,
            last_valid_s: None,
            latest: None,
            fixes: VecDeque::new(),
            tx: VecDeque::new(),
            tx_bytes: 0,
            pending_baud: None,
            configured: false,
            config_tries: 0,
            next_config_s: None,
            past_ubx: UbxStats::default(),
            past_nmea: NmeaStats::default(),
            stats: DriverStats::default(),
            close_reason: None,
            ubx_scratch: Vec::new(),
            nmea_scratch: Vec::new(),
        }
    }

    pub fn config(&self) -> &DriverConfig {
        &self.cfg
    }

    /// New settings (a parameter changed). A new receiver type or baud
    /// starts the search again; a new rate is sent to a configured u-blox.
    pub fn set_config(&mut self, cfg: DriverConfig) {
        if cfg == self.cfg {
            return;
        }
        let restart = cfg.gps_type != self.cfg.gps_type || cfg.baud != self.cfg.baud;
        let reconfigure =
            cfg.rate_hz != self.cfg.rate_hz || (cfg.auto_config && !self.cfg.auto_config);
        if restart {
            let port_open = self.port_open;
            let stats = self.stats();
            let (latest, close_reason) = (self.latest, self.close_reason.take());
            *self = GnssDriver::new(cfg);
            self.stats = stats;
            self.past_ubx = stats.ubx;
            self.past_nmea = stats.nmea;
            self.stats.ubx = UbxStats::default();
            self.stats.nmea = NmeaStats::default();
            self.latest = latest;
            self.close_reason = close_reason;
            self.port_open = port_open;
            return;
        }
        self.cfg = cfg;
        if reconfigure
            && self.cfg.auto_config
            && self.active.is_some_and(|(p, _)| p == Protocol::Ubx)
        {
            self.configured = false;
            self.config_tries = 0;
            self.next_config_s = None;
            self.queue_config();
        }
    }

    /// The baud the port should be opened at now.
    pub fn baud(&self) -> u32 {
        self.active
            .map(|(_, b)| b)
            .or_else(|| self.detector.as_ref().map(Detector::baud))
            .or(self.cfg.baud)
            .unwrap_or(AUTO_BAUDS[0])
    }

    /// Protocol and baud of the receiver, once found.
    pub fn detected(&self) -> Option<(Protocol, u32)> {
        self.active
    }

    fn searching(&self) -> bool {
        self.detector.is_some() && self.active.is_none()
    }

    fn may_be_ublox(&self) -> bool {
        matches!(self.cfg.gps_type, GpsType::Auto | GpsType::Ublox)
            && self.active.is_none_or(|(p, _)| p == Protocol::Ubx)
    }

    /// The port is open (again): search for the receiver from the current
    /// baud.
    pub fn on_port_opened(&mut self, now_s: f64) {
        self.port_open = true;
        self.close_reason = None;
        self.forget_receiver();
        self.last_valid_s = Some(now_s);
        if self.cfg.auto_config && self.may_be_ublox() {
            // A u-blox receiver talking NMEA at this baud starts talking
            // UBX too, and is then found sooner.
            self.queue_config();
        }
    }

    /// The port failed or was closed: the receiver is gone until it reopens.
    pub fn on_port_closed(&mut self, _now_s: f64, why: &str) {
        if self.port_open {
            self.stats.port_closed += 1;
        }
        self.port_open = false;
        self.close_reason = Some(why.to_string());
        self.forget_receiver();
        let dropped = self.tx.iter().filter(|(rtcm, _)| *rtcm).count();
        self.stats.rtcm_dropped += dropped as u64;
        self.tx.clear();
        self.tx_bytes = 0;
    }

    fn forget_receiver(&mut self) {
        self.retire_decoder();
        self.active = None;
        self.configured = false;
        self.config_tries = 0;
        self.next_config_s = None;
        if let Some(d) = self.detector.as_mut() {
            d.restart();
        }
    }

    fn retire_decoder(&mut self) {
        match self.decoder.take() {
            Some(Decoder::Ubx(d)) => self.past_ubx = add_ubx(self.past_ubx, d.stats()),
            Some(Decoder::Nmea(d)) => self.past_nmea = add_nmea(self.past_nmea, d.stats()),
            None => {}
        }
    }

    /// Bytes read from the port at `now_s`.
    pub fn on_bytes(&mut self, now_s: f64, bytes: &[u8]) {
        if self.searching() {
            if let Some(d) = self.detector.as_mut() {
                d.on_bytes(now_s, bytes);
            }
            self.detector_events(now_s);
        }
        let mut ubx_events = std::mem::take(&mut self.ubx_scratch);
        let mut nmea_fixes = std::mem::take(&mut self.nmea_scratch);
        ubx_events.clear();
        nmea_fixes.clear();
        let valid = match self.decoder.as_mut() {
            Some(Decoder::Ubx(d)) => {
                let before = d.stats().frames_ok;
                d.on_bytes(bytes, &mut ubx_events);
                d.stats().frames_ok > before
            }
            Some(Decoder::Nmea(d)) => {
                let before = d.stats().sentences_ok;
                d.on_bytes(bytes, &mut nmea_fixes);
                d.stats().sentences_ok > before
            }
            None => false,
        };
        if valid {
            self.last_valid_s = Some(now_s);
        }
        for e in ubx_events.drain(..) {
            match e {
                UbxEvent::Fix { fix, .. } => self.push_serial_fix(now_s, fix),
                UbxEvent::Ack { class, id, ack } => {
                    if class == ubx::CLASS_CFG && id == ubx::ID_CFG_VALSET && !self.configured {
                        self.configured = true;
                        self.next_config_s = None;
                        if ack {
                            self.stats.config_acked += 1;
                        } else {
                            // Refused (an older receiver without
                            // CFG-VALSET): it is used as configured.
                            self.stats.config_refused += 1;
                        }
                    }
                }
            }
        }
        for f in nmea_fixes.drain(..) {
            self.push_serial_fix(now_s, f);
        }
        self.ubx_scratch = ubx_events;
        self.nmea_scratch = nmea_fixes;
    }

    /// The delay compensated for the receiver found (s).
    pub fn delay_s(&self) -> f64 {
        self.cfg.delay_s.unwrap_or(match self.active {
            Some((Protocol::Nmea, _)) => NMEA_DELAY_S,
            _ => UBX_DELAY_S,
        })
    }

    /// A fix read at `now_s`; it was measured one receiver delay earlier,
    /// and the estimator fuses it at that epoch.
    fn push_serial_fix(&mut self, now_s: f64, fix: GnssFix) {
        let delay = self.delay_s();
        self.push_fix(now_s - delay, fix);
    }

    fn push_fix(&mut self, epoch_s: f64, mut fix: GnssFix) {
        fix.time_s = epoch_s;
        self.stats.fixes += 1;
        self.latest = Some(fix);
        if self.fixes.len() >= MAX_QUEUED_FIXES {
            self.fixes.pop_front();
        }
        self.fixes.push_back(fix);
    }

    /// A fix from MAVLink `GPS_INPUT` (see `gcs::gps_input`), used when
    /// `GPS_TYPE` is 14.
    pub fn on_gps_input(&mut self, fix: GnssFix) {
        if self.cfg.gps_type == GpsType::Mav {
            let t = fix.time_s;
            self.push_fix(t, fix);
            self.last_valid_s = Some(t);
        }
    }

    fn detector_events(&mut self, now_s: f64) {
        while let Some(e) = self.detector.as_mut().and_then(Detector::poll_event) {
            match e {
                DetectEvent::TryBaud(b) => {
                    self.stats.baud_switches += 1;
                    self.pending_baud = Some(b);
                    if self.cfg.auto_config && self.may_be_ublox() {
                        self.queue_config();
                    }
                }
                DetectEvent::Detected { protocol, baud } => {
                    self.stats.detections += 1;
                    self.active = Some((protocol, baud));
                    self.last_valid_s = Some(now_s);
                    self.decoder = Some(match protocol {
                        Protocol::Ubx => Decoder::Ubx(UbxDecoder::new()),
                        Protocol::Nmea => Decoder::Nmea(NmeaDecoder::new()),
                    });
                    if protocol == Protocol::Ubx && self.cfg.auto_config {
                        self.queue_config();
                        self.config_tries = 1;
                        self.next_config_s = Some(now_s + CONFIG_RETRY_S);
                    }
                }
            }
        }
    }

    fn queue_config(&mut self) {
        self.stats.config_sent += 1;
        self.push_tx(false, ubx::config_valset(self.cfg.rate_hz));
    }

    fn push_tx(&mut self, rtcm: bool, bytes: Vec<u8>) {
        if bytes.len() > self.cfg.tx_queue_bytes {
            if rtcm {
                self.stats.rtcm_dropped += 1;
            }
            return;
        }
        while self.tx_bytes + bytes.len() > self.cfg.tx_queue_bytes {
            match self.tx.pop_front() {
                Some((was_rtcm, b)) => {
                    self.tx_bytes -= b.len();
                    if was_rtcm {
                        self.stats.rtcm_dropped += 1;
                    }
                }
                None => break,
            }
        }
        self.tx_bytes += bytes.len();
        self.tx.push_back((rtcm, bytes));
    }

    /// A complete RTCM message for the receiver (from `GPS_RTCM_DATA`).
    /// Dropped while the port is closed, as on a pulled cable.
    pub fn queue_rtcm(&mut self, msg: &[u8]) {
        if !self.port_open || self.detector.is_none() {
            self.stats.rtcm_dropped += 1;
            return;
        }
        self.stats.rtcm_messages += 1;
        self.stats.rtcm_bytes += msg.len() as u64;
        self.push_tx(true, msg.to_vec());
    }

    /// Advance the clock: baud search, configuration retries, loss of a
    /// silent receiver.
    pub fn update(&mut self, now_s: f64) {
        if !self.port_open {
            return;
        }
        if self.searching() {
            if let Some(d) = self.detector.as_mut() {
                d.update(now_s);
            }
            self.detector_events(now_s);
            return;
        }
        if self.active.is_some()
            && self
                .last_valid_s
                .is_some_and(|t| now_s - t > self.cfg.lost_s)
        {
            self.stats.lost += 1;
            self.forget_receiver();
            self.last_valid_s = Some(now_s);
            return;
        }
        if let Some(t) = self.next_config_s {
            if now_s >= t && !self.configured {
                if self.config_tries < CONFIG_TRIES {
                    self.config_tries += 1;
                    self.queue_config();
                    self.next_config_s = Some(now_s + CONFIG_RETRY_S);
                } else {
                    self.next_config_s = None;
                }
            }
        }
    }

    /// Next bytes to write to the port.
    pub fn poll_transmit(&mut self, _now_s: f64) -> Option<Vec<u8>> {
        let (_, b) = self.tx.pop_front()?;
        self.tx_bytes -= b.len();
        Some(b)
    }

    /// A baud the port should switch to (the search moved on).
    pub fn poll_baud(&mut self) -> Option<u32> {
        self.pending_baud.take()
    }

    /// Next decoded fix, oldest first.
    pub fn poll_fix(&mut self) -> Option<GnssFix> {
        self.fixes.pop_front()
    }

    /// The latest fix, however old.
    pub fn latest_fix(&self) -> Option<&GnssFix> {
        self.latest.as_ref()
    }

    pub fn stats(&self) -> DriverStats {
        let mut s = self.stats;
        s.ubx = self.past_ubx;
        s.nmea = self.past_nmea;
        match &self.decoder {
            Some(Decoder::Ubx(d)) => s.ubx = add_ubx(s.ubx, d.stats()),
            Some(Decoder::Nmea(d)) => s.nmea = add_nmea(s.nmea, d.stats()),
            None => {}
        }
        s
    }

    pub fn health(&self, now_s: f64) -> GnssHealth {
        if self.cfg.gps_type == GpsType::None {
            return GnssHealth::Disabled;
        }
        if self.cfg.gps_type != GpsType::Mav {
            if !self.port_open {
                return GnssHealth::NoPort;
            }
            if self.active.is_none() {
                return GnssHealth::Searching { baud: self.baud() };
            }
        }
        match self.latest {
            None => GnssHealth::NoFix(FixType::NoFix),
            Some(f) if now_s - f.time_s > self.cfg.stale_s => GnssHealth::Stale {
                age_s: now_s - f.time_s,
            },
            Some(f) if !f.fix_type.has_position() => GnssHealth::NoFix(f.fix_type),
            Some(f) => GnssHealth::Fix(f.fix_type),
        }
    }

    /// What is wrong, in a few words for the operator; `None` with a
    /// fresh 3D fix (or when disabled).
    pub fn problem(&self, now_s: f64) -> Option<GnssProblem> {
        match self.health(now_s) {
            GnssHealth::Disabled => None,
            GnssHealth::Fix(t) if t.has_position() => None,
            GnssHealth::NoPort => Some(GnssProblem::PortClosed),
            GnssHealth::Searching { .. } => Some(GnssProblem::NoReceiver),
            GnssHealth::NoFix(_) | GnssHealth::Fix(_) => Some(GnssProblem::No3dFix),
            GnssHealth::Stale { .. } => Some(GnssProblem::FixLost),
        }
    }

    /// The operating system's reason the port last closed, for the log.
    pub fn close_reason(&self) -> Option<&str> {
        self.close_reason.as_deref()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gnss::nmea::encode_epoch;
    use crate::gnss::ubx::{encode_ack, encode_nav_pvt, UtcTime};
    use crate::navigation::geo::GeoPoint;

    fn fix(fix_type: FixType) -> GnssFix {
        GnssFix {
            fix_type,
            position: GeoPoint::new(47.0, 8.0, 400.0),
            satellites: 12,
            h_acc_m: Some(0.5),
            ..GnssFix::default()
        }
    }

    fn pvt(t: FixType) -> Vec<u8> {
        encode_nav_pvt(&fix(t), 0, UtcTime::default())
    }

    fn drain_tx(d: &mut GnssDriver) -> Vec<Vec<u8>> {
        std::iter::from_fn(|| d.poll_transmit(0.0)).collect()
    }

    /// The decoders' output buffer is kept from read to read: after the
    /// first fixes, a fix costs no allocation for it.
    #[test]
    fn decoded_events_reuse_one_buffer() {
        let mut d = GnssDriver::new(DriverConfig::default());
        d.on_port_opened(0.0);
        d.on_bytes(0.1, &pvt(FixType::Fix3d));
        d.on_bytes(0.2, &pvt(FixType::Fix3d));
        let (ptr, cap) = (d.ubx_scratch.as_ptr(), d.ubx_scratch.capacity());
        assert!(cap > 0);
        for k in 3..50 {
            d.on_bytes(0.1 * k as f64, &pvt(FixType::Fix3d));
            while d.poll_fix().is_some() {}
        }
        assert_eq!(
            (d.ubx_scratch.as_ptr(), d.ubx_scratch.capacity()),
            (ptr, cap)
        );
        assert!(d.ubx_scratch.is_empty());
    }

    #[test]
    fn detects_configures_and_delivers_ubx_fixes() {
        let mut d = GnssDriver::new(DriverConfig::default());
        assert_eq!(d.health(0.0), GnssHealth::NoPort);
        d.on_port_opened(0.0);
        assert_eq!(d.health(0.0), GnssHealth::Searching { baud: 9600 });
        let first = drain_tx(&mut d);
        assert_eq!(first.len(), 1, "CFG-VALSET at the first baud");
        d.on_bytes(0.1, &pvt(FixType::Fix3d));
        assert_eq!(d.detected(), Some((Protocol::Ubx, 9600)));
        d.on_bytes(0.2, &pvt(FixType::RtkFixed));
        let f = std::iter::from_fn(|| d.poll_fix()).last().unwrap();
        // Stamped at its epoch: the arrival less the UBX delay.
        assert_eq!(f.fix_type, FixType::RtkFixed);
        assert!(
            (f.time_s - (0.2 - UBX_DELAY_S)).abs() < 1e-12,
            "{}",
            f.time_s
        );
        assert_eq!(d.health(0.3), GnssHealth::Fix(FixType::RtkFixed));
        assert!(d.health(0.3).is_healthy());
        assert_eq!(d.problem(0.3), None);
        // Config goes out after detection and is retried until acknowledged.
        assert_eq!(drain_tx(&mut d).len(), 1);
        d.update(1.2);
        assert_eq!(drain_tx(&mut d).len(), 1, "retry");
        d.on_bytes(1.25, &encode_ack(ubx::CLASS_CFG, ubx::ID_CFG_VALSET, true));
        d.update(5.0);
        assert!(drain_tx(&mut d).is_empty(), "no retries after the ACK");
        assert_eq!(d.stats().config_acked, 1);
    }

    #[test]
    fn stale_fix_then_lost_receiver_then_found_again() {
        let mut d = GnssDriver::new(DriverConfig::default());
        d.on_port_opened(0.0);
        d.on_bytes(0.1, &pvt(FixType::Fix3d));
        d.on_bytes(0.2, &pvt(FixType::Fix3d));
        d.update(0.5);
        assert!(d.health(0.5).is_healthy());
        // Receiver goes silent.
        d.update(1.5);
        assert!(matches!(d.health(1.5), GnssHealth::Stale { .. }));
        assert_eq!(d.problem(1.5), Some(GnssProblem::FixLost));
        assert_eq!(GnssProblem::FixLost.to_string(), "GNSS: fix lost");
        d.update(2.5);
        assert_eq!(d.stats().lost, 1);
        assert!(matches!(d.health(2.5), GnssHealth::Searching { .. }));
        // It comes back at the same baud.
        d.on_bytes(3.0, &pvt(FixType::Fix3d));
        d.on_bytes(3.2, &pvt(FixType::Fix3d));
        assert!(d.health(3.3).is_healthy());
        assert_eq!(d.stats().detections, 2);
    }

    #[test]
    fn port_closed_is_reported_and_drops_corrections() {
        let mut d = GnssDriver::new(DriverConfig::default());
        d.on_port_opened(0.0);
        d.on_bytes(0.1, &pvt(FixType::Fix3d));
        drain_tx(&mut d);
        d.queue_rtcm(&[0xD3, 0x00, 0x01, 0xAA]);
        d.on_port_closed(0.2, "No such file or directory");
        assert_eq!(d.health(0.3), GnssHealth::NoPort);
        assert_eq!(d.problem(0.3), Some(GnssProblem::PortClosed));
        assert_eq!(
            GnssProblem::PortClosed.to_string(),
            "GNSS: serial port closed"
        );
        assert_eq!(d.close_reason(), Some("No such file or directory"));
        assert!(drain_tx(&mut d).is_empty());
        d.queue_rtcm(&[0xD3]);
        assert_eq!(d.stats().rtcm_dropped, 2);
        d.on_port_opened(1.0);
        d.on_bytes(1.1, &pvt(FixType::Fix3d));
        d.on_bytes(1.2, &pvt(FixType::Fix3d));
        assert!(d.health(1.3).is_healthy());
    }

    #[test]
    fn rtcm_goes_out_in_order_and_the_queue_is_bounded() {
        let mut d = GnssDriver::new(DriverConfig {
            tx_queue_bytes: 1000,
            auto_config: false,
            ..DriverConfig::default()
        });
        d.on_port_opened(0.0);
        d.on_bytes(0.1, &pvt(FixType::Fix3d));
        for i in 0..10u8 {
            d.queue_rtcm(&[i; 300]);
        }
        let out = drain_tx(&mut d);
        assert_eq!(out.len(), 3);
        assert_eq!(out[0][0], 7);
        assert_eq!(out[2][0], 9);
        assert_eq!(d.stats().rtcm_dropped, 7);
        assert_eq!(d.stats().rtcm_messages, 10);
    }

    #[test]
    fn nmea_receiver_at_a_fixed_baud() {
        let mut d = GnssDriver::new(DriverConfig {
            gps_type: GpsType::Nmea,
            baud: Some(38_400),
            ..DriverConfig::default()
        });
        d.on_port_opened(0.0);
        assert!(drain_tx(&mut d).is_empty(), "no UBX config for GPS_TYPE 5");
        assert_eq!(d.baud(), 38_400);
        let epoch = encode_epoch(&fix(FixType::Dgps), 10.0, "171226");
        d.on_bytes(0.1, epoch.as_bytes());
        d.on_bytes(0.3, epoch.as_bytes());
        assert_eq!(d.detected(), Some((Protocol::Nmea, 38_400)));
        let f = d.poll_fix().unwrap();
        assert_eq!(f.fix_type, FixType::Dgps);
        d.update(10.0);
        assert_eq!(d.poll_baud(), None, "a fixed baud is never switched");
    }

    #[test]
    fn asks_for_the_next_baud_while_searching() {
        let mut d = GnssDriver::new(DriverConfig::default());
        d.on_port_opened(0.0);
        d.update(0.5);
        assert_eq!(d.poll_baud(), None);
        d.update(1.8);
        assert_eq!(d.poll_baud(), Some(115_200));
        assert_eq!(d.baud(), 115_200);
        d.on_bytes(1.9, &[0x55; 64]);
        d.update(3.1);
        assert_eq!(d.poll_baud(), Some(4800));
    }

    #[test]
    fn no_fix_is_reported() {
        let mut d = GnssDriver::new(DriverConfig::default());
        d.on_port_opened(0.0);
        d.on_bytes(0.1, &pvt(FixType::NoFix));
        d.on_bytes(0.2, &pvt(FixType::NoFix));
        assert_eq!(d.health(0.3), GnssHealth::NoFix(FixType::NoFix));
        assert_eq!(d.problem(0.3), Some(GnssProblem::No3dFix));
        assert_eq!(GnssProblem::No3dFix.to_string(), "GNSS: no 3D fix");
        assert_eq!(
            GnssProblem::NoReceiver.to_string(),
            "GNSS: no receiver found"
        );
    }

    #[test]
    fn gps_input_type() {
        let mut d = GnssDriver::new(DriverConfig {
            gps_type: GpsType::Mav,
            ..DriverConfig::default()
        });
        d.on_gps_input(GnssFix {
            time_s: 4.0,
            ..fix(FixType::Fix3d)
        });
        assert!(d.health(4.5).is_healthy());
        assert!(matches!(d.health(6.0), GnssHealth::Stale { .. }));
        assert_eq!(GpsType::from_param(14.0), Some(GpsType::Mav));
        assert_eq!(GpsType::from_param(3.0), None);
    }
}
