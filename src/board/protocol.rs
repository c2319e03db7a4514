//! Frame layout, messages in both directions, and frame encoding.
//!
//! A frame body (before COBS) is
//! `version:u8 | msg_type:u8 | seq:u16 | payload | crc:u16`, all
//! little-endian, with the CRC-16/CCITT-FALSE taken over everything before
//! it. On the wire a frame is `0x00 | COBS(body) | 0x00`.
//! `docs/motor-board-protocol.md` is the normative description; the
//! constants and layouts here follow it byte for byte.

use std::ops::{BitAnd, BitOr, BitOrAssign};

use thiserror::Error;

use super::cobs::{self, CobsError};
use super::crc::crc16;

/// Protocol version spoken by this implementation.
pub const PROTOCOL_VERSION: u8 = 1;
/// Frame header length: version, type, sequence number.
pub const HEADER_LEN: usize = 4;
/// CRC length.
pub const CRC_LEN: usize = 2;
/// Largest payload any frame may carry (any version).
pub const MAX_PAYLOAD_LEN: usize = 58;
/// Largest un-stuffed frame body: header + payload + CRC.
pub const MAX_BODY_LEN: usize = HEADER_LEN + MAX_PAYLOAD_LEN + CRC_LEN;
/// Largest COBS-encoded frame, delimiters excluded.
pub const MAX_ENCODED_LEN: usize = cobs::max_encoded_len(MAX_BODY_LEN);
/// Largest frame on the wire, both delimiters included.
pub const MAX_WIRE_LEN: usize = MAX_ENCODED_LEN + 2;
/// Frame delimiter.
pub const DELIMITER: u8 = 0x00;
/// Command timeout the board uses when Hello asks for 0.
pub const DEFAULT_CMD_TIMEOUT_MS: u16 = 200;
/// Shortest and longest command timeout a board must accept.
pub const MIN_CMD_TIMEOUT_MS: u16 = 20;
pub const MAX_CMD_TIMEOUT_MS: u16 = 1000;
/// Telemetry rate the board uses when Hello asks for 0.
pub const DEFAULT_TELEMETRY_RATE_HZ: u16 = 50;
/// Interval between Hello retries while no HelloAck has arrived.
pub const HELLO_RETRY_MS: u32 = 200;

/// Message type codes. 0x01–0x7F travel autopilot → board, 0x81–0xFF
/// board → autopilot; 0x00 and 0x80 are never used.
pub mod msg_type {
    pub const HELLO: u8 = 0x01;
    pub const DRIVE: u8 = 0x02;
    pub const ARM: u8 = 0x03;
    pub const PING: u8 = 0x04;
    pub const CLEAR_FAULTS: u8 = 0x05;
    pub const HELLO_ACK: u8 = 0x81;
    pub const TELEMETRY: u8 = 0x82;
    pub const NACK: u8 = 0x83;
    pub const PONG: u8 = 0x84;

    /// Hello and HelloAck keep their type code and payload prefix in every
    /// protocol version, so a version mismatch can always be discovered.
    pub const fn is_version_frozen(t: u8) -> bool {
        t == HELLO || t == HELLO_ACK
    }
}

/// Payload lengths in protocol version 1.
pub mod payload_len {
    pub const HELLO: usize = 5;
    pub const DRIVE: usize = 5;
    pub const ARM: usize = 1;
    pub const PING: usize = 0;
    pub const CLEAR_FAULTS: usize = 0;
    pub const HELLO_ACK: usize = 18;
    pub const TELEMETRY: usize = 25;
    /// Telemetry with the sensor extension (section 8.2 of the protocol
    /// document): sent only while the autopilot's Drive asks for it.
    pub const TELEMETRY_EXT: usize = 31;
    pub const NACK: usize = 4;
    pub const PONG: usize = 6;
}

/// The four header bytes of every frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct FrameHeader {
    pub version: u8,
    pub msg_type: u8,
    /// Per-direction frame counter, +1 (wrapping) for every frame sent.
    pub seq: u16,
}

/// Why a frame could not be turned into a message.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum DecodeError {
    /// More than [`MAX_ENCODED_LEN`] bytes without a delimiter; the bytes up
    /// to the next delimiter are dropped.
    #[error("frame longer than {max} encoded bytes, discarded up to the next delimiter")]
    Oversize { max: usize },
    #[error("invalid COBS encoding: {0}")]
    Cobs(#[from] CobsError),
    #[error("frame body of {len} bytes is shorter than header and CRC")]
    TooShort { len: usize },
    #[error("CRC mismatch (received {received:#06x}, computed {computed:#06x})")]
    Crc { received: u16, computed: u16 },
    #[error("protocol version {} not supported (this side speaks {PROTOCOL_VERSION})", .header.version)]
    Version { header: FrameHeader },
    #[error("unknown message type {:#04x} for this direction", .header.msg_type)]
    UnknownType { header: FrameHeader },
    #[error("message type {:#04x}: payload is {got} bytes, expected {expected}", .header.msg_type)]
    Length {
        header: FrameHeader,
        expected: usize,
        got: usize,
    },
    #[error("message type {:#04x}: invalid value in field `{field}`", .header.msg_type)]
    InvalidField {
        header: FrameHeader,
        field: &'static str,
    },
}

impl DecodeError {
    /// The header of the offending frame, when it passed the CRC check.
    pub fn header(&self) -> Option<FrameHeader> {
        match self {
            DecodeError::Version { header }
            | DecodeError::UnknownType { header }
            | DecodeError::Length { header, .. }
            | DecodeError::InvalidField { header, .. } => Some(*header),
            _ => None,
        }
    }
}

/// Why a frame could not be encoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Error)]
pub enum EncodeError {
    #[error("output buffer of {got} bytes is too small, {needed} needed")]
    BufferTooSmall { needed: usize, got: usize },
    #[error("payload of {len} bytes exceeds the maximum of {MAX_PAYLOAD_LEN}")]
    PayloadTooLong { len: usize },
}

macro_rules! flag_set {
    (
        $(#[$meta:meta])*
        $name:ident($repr:ty) {
            $( $(#[$fmeta:meta])* $flag:ident = $bit:expr; )*
        }
    ) => {
        $(#[$meta])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
        pub struct $name(pub $repr);

        impl $name {
            $( $(#[$fmeta])* pub const $flag: $name = $name(1 << $bit); )*

            /// Every named flag with its name, lowest bit first.
            pub const ALL: &'static [(&'static str, $name)] = &[
                $( (stringify!($flag), $name::$flag), )*
            ];

            pub const fn empty() -> Self {
                $name(0)
            }
            pub const fn bits(self) -> $repr {
                self.0
            }
            pub const fn is_empty(self) -> bool {
                self.0 == 0
            }
            /// All bits of `other` are set.
            pub const fn contains(self, other: Self) -> bool {
                self.0 & other.0 == other.0
            }
            /// Any bit of `other` is set.
            pub const fn intersects(self, other: Self) -> bool {
                self.0 & other.0 != 0
            }
            pub fn insert(&mut self, other: Self) {
                self.0 |= other.0;
            }
            pub fn remove(&mut self, other: Self) {
                self.0 &= !other.0;
            }
            /// Names of the named flags that are set.
            pub fn names(self) -> impl Iterator<Item = &'static str> {
                Self::ALL
                    .iter()
                    .filter(move |(_, f)| self.contains(*f))
                    .map(|(n, _)| *n)
            }
        }

        impl BitOr for $name {
            type Output = $name;
            fn bitor(self, rhs: $name) -> $name {
                $name(self.0 | rhs.0)
            }
        }
        impl BitOrAssign for $name {
            fn bitor_assign(&mut self, rhs: $name) {
                self.0 |= rhs.0;
            }
        }
        impl BitAnd for $name {
            type Output = $name;
            fn bitand(self, rhs: $name) -> $name {
                $name(self.0 & rhs.0)
            }
        }
    };
}

flag_set! {
    /// Board fault flags (Telemetry). Every bit is latched: set when the
    /// condition occurs, cleared by ClearFaults once the condition is gone.
    /// Any set bit disarms the board and refuses Arm.
    FaultFlags(u16) {
        /// Motor current above the board's limit.
        OVERCURRENT = 0;
        /// Driver or motor temperature above the limit.
        OVERTEMP = 1;
        /// Emergency-stop input active.
        ESTOP = 2;
        /// No valid Drive within the command timeout; motor was cut.
        WATCHDOG_TRIPPED = 3;
        /// Encoder signal implausible (lost, illegal quadrature transition).
        ENCODER_FAULT = 4;
        /// Bus voltage below the board's limit.
        UNDERVOLTAGE = 5;
        /// Bus voltage above the board's limit.
        OVERVOLTAGE = 6;
        /// Steering actuator stalled, out of range or feedback lost.
        STEERING_FAULT = 7;
        /// Gate driver or motor controller reported a fault.
        DRIVER_FAULT = 8;
        /// The board has (re)started since faults were last cleared;
        /// encoder counts and the board clock restarted.
        BOARD_RESET = 9;
    }
}

flag_set! {
    /// What the board can do (HelloAck).
    Capabilities(u16) {
        /// Negative duty drives backwards; without it negative duty is treated as 0.
        CAN_REVERSE = 0;
        /// Telemetry carries a motor current measurement.
        HAS_CURRENT_SENSOR = 1;
        /// The steering angle is measured, not an open-loop estimate.
        HAS_STEER_FEEDBACK = 2;
        /// The board has a hardware emergency-stop input.
        HAS_ESTOP_INPUT = 3;
        /// The board monitors driver/motor temperature.
        HAS_TEMP_SENSOR = 4;
        /// The drive motor's speed is measured (Hall sensors), in the
        /// Telemetry extension.
        HAS_DRIVE_SPEED = 5;
        /// A yaw-rate gyro (an IMU on the board), in the Telemetry extension.
        HAS_YAW_GYRO = 6;
    }
}

/// Telemetry status byte bits.
pub mod status {
    pub const ARMED: u8 = 1 << 0;
    pub const CURRENT_VALID: u8 = 1 << 1;
    /// The extension's `drive_speed` is a measurement.
    pub const DRIVE_SPEED_VALID: u8 = 1 << 2;
    /// The extension's `yaw_rate` and `imu_temp` are measurements.
    pub const GYRO_VALID: u8 = 1 << 3;
}

/// Drive flags byte bits.
pub mod drive_flags {
    pub const ARMED: u8 = 1 << 0;
    /// The autopilot reads the Telemetry extension. A board without it
    /// ignores the bit (reserved bits are ignored), so an old board and a
    /// new autopilot, or a new board and an old autopilot, still agree.
    pub const EXT_TELEMETRY: u8 = 1 << 1;
}

// ---------------------------------------------------------------------------
// Messages, autopilot → board

/// Opens (or re-opens) a session; answered by HelloAck.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hello {
    /// Protocol version the autopilot speaks.
    pub protocol_version: u8,
    /// Requested command (watchdog) timeout; 0 asks for the default (200 ms).
    pub cmd_timeout_ms: u16,
    /// Requested telemetry rate; 0 asks for the default (50 Hz).
    pub telemetry_rate_hz: u16,
}

impl Default for Hello {
    fn default() -> Self {
        Hello {
            protocol_version: PROTOCOL_VERSION,
            cmd_timeout_ms: DEFAULT_CMD_TIMEOUT_MS,
            telemetry_rate_hz: DEFAULT_TELEMETRY_RATE_HZ,
        }
    }
}

/// Actuator command; also feeds the board's command watchdog.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Drive {
    /// Motor PWM duty in [−1, 1]; positive drives forwards. Sent as i16 × 32767.
    pub duty: f32,
    /// Steering command in [−1, 1] of the board's steering range
    /// (HelloAck `steer_limit_rad`); positive steers left. Sent as i16 × 32767.
    pub steer_cmd: f32,
    /// The autopilot wants the vehicle armed. `false` disarms the board;
    /// `true` does not arm it (only [`ToBoard::Arm`] does) but is required
    /// for the duty to be applied.
    pub armed: bool,
    /// Ask for the Telemetry extension (drive speed, yaw rate).
    pub ext_telemetry: bool,
}

/// Everything the autopilot sends.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ToBoard {
    Hello(Hello),
    Drive(Drive),
    /// Request to arm (`true`) or disarm (`false`) the board.
    Arm {
        armed: bool,
    },
    /// Answered at once by Pong.
    Ping,
    /// Clear the latched fault flags whose conditions are gone.
    ClearFaults,
}

// ---------------------------------------------------------------------------
// Messages, board → autopilot

/// Firmware version, semantic-versioning style.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct FirmwareVersion {
    pub major: u8,
    pub minor: u8,
    pub patch: u8,
}

/// Answer to Hello.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HelloAck {
    /// Protocol version the board speaks (which may differ from the Hello's).
    pub protocol_version: u8,
    /// Unique board identifier (e.g. from the MCU's unique id).
    pub board_id: u32,
    pub firmware: FirmwareVersion,
    /// Encoder counts per rear-wheel revolution, every edge counted.
    pub encoder_cpr: u16,
    pub capabilities: Capabilities,
    /// Command timeout in force after clamping.
    pub cmd_timeout_ms: u16,
    /// Telemetry rate in force after clamping.
    pub telemetry_rate_hz: u16,
    /// Steering angle reached at `steer_cmd` = ±1 (rad). Sent as u16 in 1e-4 rad.
    pub steer_limit_rad: f32,
}

/// Periodic state report.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Telemetry {
    /// Board clock (µs since board start), wraps every 2³² µs ≈ 71.6 min.
    pub board_time_us: u32,
    /// Cumulative left rear encoder count, wraps; forwards counts up.
    pub enc_left: i32,
    /// Cumulative right rear encoder count, wraps; forwards counts up.
    pub enc_right: i32,
    /// Front wheel steering angle (rad), positive left. Sent as i16 in 1e-4 rad.
    pub steer_angle_rad: f32,
    /// Bus voltage (V). Sent as u16 in mV.
    pub bus_voltage_v: f32,
    /// Motor current (A), when the board measures it. Sent as i16 in 10 mA.
    pub current_a: Option<f32>,
    /// Duty actually applied to the motor in [−1, 1] (0 while disarmed).
    pub duty_applied: f32,
    pub faults: FaultFlags,
    pub armed: bool,
    /// Sequence number of the last valid frame received from the autopilot.
    pub last_cmd_seq: u16,
    /// The extension (sent only when the Drive asks for it). The driven
    /// front wheel's angular speed from the motor's Hall sensors (rad/s,
    /// forwards positive). Sent as i16 in 0.01 rad/s.
    pub drive_wheel_rad_s: Option<f32>,
    /// The mean yaw rate since the previous Telemetry (rad/s,
    /// counter-clockwise seen from above, as the rear wheels' ω). Sent as
    /// i16 in 1e-4 rad/s.
    pub yaw_rate_rad_s: Option<f32>,
    /// The gyro's temperature (°C), with the yaw rate. Sent as i16 in 0.01 °C.
    pub imu_temp_c: Option<f32>,
}

impl Telemetry {
    /// Whether this telemetry needs the extension's layout.
    pub fn has_extension(&self) -> bool {
        self.drive_wheel_rad_s.is_some() || self.yaw_rate_rad_s.is_some()
    }
}

/// Why the board refused a frame that passed the CRC check.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum NackReason {
    /// No Hello of a supported version accepted yet.
    NotConfigured,
    /// Arm refused because fault flags are set.
    FaultsActive,
    /// Payload length or field value invalid.
    Malformed,
    /// Message type not known to the board.
    UnknownType,
    /// A reason code this side does not know.
    Other(u8),
}

impl NackReason {
    pub const fn code(self) -> u8 {
        match self {
            NackReason::NotConfigured => 1,
            NackReason::FaultsActive => 2,
            NackReason::Malformed => 3,
            NackReason::UnknownType => 4,
            NackReason::Other(c) => c,
        }
    }

    pub const fn from_code(c: u8) -> Self {
        match c {
            1 => NackReason::NotConfigured,
            2 => NackReason::FaultsActive,
            3 => NackReason::Malformed,
            4 => NackReason::UnknownType,
            c => NackReason::Other(c),
        }
    }
}

/// A refused autopilot frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Nack {
    pub rejected_seq: u16,
    pub rejected_type: u8,
    pub reason: NackReason,
}

/// Answer to Ping.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Pong {
    /// Sequence number of the Ping answered.
    pub ping_seq: u16,
    pub board_time_us: u32,
}

/// Everything the board sends.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FromBoard {
    HelloAck(HelloAck),
    Telemetry(Telemetry),
    Nack(Nack),
    Pong(Pong),
}

// ---------------------------------------------------------------------------
// Scaling

const UNIT_SCALE: f32 = 32767.0;
const RAD_SCALE: f32 = 10_000.0; // 1e-4 rad per count
const VOLT_SCALE: f32 = 1_000.0; // mV
const AMP_SCALE: f32 = 100.0; // 10 mA
const WHEEL_RATE_SCALE: f32 = 100.0; // 0.01 rad/s
const YAW_RATE_SCALE: f32 = 10_000.0; // 1e-4 rad/s
const TEMP_SCALE: f32 = 100.0; // 0.01 °C

/// [−1, 1] → i16 × 32767, rounded to nearest; NaN → 0.
pub fn unit_to_i16(x: f32) -> i16 {
    // `as` saturates and maps NaN to 0.
    (x.clamp(-1.0, 1.0) * UNIT_SCALE).round() as i16
}

/// i16 → [−1, 1]; −32768 reads as −1.
pub fn i16_to_unit(raw: i16) -> f32 {
    f32::from(raw.max(-32767)) / UNIT_SCALE
}

fn scaled_i16(x: f32, per_unit: f32) -> i16 {
    (x * per_unit).round() as i16
}

fn scaled_u16(x: f32, per_unit: f32) -> u16 {
    (x * per_unit).round() as u16
}

// ---------------------------------------------------------------------------
// Payload reading and writing

struct Writer<'a> {
    buf: &'a mut [u8; MAX_PAYLOAD_LEN],
    len: usize,
}

impl Writer<'_> {
    fn bytes(&mut self, b: &[u8]) {
        // Payloads are fixed and far below MAX_PAYLOAD_LEN; never truncates.
        if let Some(dst) = self.buf.get_mut(self.len..self.len + b.len()) {
            dst.copy_from_slice(b);
            self.len += b.len();
        }
    }
    fn u8(&mut self, v: u8) {
        self.bytes(&[v]);
    }
    fn u16(&mut self, v: u16) {
        self.bytes(&v.to_le_bytes());
    }
    fn i16(&mut self, v: i16) {
        self.bytes(&v.to_le_bytes());
    }
    fn u32(&mut self, v: u32) {
        self.bytes(&v.to_le_bytes());
    }
    fn i32(&mut self, v: i32) {
        self.bytes(&v.to_le_bytes());
    }
}

struct Reader<'a> {
    header: FrameHeader,
    buf: &'a [u8],
    pos: usize,
}

impl<'a> Reader<'a> {
    /// Checks the payload length: exact in our version; for the
    /// version-frozen messages of another version, at least `expected`
    /// (later versions may append fields).
    fn new(header: FrameHeader, buf: &'a [u8], expected: usize) -> Result<Self, DecodeError> {
        let ok = if header.version == PROTOCOL_VERSION {
            buf.len() == expected
        } else {
            buf.len() >= expected
        };
        if ok {
            Ok(Reader {
                header,
                buf,
                pos: 0,
            })
        } else {
            Err(DecodeError::Length {
                header,
                expected,
                got: buf.len(),
            })
        }
    }

    fn array<const N: usize>(&mut self) -> Result<[u8; N], DecodeError> {
        let mut out = [0u8; N];
        let src = self
            .buf
            .get(self.pos..self.pos + N)
            .ok_or(DecodeError::Length {
                header: self.header,
                expected: self.pos + N,
                got: self.buf.len(),
            })?;
        out.copy_from_slice(src);
        self.pos += N;
        Ok(out)
    }
    fn u8(&mut self) -> Result<u8, DecodeError> {
        Ok(self.array::<1>()?[0])
    }
    fn u16(&mut self) -> Result<u16, DecodeError> {
        self.array().map(u16::from_le_bytes)
    }
    fn i16(&mut self) -> Result<i16, DecodeError> {
        self.array().map(i16::from_le_bytes)
    }
    fn u32(&mut self) -> Result<u32, DecodeError> {
        self.array().map(u32::from_le_bytes)
    }
    fn i32(&mut self) -> Result<i32, DecodeError> {
        self.array().map(i32::from_le_bytes)
    }
}

/// A message set for one direction. Implemented by [`ToBoard`] and
/// [`FromBoard`]; the frame codec is generic over it, so the board side
/// decodes `ToBoard` and encodes `FromBoard` with the same code.
pub trait Message: Sized {
    /// Type code of this message.
    fn msg_type(&self) -> u8;
    /// Write the payload; returns its length (≤ [`MAX_PAYLOAD_LEN`]).
    fn write_payload(&self, out: &mut [u8; MAX_PAYLOAD_LEN]) -> usize;
    /// Parse the payload of a frame whose CRC and version were accepted.
    fn read_payload(header: FrameHeader, payload: &[u8]) -> Result<Self, DecodeError>;
}

impl Message for ToBoard {
    fn msg_type(&self) -> u8 {
        match self {
            ToBoard::Hello(_) => msg_type::HELLO,
            ToBoard::Drive(_) => msg_type::DRIVE,
            ToBoard::Arm { .. } => msg_type::ARM,
            ToBoard::Ping => msg_type::PING,
            ToBoard::ClearFaults => msg_type::CLEAR_FAULTS,
        }
    }

    fn write_payload(&self, out: &mut [u8; MAX_PAYLOAD_LEN]) -> usize {
        let mut w = Writer { buf: out, len: 0 };
        match self {
            ToBoard::Hello(h) => {
                w.u8(h.protocol_version);
                w.u16(h.cmd_timeout_ms);
                w.u16(h.telemetry_rate_hz);
            }
            ToBoard::Drive(d) => {
                w.i16(unit_to_i16(d.duty));
                w.i16(unit_to_i16(d.steer_cmd));
                let mut flags = 0;
                if d.armed {
                    flags |= drive_flags::ARMED;
                }
                if d.ext_telemetry {
                    flags |= drive_flags::EXT_TELEMETRY;
                }
                w.u8(flags);
            }
            ToBoard::Arm { armed } => w.u8(u8::from(*armed)),
            ToBoard::Ping | ToBoard::ClearFaults => {}
        }
        w.len
    }

    fn read_payload(header: FrameHeader, payload: &[u8]) -> Result<Self, DecodeError> {
        let reader = |n| Reader::new(header, payload, n);
        Ok(match header.msg_type {
            msg_type::HELLO => {
                let mut r = reader(payload_len::HELLO)?;
                ToBoard::Hello(Hello {
                    protocol_version: r.u8()?,
                    cmd_timeout_ms: r.u16()?,
                    telemetry_rate_hz: r.u16()?,
                })
            }
            msg_type::DRIVE => {
                let mut r = reader(payload_len::DRIVE)?;
                let duty = i16_to_unit(r.i16()?);
                let steer_cmd = i16_to_unit(r.i16()?);
                // Reserved bits are ignored.
                let flags = r.u8()?;
                ToBoard::Drive(Drive {
                    duty,
                    steer_cmd,
                    armed: flags & drive_flags::ARMED != 0,
                    ext_telemetry: flags & drive_flags::EXT_TELEMETRY != 0,
                })
            }
            msg_type::ARM => {
                let mut r = reader(payload_len::ARM)?;
                let armed = match r.u8()? {
                    0 => false,
                    1 => true,
                    _ => {
                        return Err(DecodeError::InvalidField {
                            header,
                            field: "armed",
                        })
                    }
                };
                ToBoard::Arm { armed }
            }
            msg_type::PING => {
                reader(payload_len::PING)?;
                ToBoard::Ping
            }
            msg_type::CLEAR_FAULTS => {
                reader(payload_len::CLEAR_FAULTS)?;
                ToBoard::ClearFaults
            }
            _ => return Err(DecodeError::UnknownType { header }),
        })
    }
}

impl Message for FromBoard {
    fn msg_type(&self) -> u8 {
        match self {
            FromBoard::HelloAck(_) => msg_type::HELLO_ACK,
            FromBoard::Telemetry(_) => msg_type::TELEMETRY,
            FromBoard::Nack(_) => msg_type::NACK,
            FromBoard::Pong(_) => msg_type::PONG,
        }
    }

    fn write_payload(&self, out: &mut [u8; MAX_PAYLOAD_LEN]) -> usize {
        let mut w = Writer { buf: out, len: 0 };
        match self {
            FromBoard::HelloAck(a) => {
                w.u8(a.protocol_version);
                w.u32(a.board_id);
                w.u8(a.firmware.major);
                w.u8(a.firmware.minor);
                w.u8(a.firmware.patch);
                w.u16(a.encoder_cpr);
                w.u16(a.capabilities.bits());
                w.u16(a.cmd_timeout_ms);
                w.u16(a.telemetry_rate_hz);
                w.u16(scaled_u16(a.steer_limit_rad, RAD_SCALE));
            }
            FromBoard::Telemetry(t) => {
                w.u32(t.board_time_us);
                w.i32(t.enc_left);
                w.i32(t.enc_right);
                w.i16(scaled_i16(t.steer_angle_rad, RAD_SCALE));
                w.u16(scaled_u16(t.bus_voltage_v, VOLT_SCALE));
                w.i16(t.current_a.map_or(0, |a| scaled_i16(a, AMP_SCALE)));
                w.i16(unit_to_i16(t.duty_applied));
                w.u16(t.faults.bits());
                let mut s = 0;
                if t.armed {
                    s |= status::ARMED;
                }
                if t.current_a.is_some() {
                    s |= status::CURRENT_VALID;
                }
                if t.drive_wheel_rad_s.is_some() {
                    s |= status::DRIVE_SPEED_VALID;
                }
                if t.yaw_rate_rad_s.is_some() {
                    s |= status::GYRO_VALID;
                }
                w.u8(s);
                w.u16(t.last_cmd_seq);
                if t.has_extension() {
                    w.i16(
                        t.drive_wheel_rad_s
                            .map_or(0, |v| scaled_i16(v, WHEEL_RATE_SCALE)),
                    );
                    w.i16(
                        t.yaw_rate_rad_s
                            .map_or(0, |v| scaled_i16(v, YAW_RATE_SCALE)),
                    );
                    w.i16(t.imu_temp_c.map_or(0, |v| scaled_i16(v, TEMP_SCALE)));
                }
            }
            FromBoard::Nack(n) => {
                w.u16(n.rejected_seq);
                w.u8(n.rejected_type);
                w.u8(n.reason.code());
            }
            FromBoard::Pong(p) => {
                w.u16(p.ping_seq);
                w.u32(p.board_time_us);
            }
        }
        w.len
    }

    fn read_payload(header: FrameHeader, payload: &[u8]) -> Result<Self, DecodeError> {
        let reader = |n| Reader::new(header, payload, n);
        Ok(match header.msg_type {
            msg_type::HELLO_ACK => {
                let mut r = reader(payload_len::HELLO_ACK)?;
                FromBoard::HelloAck(HelloAck {
                    protocol_version: r.u8()?,
                    board_id: r.u32()?,
                    firmware: FirmwareVersion {
                        major: r.u8()?,
                        minor: r.u8()?,
                        patch: r.u8()?,
                    },
                    encoder_cpr: r.u16()?,
                    capabilities: Capabilities(r.u16()?),
                    cmd_timeout_ms: r.u16()?,
                    telemetry_rate_hz: r.u16()?,
                    steer_limit_rad: f32::from(r.u16()?) / RAD_SCALE,
                })
            }
            msg_type::TELEMETRY => {
                // The extension's layout when it is there: 25 bytes or 31.
                let ext = payload.len() == payload_len::TELEMETRY_EXT
                    && header.version == PROTOCOL_VERSION;
                let mut r = reader(if ext {
                    payload_len::TELEMETRY_EXT
                } else {
                    payload_len::TELEMETRY
                })?;
                let board_time_us = r.u32()?;
                let enc_left = r.i32()?;
                let enc_right = r.i32()?;
                let steer_angle_rad = f32::from(r.i16()?) / RAD_SCALE;
                let bus_voltage_v = f32::from(r.u16()?) / VOLT_SCALE;
                let current_raw = r.i16()?;
                let duty_applied = i16_to_unit(r.i16()?);
                let faults = FaultFlags(r.u16()?);
                let s = r.u8()?;
                let last_cmd_seq = r.u16()?;
                let (wheel_raw, yaw_raw, temp_raw) = if ext {
                    (r.i16()?, r.i16()?, r.i16()?)
                } else {
                    (0, 0, 0)
                };
                let gyro = ext && s & status::GYRO_VALID != 0;
                FromBoard::Telemetry(Telemetry {
                    board_time_us,
                    enc_left,
                    enc_right,
                    steer_angle_rad,
                    bus_voltage_v,
                    current_a: (s & status::CURRENT_VALID != 0)
                        .then(|| f32::from(current_raw) / AMP_SCALE),
                    duty_applied,
                    faults,
                    armed: s & status::ARMED != 0,
                    last_cmd_seq,
                    drive_wheel_rad_s: (ext && s & status::DRIVE_SPEED_VALID != 0)
                        .then(|| f32::from(wheel_raw) / WHEEL_RATE_SCALE),
                    yaw_rate_rad_s: gyro.then(|| f32::from(yaw_raw) / YAW_RATE_SCALE),
                    imu_temp_c: gyro.then(|| f32::from(temp_raw) / TEMP_SCALE),
                })
            }
            msg_type::NACK => {
                let mut r = reader(payload_len::NACK)?;
                FromBoard::Nack(Nack {
                    rejected_seq: r.u16()?,
                    rejected_type: r.u8()?,
                    reason: NackReason::from_code(r.u8()?),
                })
            }
            msg_type::PONG => {
                let mut r = reader(payload_len::PONG)?;
                FromBoard::Pong(Pong {
                    ping_seq: r.u16()?,
                    board_time_us: r.u32()?,
                })
            }
            _ => return Err(DecodeError::UnknownType { header }),
        })
    }
}

// ---------------------------------------------------------------------------
// Frames

/// Low-level: write `0x00 | COBS(header | payload | crc) | 0x00` into `out`
/// with an arbitrary version and type; returns the number of bytes written.
pub fn encode_raw_into(
    header: FrameHeader,
    payload: &[u8],
    out: &mut [u8],
) -> Result<usize, EncodeError> {
    if payload.len() > MAX_PAYLOAD_LEN {
        return Err(EncodeError::PayloadTooLong { len: payload.len() });
    }
    let body_len = HEADER_LEN + payload.len() + CRC_LEN;
    let needed = cobs::max_encoded_len(body_len) + 2;
    if out.len() < needed {
        return Err(EncodeError::BufferTooSmall {
            needed,
            got: out.len(),
        });
    }
    let mut body = [0u8; MAX_BODY_LEN];
    body[0] = header.version;
    body[1] = header.msg_type;
    body[2..4].copy_from_slice(&header.seq.to_le_bytes());
    body[HEADER_LEN..HEADER_LEN + payload.len()].copy_from_slice(payload);
    let crc_at = HEADER_LEN + payload.len();
    let crc = crc16(&body[..crc_at]);
    body[crc_at..crc_at + CRC_LEN].copy_from_slice(&crc.to_le_bytes());

    out[0] = DELIMITER;
    let n = cobs::encode(&body[..body_len], &mut out[1..needed - 1]).map_err(|_| {
        EncodeError::BufferTooSmall {
            needed,
            got: out.len(),
        }
    })?;
    out[1 + n] = DELIMITER;
    Ok(n + 2)
}

/// Encode `msg` with sequence number `seq` into `out` (at least
/// [`MAX_WIRE_LEN`] bytes always suffices); returns the bytes written.
pub fn encode_into<M: Message>(msg: &M, seq: u16, out: &mut [u8]) -> Result<usize, EncodeError> {
    let mut payload = [0u8; MAX_PAYLOAD_LEN];
    let len = msg.write_payload(&mut payload);
    let header = FrameHeader {
        version: PROTOCOL_VERSION,
        msg_type: msg.msg_type(),
        seq,
    };
    encode_raw_into(header, &payload[..len], out)
}

/// Encode `msg` with sequence number `seq` into a new vector: the complete
/// wire bytes, both delimiters included.
pub fn encode<M: Message>(msg: &M, seq: u16) -> Vec<u8> {
    let mut buf = vec![0u8; MAX_WIRE_LEN];
    match encode_into(msg, seq, &mut buf) {
        Ok(n) => buf.truncate(n),
        // Unreachable: every message fits MAX_WIRE_LEN.
        Err(_) => buf.clear(),
    }
    buf
}

/// Parse one un-stuffed frame body. Checks, in this order: length, CRC,
/// version (Hello/HelloAck are accepted from any version), type, payload.
pub fn decode_body<M: Message>(body: &[u8]) -> Result<(FrameHeader, M), DecodeError> {
    if body.len() < HEADER_LEN + CRC_LEN {
        return Err(DecodeError::TooShort { len: body.len() });
    }
    let (data, crc_bytes) = body.split_at(body.len() - CRC_LEN);
    let received = u16::from_le_bytes([crc_bytes[0], crc_bytes[1]]);
    let computed = crc16(data);
    if received != computed {
        return Err(DecodeError::Crc { received, computed });
    }
    let header = FrameHeader {
        version: data[0],
        msg_type: data[1],
        seq: u16::from_le_bytes([data[2], data[3]]),
    };
    if header.version != PROTOCOL_VERSION && !msg_type::is_version_frozen(header.msg_type) {
        return Err(DecodeError::Version { header });
    }
    let msg = M::read_payload(header, &data[HEADER_LEN..])?;
    Ok((header, msg))
}

/// Convenience sender state: hands out consecutive sequence numbers.
#[derive(Debug, Clone, Default)]
pub struct FrameEncoder {
    next_seq: u16,
}

impl FrameEncoder {
    /// Starts at sequence number 0.
    pub fn new() -> Self {
        Self::default()
    }

    pub fn starting_at(seq: u16) -> Self {
        FrameEncoder { next_seq: seq }
    }

    /// The sequence number the next frame will carry.
    pub fn next_seq(&self) -> u16 {
        self.next_seq
    }

    /// Encode `msg` with the next sequence number; returns (seq, wire bytes).
    pub fn encode<M: Message>(&mut self, msg: &M) -> (u16, Vec<u8>) {
        let seq = self.next_seq;
        self.next_seq = seq.wrapping_add(1);
        (seq, encode(msg, seq))
    }

    /// Encode into a caller buffer; the sequence number advances only on success.
    pub fn encode_into<M: Message>(
        &mut self,
        msg: &M,
        out: &mut [u8],
    ) -> Result<(u16, usize), EncodeError> {
        let seq = self.next_seq;
        let n = encode_into(msg, seq, out)?;
        self.next_seq = seq.wrapping_add(1);
        Ok((seq, n))
    }
}

#[cfg(test)]
pub(crate) mod strategies {
    //! proptest strategies for messages whose fields are exactly
    //! representable, so that decode(encode(m)) == m.
    use super::*;
    use proptest::prelude::*;

    fn unit() -> impl Strategy<Value = f32> {
        (-32767i16..=32767).prop_map(i16_to_unit)
    }

    pub fn to_board() -> impl Strategy<Value = ToBoard> {
        prop_oneof![
            (any::<u8>(), any::<u16>(), any::<u16>()).prop_map(|(v, t, r)| ToBoard::Hello(Hello {
                protocol_version: v,
                cmd_timeout_ms: t,
                telemetry_rate_hz: r,
            })),
            (unit(), unit(), any::<bool>(), any::<bool>()).prop_map(
                |(duty, steer_cmd, armed, ext_telemetry)| ToBoard::Drive(Drive {
                    duty,
                    steer_cmd,
                    armed,
                    ext_telemetry,
                })
            ),
            any::<bool>().prop_map(|armed| ToBoard::Arm { armed }),
            Just(ToBoard::Ping),
            Just(ToBoard::ClearFaults),
        ]
    }

    pub fn from_board() -> impl Strategy<Value = FromBoard> {
        let hello_ack = (
            any::<u8>(),
            any::<u32>(),
            any::<[u8; 3]>(),
            any::<u16>(),
            any::<u16>(),
            any::<(u16, u16)>(),
            any::<u16>(),
        )
            .prop_map(|(v, id, fw, cpr, caps, (t, r), lim)| {
                FromBoard::HelloAck(HelloAck {
                    protocol_version: v,
                    board_id: id,
                    firmware: FirmwareVersion {
                        major: fw[0],
                        minor: fw[1],
                        patch: fw[2],
                    },
                    encoder_cpr: cpr,
                    capabilities: Capabilities(caps),
                    cmd_timeout_ms: t,
                    telemetry_rate_hz: r,
                    steer_limit_rad: f32::from(lim) / 10_000.0,
                })
            });
        let telemetry = (
            any::<u32>(),
            any::<(i32, i32)>(),
            any::<i16>(),
            any::<u16>(),
            proptest::option::of(any::<i16>()),
            unit(),
            any::<u16>(),
            any::<bool>(),
            any::<u16>(),
            proptest::option::of(any::<i16>()),
            proptest::option::of(any::<(i16, i16)>()),
        )
            .prop_map(|(t, (l, r), st, v, i, d, f, armed, seq, hall, gyro)| {
                FromBoard::Telemetry(Telemetry {
                    board_time_us: t,
                    enc_left: l,
                    enc_right: r,
                    steer_angle_rad: f32::from(st) / 10_000.0,
                    bus_voltage_v: f32::from(v) / 1_000.0,
                    current_a: i.map(|i| f32::from(i) / 100.0),
                    duty_applied: d,
                    faults: FaultFlags(f),
                    armed,
                    last_cmd_seq: seq,
                    drive_wheel_rad_s: hall.map(|w| f32::from(w) / 100.0),
                    yaw_rate_rad_s: gyro.map(|(w, _)| f32::from(w) / 10_000.0),
                    imu_temp_c: gyro.map(|(_, c)| f32::from(c) / 100.0),
                })
            });
        prop_oneof![
            hello_ack,
            telemetry,
            (any::<u16>(), any::<u8>(), any::<u8>()).prop_map(|(s, t, r)| FromBoard::Nack(Nack {
                rejected_seq: s,
                rejected_type: t,
                reason: NackReason::from_code(r),
            })),
            (any::<u16>(), any::<u32>()).prop_map(|(s, t)| FromBoard::Pong(Pong {
                ping_seq: s,
                board_time_us: t,
            })),
        ]
    }
}

#[cfg(test)]
pub(crate) mod golden {
    //! The worked examples of docs/motor-board-protocol.md, byte for byte.
    use super::*;

    /// Hello, seq 0: protocol 1, timeout 200 ms, telemetry 50 Hz.
    pub const HELLO_WIRE: &[u8] = &[
        0x00, 0x03, 0x01, 0x01, 0x01, 0x03, 0x01, 0xC8, 0x02, 0x32, 0x03, 0x43, 0x4B, 0x00,
    ];
    pub const HELLO_BODY: &[u8] = &[
        0x01, 0x01, 0x00, 0x00, 0x01, 0xC8, 0x00, 0x32, 0x00, 0x43, 0x4B,
    ];

    /// Drive, seq 7: duty 0.25, steer −0.5, armed.
    pub const DRIVE_WIRE: &[u8] = &[
        0x00, 0x04, 0x01, 0x02, 0x07, 0x01, 0x02, 0x20, 0x05, 0xC0, 0x01, 0x88, 0x54, 0x00,
    ];
    pub const DRIVE_BODY: &[u8] = &[
        0x01, 0x02, 0x07, 0x00, 0x00, 0x20, 0x00, 0xC0, 0x01, 0x88, 0x54,
    ];

    /// HelloAck, seq 0.
    pub const HELLO_ACK_WIRE: &[u8] = &[
        0x00, 0x03, 0x01, 0x81, 0x01, 0x09, 0x01, 0x78, 0x56, 0x34, 0x12, 0x01, 0x02, 0x03, 0x03,
        0x10, 0x07, 0x02, 0xC8, 0x02, 0x32, 0x05, 0x70, 0x17, 0x39, 0x9C, 0x00,
    ];

    /// Telemetry, seq 256.
    pub const TELEMETRY_WIRE: &[u8] = &[
        0x00, 0x03, 0x01, 0x82, 0x05, 0x01, 0x40, 0x42, 0x0F, 0x03, 0xD2, 0x04, 0x01, 0x0A, 0xFE,
        0xFF, 0xFF, 0xFF, 0xE8, 0x03, 0x38, 0x31, 0x96, 0x01, 0x02, 0x20, 0x01, 0x03, 0x03, 0x07,
        0x03, 0xB0, 0xE2, 0x00,
    ];
    pub const TELEMETRY_BODY: &[u8] = &[
        0x01, 0x82, 0x00, 0x01, 0x40, 0x42, 0x0F, 0x00, 0xD2, 0x04, 0x00, 0x00, 0xFE, 0xFF, 0xFF,
        0xFF, 0xE8, 0x03, 0x38, 0x31, 0x96, 0x00, 0x00, 0x20, 0x00, 0x00, 0x03, 0x07, 0x00, 0xB0,
        0xE2,
    ];

    pub fn hello() -> ToBoard {
        ToBoard::Hello(Hello {
            protocol_version: 1,
            cmd_timeout_ms: 200,
            telemetry_rate_hz: 50,
        })
    }

    pub fn drive() -> ToBoard {
        ToBoard::Drive(Drive {
            duty: 0.25,
            steer_cmd: -0.5,
            armed: true,
            ext_telemetry: false,
        })
    }

    pub fn hello_ack() -> FromBoard {
        FromBoard::HelloAck(HelloAck {
            protocol_version: 1,
            board_id: 0x1234_5678,
            firmware: FirmwareVersion {
                major: 1,
                minor: 2,
                patch: 3,
            },
            encoder_cpr: 4096,
            capabilities: Capabilities::CAN_REVERSE
                | Capabilities::HAS_CURRENT_SENSOR
                | Capabilities::HAS_STEER_FEEDBACK,
            cmd_timeout_ms: 200,
            telemetry_rate_hz: 50,
            steer_limit_rad: 0.6,
        })
    }

    /// `telemetry()` as the receiver sees it (duty quantised).
    pub fn telemetry_decoded() -> FromBoard {
        match telemetry() {
            FromBoard::Telemetry(t) => FromBoard::Telemetry(Telemetry {
                duty_applied: i16_to_unit(8192),
                ..t
            }),
            other => other,
        }
    }

    pub fn telemetry() -> FromBoard {
        FromBoard::Telemetry(Telemetry {
            board_time_us: 1_000_000,
            enc_left: 1234,
            enc_right: -2,
            steer_angle_rad: 0.1,
            bus_voltage_v: 12.6,
            current_a: Some(1.5),
            duty_applied: 0.25,
            faults: FaultFlags::empty(),
            armed: true,
            last_cmd_seq: 7,
            drive_wheel_rad_s: None,
            yaw_rate_rad_s: None,
            imu_temp_c: None,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::golden::*;
    use super::*;
    use proptest::prelude::*;

    /// The simulated bus voltage can never exceed what the telemetry frame
    /// carries (u16 in mV): above it, the board would report 65.5 V while
    /// the simulator drives with more, and the battery failsafe would see a
    /// voltage that is not the rover's.
    #[test]
    fn the_simulated_bus_voltage_fits_the_telemetry_field() {
        let def = crate::params::P::SIM_BATT_V.def();
        assert!(
            f64::from(u16::MAX) / f64::from(VOLT_SCALE) >= def.max,
            "{}",
            def.max
        );
    }

    /// Strip the delimiters and undo COBS.
    fn body_of(wire: &[u8]) -> Vec<u8> {
        assert_eq!(wire.first(), Some(&0));
        assert_eq!(wire.last(), Some(&0));
        let mut out = vec![0u8; wire.len()];
        let n = cobs::decode(&wire[1..wire.len() - 1], &mut out).unwrap();
        out.truncate(n);
        out
    }

    fn decode_wire<M: Message>(wire: &[u8]) -> Result<(FrameHeader, M), DecodeError> {
        decode_body(&body_of(wire))
    }

    fn close(a: f32, b: f32, tol: f32) -> bool {
        (a - b).abs() <= tol
    }

    #[test]
    fn golden_hello() {
        assert_eq!(encode(&hello(), 0), HELLO_WIRE);
        assert_eq!(body_of(HELLO_WIRE), HELLO_BODY);
        assert_eq!(crc16(&HELLO_BODY[..9]), 0x4B43);
        let (h, m) = decode_wire::<ToBoard>(HELLO_WIRE).unwrap();
        assert_eq!(
            h,
            FrameHeader {
                version: 1,
                msg_type: msg_type::HELLO,
                seq: 0
            }
        );
        assert_eq!(m, hello());
    }

    #[test]
    fn golden_drive() {
        assert_eq!(encode(&drive(), 7), DRIVE_WIRE);
        assert_eq!(body_of(DRIVE_WIRE), DRIVE_BODY);
        assert_eq!(crc16(&DRIVE_BODY[..9]), 0x5488);
        let (h, m) = decode_wire::<ToBoard>(DRIVE_WIRE).unwrap();
        assert_eq!(h.seq, 7);
        let ToBoard::Drive(d) = m else {
            panic!("not a Drive: {m:?}")
        };
        assert_eq!(d.duty, 8192.0 / 32767.0);
        assert_eq!(d.steer_cmd, -16384.0 / 32767.0);
        assert!(d.armed);
    }

    #[test]
    fn golden_hello_ack() {
        assert_eq!(encode(&hello_ack(), 0), HELLO_ACK_WIRE);
        let (_, m) = decode_wire::<FromBoard>(HELLO_ACK_WIRE).unwrap();
        assert_eq!(m, hello_ack());
    }

    #[test]
    fn golden_telemetry() {
        assert_eq!(encode(&telemetry(), 256), TELEMETRY_WIRE);
        assert_eq!(body_of(TELEMETRY_WIRE), TELEMETRY_BODY);
        assert_eq!(crc16(&TELEMETRY_BODY[..29]), 0xE2B0);
        let (h, m) = decode_wire::<FromBoard>(TELEMETRY_WIRE).unwrap();
        assert_eq!(h.seq, 256);
        let FromBoard::Telemetry(t) = m else {
            panic!("not Telemetry: {m:?}")
        };
        assert_eq!(t.board_time_us, 1_000_000);
        assert_eq!((t.enc_left, t.enc_right), (1234, -2));
        assert_eq!(t.steer_angle_rad, 0.1);
        assert_eq!(t.bus_voltage_v, 12.6);
        assert_eq!(t.current_a, Some(1.5));
        assert!(close(t.duty_applied, 0.25, 1e-4));
        assert_eq!(t.faults, FaultFlags::empty());
        assert!(t.armed);
        assert_eq!(t.last_cmd_seq, 7);
    }

    /// The protocol document shows the same bytes as these tests.
    #[test]
    fn document_examples_match_golden_vectors() {
        let doc = include_str!("../../docs/motor-board-protocol.md");
        let hex = |b: &[u8]| {
            b.iter()
                .map(|x| format!("{x:02X}"))
                .collect::<Vec<_>>()
                .join(" ")
        };
        let hello_ack_body = body_of(HELLO_ACK_WIRE);
        for (name, bytes, prefix) in [
            ("Hello body", HELLO_BODY, "body: "),
            ("Hello wire", HELLO_WIRE, "wire: "),
            ("Drive body", DRIVE_BODY, "body: "),
            ("Drive wire", DRIVE_WIRE, "wire: "),
            ("HelloAck body", hello_ack_body.as_slice(), "body: "),
            ("HelloAck wire", HELLO_ACK_WIRE, "wire: "),
            ("Telemetry body", TELEMETRY_BODY, "body: "),
            ("Telemetry wire", TELEMETRY_WIRE, "wire: "),
        ] {
            let line = format!("{prefix}{}\n", hex(bytes));
            assert!(
                doc.contains(&line),
                "{name} missing from the document: {line}"
            );
        }
        for (crc, body) in [
            (0x4B43, HELLO_BODY),
            (0x5488, DRIVE_BODY),
            (0x9C39, hello_ack_body.as_slice()),
            (0xE2B0, TELEMETRY_BODY),
        ] {
            assert_eq!(crc16(&body[..body.len() - 2]), crc);
            assert!(doc.contains(&format!("CRC {crc:#06X}").replace("0X", "0x")));
        }
        assert!(doc.contains("0x29B1"));
    }

    #[test]
    fn payload_lengths_match_table() {
        let cases: Vec<(u8, usize, Vec<u8>)> = vec![
            (msg_type::HELLO, payload_len::HELLO, encode(&hello(), 0)),
            (msg_type::DRIVE, payload_len::DRIVE, encode(&drive(), 0)),
            (
                msg_type::ARM,
                payload_len::ARM,
                encode(&ToBoard::Arm { armed: true }, 0),
            ),
            (msg_type::PING, payload_len::PING, encode(&ToBoard::Ping, 0)),
            (
                msg_type::CLEAR_FAULTS,
                payload_len::CLEAR_FAULTS,
                encode(&ToBoard::ClearFaults, 0),
            ),
            (
                msg_type::HELLO_ACK,
                payload_len::HELLO_ACK,
                encode(&hello_ack(), 0),
            ),
            (
                msg_type::TELEMETRY,
                payload_len::TELEMETRY,
                encode(&telemetry(), 0),
            ),
        ];
        for (t, len, wire) in cases {
            let body = body_of(&wire);
            assert_eq!(body[1], t);
            assert_eq!(body.len(), HEADER_LEN + len + CRC_LEN, "type {t:#04x}");
            assert!(wire.len() <= MAX_WIRE_LEN);
        }
        assert_eq!(MAX_BODY_LEN, 64);
        assert_eq!(MAX_ENCODED_LEN, 65);
        assert_eq!(MAX_WIRE_LEN, 67);
    }

    #[test]
    fn every_message_round_trips() {
        let to: Vec<ToBoard> = vec![
            hello(),
            drive(),
            ToBoard::Drive(Drive {
                duty: -1.0,
                steer_cmd: 1.0,
                armed: false,
                ext_telemetry: false,
            }),
            ToBoard::Arm { armed: true },
            ToBoard::Arm { armed: false },
            ToBoard::Ping,
            ToBoard::ClearFaults,
        ];
        for (i, m) in to.iter().enumerate() {
            let (h, back) = decode_wire::<ToBoard>(&encode(m, i as u16)).unwrap();
            assert_eq!(h.seq, i as u16);
            assert_eq!(h.msg_type, m.msg_type());
            let again = encode(&back, i as u16);
            assert_eq!(again, encode(m, i as u16), "{m:?}");
        }
        let from: Vec<FromBoard> = vec![
            hello_ack(),
            telemetry(),
            FromBoard::Telemetry(Telemetry {
                current_a: None,
                faults: FaultFlags::WATCHDOG_TRIPPED | FaultFlags::BOARD_RESET,
                armed: false,
                ..match telemetry() {
                    FromBoard::Telemetry(t) => t,
                    _ => unreachable!(),
                }
            }),
            FromBoard::Nack(Nack {
                rejected_seq: 0xBEEF,
                rejected_type: msg_type::ARM,
                reason: NackReason::FaultsActive,
            }),
            FromBoard::Nack(Nack {
                rejected_seq: 1,
                rejected_type: 0x7E,
                reason: NackReason::Other(200),
            }),
            FromBoard::Pong(Pong {
                ping_seq: 65535,
                board_time_us: u32::MAX,
            }),
        ];
        for m in &from {
            let wire = encode(m, 65535);
            let (_, back) = decode_wire::<FromBoard>(&wire).unwrap();
            assert_eq!(back.msg_type(), m.msg_type());
            assert_eq!(encode(&back, 65535), wire, "{m:?}");
        }
    }

    #[test]
    fn scaling_saturates_and_rejects_nan() {
        assert_eq!(unit_to_i16(1.0), 32767);
        assert_eq!(unit_to_i16(-1.0), -32767);
        assert_eq!(unit_to_i16(7.0), 32767);
        assert_eq!(unit_to_i16(-7.0), -32767);
        assert_eq!(unit_to_i16(f32::NAN), 0);
        assert_eq!(unit_to_i16(f32::INFINITY), 32767);
        assert_eq!(i16_to_unit(-32768), -1.0);
        assert_eq!(i16_to_unit(32767), 1.0);
        assert_eq!(scaled_i16(10.0, RAD_SCALE), i16::MAX);
        assert_eq!(scaled_u16(-3.0, VOLT_SCALE), 0);
        assert_eq!(scaled_u16(100.0, VOLT_SCALE), u16::MAX);
        // NaN duty is sent as zero duty.
        let nan = ToBoard::Drive(Drive {
            duty: f32::NAN,
            steer_cmd: f32::NAN,
            armed: true,
            ext_telemetry: false,
        });
        let body = body_of(&encode(&nan, 0));
        assert_eq!(&body[4..8], &[0, 0, 0, 0]);
    }

    #[test]
    fn version_mismatch() {
        let mut buf = [0u8; MAX_WIRE_LEN];
        // Drive of version 2: rejected.
        let h2 = FrameHeader {
            version: 2,
            msg_type: msg_type::DRIVE,
            seq: 3,
        };
        let n = encode_raw_into(h2, &[0, 0, 0, 0, 0], &mut buf).unwrap();
        assert_eq!(
            decode_wire::<ToBoard>(&buf[..n]),
            Err(DecodeError::Version { header: h2 })
        );
        // Hello of version 2 with an appended field: accepted, extra ignored.
        let h2 = FrameHeader {
            version: 2,
            msg_type: msg_type::HELLO,
            seq: 0,
        };
        let n = encode_raw_into(h2, &[2, 0xC8, 0, 0x32, 0, 0xAA, 0xBB], &mut buf).unwrap();
        let (h, m) = decode_wire::<ToBoard>(&buf[..n]).unwrap();
        assert_eq!(h.version, 2);
        assert_eq!(
            m,
            ToBoard::Hello(Hello {
                protocol_version: 2,
                cmd_timeout_ms: 200,
                telemetry_rate_hz: 50
            })
        );
        // ...but in our own version the length must be exact.
        let h1 = FrameHeader { version: 1, ..h2 };
        let n = encode_raw_into(h1, &[1, 0xC8, 0, 0x32, 0, 0xAA], &mut buf).unwrap();
        assert_eq!(
            decode_wire::<ToBoard>(&buf[..n]),
            Err(DecodeError::Length {
                header: h1,
                expected: 5,
                got: 6
            })
        );
        // A version-2 HelloAck too short for the frozen prefix.
        let h = FrameHeader {
            version: 2,
            msg_type: msg_type::HELLO_ACK,
            seq: 0,
        };
        let n = encode_raw_into(h, &[2, 1, 2, 3], &mut buf).unwrap();
        assert!(matches!(
            decode_wire::<FromBoard>(&buf[..n]),
            Err(DecodeError::Length { .. })
        ));
    }

    #[test]
    fn wrong_direction_and_bad_fields() {
        assert!(matches!(
            decode_wire::<FromBoard>(DRIVE_WIRE),
            Err(DecodeError::UnknownType { header }) if header.msg_type == msg_type::DRIVE
        ));
        assert!(matches!(
            decode_wire::<ToBoard>(TELEMETRY_WIRE),
            Err(DecodeError::UnknownType { .. })
        ));
        let mut buf = [0u8; MAX_WIRE_LEN];
        let h = FrameHeader {
            version: 1,
            msg_type: msg_type::ARM,
            seq: 9,
        };
        let n = encode_raw_into(h, &[2], &mut buf).unwrap();
        assert_eq!(
            decode_wire::<ToBoard>(&buf[..n]),
            Err(DecodeError::InvalidField {
                header: h,
                field: "armed"
            })
        );
        // Reserved Drive flag bits are ignored.
        let h = FrameHeader {
            msg_type: msg_type::DRIVE,
            ..h
        };
        let n = encode_raw_into(h, &[0, 0, 0, 0, 0xFE], &mut buf).unwrap();
        assert!(matches!(
            decode_wire::<ToBoard>(&buf[..n]),
            Ok((_, ToBoard::Drive(Drive { armed: false, .. })))
        ));
        assert_eq!(
            decode_body::<ToBoard>(&[1, 2, 3, 4, 5]),
            Err(DecodeError::TooShort { len: 5 })
        );
    }

    #[test]
    fn encode_errors() {
        let mut small = [0u8; 10];
        assert_eq!(
            encode_into(&drive(), 0, &mut small),
            Err(EncodeError::BufferTooSmall {
                needed: 14,
                got: 10
            })
        );
        let h = FrameHeader {
            version: 1,
            msg_type: 0x7F,
            seq: 0,
        };
        let mut buf = [0u8; 100];
        assert_eq!(
            encode_raw_into(h, &[1u8; MAX_PAYLOAD_LEN + 1], &mut buf),
            Err(EncodeError::PayloadTooLong {
                len: MAX_PAYLOAD_LEN + 1
            })
        );
        // The largest payload still fits MAX_WIRE_LEN.
        let n = encode_raw_into(h, &[1u8; MAX_PAYLOAD_LEN], &mut buf).unwrap();
        assert!(n <= MAX_WIRE_LEN);
    }

    #[test]
    fn frame_encoder_counts_and_wraps() {
        let mut enc = FrameEncoder::starting_at(65535);
        let (s0, w0) = enc.encode(&ToBoard::Ping);
        let (s1, _) = enc.encode(&ToBoard::Ping);
        assert_eq!((s0, s1, enc.next_seq()), (65535, 0, 1));
        assert_eq!(decode_wire::<ToBoard>(&w0).unwrap().0.seq, 65535);
        let mut small = [0u8; 4];
        assert!(enc.encode_into(&ToBoard::Ping, &mut small).is_err());
        assert_eq!(enc.next_seq(), 1);
    }

    #[test]
    fn flag_helpers() {
        let f = FaultFlags::OVERCURRENT | FaultFlags::WATCHDOG_TRIPPED;
        assert_eq!(f.bits(), 0b1001);
        assert!(f.contains(FaultFlags::WATCHDOG_TRIPPED));
        assert!(!f.contains(FaultFlags::OVERCURRENT | FaultFlags::ESTOP));
        assert!(f.intersects(FaultFlags::OVERCURRENT | FaultFlags::ESTOP));
        assert_eq!(
            f.names().collect::<Vec<_>>(),
            ["OVERCURRENT", "WATCHDOG_TRIPPED"]
        );
        let mut g = f;
        g.remove(FaultFlags::OVERCURRENT);
        assert_eq!(g, FaultFlags::WATCHDOG_TRIPPED);
        assert_eq!(FaultFlags::BOARD_RESET.bits(), 1 << 9);
        assert_eq!(Capabilities::HAS_TEMP_SENSOR.bits(), 1 << 4);
        for c in 0..=255u8 {
            assert_eq!(NackReason::from_code(c).code(), c);
        }
    }

    proptest! {
        #[test]
        fn to_board_round_trips(m in strategies::to_board(), seq in any::<u16>()) {
            let wire = encode(&m, seq);
            prop_assert!(wire.len() <= MAX_WIRE_LEN);
            let (h, back) = decode_wire::<ToBoard>(&wire).unwrap();
            prop_assert_eq!(h.seq, seq);
            prop_assert_eq!(back, m);
        }

        #[test]
        fn from_board_round_trips(m in strategies::from_board(), seq in any::<u16>()) {
            let wire = encode(&m, seq);
            prop_assert!(wire.len() <= MAX_WIRE_LEN);
            let (h, back) = decode_wire::<FromBoard>(&wire).unwrap();
            prop_assert_eq!(h.seq, seq);
            prop_assert_eq!(back, m);
        }

        #[test]
        fn decode_body_never_panics(body in proptest::collection::vec(any::<u8>(), 0..80)) {
            let _ = decode_body::<ToBoard>(&body);
            let _ = decode_body::<FromBoard>(&body);
        }
    }
}
