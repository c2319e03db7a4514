//! The simulated motor board: the board side of the protocol around the
//! rover simulator, with fault injection. Sans-IO and deterministic: the
//! caller feeds the bytes the autopilot sent ([`SimBoard::on_bytes`]),
//! advances the board's clock ([`SimBoard::advance_to`]), and takes the
//! bytes the board sent ([`SimBoard::take_output`]). The same seed and the
//! same inputs give the same bytes.
//!
//! It behaves as section 10 of `docs/motor-board-protocol.md` requires of
//! a board: Unconfigured until a Hello, HelloAck with the simulator's
//! encoder resolution, arming only by Arm without faults, the command
//! watchdog (duty 0, disarm, latch WATCHDOG_TRIPPED), Telemetry at the
//! rate in force. One difference from a real board: `steer_cmd` drives the
//! simulated steering motor directly (the autopilot closes the steering
//! angle loop), as the simulator's actuator model expects.

use rand::rngs::SmallRng;
use rand::{Rng, SeedableRng};

use super::decoder::{DecoderStats, ToBoardDecoder};
use super::protocol::{
    encode_raw_into, Capabilities, DecodeError, Drive, FaultFlags, FirmwareVersion, FrameHeader,
    FromBoard, HelloAck, Message, Nack, NackReason, Pong, Telemetry, ToBoard,
    DEFAULT_CMD_TIMEOUT_MS, DEFAULT_TELEMETRY_RATE_HZ, MAX_CMD_TIMEOUT_MS, MAX_PAYLOAD_LEN,
    MAX_WIRE_LEN, MIN_CMD_TIMEOUT_MS, PROTOCOL_VERSION,
};
use crate::params::{ParamStore, P};
use crate::sim::{Actuation, RoverSim};

/// Telemetry rates the simulated board supports (Hz).
pub const MIN_RATE_HZ: u16 = 10;
pub const MAX_RATE_HZ: u16 = 200;

/// Faults injected on the simulated wire and in the board.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FaultInjection {
    /// Fraction of frames lost, in each direction (0 … 1).
    pub drop: f64,
    /// Probability that a byte is corrupted (one bit flipped), in each
    /// direction (0 … 1).
    pub corrupt: f64,
    /// Telemetry is not sent (the board still obeys commands).
    pub stall_telemetry: bool,
    /// The cable is pulled: nothing arrives in either direction; the board
    /// keeps running (its watchdog trips).
    pub disconnected: bool,
}

/// Identity and behaviour of the simulated board.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimBoardConfig {
    pub board_id: u32,
    pub firmware: FirmwareVersion,
    /// Protocol version the board speaks (change it to test a mismatch).
    pub protocol_version: u8,
    pub capabilities: Capabilities,
    pub steer_limit_rad: f32,
    pub faults: FaultInjection,
    /// Seed of the fault-injection random numbers.
    pub seed: u64,
}

impl Default for SimBoardConfig {
    fn default() -> Self {
        SimBoardConfig {
            board_id: 0x5154_0001,
            firmware: FirmwareVersion {
                major: 1,
                minor: 0,
                patch: 0,
            },
            protocol_version: PROTOCOL_VERSION,
            capabilities: Capabilities::CAN_REVERSE | Capabilities::HAS_STEER_FEEDBACK,
            steer_limit_rad: 35f32.to_radians(),
            faults: FaultInjection::default(),
            seed: 1,
        }
    }
}

impl SimBoardConfig {
    /// Defaults with the steering limit, seed, fault rates and whether it
    /// can reverse from the `SIM_*` parameters.
    pub fn from_params(p: &ParamStore) -> Self {
        SimBoardConfig {
            steer_limit_rad: p.get(P::SIM_STR_STOP).to_radians() as f32,
            faults: FaultInjection {
                drop: p.get(P::SIM_BRD_DROP),
                corrupt: p.get(P::SIM_BRD_CORRUPT),
                ..FaultInjection::default()
            },
            seed: p.get(P::SIM_SEED) as u64,
            capabilities: {
                let mut c = Capabilities::HAS_STEER_FEEDBACK;
                if p.get(P::SIM_BRD_REVERSE) != 0.0 {
                    c |= Capabilities::CAN_REVERSE;
                }
                if p.get(P::SIM_GYRO) != 0.0 {
                    c |= Capabilities::HAS_YAW_GYRO;
                }
                if p.get(P::SIM_HALL) != 0.0 {
                    c |= Capabilities::HAS_DRIVE_SPEED;
                }
                c
            },
            ..SimBoardConfig::default()
        }
    }
}

/// Counters of the simulated board.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SimBoardStats {
    /// The board's frame decoder.
    pub decoder: DecoderStats,
    pub frames_sent: u64,
    /// Frames thrown away by fault injection (both directions).
    pub frames_dropped: u64,
    pub bytes_corrupted: u64,
    pub watchdog_trips: u64,
    pub nacks_sent: u64,
    /// Hellos accepted (sessions opened).
    pub handshakes: u64,
}

/// The board side of the protocol around a [`RoverSim`].
#[derive(Debug, Clone)]
pub struct SimBoard {
    sim: RoverSim,
    cfg: SimBoardConfig,
    rng: SmallRng,
    decoder: ToBoardDecoder,
    next_seq: u16,
    out: Vec<u8>,
    now_us: u64,
    step_us: u64,
    configured: bool,
    armed: bool,
    faults: FaultFlags,
    cmd_timeout_us: u64,
    telem_period_us: u64,
    next_telem_us: u64,
    last_drive_us: u64,
    drive: Drive,
    duty_applied: f64,
    last_rx_seq: u16,
    stats: SimBoardStats,
    /// The gyro's angle and time since the last Telemetry (rad, s): the
    /// yaw rate sent is their mean over the interval.
    gyro_acc: (f64, f64),
}

impl SimBoard {
    /// A board that has just powered up (Unconfigured, BOARD_RESET set).
    pub fn new(sim: RoverSim, cfg: SimBoardConfig) -> Self {
        let step_us = ((sim.config().step_s * 1e6).round() as u64).max(1);
        SimBoard {
            rng: SmallRng::seed_from_u64(cfg.seed ^ 0xB0A2_D5EE_D000_0001),
            sim,
            cfg,
            decoder: ToBoardDecoder::new(),
            next_seq: 0,
            out: Vec::new(),
            now_us: 0,
            step_us,
            configured: false,
            armed: false,
            faults: FaultFlags::BOARD_RESET,
            cmd_timeout_us: u64::from(DEFAULT_CMD_TIMEOUT_MS) * 1000,
            telem_period_us: 1_000_000 / u64::from(DEFAULT_TELEMETRY_RATE_HZ),
            next_telem_us: 0,
            last_drive_us: 0,
            drive: Drive {
                duty: 0.0,
                steer_cmd: 0.0,
                armed: false,
                ext_telemetry: false,
            },
            duty_applied: 0.0,
            last_rx_seq: 0,
            stats: SimBoardStats::default(),
            gyro_acc: (0.0, 0.0),
        }
    }

    pub fn sim(&self) -> &RoverSim {
        &self.sim
    }

    pub fn sim_mut(&mut self) -> &mut RoverSim {
        &mut self.sim
    }

    pub fn config(&self) -> &SimBoardConfig {
        &self.cfg
    }

    /// Change the injected faults (e.g. pull or plug the cable).
    pub fn set_faults(&mut self, f: FaultInjection) {
        self.cfg.faults = f;
    }

    pub fn faults_injected(&self) -> FaultInjection {
        self.cfg.faults
    }

    /// Board time (s since power-up).
    pub fn time_s(&self) -> f64 {
        self.now_us as f64 / 1e6
    }

    pub fn configured(&self) -> bool {
        self.configured
    }

    pub fn armed(&self) -> bool {
        self.armed
    }

    /// Latched fault flags.
    pub fn fault_flags(&self) -> FaultFlags {
        self.faults
    }

    /// Duty applied to the motor now (0 while disarmed).
    pub fn duty_applied(&self) -> f64 {
        self.duty_applied
    }

    /// Command timeout in force (s).
    pub fn cmd_timeout_s(&self) -> f64 {
        self.cmd_timeout_us as f64 / 1e6
    }

    /// Board time (s) at which `advance_to` will send the next Telemetry
    /// (the end of the step that reaches its due time); `None` before the
    /// board is configured.
    pub fn next_telemetry_s(&self) -> Option<f64> {
        if !self.configured {
            return None;
        }
        let steps = self
            .next_telem_us
            .saturating_sub(self.now_us)
            .div_ceil(self.step_us)
            .max(1);
        Some((self.now_us + steps * self.step_us) as f64 / 1e6)
    }

    /// Telemetry period in force (s).
    pub fn telemetry_period_s(&self) -> f64 {
        self.telem_period_us as f64 / 1e6
    }

    /// Board time of the last valid Drive (or of the accepted Hello) (s).
    pub fn last_drive_s(&self) -> f64 {
        self.last_drive_us as f64 / 1e6
    }

    pub fn stats(&self) -> SimBoardStats {
        let mut s = self.stats;
        s.decoder = *self.decoder.stats();
        s
    }

    /// The bytes the board has sent since the last call.
    pub fn take_output(&mut self) -> Vec<u8> {
        std::mem::take(&mut self.out)
    }

    /// Bytes from the autopilot, received at the board's current time.
    pub fn on_bytes(&mut self, bytes: &[u8]) {
        if self.cfg.faults.disconnected {
            return;
        }
        let mut data = bytes.to_vec();
        self.corrupt(&mut data);
        let mut items = Vec::new();
        for item in self.decoder.push(&data) {
            items.push(item);
        }
        for item in items {
            match item {
                Ok((header, msg)) => {
                    if self.roll(self.cfg.faults.drop) {
                        self.stats.frames_dropped += 1;
                        continue;
                    }
                    self.last_rx_seq = header.seq;
                    self.handle(header, msg);
                }
                Err(e) => self.on_bad_frame(&e),
            }
        }
    }

    /// Run the board and the simulator up to board time `t_s`, in whole
    /// simulator steps (a remainder waits for the next call).
    pub fn advance_to(&mut self, t_s: f64) {
        if !t_s.is_finite() || t_s < 0.0 {
            return;
        }
        let target_us = (t_s * 1e6).round() as u64;
        while self.now_us + self.step_us <= target_us {
            let act = self.actuation();
            let h = self.step_us as f64 / 1e6;
            let s = self.sim.step(&act, h);
            if let Some(w) = s.yaw_rate_rad_s {
                self.gyro_acc.0 += w * h;
                self.gyro_acc.1 += h;
            }
            self.now_us += self.step_us;
            self.check_watchdog();
            if self.configured && self.now_us >= self.next_telem_us {
                self.send_telemetry();
                self.next_telem_us += self.telem_period_us;
                if self.next_telem_us <= self.now_us {
                    self.next_telem_us = self.now_us + self.telem_period_us;
                }
            }
        }
    }

    fn actuation(&self) -> Actuation {
        if !self.armed || !self.drive.armed {
            return Actuation::default();
        }
        let mut duty = f64::from(self.drive.duty);
        if duty < 0.0 && !self.cfg.capabilities.contains(Capabilities::CAN_REVERSE) {
            duty = 0.0;
        }
        Actuation {
            duty,
            steer_cmd: f64::from(self.drive.steer_cmd),
        }
    }

    fn check_watchdog(&mut self) {
        if !self.configured {
            return;
        }
        if self.now_us.saturating_sub(self.last_drive_us) > self.cmd_timeout_us
            && !self.faults.contains(FaultFlags::WATCHDOG_TRIPPED)
        {
            self.faults.insert(FaultFlags::WATCHDOG_TRIPPED);
            self.disarm();
            self.stats.watchdog_trips += 1;
            // A fault becoming set is reported at once.
            self.send_telemetry();
        }
    }

    fn disarm(&mut self) {
        self.armed = false;
        self.duty_applied = 0.0;
    }

    fn handle(&mut self, header: FrameHeader, msg: ToBoard) {
        if msg == ToBoard::Ping {
            // Answered at once, in any state.
            let pong = FromBoard::Pong(Pong {
                ping_seq: header.seq,
                board_time_us: self.now_us as u32,
            });
            self.emit(PROTOCOL_VERSION, &pong);
            return;
        }
        match msg {
            ToBoard::Hello(h) => {
                self.disarm();
                if h.protocol_version == self.cfg.protocol_version {
                    let timeout = match h.cmd_timeout_ms {
                        0 => DEFAULT_CMD_TIMEOUT_MS,
                        t => t.clamp(MIN_CMD_TIMEOUT_MS, MAX_CMD_TIMEOUT_MS),
                    };
                    let rate = match h.telemetry_rate_hz {
                        0 => DEFAULT_TELEMETRY_RATE_HZ,
                        r => r.clamp(MIN_RATE_HZ, MAX_RATE_HZ),
                    };
                    self.cmd_timeout_us = u64::from(timeout) * 1000;
                    self.telem_period_us = 1_000_000 / u64::from(rate);
                    self.configured = true;
                    self.stats.handshakes += 1;
                    self.last_drive_us = self.now_us;
                    self.next_telem_us = self.now_us + self.telem_period_us;
                    self.send_hello_ack(timeout, rate);
                } else {
                    self.configured = false;
                    self.send_hello_ack(0, 0);
                }
            }
            _ if !self.configured => self.nack(header, NackReason::NotConfigured),
            ToBoard::Drive(d) => {
                self.last_drive_us = self.now_us;
                self.drive = d;
                if !d.armed {
                    self.disarm();
                }
                self.duty_applied = self.actuation().duty;
            }
            ToBoard::Arm { armed: true } => {
                if self.faults.is_empty() {
                    self.armed = true;
                    self.duty_applied = self.actuation().duty;
                } else {
                    self.nack(header, NackReason::FaultsActive);
                }
            }
            ToBoard::Arm { armed: false } => self.disarm(),
            ToBoard::Ping => {}
            ToBoard::ClearFaults => {
                // The simulated conditions behind these are always gone.
                self.faults
                    .remove(FaultFlags::WATCHDOG_TRIPPED | FaultFlags::BOARD_RESET);
            }
        }
    }

    fn on_bad_frame(&mut self, e: &DecodeError) {
        // Only CRC-valid frames of our version have a trustworthy header.
        let Some(header) = e.header() else { return };
        if header.version != PROTOCOL_VERSION {
            return;
        }
        self.last_rx_seq = header.seq;
        let reason = match e {
            DecodeError::UnknownType { .. } => NackReason::UnknownType,
            _ => NackReason::Malformed,
        };
        self.nack(header, reason);
    }

    fn nack(&mut self, header: FrameHeader, reason: NackReason) {
        self.stats.nacks_sent += 1;
        let nack = FromBoard::Nack(Nack {
            rejected_seq: header.seq,
            rejected_type: header.msg_type,
            reason,
        });
        self.emit(PROTOCOL_VERSION, &nack);
    }

    fn send_hello_ack(&mut self, timeout_ms: u16, rate_hz: u16) {
        let cpr = self.sim.config().counts_per_rev.round().clamp(1.0, 65535.0) as u16;
        let ack = FromBoard::HelloAck(HelloAck {
            protocol_version: self.cfg.protocol_version,
            board_id: self.cfg.board_id,
            firmware: self.cfg.firmware,
            encoder_cpr: cpr,
            capabilities: self.cfg.capabilities,
            cmd_timeout_ms: timeout_ms,
            telemetry_rate_hz: rate_hz,
            steer_limit_rad: self.cfg.steer_limit_rad,
        });
        self.emit(self.cfg.protocol_version, &ack);
    }

    fn send_telemetry(&mut self) {
        if self.cfg.faults.stall_telemetry {
            return;
        }
        let s = self.sim.sample();
        // The extension only for an autopilot that asked for it, and only
        // what the board has.
        let ext = self.drive.ext_telemetry;
        let caps = self.cfg.capabilities;
        let speed = (ext && caps.contains(Capabilities::HAS_DRIVE_SPEED))
            .then_some(s.drive_wheel_rad_s)
            .flatten();
        let gyro = ext && caps.contains(Capabilities::HAS_YAW_GYRO);
        let (angle, span) = std::mem::take(&mut self.gyro_acc);
        let yaw_rate = if span > 0.0 {
            Some(angle / span)
        } else {
            s.yaw_rate_rad_s
        };
        let t = FromBoard::Telemetry(Telemetry {
            board_time_us: self.now_us as u32,
            enc_left: s.left_counts,
            enc_right: s.right_counts,
            steer_angle_rad: s.steer_angle_rad as f32,
            bus_voltage_v: s.bus_voltage_v as f32,
            current_a: None,
            duty_applied: self.duty_applied as f32,
            faults: self.faults,
            armed: self.armed,
            last_cmd_seq: self.last_rx_seq,
            drive_wheel_rad_s: speed.map(|v| v as f32),
            yaw_rate_rad_s: gyro.then_some(yaw_rate).flatten().map(|v| v as f32),
            imu_temp_c: gyro.then_some(s.imu_temp_c).flatten().map(|v| v as f32),
        });
        self.emit(PROTOCOL_VERSION, &t);
    }

    /// Encode and "send" a frame: the sequence number advances even when
    /// fault injection loses the frame on the wire.
    fn emit(&mut self, version: u8, msg: &FromBoard) {
        let seq = self.next_seq;
        self.next_seq = seq.wrapping_add(1);
        self.stats.frames_sent += 1;
        if self.cfg.faults.disconnected {
            return;
        }
        if self.roll(self.cfg.faults.drop) {
            self.stats.frames_dropped += 1;
            return;
        }
        let mut payload = [0u8; MAX_PAYLOAD_LEN];
        let len = msg.write_payload(&mut payload);
        let header = FrameHeader {
            version,
            msg_type: msg.msg_type(),
            seq,
        };
        let mut buf = [0u8; MAX_WIRE_LEN];
        if let Ok(n) = encode_raw_into(header, &payload[..len], &mut buf) {
            let mut frame = buf[..n].to_vec();
            self.corrupt(&mut frame);
            self.out.extend_from_slice(&frame);
        }
    }

    fn roll(&mut self, p: f64) -> bool {
        p > 0.0 && self.rng.gen::<f64>() < p
    }

    fn corrupt(&mut self, bytes: &mut [u8]) {
        let p = self.cfg.faults.corrupt;
        if p <= 0.0 {
            return;
        }
        for b in bytes.iter_mut() {
            if self.rng.gen::<f64>() < p {
                *b ^= 1 << self.rng.gen_range(0..8);
                self.stats.bytes_corrupted += 1;
            }
        }
    }
}
