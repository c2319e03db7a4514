//! MAVLink 2 message signing, sans-IO: checks incoming frames and signs
//! outgoing ones with a 32-byte secret key. The SHA-256/48 signature itself
//! is the `mavlink` crate's (`MAVLinkV2MessageRaw::calculate_signature`);
//! timestamps come from the caller's clock, not from inside, so that the
//! vehicle stays deterministic and testable.
//!
//! Rules (as the MAVLink signing guide and ArduPilot apply them): with a key
//! installed, an incoming frame is accepted if it is signed with the key and
//! its timestamp is newer than the last one seen from the same (link id,
//! system, component) stream — a replay is dropped — and, for a stream not
//! seen before, no more than a minute older than our own clock. Unsigned
//! frames are dropped except RADIO_STATUS (radios cannot sign) and frames
//! from a link marked trusted. Every frame we send is signed.

use super::frame::Frame;
use mavlink::MAVLinkV2MessageRaw;
use std::collections::HashMap;

/// Signing timestamps count 10 µs units since 2015-01-01T00:00:00Z.
pub const EPOCH_2015_UNIX_US: u64 = 1_420_070_400_000_000;
const IFLAG_SIGNED: u8 = 0x01;
const RADIO_STATUS: u32 = 109;
const SIGNATURE_LEN: usize = 13;
/// A new stream may start at most this much before our clock (10 µs units).
const NEW_STREAM_WINDOW: u64 = 60 * 100_000;
/// A frame may be at most this much ahead of our clock (10 µs units): a
/// timestamp far in the future would otherwise drag our clock along and
/// lock out every correctly clocked ground station (near 2^48, until the
/// 48-bit field wraps).
pub const FUTURE_WINDOW: u64 = 60 * 100_000;
/// The largest timestamp the 48-bit signature field holds.
pub const MAX_TIMESTAMP: u64 = (1 << 48) - 1;
/// The newest accepted timestamp is saved at most this often (10 µs units).
const SEEN_SAVE_INTERVAL: u64 = 100_000;

/// Why a frame was dropped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reject {
    Unsigned,
    BadSignature,
    Replay,
    /// The timestamp is further ahead of our clock than [`FUTURE_WINDOW`].
    Future,
}

/// The key and the persistent part of the signing state.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SigningKey {
    pub key: [u8; 32],
    /// The last timestamp used or seen (10 µs since 2015).
    pub timestamp: u64,
    /// The newest timestamp accepted from any incoming frame: after a
    /// restart, nothing at or before it is accepted, so that frames
    /// captured before the restart cannot be replayed.
    pub seen: u64,
}

impl SigningKey {
    /// `KEY <64 hex digits>` and `TIMESTAMP <u64>` lines.
    pub fn render(&self) -> String {
        let hex: String = self.key.iter().map(|b| format!("{b:02x}")).collect();
        format!(
            "# MAVLink 2 signing key (keep secret)\nKEY {hex}\nTIMESTAMP {}\nSEEN {}\n",
            self.timestamp, self.seen
        )
    }

    pub fn parse(text: &str) -> Result<SigningKey, String> {
        let mut key = None;
        let mut ts = 0u64;
        let mut seen = 0u64;
        for (n, line) in text.lines().enumerate() {
            let line = line.trim();
            if line.is_empty() || line.starts_with('#') {
                continue;
            }
            let (k, v) = line
                .split_once(char::is_whitespace)
                .ok_or(format!("line {}: expected NAME VALUE", n + 1))?;
            match k {
                "KEY" => {
                    key = Some(parse_hex_key(v.trim()).map_err(|e| format!("line {}: {e}", n + 1))?)
                }
                "TIMESTAMP" => {
                    ts = v
                        .trim()
                        .parse()
                        .map_err(|_| format!("line {}: bad timestamp", n + 1))?
                }
                "SEEN" => {
                    seen = v
                        .trim()
                        .parse()
                        .map_err(|_| format!("line {}: bad seen timestamp", n + 1))?
                }
                other => return Err(format!("line {}: unknown field {other}", n + 1)),
            }
        }
        Ok(SigningKey {
            key: key.ok_or("no KEY line")?,
            timestamp: ts,
            seen,
        })
    }
}

/// 64 hex digits → 32 bytes.
pub fn parse_hex_key(s: &str) -> Result<[u8; 32], String> {
    if s.len() != 64 || !s.is_ascii() {
        return Err("the key must be 64 hex digits".into());
    }
    let mut key = [0u8; 32];
    for (i, b) in key.iter_mut().enumerate() {
        *b = u8::from_str_radix(&s[2 * i..2 * i + 2], 16)
            .map_err(|_| "the key must be 64 hex digits".to_string())?;
    }
    Ok(key)
}

/// The key MAVProxy's `signing setup PASSPHRASE` derives: SHA-256 of the passphrase.
pub fn key_from_passphrase(passphrase: &str) -> [u8; 32] {
    use sha2::{Digest, Sha256};
    let d = Sha256::digest(passphrase.as_bytes());
    let mut key = [0u8; 32];
    key.copy_from_slice(&d);
    key
}

/// Signing timestamp for a Unix time in microseconds.
pub fn timestamp_from_unix_us(unix_us: u64) -> u64 {
    unix_us.saturating_sub(EPOCH_2015_UNIX_US) / 10
}

#[derive(Debug, Clone, Default)]
pub struct Signing {
    key: Option<SigningKey>,
    streams: HashMap<(u8, u8, u8), u64>,
    /// Our link id in outgoing signatures.
    pub link_id: u8,
    pub rejected: u64,
    dirty: bool,
    /// Our clock as of the last `tick` / `set_key` / `restore`.
    clock: Option<u64>,
    /// Nothing at or before this is accepted (the `seen` restored at boot).
    floor: u64,
    /// `seen` as last handed out for saving, and our clock then.
    seen_saved: (u64, u64),
}

impl Signing {
    pub fn new(key: Option<SigningKey>) -> Self {
        Signing {
            key,
            ..Default::default()
        }
    }

    /// The persisted key at boot, with our clock `now`: the timestamp
    /// continues from max(stored, now), as the MAVLink signing guide asks,
    /// and frames at or before the newest one accepted before the restart
    /// stay refused. A stored value beyond `now` + [`FUTURE_WINDOW`] (a
    /// file written by a clock that ran away) is pulled back to it.
    pub fn restore(key: Option<SigningKey>, now: u64) -> Self {
        let limit = now.saturating_add(FUTURE_WINDOW).min(MAX_TIMESTAMP);
        let key = key.map(|mut k| {
            if k.timestamp > limit || k.seen > limit {
                tracing::error!(
                    "signing: the stored timestamp is ahead of the clock; continuing from the clock"
                );
            }
            k.timestamp = k.timestamp.min(limit).max(now.min(MAX_TIMESTAMP));
            k.seen = k.seen.min(limit);
            k
        });
        let floor = key.map_or(0, |k| k.seen);
        Signing {
            key,
            clock: Some(now),
            floor,
            seen_saved: (floor, now),
            ..Default::default()
        }
    }

    /// The newest accepted timestamp advanced and has not been handed out
    /// for saving for a second: save the key now (then it is marked saved).
    pub fn take_seen_save_due(&mut self) -> bool {
        let (Some(k), Some(clock)) = (self.key, self.clock) else {
            return false;
        };
        let due = k.seen > self.seen_saved.0
            && clock.saturating_sub(self.seen_saved.1) >= SEEN_SAVE_INTERVAL;
        if due {
            self.seen_saved = (k.seen, clock);
        }
        due
    }

    pub fn enabled(&self) -> bool {
        self.key.is_some()
    }

    pub fn key(&self) -> Option<&SigningKey> {
        self.key.as_ref()
    }

    /// Install a key (None or an all-zero key disables signing).
    pub fn set_key(&mut self, key: Option<[u8; 32]>, initial_timestamp: u64, now: u64) {
        self.key = key
            .filter(|k| k.iter().any(|b| *b != 0))
            .map(|k| SigningKey {
                key: k,
                timestamp: initial_timestamp
                    .min(now.saturating_add(FUTURE_WINDOW))
                    .max(now)
                    .min(MAX_TIMESTAMP),
                seen: 0,
            });
        self.streams.clear();
        self.clock = Some(now);
        self.floor = 0;
        self.seen_saved = (0, now);
        self.dirty = true;
    }

    /// The key changed (to be saved).
    pub fn take_dirty(&mut self) -> bool {
        std::mem::take(&mut self.dirty)
    }

    /// Advance our clock to `now` (never backwards).
    pub fn tick(&mut self, now: u64) {
        self.clock = Some(self.clock.map_or(now, |c| c.max(now)));
        if let Some(k) = &mut self.key {
            k.timestamp = k.timestamp.max(now).min(MAX_TIMESTAMP);
        }
    }

    /// Accept or drop an incoming frame.
    pub fn check(&mut self, frame: &Frame, trusted_link: bool) -> Result<(), Reject> {
        let Some(k) = self.key else {
            return Ok(());
        };
        if trusted_link {
            return Ok(());
        }
        if !frame.signed {
            return if frame.msgid == RADIO_STATUS {
                Ok(())
            } else {
                self.rejected += 1;
                Err(Reject::Unsigned)
            };
        }
        let raw = &frame.raw;
        let n = raw.len();
        let mut msg = MAVLinkV2MessageRaw::new();
        if n < 12 + SIGNATURE_LEN || n > msg.as_slice().len() {
            self.rejected += 1;
            return Err(Reject::BadSignature);
        }
        msg.as_mut_slice()[..n].copy_from_slice(raw);
        let ts = msg.signature_timestamp();
        let stream = (
            msg.signature_link_id(),
            frame.header.system_id as u8,
            frame.header.component_id,
        );
        let mut sig = [0u8; 6];
        msg.calculate_signature(&k.key, &mut sig);
        if sig != msg.signature_value() {
            self.rejected += 1;
            return Err(Reject::BadSignature);
        }
        if self
            .clock
            .is_some_and(|c| ts > c.saturating_add(FUTURE_WINDOW))
        {
            self.rejected += 1;
            return Err(Reject::Future);
        }
        if ts <= self.floor {
            self.rejected += 1;
            return Err(Reject::Replay);
        }
        match self.streams.get(&stream) {
            Some(last) if ts <= *last => {
                self.rejected += 1;
                return Err(Reject::Replay);
            }
            None if ts + NEW_STREAM_WINDOW < k.timestamp => {
                self.rejected += 1;
                return Err(Reject::Replay);
            }
            _ => {}
        }
        self.streams.insert(stream, ts);
        if let Some(key) = &mut self.key {
            key.timestamp = key.timestamp.max(ts);
            key.seen = key.seen.max(ts);
        }
        Ok(())
    }

    /// Encode a message, signed if a key is installed.
    pub fn encode(&mut self, header: mavlink::MavHeader, msg: &super::mav::MavMessage) -> Vec<u8> {
        self.encode_patched(header, msg, 0, &[])
    }

    /// Like [`Signing::encode`], with `patch` written over the payload at
    /// byte `offset` before the CRC and the signature are computed: for an
    /// answer that must carry a value the dialect's enums cannot hold (the
    /// id of a command outside the dialect in COMMAND_ACK). The patch must
    /// lie within the serialised payload; outside it, it is not applied.
    pub fn encode_patched(
        &mut self,
        header: mavlink::MavHeader,
        msg: &super::mav::MavMessage,
        offset: usize,
        patch: &[u8],
    ) -> Vec<u8> {
        use mavlink::Message;
        let mut raw = MAVLinkV2MessageRaw::new();
        match &self.key {
            Some(_) => raw.serialize_message_for_signing(header, msg),
            None => raw.serialize_message(header, msg),
        }
        let len = usize::from(raw.payload_length());
        if !patch.is_empty() && offset.saturating_add(patch.len()) <= len {
            // STX + 9 header bytes, then the payload, then the CRC.
            const PAYLOAD_AT: usize = 10;
            let buf = raw.as_mut_slice();
            if let Some(dst) = buf.get_mut(PAYLOAD_AT + offset..PAYLOAD_AT + offset + patch.len()) {
                dst.copy_from_slice(patch);
            }
            let crc = mavlink::calculate_crc(
                &buf[1..PAYLOAD_AT + len],
                super::mav::MavMessage::extra_crc(msg.message_id()),
            );
            buf[PAYLOAD_AT + len..PAYLOAD_AT + len + 2].copy_from_slice(&crc.to_le_bytes());
        }
        let Some(k) = &mut self.key else {
            return raw.raw_bytes().to_vec();
        };
        // Every signed frame gets a fresh timestamp; the 48-bit field never wraps.
        k.timestamp = (k.timestamp + 1).min(MAX_TIMESTAMP);
        *raw.signature_link_id_mut() = self.link_id;
        let ts = k.timestamp.to_le_bytes();
        raw.signature_timestamp_bytes_mut()
            .copy_from_slice(&ts[..6]);
        let mut sig = [0u8; 6];
        raw.calculate_signature(&k.key, &mut sig);
        raw.signature_value_mut().copy_from_slice(&sig);
        raw.raw_bytes().to_vec()
    }
}

/// Is this raw frame marked signed?
pub fn is_signed(raw: &[u8]) -> bool {
    raw.first() == Some(&0xFD) && raw.get(2).is_some_and(|f| f & IFLAG_SIGNED != 0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gcs::frame::FrameParser;
    use crate::gcs::mav::*;
    use mavlink::MavHeader;

    fn hb() -> MavMessage {
        MavMessage::HEARTBEAT(HEARTBEAT_DATA::default())
    }

    fn parse(bytes: &[u8]) -> Frame {
        let mut p = FrameParser::new();
        let mut out = Vec::new();
        p.push(bytes, &mut out);
        assert_eq!(out.len(), 1, "{bytes:?}");
        out.remove(0)
    }

    const H: MavHeader = MavHeader {
        system_id: 255,
        component_id: 190,
        sequence: 0,
    };

    #[test]
    fn a_patched_frame_carries_the_patch_and_verifies() {
        let key = key_from_passphrase("trikepilot");
        let sk = SigningKey {
            key,
            timestamp: 1000,
            seen: 0,
        };
        let mut tx = Signing::new(Some(sk));
        let mut rx = Signing::new(Some(sk));
        let ack = MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
            command: MavCmd::MAV_CMD_NAV_WAYPOINT,
            result: MavResult::MAV_RESULT_UNSUPPORTED,
            ..Default::default()
        });
        let f = parse(&tx.encode_patched(H, &ack, 0, &12345u16.to_le_bytes()));
        assert_eq!(&f.payload()[..3], &[0x39, 0x30, 3]);
        assert_eq!(rx.check(&f, false), Ok(()));
        // Unsigned, the CRC is recomputed too (the parser accepts the frame).
        let f = parse(&Signing::new(None).encode_patched(H, &ack, 0, &[7, 0]));
        assert_eq!(&f.payload()[..2], &[7, 0]);
    }

    #[test]
    fn signed_frames_verify_and_replays_are_dropped() {
        let key = key_from_passphrase("trikepilot");
        let mut tx = Signing::new(Some(SigningKey {
            key,
            timestamp: 1000,
            seen: 0,
        }));
        let mut rx = Signing::new(Some(SigningKey {
            key,
            timestamp: 1000,
            seen: 0,
        }));
        let a = tx.encode(H, &hb());
        assert!(is_signed(&a));
        let fa = parse(&a);
        assert!(fa.signed);
        assert_eq!(rx.check(&fa, false), Ok(()));
        assert_eq!(
            rx.check(&fa, false),
            Err(Reject::Replay),
            "the same frame twice is a replay"
        );
        let b = parse(&tx.encode(H, &hb()));
        assert_eq!(rx.check(&b, false), Ok(()));
        // Tampered payload: bad signature (CRC fixed up so the parser accepts it).
        let mut wrong = Signing::new(Some(SigningKey {
            key: key_from_passphrase("other"),
            timestamp: 5000,
            seen: 0,
        }));
        let c = parse(&wrong.encode(H, &hb()));
        assert_eq!(rx.check(&c, false), Err(Reject::BadSignature));
        // Unsigned: dropped, except RADIO_STATUS and on a trusted link.
        let plain = parse(&crate::gcs::frame::encode(H, &hb()));
        assert_eq!(rx.check(&plain, false), Err(Reject::Unsigned));
        assert_eq!(rx.check(&plain, true), Ok(()));
        let radio = parse(&crate::gcs::frame::encode(
            H,
            &MavMessage::RADIO_STATUS(RADIO_STATUS_DATA::default()),
        ));
        assert_eq!(rx.check(&radio, false), Ok(()));
        // Without a key everything passes.
        let mut off = Signing::new(None);
        assert_eq!(off.check(&plain, false), Ok(()));
        assert_eq!(rx.rejected, 3);
    }

    #[test]
    fn a_new_stream_far_in_the_past_is_a_replay() {
        let key = [7u8; 32];
        let mut old = Signing::new(Some(SigningKey {
            key,
            timestamp: 10,
            seen: 0,
        }));
        let f = parse(&old.encode(H, &hb()));
        let mut rx = Signing::new(Some(SigningKey {
            key,
            timestamp: 10 + 2 * NEW_STREAM_WINDOW,
            seen: 0,
        }));
        assert_eq!(rx.check(&f, false), Err(Reject::Replay));
    }

    #[test]
    fn key_file_round_trip_and_errors() {
        let k = SigningKey {
            key: key_from_passphrase("x"),
            timestamp: 123456,
            seen: 0,
        };
        assert_eq!(SigningKey::parse(&k.render()), Ok(k));
        assert!(SigningKey::parse("KEY 12\n").is_err());
        assert!(SigningKey::parse("TIMESTAMP 5\n").is_err());
        // MAVProxy's passphrase key: SHA-256("abc") starts ba7816bf.
        assert_eq!(&key_from_passphrase("abc")[..4], &[0xba, 0x78, 0x16, 0xbf]);
    }

    #[test]
    fn zero_key_disables() {
        let mut s = Signing::new(None);
        s.set_key(Some([0; 32]), 0, 0);
        assert!(!s.enabled());
        s.set_key(Some([1; 32]), 5, 100);
        assert_eq!(s.key().map(|k| k.timestamp), Some(100));
    }

    /// A signed heartbeat from (link 0, 255, 190) with timestamp `ts`.
    fn signed_at(key: [u8; 32], ts: u64) -> Frame {
        let mut tx = Signing::new(Some(SigningKey {
            key,
            timestamp: ts - 1,
            seen: 0,
        }));
        parse(&tx.encode(H, &hb()))
    }

    const NOW: u64 = 377_000_000_000; // about 2027, in 10 µs since 2015

    #[test]
    fn a_timestamp_far_ahead_is_refused_and_cannot_lock_anyone_out() {
        let key = key_from_passphrase("trikepilot");
        let mut rx = Signing::restore(
            Some(SigningKey {
                key,
                timestamp: NOW,
                seen: 0,
            }),
            NOW,
        );
        // Near 2^48, and 10 minutes ahead: refused, our clock stays put.
        for ts in [MAX_TIMESTAMP - 5, NOW + 10 * 60 * 100_000] {
            let f = signed_at(key, ts);
            assert_eq!(rx.check(&f, false), Err(Reject::Future), "{ts}");
        }
        assert!(rx.key().unwrap().timestamp <= NOW + FUTURE_WINDOW);
        // A correctly clocked new stream is still welcome.
        let f = signed_at(key, NOW + 1);
        assert_eq!(rx.check(&f, false), Ok(()));
        // A stored timestamp that ran away is pulled back to the clock.
        let rx = Signing::restore(
            Some(SigningKey {
                key,
                timestamp: MAX_TIMESTAMP - 5,
                seen: MAX_TIMESTAMP - 5,
            }),
            NOW,
        );
        assert!(rx.key().unwrap().timestamp <= NOW + FUTURE_WINDOW);
    }

    #[test]
    fn the_outgoing_timestamp_never_wraps() {
        let key = key_from_passphrase("trikepilot");
        let mut tx = Signing::new(Some(SigningKey {
            key,
            timestamp: MAX_TIMESTAMP - 2,
            seen: 0,
        }));
        for _ in 0..5 {
            let mut raw = MAVLinkV2MessageRaw::new();
            let bytes = tx.encode(H, &hb());
            raw.as_mut_slice()[..bytes.len()].copy_from_slice(&bytes);
            assert!(raw.signature_timestamp() >= MAX_TIMESTAMP - 1);
        }
    }

    #[test]
    fn frames_captured_before_a_restart_are_not_accepted_after_it() {
        let key = key_from_passphrase("trikepilot");
        let mut rx = Signing::restore(
            Some(SigningKey {
                key,
                timestamp: NOW,
                seen: 0,
            }),
            NOW,
        );
        let old = signed_at(key, NOW - 45 * 100_000);
        let recent = signed_at(key, NOW - 10 * 100_000);
        assert_eq!(rx.check(&old, false), Ok(()));
        assert_eq!(rx.check(&recent, false), Ok(()));
        rx.tick(NOW + 2 * 100_000);
        assert!(
            rx.take_seen_save_due(),
            "the newest accepted timestamp is saved"
        );
        assert!(!rx.take_seen_save_due(), "once");
        // What the vehicle saved, read back after a restart 5 s later.
        let stored = SigningKey::parse(&rx.key().unwrap().render()).unwrap();
        let mut after = Signing::restore(Some(stored), NOW + 5 * 100_000);
        assert_eq!(after.check(&old, false), Err(Reject::Replay));
        assert_eq!(after.check(&recent, false), Err(Reject::Replay));
        // The ground station's next frame is accepted.
        assert_eq!(
            after.check(&signed_at(key, NOW + 5 * 100_000), false),
            Ok(())
        );
    }
}
