//! Commands the dialect cannot decode.
//!
//! The `mavlink` crate refuses a payload with an enum value it does not
//! know (a command id from a newer dialect, an unknown frame). A ground
//! station that sent one would wait and retry in vain, so the command id
//! is read from the raw payload and answered with exactly one
//! `COMMAND_ACK` `MAV_RESULT_UNSUPPORTED`.

use super::frame::Frame;
use super::mav::*;
use super::signing::Signing;
use mavlink::MavHeader;

/// COMMAND_INT (#75) and COMMAND_LONG (#76) both carry `command` (u16) at
/// payload bytes 28–29 and the target at 30–31.
const COMMAND_INT_ID: u32 = 75;
const COMMAND_LONG_ID: u32 = 76;
const COMMAND_AT: usize = 28;
/// COMMAND_ACK's payload starts with `command` (u16).
const ACK_COMMAND_AT: usize = 0;

/// A command read from the raw payload of a COMMAND_LONG / COMMAND_INT.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RawCommand {
    pub command: u16,
    pub target_system: u8,
    pub target_component: u8,
}

impl RawCommand {
    /// The command of a COMMAND_LONG / COMMAND_INT frame (trailing zeros of
    /// MAVLink 2 restored); `None` for any other message.
    pub fn parse(frame: &Frame) -> Option<RawCommand> {
        if frame.msgid != COMMAND_INT_ID && frame.msgid != COMMAND_LONG_ID {
            return None;
        }
        let p = frame.payload();
        let byte = |i: usize| p.get(i).copied().unwrap_or(0);
        Some(RawCommand {
            command: u16::from_le_bytes([byte(COMMAND_AT), byte(COMMAND_AT + 1)]),
            target_system: byte(COMMAND_AT + 2),
            target_component: byte(COMMAND_AT + 3),
        })
    }
}

/// The one COMMAND_ACK `MAV_RESULT_UNSUPPORTED` for a command the dialect
/// cannot decode, signed as the link requires. It is built with a
/// placeholder command and the real id written into its payload (the enum
/// cannot hold it).
pub fn unsupported_ack(
    cmd: &RawCommand,
    from: MavHeader,
    ours: MavHeader,
    signing: &mut Signing,
) -> Vec<u8> {
    let ack = MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
        command: MavCmd::MAV_CMD_NAV_WAYPOINT,
        result: MavResult::MAV_RESULT_UNSUPPORTED,
        progress: 0,
        result_param2: 0,
        target_system: from.system_id as u8,
        target_component: from.component_id,
    });
    signing.encode_patched(ours, &ack, ACK_COMMAND_AT, &cmd.command.to_le_bytes())
}
