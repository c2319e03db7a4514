//! The autopilot side of the motor-board link as a sans-IO state machine.
//!
//! No clock, no port, no thread: the caller feeds received bytes with the
//! time ([`BoardLink::on_bytes`]), tells it the drive command of every loop
//! tick ([`BoardLink::set_drive`]), and pulls the bytes to write
//! ([`BoardLink::poll_transmit`]). It runs the handshake (Hello every
//! 200 ms until HelloAck), keeps the board's watchdog fed, runs the arming
//! sequence (ClearFaults → Arm), turns Telemetry into the autopilot's
//! [`SensorSample`], watches for stale telemetry and board restarts, and
//! counts link errors and command latency. `docs/motor-board-protocol.md`
//! (sections 9, 10 and 15) describes the behaviour.

use std::collections::VecDeque;
use std::fmt;

use super::decoder::{DecoderStats, FromBoardDecoder};
use super::protocol::{
    Capabilities, Drive, FaultFlags, FirmwareVersion, FrameEncoder, FromBoard, Hello, HelloAck,
    NackReason, Telemetry, ToBoard, DEFAULT_CMD_TIMEOUT_MS, DEFAULT_TELEMETRY_RATE_HZ,
    HELLO_RETRY_MS, MAX_CMD_TIMEOUT_MS, MIN_CMD_TIMEOUT_MS, PROTOCOL_VERSION,
};
use crate::interfaces::SensorSample;

/// Timing of the link; [`LinkConfig::default`] follows the protocol document.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinkConfig {
    /// Command timeout asked for in Hello (ms).
    pub cmd_timeout_ms: u16,
    /// Telemetry rate asked for in Hello (Hz).
    pub telemetry_rate_hz: u16,
    /// Interval between Hello retries while no HelloAck arrives (s).
    pub hello_retry_s: f64,
    /// Interval between Hello retries after a version mismatch (s).
    pub mismatch_retry_s: f64,
    /// Without any valid frame for this long, return to the handshake (s).
    pub rehandshake_s: f64,
    /// Longest gap between Drive frames when `set_drive` is not called (s);
    /// `None`: a quarter of the command timeout in force.
    pub drive_interval_s: Option<f64>,
    /// Interval between Arm and ClearFaults retries (s).
    pub arm_retry_s: f64,
    /// Telemetry older than this is stale; `None`: the documented
    /// `max(3 / rate, 100 ms)` for the rate in force.
    pub stale_s: Option<f64>,
    /// Interval between Pings while connected, for the round-trip time (s);
    /// `None`: no Pings.
    pub ping_interval_s: Option<f64>,
}

impl Default for LinkConfig {
    fn default() -> Self {
        LinkConfig {
            cmd_timeout_ms: DEFAULT_CMD_TIMEOUT_MS,
            telemetry_rate_hz: DEFAULT_TELEMETRY_RATE_HZ,
            hello_retry_s: f64::from(HELLO_RETRY_MS) / 1000.0,
            mismatch_retry_s: 1.0,
            rehandshake_s: 1.0,
            drive_interval_s: None,
            arm_retry_s: 0.1,
            stale_s: None,
            ping_interval_s: Some(1.0),
        }
    }
}

impl LinkConfig {
    /// Settings for a control loop of period `period_s` that sends one
    /// Drive per tick, the same on the rover and in SITL: two Telemetry
    /// per period (within 10 … 100 Hz), so that a fresh sample is there at
    /// every tick and one lost frame never makes a tick go without, and a
    /// command timeout of five periods (at least the protocol's default
    /// 200 ms), so that one or two lost Drives do not trip the board's
    /// watchdog. Telemetry is stale after three loop periods (at least the
    /// documented `max(3 / rate, 100 ms)`), so that a loop delayed by a busy
    /// machine for two periods does not lose the board.
    pub fn for_loop_period(period_s: f64) -> Self {
        let period_s = if period_s.is_finite() && period_s > 0.0 {
            period_s
        } else {
            0.05
        };
        let timeout_ms = (5.0 * period_s * 1000.0).clamp(
            f64::from(DEFAULT_CMD_TIMEOUT_MS),
            f64::from(MAX_CMD_TIMEOUT_MS),
        );
        let rate = (2.0 / period_s).round().clamp(10.0, 100.0);
        let stale_s = (3.0 * period_s).max(3.0 / rate).max(0.1);
        LinkConfig {
            cmd_timeout_ms: timeout_ms.round() as u16,
            telemetry_rate_hz: rate as u16,
            stale_s: Some(stale_s),
            ..LinkConfig::default()
        }
    }
}

/// What the board said about itself in HelloAck.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoardInfo {
    pub board_id: u32,
    pub firmware: FirmwareVersion,
    /// Encoder counts per rear-wheel revolution.
    pub encoder_cpr: u16,
    pub capabilities: Capabilities,
    /// Command timeout in force (ms).
    pub cmd_timeout_ms: u16,
    /// Telemetry rate in force (Hz).
    pub telemetry_rate_hz: u16,
    /// Steering angle at steer_cmd = ±1 (rad).
    pub steer_limit_rad: f32,
}

impl BoardInfo {
    fn from_ack(a: &HelloAck) -> Self {
        BoardInfo {
            board_id: a.board_id,
            firmware: a.firmware,
            encoder_cpr: a.encoder_cpr,
            capabilities: a.capabilities,
            cmd_timeout_ms: a.cmd_timeout_ms,
            telemetry_rate_hz: a.telemetry_rate_hz,
            steer_limit_rad: a.steer_limit_rad,
        }
    }

    /// Whether the board measures the drive speed or the yaw rate, which
    /// come in the Telemetry extension the Drive then asks for.
    pub fn has_sensor_extension(&self) -> bool {
        self.capabilities.contains(Capabilities::HAS_DRIVE_SPEED)
            || self.capabilities.contains(Capabilities::HAS_YAW_GYRO)
    }

    /// Whether the board drives negative duty (`CAN_REVERSE`), i.e. can brake.
    pub fn can_reverse(&self) -> bool {
        self.capabilities.contains(Capabilities::CAN_REVERSE)
    }

    /// Telemetry older than this is stale: `max(3 / rate, 100 ms)`.
    pub fn stale_after_s(&self) -> f64 {
        let rate = f64::from(self.telemetry_rate_hz.max(1));
        (3.0 / rate).max(0.1)
    }
}

impl fmt::Display for BoardInfo {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "id {:#010x}, fw {}.{}.{}",
            self.board_id, self.firmware.major, self.firmware.minor, self.firmware.patch
        )
    }
}

/// Why a connected board was given up.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum LostReason {
    /// No valid Telemetry within the stale timeout.
    TelemetryStale,
    /// Telemetry reported WATCHDOG_TRIPPED after it had been clear: the
    /// board stopped hearing our Drive frames.
    WatchdogTripped,
    /// The board restarted (Nack NotConfigured, or its clock went backwards).
    BoardRestarted,
    /// The serial port went away (reported by the I/O layer).
    PortClosed(String),
}

impl fmt::Display for LostReason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            LostReason::TelemetryStale => f.write_str("telemetry stale"),
            LostReason::WatchdogTripped => f.write_str("board command watchdog tripped"),
            LostReason::BoardRestarted => f.write_str("board restarted"),
            // The operating system's reason goes to the log, not to the
            // operator's short status line.
            LostReason::PortClosed(_) => f.write_str("serial port closed"),
        }
    }
}

/// Why the board cannot be used; its `Display` is what the operator reads.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum LinkProblem {
    /// No answer to Hello yet.
    NotConnected,
    /// Handshake done, no telemetry yet.
    AwaitingTelemetry,
    /// The board's telemetry reports faults.
    Faults(FaultFlags),
    Lost(LostReason),
    /// The board speaks another protocol version.
    Incompatible {
        board_version: u8,
        board_id: u32,
        firmware: FirmwareVersion,
    },
}

impl fmt::Display for LinkProblem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            LinkProblem::NotConnected => write!(f, "{}", LinkState::Connecting),
            LinkProblem::AwaitingTelemetry => f.write_str("connected, waiting for telemetry"),
            LinkProblem::Faults(faults) => {
                f.write_str("faults ")?;
                for (i, name) in faults.names().enumerate() {
                    if i > 0 {
                        f.write_str("|")?;
                    }
                    f.write_str(name)?;
                }
                Ok(())
            }
            LinkProblem::Lost(reason) => write!(f, "lost: {reason}"),
            LinkProblem::Incompatible {
                board_version,
                board_id,
                firmware,
            } => write!(
                f,
                "{}",
                LinkState::Incompatible {
                    board_version: *board_version,
                    board_id: *board_id,
                    firmware: *firmware,
                }
            ),
        }
    }
}

/// State of the link.
#[derive(Debug, Clone, PartialEq)]
pub enum LinkState {
    /// Sending Hello, waiting for HelloAck.
    Connecting,
    /// Handshake done; healthy once fresh telemetry without faults arrives.
    Connected(BoardInfo),
    /// Was connected, is not any more; returns to the handshake when a
    /// frame arrives again or after [`LinkConfig::rehandshake_s`].
    Lost { reason: LostReason, since_s: f64 },
    /// The board speaks another protocol version: fatal, nothing but a
    /// Hello once per [`LinkConfig::mismatch_retry_s`] is sent.
    Incompatible {
        board_version: u8,
        board_id: u32,
        firmware: FirmwareVersion,
    },
}

impl fmt::Display for LinkState {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            LinkState::Connecting => f.write_str("not connected (no answer to Hello)"),
            LinkState::Connected(info) => write!(f, "connected, {info}"),
            LinkState::Lost { reason, .. } => write!(f, "lost: {reason}"),
            LinkState::Incompatible {
                board_version,
                board_id,
                firmware,
            } => write!(
                f,
                "protocol version mismatch: board {board_id:#010x} (fw {}.{}.{}) speaks version {board_version}, this autopilot speaks {PROTOCOL_VERSION}",
                firmware.major, firmware.minor, firmware.patch
            ),
        }
    }
}

/// Link counters and latency figures.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LinkStats {
    /// The decoder's counters (CRC errors, framing errors, sequence gaps …).
    pub decoder: DecoderStats,
    /// Telemetry frames accepted.
    pub telemetry: u64,
    /// Telemetry frames that repeated the previous one's sequence number or
    /// board clock: no news, so they do not count as fresh.
    pub repeated_telemetry: u64,
    /// Nacks received.
    pub nacks: u64,
    /// Completed handshakes.
    pub handshakes: u64,
    /// Times a connected board was lost.
    pub losses: u64,
    /// Frames sent.
    pub frames_sent: u64,
    /// Median and largest command age over the recent window (s): time from
    /// sending a frame to the Telemetry that first echoes its `seq` in
    /// `last_cmd_seq` (a round trip plus up to one telemetry period).
    pub latency_p50_s: Option<f64>,
    pub latency_max_s: Option<f64>,
    /// Median and largest Ping → Pong round trip over the recent window (s).
    pub rtt_p50_s: Option<f64>,
    pub rtt_max_s: Option<f64>,
    /// Age of the latest Telemetry (s).
    pub telemetry_age_s: Option<f64>,
    /// Share of the board's frames that did not arrive intact (lost on the
    /// line or rejected by the CRC, from the sequence gaps) over the last
    /// few seconds (0 … 1).
    pub drop_rate: f64,
}

impl LinkStats {
    /// Receive errors of every kind: CRC, framing, version, type, malformed.
    pub fn receive_errors(&self) -> u64 {
        let d = &self.decoder;
        d.crc_errors + d.framing_errors + d.version_errors + d.unknown_type + d.malformed
    }
}

/// Command latency samples kept for the p50/max figures.
const LATENCY_WINDOW: usize = 128;
/// Drop-rate window: this many one-second buckets.
const DROP_BUCKETS: usize = 5;

#[derive(Debug, Clone, Copy, Default)]
struct DropBucket {
    start_s: f64,
    good: u64,
    bad: u64,
}

/// The autopilot's end of the motor-board link.
#[derive(Debug, Clone)]
pub struct BoardLink {
    cfg: LinkConfig,
    state: LinkState,
    decoder: FromBoardDecoder,
    encoder: FrameEncoder,
    /// Send time of recent frames, by `seq & 0xFF`.
    sent: [Option<(u16, f64)>; 256],
    last_hello_s: Option<f64>,
    /// Last valid frame of any type.
    last_frame_s: Option<f64>,
    /// Last Telemetry (or the handshake, which starts the stale timer).
    last_telem_s: Option<f64>,
    telem: Option<Telemetry>,
    /// Frame sequence number of `telem`.
    telem_seq: Option<u16>,
    /// A Telemetry without WATCHDOG_TRIPPED has been seen this session.
    watchdog_clear_seen: bool,
    fresh: Option<SensorSample>,
    enc_prev: Option<(i32, i32)>,
    enc_out: (i32, i32),
    drive: Drive,
    drive_dirty: bool,
    last_drive_s: Option<f64>,
    last_arm_s: Option<f64>,
    last_clear_s: Option<f64>,
    last_echo_seq: Option<u16>,
    last_ping_s: Option<f64>,
    latency: VecDeque<f64>,
    rtt: VecDeque<f64>,
    buckets: VecDeque<DropBucket>,
    bucket_base: (u64, u64),
    stats: LinkStats,
    /// The latest loss of a connected board not yet taken by the vehicle:
    /// a loss the driver recovers from within one tick (a Nack
    /// NotConfigured answered by a fresh handshake) must still be seen.
    unreported_loss: Option<LostReason>,
}

impl Default for BoardLink {
    fn default() -> Self {
        Self::new(LinkConfig::default())
    }
}

impl BoardLink {
    pub fn new(cfg: LinkConfig) -> Self {
        BoardLink {
            cfg,
            state: LinkState::Connecting,
            decoder: FromBoardDecoder::new(),
            encoder: FrameEncoder::new(),
            sent: [None; 256],
            last_hello_s: None,
            last_frame_s: None,
            last_telem_s: None,
            telem: None,
            telem_seq: None,
            watchdog_clear_seen: false,
            fresh: None,
            enc_prev: None,
            enc_out: (0, 0),
            drive: Drive {
                duty: 0.0,
                steer_cmd: 0.0,
                armed: false,
                ext_telemetry: false,
            },
            drive_dirty: false,
            last_drive_s: None,
            last_arm_s: None,
            last_clear_s: None,
            last_echo_seq: None,
            last_ping_s: None,
            latency: VecDeque::with_capacity(LATENCY_WINDOW),
            rtt: VecDeque::with_capacity(LATENCY_WINDOW),
            buckets: VecDeque::with_capacity(DROP_BUCKETS + 1),
            bucket_base: (0, 0),
            stats: LinkStats::default(),
            unreported_loss: None,
        }
    }

    pub fn config(&self) -> &LinkConfig {
        &self.cfg
    }

    pub fn state(&self) -> &LinkState {
        &self.state
    }

    /// The board's identity, when connected.
    pub fn board_info(&self) -> Option<&BoardInfo> {
        match &self.state {
            LinkState::Connected(i) => Some(i),
            _ => None,
        }
    }

    /// The latest Telemetry of this session.
    pub fn telemetry(&self) -> Option<&Telemetry> {
        self.telem.as_ref()
    }

    /// Connected, with telemetry that is fresh (as of the last call that
    /// passed the time) and reports no fault.
    pub fn healthy(&self) -> bool {
        matches!(self.state, LinkState::Connected(_))
            && self.telem.is_some_and(|t| t.faults.is_empty())
    }

    /// Why the board cannot be used now; `None` when healthy.
    pub fn problem(&self) -> Option<LinkProblem> {
        match &self.state {
            LinkState::Connected(_) => match &self.telem {
                None => Some(LinkProblem::AwaitingTelemetry),
                Some(t) if !t.faults.is_empty() => Some(LinkProblem::Faults(t.faults)),
                Some(_) => None,
            },
            LinkState::Connecting => Some(LinkProblem::NotConnected),
            LinkState::Lost { reason, .. } => Some(LinkProblem::Lost(reason.clone())),
            LinkState::Incompatible {
                board_version,
                board_id,
                firmware,
            } => Some(LinkProblem::Incompatible {
                board_version: *board_version,
                board_id: *board_id,
                firmware: *firmware,
            }),
        }
    }

    /// Take the sensor sample of the latest Telemetry received since the
    /// previous call. Encoder counts are continuous across re-handshakes
    /// and board restarts (the baseline is re-taken), so odometry never
    /// sees a jump.
    pub fn take_sample(&mut self) -> Option<SensorSample> {
        self.fresh.take()
    }

    /// Why a connected board was lost since the previous call, if it was,
    /// even when the link has recovered since (the vehicle acts on every
    /// loss, not only on those it happens to see at a tick).
    pub fn take_loss(&mut self) -> Option<LostReason> {
        self.unreported_loss.take()
    }

    /// A sample is waiting for [`BoardLink::take_sample`].
    pub fn has_sample(&self) -> bool {
        self.fresh.is_some()
    }

    /// The drive command of this tick. It is sent (at the next
    /// `poll_transmit`) with duty 0 and disarmed whenever the link is not
    /// healthy.
    pub fn set_drive(&mut self, duty: f64, steer_cmd: f64, armed: bool) {
        let clean = |v: f64| {
            if v.is_finite() {
                v.clamp(-1.0, 1.0) as f32
            } else {
                0.0
            }
        };
        self.drive = Drive {
            duty: clean(duty),
            steer_cmd: clean(steer_cmd),
            armed,
            ext_telemetry: false,
        };
        self.drive_dirty = true;
    }

    /// The I/O layer lost the port (unplugged, read error, EOF).
    pub fn port_closed(&mut self, now_s: f64, why: impl Into<String>) {
        self.decoder.reset();
        self.lose(now_s, LostReason::PortClosed(why.into()));
    }

    /// The I/O layer (re)opened the port: start a fresh handshake.
    pub fn port_opened(&mut self, _now_s: f64) {
        self.decoder.reset();
        self.start_handshake();
    }

    /// Counters and latency as of `now_s`.
    pub fn stats(&self, now_s: f64) -> LinkStats {
        let mut s = self.stats;
        s.decoder = *self.decoder.stats();
        (s.latency_p50_s, s.latency_max_s) = median_max(&self.latency);
        (s.rtt_p50_s, s.rtt_max_s) = median_max(&self.rtt);
        s.telemetry_age_s = match (&self.telem, self.last_telem_s) {
            (Some(_), Some(t)) => Some((now_s - t).max(0.0)),
            _ => None,
        };
        s.drop_rate = self.drop_rate();
        s
    }

    /// Feed received bytes, at time `now_s`.
    pub fn on_bytes(&mut self, now_s: f64, bytes: &[u8]) {
        // Bad frames are only counted (by the decoder).
        let frames: Vec<(u16, FromBoard)> = self
            .decoder
            .push(bytes)
            .flatten()
            .map(|(h, m)| (h.seq, m))
            .collect();
        for (seq, msg) in frames {
            self.last_frame_s = Some(now_s);
            self.handle(now_s, seq, msg);
        }
        self.update(now_s);
    }

    /// Advance the timers to `now_s` (stale telemetry, re-handshake).
    /// `poll_transmit` calls it too.
    pub fn update(&mut self, now_s: f64) {
        self.roll_drop_window(now_s);
        match &self.state {
            LinkState::Connected(info) => {
                let stale = self.cfg.stale_s.unwrap_or_else(|| info.stale_after_s());
                if self.last_telem_s.is_none_or(|t| now_s - t > stale) {
                    self.lose(now_s, LostReason::TelemetryStale);
                }
            }
            LinkState::Lost { since_s, .. } => {
                let quiet_since = self.last_frame_s.unwrap_or(*since_s).max(*since_s);
                if now_s - quiet_since >= self.cfg.rehandshake_s {
                    self.start_handshake();
                }
            }
            LinkState::Connecting | LinkState::Incompatible { .. } => {}
        }
    }

    /// The bytes to write now, if any (complete frames).
    pub fn poll_transmit(&mut self, now_s: f64) -> Option<Vec<u8>> {
        self.update(now_s);
        let mut out = Vec::new();
        match self.state.clone() {
            LinkState::Connecting => {
                if self
                    .last_hello_s
                    .is_none_or(|t| now_s - t >= self.cfg.hello_retry_s - 1e-9)
                {
                    self.send_hello(now_s, &mut out);
                }
            }
            LinkState::Incompatible { .. } => {
                if self
                    .last_hello_s
                    .is_none_or(|t| now_s - t >= self.cfg.mismatch_retry_s - 1e-9)
                {
                    self.send_hello(now_s, &mut out);
                }
            }
            LinkState::Connected(info) => {
                if let Some(t) = self.telem {
                    if !t.faults.is_empty() && self.due(self.last_clear_s, now_s) {
                        self.last_clear_s = Some(now_s);
                        self.send(now_s, &ToBoard::ClearFaults, &mut out);
                    } else if self.drive.armed
                        && t.faults.is_empty()
                        && !t.armed
                        && self.due(self.last_arm_s, now_s)
                    {
                        self.last_arm_s = Some(now_s);
                        self.send(now_s, &ToBoard::Arm { armed: true }, &mut out);
                    }
                }
                self.maybe_drive(now_s, Some(&info), &mut out);
                if let Some(every) = self.cfg.ping_interval_s {
                    if self.last_ping_s.is_none_or(|t| now_s - t >= every - 1e-9) {
                        self.last_ping_s = Some(now_s);
                        self.send(now_s, &ToBoard::Ping, &mut out);
                    }
                }
            }
            LinkState::Lost { .. } => self.maybe_drive(now_s, None, &mut out),
        }
        (!out.is_empty()).then_some(out)
    }

    // ----- internals ------------------------------------------------------

    fn due(&self, last: Option<f64>, now_s: f64) -> bool {
        last.is_none_or(|t| now_s - t >= self.cfg.arm_retry_s - 1e-9)
    }

    fn maybe_drive(&mut self, now_s: f64, info: Option<&BoardInfo>, out: &mut Vec<u8>) {
        let interval = self.cfg.drive_interval_s.unwrap_or_else(|| {
            let ms = info.map_or(DEFAULT_CMD_TIMEOUT_MS, |i| i.cmd_timeout_ms);
            f64::from(ms.clamp(MIN_CMD_TIMEOUT_MS, MAX_CMD_TIMEOUT_MS)) / 4000.0
        });
        let periodic = self
            .last_drive_s
            .is_none_or(|t| now_s - t >= interval - 1e-9);
        if !self.drive_dirty && !periodic {
            return;
        }
        self.drive_dirty = false;
        self.last_drive_s = Some(now_s);
        let cmd = if self.healthy() && self.drive.armed {
            self.drive
        } else {
            Drive {
                duty: 0.0,
                steer_cmd: if self.healthy() {
                    self.drive.steer_cmd
                } else {
                    0.0
                },
                armed: false,
                ext_telemetry: false,
            }
        };
        let cmd = Drive {
            ext_telemetry: self
                .board_info()
                .is_some_and(BoardInfo::has_sensor_extension),
            ..cmd
        };
        self.send(now_s, &ToBoard::Drive(cmd), out);
    }

    fn send_hello(&mut self, now_s: f64, out: &mut Vec<u8>) {
        self.last_hello_s = Some(now_s);
        let hello = ToBoard::Hello(Hello {
            protocol_version: PROTOCOL_VERSION,
            cmd_timeout_ms: self.cfg.cmd_timeout_ms,
            telemetry_rate_hz: self.cfg.telemetry_rate_hz,
        });
        self.send(now_s, &hello, out);
    }

    fn send(&mut self, now_s: f64, msg: &ToBoard, out: &mut Vec<u8>) {
        let (seq, bytes) = self.encoder.encode(msg);
        self.sent[usize::from(seq & 0xFF)] = Some((seq, now_s));
        self.stats.frames_sent += 1;
        out.extend_from_slice(&bytes);
    }

    fn start_handshake(&mut self) {
        self.state = LinkState::Connecting;
        self.last_hello_s = None;
        self.telem = None;
        self.fresh = None;
    }

    fn lose(&mut self, now_s: f64, reason: LostReason) {
        if matches!(self.state, LinkState::Connected(_)) {
            self.stats.losses += 1;
            self.unreported_loss = Some(reason.clone());
        }
        self.state = LinkState::Lost {
            reason,
            since_s: now_s,
        };
        self.telem = None;
        self.fresh = None;
        self.enc_prev = None;
    }

    fn handle(&mut self, now_s: f64, seq: u16, msg: FromBoard) {
        match msg {
            FromBoard::HelloAck(ack) => self.on_hello_ack(now_s, &ack),
            FromBoard::Telemetry(t) => self.on_telemetry(now_s, seq, t),
            FromBoard::Nack(n) => {
                self.stats.nacks += 1;
                if n.reason == NackReason::NotConfigured
                    && matches!(self.state, LinkState::Connected(_))
                {
                    self.lose(now_s, LostReason::BoardRestarted);
                    self.start_handshake();
                }
            }
            FromBoard::Pong(p) => {
                if let Some((seq, sent_s)) = self.sent[usize::from(p.ping_seq & 0xFF)] {
                    if seq == p.ping_seq && now_s >= sent_s {
                        push_window(&mut self.rtt, now_s - sent_s);
                    }
                }
            }
        }
    }

    fn on_hello_ack(&mut self, now_s: f64, ack: &HelloAck) {
        match self.state {
            // A late answer to an earlier Hello of the same session.
            LinkState::Connected(_) => return,
            // HelloAck only counts as an answer while we are asking.
            LinkState::Lost { .. } => return,
            LinkState::Connecting | LinkState::Incompatible { .. } => {}
        }
        if ack.protocol_version != PROTOCOL_VERSION {
            self.state = LinkState::Incompatible {
                board_version: ack.protocol_version,
                board_id: ack.board_id,
                firmware: ack.firmware,
            };
            return;
        }
        self.state = LinkState::Connected(BoardInfo::from_ack(ack));
        self.stats.handshakes += 1;
        // The stale timer starts with the handshake.
        self.last_telem_s = Some(now_s);
        self.telem = None;
        self.fresh = None;
        self.enc_prev = None;
        self.watchdog_clear_seen = false;
        self.last_arm_s = None;
        self.last_clear_s = None;
        self.last_drive_s = None;
        self.last_ping_s = None;
        self.drive_dirty = true;
    }

    fn on_telemetry(&mut self, now_s: f64, seq: u16, t: Telemetry) {
        match self.state {
            LinkState::Connected(_) => {}
            // Telemetry coming back: the board (or cable) is back; the
            // session is renewed with a handshake.
            LinkState::Lost { .. } => {
                self.start_handshake();
                return;
            }
            // Telemetry of a session we have not (yet) opened.
            LinkState::Connecting | LinkState::Incompatible { .. } => return,
        }
        if let Some(prev) = self.telem {
            // The same frame again (a replaying man in the middle, a hung
            // board re-sending its buffer): no news. It must not restart the
            // stale timer, or a frozen board reads as a rover standing still
            // while the speed loop raises the duty.
            if t.board_time_us == prev.board_time_us || self.telem_seq == Some(seq) {
                self.stats.repeated_telemetry += 1;
                return;
            }
            // A wrapping difference that is negative: the clock went back.
            if (t.board_time_us.wrapping_sub(prev.board_time_us) as i32) < 0 {
                self.lose(now_s, LostReason::BoardRestarted);
                self.start_handshake();
                return;
            }
        }
        if t.faults.contains(FaultFlags::WATCHDOG_TRIPPED) {
            if self.watchdog_clear_seen {
                self.lose(now_s, LostReason::WatchdogTripped);
                self.start_handshake();
                return;
            }
        } else {
            self.watchdog_clear_seen = true;
        }
        self.stats.telemetry += 1;
        if self.last_echo_seq != Some(t.last_cmd_seq) {
            self.last_echo_seq = Some(t.last_cmd_seq);
            if let Some((seq, sent_s)) = self.sent[usize::from(t.last_cmd_seq & 0xFF)] {
                if seq == t.last_cmd_seq && now_s >= sent_s {
                    push_window(&mut self.latency, now_s - sent_s);
                }
            }
        }
        if let Some((l, r)) = self.enc_prev {
            self.enc_out.0 = self.enc_out.0.wrapping_add(t.enc_left.wrapping_sub(l));
            self.enc_out.1 = self.enc_out.1.wrapping_add(t.enc_right.wrapping_sub(r));
        }
        self.enc_prev = Some((t.enc_left, t.enc_right));
        self.telem = Some(t);
        self.telem_seq = Some(seq);
        self.last_telem_s = Some(now_s);
        self.fresh = Some(SensorSample {
            time_s: now_s,
            left_counts: self.enc_out.0,
            right_counts: self.enc_out.1,
            steer_angle_rad: f64::from(t.steer_angle_rad),
            bus_voltage_v: f64::from(t.bus_voltage_v),
            drive_wheel_rad_s: t.drive_wheel_rad_s.map(f64::from),
            yaw_rate_rad_s: t.yaw_rate_rad_s.map(f64::from),
            imu_temp_c: t.imu_temp_c.map(f64::from),
        });
    }

    fn good_bad(&self) -> (u64, u64) {
        // Sequence gaps count the frames lost on the line and those the CRC
        // rejected (whose sequence number is missing too).
        let d = self.decoder.stats();
        (d.frames_ok, d.seq_gaps)
    }

    fn roll_drop_window(&mut self, now_s: f64) {
        let (good, bad) = self.good_bad();
        if let Some(b) = self.buckets.back_mut() {
            b.good = good.saturating_sub(self.bucket_base.0);
            b.bad = bad.saturating_sub(self.bucket_base.1);
        }
        if self.buckets.back().is_none_or(|b| now_s - b.start_s >= 1.0) {
            self.bucket_base = (good, bad);
            self.buckets.push_back(DropBucket {
                start_s: now_s,
                good: 0,
                bad: 0,
            });
            while self.buckets.len() > DROP_BUCKETS {
                self.buckets.pop_front();
            }
        }
    }

    fn drop_rate(&self) -> f64 {
        let (g, b) = self
            .buckets
            .iter()
            .fold((0u64, 0u64), |(g, b), k| (g + k.good, b + k.bad));
        if g + b == 0 {
            0.0
        } else {
            b as f64 / (g + b) as f64
        }
    }
}

fn push_window(w: &mut VecDeque<f64>, v: f64) {
    if w.len() == LATENCY_WINDOW {
        w.pop_front();
    }
    w.push_back(v);
}

fn median_max(w: &VecDeque<f64>) -> (Option<f64>, Option<f64>) {
    let mut v: Vec<f64> = w.iter().copied().collect();
    v.sort_by(|a, b| a.total_cmp(b));
    (v.get(v.len() / 2).copied(), v.last().copied())
}
