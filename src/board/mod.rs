//! Sans-IO codec for the serial protocol between trikepilot and the motor
//! board (BLDC drive motor, steering actuator, rear wheel encoders, bus
//! voltage). No I/O, no clock, no threads: callers feed received bytes to a
//! [`FrameDecoder`] and write the bytes [`encode`] returns.
//!
//! The same code serves both ends: the autopilot encodes [`ToBoard`] and
//! decodes [`FromBoard`], a (simulated) board the other way round.
//! `docs/motor-board-protocol.md` specifies the protocol.

pub mod cobs;
pub mod crc;
pub mod decoder;
pub mod link;
pub mod protocol;
pub mod sim_board;

pub use decoder::{Decoded, DecoderStats, FrameDecoder, Frames, FromBoardDecoder, ToBoardDecoder};
pub use link::{BoardInfo, BoardLink, LinkConfig, LinkState, LinkStats, LostReason};
pub use protocol::{
    decode_body, encode, encode_into, encode_raw_into, i16_to_unit, msg_type, payload_len,
    unit_to_i16, Capabilities, DecodeError, Drive, EncodeError, FaultFlags, FirmwareVersion,
    FrameEncoder, FrameHeader, FromBoard, Hello, HelloAck, Message, Nack, NackReason, Pong,
    Telemetry, ToBoard, CRC_LEN, DEFAULT_CMD_TIMEOUT_MS, DEFAULT_TELEMETRY_RATE_HZ, DELIMITER,
    HEADER_LEN, HELLO_RETRY_MS, MAX_BODY_LEN, MAX_CMD_TIMEOUT_MS, MAX_ENCODED_LEN, MAX_PAYLOAD_LEN,
    MAX_WIRE_LEN, MIN_CMD_TIMEOUT_MS, PROTOCOL_VERSION,
};
pub use sim_board::{FaultInjection, SimBoard, SimBoardConfig, SimBoardStats};
