//! Frames the dialect cannot decode, and the one entry point that routes
//! and handles a received frame.
//!
//! The `mavlink` crate refuses a payload with an enum value it does not
//! know (a command id from a newer dialect, an unknown frame). A ground
//! station that sent one would wait and retry in vain, so the command id
//! is read from the raw payload and answered with exactly one
//! `COMMAND_ACK` `MAV_RESULT_UNSUPPORTED`.

use super::frame::Frame;
use super::mav::*;
use super::mission::WireItem;
use super::server::{Dest, Effect, GcsServer, LinkId, Outgoing};
use crate::vehicle::Autopilot;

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

impl GcsServer {
    /// Route one received (and signature-checked) frame and act on it if
    /// it is for us: mission items from their raw payload, other messages
    /// decoded, and commands the dialect cannot decode answered as
    /// unsupported.
    #[allow(clippy::too_many_arguments)]
    pub fn dispatch(
        &mut self,
        now_s: f64,
        link: LinkId,
        frame: &Frame,
        our_sysid: u8,
        ap: &mut Autopilot,
        out: &mut Vec<Outgoing>,
        effects: &mut Vec<Effect>,
    ) {
        let msg = frame.decode();
        if !self.route(link, frame, msg.as_ref(), our_sysid, out) {
            return;
        }
        if let Some(w) = WireItem::parse(frame) {
            self.handle_mission_item(now_s, link, frame.header, &w, ap, out);
        } else if let Some(m) = msg {
            self.handle(now_s, link, frame.header, &m, ap, out, effects);
        } else {
            self.handle_undecoded(link, frame, ap, out);
        }
    }

    /// A frame addressed to us that the dialect could not decode.
    pub fn handle_undecoded(
        &mut self,
        link: LinkId,
        frame: &Frame,
        ap: &mut Autopilot,
        out: &mut Vec<Outgoing>,
    ) {
        let Some(cmd) = RawCommand::parse(frame) else {
            return;
        };
        if !self.control_allowed(frame.header, ap) {
            return;
        }
        tracing::debug!(
            "command {} from {}/{} is outside the dialect: unsupported",
            cmd.command,
            frame.header.system_id,
            frame.header.component_id
        );
        // The ACK is built with a placeholder command and the real id
        // written into its payload (the enum cannot hold it).
        let ack = MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
            command: MavCmd::MAV_CMD_NAV_WAYPOINT,
            result: MavResult::MAV_RESULT_UNSUPPORTED,
            progress: 0,
            result_param2: 0,
            target_system: frame.header.system_id as u8,
            target_component: frame.header.component_id,
        });
        let h = self.header(ap);
        out.push(Outgoing {
            dest: Dest::Link(link),
            bytes: self
                .signing
                .encode_patched(h, &ack, ACK_COMMAND_AT, &cmd.command.to_le_bytes()),
            class: super::server::Traffic::Reply,
        });
    }
}
