//! MAVLink framing as a streaming, sans-IO parser: bytes in, complete and
//! CRC-checked frames out. It resynchronises after garbage by scanning for
//! the next start byte, keeps a bounded buffer, and counts what it drops.

use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::{MavHeader, MavlinkVersion, Message};

const STX_V1: u8 = 0xFE;
const STX_V2: u8 = 0xFD;
const SIGNED_FLAG: u8 = 0x01;
const SIGNATURE_LEN: usize = 13;
/// Largest possible frame (v2, 255-byte payload, signed).
pub const MAX_FRAME: usize = 10 + 255 + 2 + SIGNATURE_LEN;

/// One complete, CRC-valid frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    pub version: MavlinkVersion,
    pub header: MavHeader,
    pub msgid: u32,
    /// The whole frame as received (for forwarding and signature checks).
    pub raw: Vec<u8>,
    pub signed: bool,
}

impl Frame {
    fn payload_range(&self) -> std::ops::Range<usize> {
        match self.version {
            MavlinkVersion::V1 => 6..6 + self.raw[1] as usize,
            MavlinkVersion::V2 => 10..10 + self.raw[1] as usize,
        }
    }

    pub fn payload(&self) -> &[u8] {
        &self.raw[self.payload_range()]
    }

    /// Decode the payload (None if the dialect does not know it or a field is invalid).
    pub fn decode(&self) -> Option<MavMessage> {
        MavMessage::parse(self.version, self.msgid, self.payload()).ok()
    }

    /// (target system, target component) read from the payload, for routing
    /// messages we cannot decode.
    pub fn target(&self, msg: Option<&MavMessage>) -> (Option<u8>, Option<u8>) {
        match msg {
            Some(m) => (m.target_system_id(), m.target_component_id()),
            // MISSION_ITEM / MISSION_ITEM_INT carry their target at bytes 32–33.
            None if self.msgid == 39 || self.msgid == 73 => {
                let p = self.payload();
                (
                    Some(p.get(32).copied().unwrap_or(0)),
                    Some(p.get(33).copied().unwrap_or(0)),
                )
            }
            // COMMAND_INT / COMMAND_LONG (an out-of-dialect command id) at 30–31.
            None if self.msgid == 75 || self.msgid == 76 => {
                let p = self.payload();
                (
                    Some(p.get(30).copied().unwrap_or(0)),
                    Some(p.get(31).copied().unwrap_or(0)),
                )
            }
            None => (None, None),
        }
    }
}

/// Counters of what the parser dropped.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ParserStats {
    pub frames: u64,
    pub crc_errors: u64,
    pub unknown_ids: u64,
    pub bytes_discarded: u64,
}

/// Streaming parser.
#[derive(Debug, Default)]
pub struct FrameParser {
    buf: Vec<u8>,
    pub stats: ParserStats,
}

impl FrameParser {
    pub fn new() -> Self {
        FrameParser {
            buf: Vec::with_capacity(2 * MAX_FRAME),
            stats: ParserStats::default(),
        }
    }

    /// Bytes held waiting for the rest of a frame (bounded by two frames).
    pub fn buffered(&self) -> usize {
        self.buf.len()
    }

    /// Feed bytes; complete frames are appended to `out`.
    pub fn push(&mut self, bytes: &[u8], out: &mut Vec<Frame>) {
        for chunk in bytes.chunks(MAX_FRAME) {
            self.buf.extend_from_slice(chunk);
            self.drain(out);
        }
    }

    fn drain(&mut self, out: &mut Vec<Frame>) {
        let mut start = 0;
        loop {
            // Find the next start byte.
            let Some(off) = self.buf[start..]
                .iter()
                .position(|b| *b == STX_V1 || *b == STX_V2)
            else {
                self.stats.bytes_discarded += (self.buf.len() - start) as u64;
                start = self.buf.len();
                break;
            };
            self.stats.bytes_discarded += off as u64;
            start += off;
            let rest = &self.buf[start..];
            if rest.len() < 2 {
                break;
            }
            let v2 = rest[0] == STX_V2;
            let len = rest[1] as usize;
            let (hdr, signed) = if v2 {
                if rest.len() < 3 {
                    break;
                }
                (10, rest[2] & SIGNED_FLAG != 0)
            } else {
                (6, false)
            };
            let total = hdr + len + 2 + if signed { SIGNATURE_LEN } else { 0 };
            if rest.len() < total {
                break;
            }
            let frame = &rest[..total];
            match check(frame, v2, hdr, len) {
                Check::Ok(msgid) => {
                    let header = if v2 {
                        MavHeader {
                            sequence: frame[4],
                            system_id: frame[5] as u32,
                            component_id: frame[6],
                        }
                    } else {
                        MavHeader {
                            sequence: frame[2],
                            system_id: frame[3] as u32,
                            component_id: frame[4],
                        }
                    };
                    out.push(Frame {
                        version: if v2 {
                            MavlinkVersion::V2
                        } else {
                            MavlinkVersion::V1
                        },
                        header,
                        msgid,
                        raw: frame.to_vec(),
                        signed,
                    });
                    self.stats.frames += 1;
                    start += total;
                }
                Check::BadCrc => {
                    self.stats.crc_errors += 1;
                    self.stats.bytes_discarded += 1;
                    start += 1;
                }
                Check::Unknown => {
                    self.stats.unknown_ids += 1;
                    self.stats.bytes_discarded += 1;
                    start += 1;
                }
            }
        }
        self.buf.drain(..start);
    }
}

enum Check {
    Ok(u32),
    BadCrc,
    Unknown,
}

fn check(frame: &[u8], v2: bool, hdr: usize, len: usize) -> Check {
    let msgid = if v2 {
        // Unknown incompatibility flags: we cannot interpret the frame.
        if frame[2] & !SIGNED_FLAG != 0 {
            return Check::Unknown;
        }
        u32::from_le_bytes([frame[7], frame[8], frame[9], 0])
    } else {
        frame[5] as u32
    };
    // Frames of messages outside the dialect cannot be CRC-checked; a router
    // would forward them, but we only act on what we know, so drop them.
    let Some(extra) = crc_extra(msgid) else {
        return Check::Unknown;
    };
    let crc = mavlink::calculate_crc(&frame[1..hdr + len], extra);
    let got = u16::from_le_bytes([frame[hdr + len], frame[hdr + len + 1]]);
    if crc == got {
        Check::Ok(msgid)
    } else {
        Check::BadCrc
    }
}

/// CRC_EXTRA of a known message id.
fn crc_extra(msgid: u32) -> Option<u8> {
    MavMessage::default_message_from_id(msgid).map(|_| MavMessage::extra_crc(msgid))
}

/// Encode a message as a MAVLink 2 frame.
pub fn encode(header: MavHeader, msg: &MavMessage) -> Vec<u8> {
    let mut raw = mavlink::MAVLinkV2MessageRaw::new();
    raw.serialize_message(header, msg);
    raw.raw_bytes().to_vec()
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::ardupilotmega::*;

    fn hb() -> MavMessage {
        MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: 4,
            mavtype: MavType::MAV_TYPE_GROUND_ROVER,
            autopilot: MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
            base_mode: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
            system_status: MavState::MAV_STATE_STANDBY,
            mavlink_version: 3,
        })
    }

    #[test]
    fn golden_heartbeat_frame() {
        let h = MavHeader {
            system_id: 1,
            component_id: 1,
            sequence: 0,
        };
        let bytes = encode(h, &hb());
        // STX, len 9, flags 0 0, seq 0, sys 1, comp 1, msgid 0 0 0,
        // custom_mode 4 (LE u32), type 10, autopilot 3, base_mode 1, status 3, version 3.
        assert_eq!(
            &bytes[..19],
            &[0xFD, 9, 0, 0, 0, 1, 1, 0, 0, 0, 4, 0, 0, 0, 10, 3, 1, 3, 3]
        );
        assert_eq!(bytes.len(), 21);
    }

    #[test]
    fn resyncs_after_garbage_and_rejects_bad_crc() {
        let h = MavHeader {
            system_id: 1,
            component_id: 1,
            sequence: 7,
        };
        let good = encode(h, &hb());
        let mut bad = good.clone();
        bad[12] ^= 0xFF;
        let mut stream = vec![0x00, 0xFD, 0x13, 0xFE];
        stream.extend_from_slice(&bad);
        stream.extend_from_slice(&[1, 2, 3]);
        stream.extend_from_slice(&good);
        // A false start byte may claim a long frame; once enough bytes have
        // arrived to disprove it, the parser rescans and finds the good frame.
        stream.extend_from_slice(&[0u8; 300]);
        let mut p = FrameParser::new();
        let mut out = Vec::new();
        // Byte by byte, to exercise partial frames.
        for b in &stream {
            p.push(std::slice::from_ref(b), &mut out);
        }
        assert_eq!(out.len(), 1);
        assert_eq!(out[0].header.sequence, 7);
        assert_eq!(out[0].decode(), Some(hb()));
        assert!(p.stats.crc_errors >= 1);
    }

    #[test]
    fn v1_frames_decode() {
        let mut raw = mavlink::MAVLinkV1MessageRaw::new();
        raw.serialize_message(
            MavHeader {
                system_id: 255,
                component_id: 190,
                sequence: 1,
            },
            &hb(),
        );
        let mut p = FrameParser::new();
        let mut out = Vec::new();
        p.push(raw.raw_bytes(), &mut out);
        assert_eq!(out.len(), 1);
        assert_eq!(out[0].version, MavlinkVersion::V1);
        assert_eq!(out[0].header.system_id, 255);
    }
}
