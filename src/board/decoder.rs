//! Streaming frame decoder: bytes in, messages out, with a fixed-size
//! buffer and link-quality counters.

use std::marker::PhantomData;

use super::cobs;
use super::protocol::{
    decode_body, DecodeError, FrameHeader, FromBoard, Message, ToBoard, DELIMITER, MAX_BODY_LEN,
    MAX_ENCODED_LEN,
};

/// Link-quality counters of one [`FrameDecoder`]. All counts are since
/// creation (or [`FrameDecoder::reset_stats`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct DecoderStats {
    /// Frames decoded into a message.
    pub frames_ok: u64,
    /// Frames whose CRC did not match.
    pub crc_errors: u64,
    /// Invalid COBS, body shorter than header + CRC, or oversize (once per
    /// oversize run).
    pub framing_errors: u64,
    /// CRC-valid frames with a type unknown for this direction.
    pub unknown_type: u64,
    /// CRC-valid frames of another protocol version.
    pub version_errors: u64,
    /// CRC-valid frames with a bad payload length or field value.
    pub malformed: u64,
    /// Non-delimiter bytes that did not end up in a decoded message.
    pub bytes_discarded: u64,
    /// Frames missing according to the sequence numbers of CRC-valid frames
    /// (lost on the line or rejected by the CRC check).
    pub seq_gaps: u64,
    /// CRC-valid frames whose sequence number did not move forward
    /// (duplicate, or the peer restarted its counter); not counted as gaps.
    pub seq_resets: u64,
}

/// Sequence numbers ahead of the last one by less than this count as gaps;
/// anything else is treated as a restart of the peer's counter.
const SEQ_GAP_WINDOW: u16 = 0x8000;

/// Decodes a byte stream into messages of one direction: `ToBoard` on the
/// board, `FromBoard` on the autopilot.
///
/// Holds at most [`MAX_ENCODED_LEN`] bytes of a partial frame; a longer run
/// without a delimiter is reported once as [`DecodeError::Oversize`] and
/// dropped up to the next delimiter. Never panics, whatever the input.
#[derive(Debug, Clone)]
pub struct FrameDecoder<M> {
    buf: [u8; MAX_ENCODED_LEN],
    len: usize,
    skipping: bool,
    last_seq: Option<u16>,
    stats: DecoderStats,
    _msg: PhantomData<fn() -> M>,
}

/// Decoder running on the board.
pub type ToBoardDecoder = FrameDecoder<ToBoard>;
/// Decoder running on the autopilot.
pub type FromBoardDecoder = FrameDecoder<FromBoard>;

/// Result of one decoded frame.
pub type Decoded<M> = Result<(FrameHeader, M), DecodeError>;

impl<M: Message> Default for FrameDecoder<M> {
    fn default() -> Self {
        Self::new()
    }
}

impl<M: Message> FrameDecoder<M> {
    pub fn new() -> Self {
        FrameDecoder {
            buf: [0; MAX_ENCODED_LEN],
            len: 0,
            skipping: false,
            last_seq: None,
            stats: DecoderStats::default(),
            _msg: PhantomData,
        }
    }

    /// Feed bytes; the returned iterator yields one item per completed
    /// frame, lazily. Dropping it early still consumes the remaining bytes
    /// (updating state and counters) but discards the frames they complete,
    /// so iterate it to the end.
    pub fn push<'a>(&'a mut self, bytes: &'a [u8]) -> Frames<'a, M> {
        Frames { dec: self, bytes }
    }

    /// Feed one byte; returns an item when it completes a frame.
    pub fn push_byte(&mut self, b: u8) -> Option<Decoded<M>> {
        if b == DELIMITER {
            if self.skipping {
                self.skipping = false;
                return None;
            }
            if self.len == 0 {
                return None; // idle or doubled delimiter: an empty frame
            }
            let n = self.len;
            self.len = 0;
            return Some(self.finish_frame(n));
        }
        if self.skipping {
            self.stats.bytes_discarded += 1;
            return None;
        }
        if self.len == MAX_ENCODED_LEN {
            self.stats.framing_errors += 1;
            self.stats.bytes_discarded += self.len as u64 + 1;
            self.len = 0;
            self.skipping = true;
            return Some(Err(DecodeError::Oversize {
                max: MAX_ENCODED_LEN,
            }));
        }
        self.buf[self.len] = b;
        self.len += 1;
        None
    }

    fn finish_frame(&mut self, n: usize) -> Decoded<M> {
        let mut body = [0u8; MAX_BODY_LEN];
        let result = match self.buf.get(..n) {
            Some(enc) => cobs::decode(enc, &mut body)
                .map_err(DecodeError::from)
                .and_then(|len| decode_body::<M>(&body[..len])),
            None => Err(DecodeError::TooShort { len: 0 }),
        };
        match &result {
            Ok((header, _)) => {
                self.stats.frames_ok += 1;
                self.track_seq(header.seq);
            }
            Err(e) => {
                self.stats.bytes_discarded += n as u64;
                match e {
                    DecodeError::Oversize { .. }
                    | DecodeError::Cobs(_)
                    | DecodeError::TooShort { .. } => self.stats.framing_errors += 1,
                    DecodeError::Crc { .. } => self.stats.crc_errors += 1,
                    DecodeError::Version { .. } => self.stats.version_errors += 1,
                    DecodeError::UnknownType { .. } => self.stats.unknown_type += 1,
                    DecodeError::Length { .. } | DecodeError::InvalidField { .. } => {
                        self.stats.malformed += 1
                    }
                }
                if let Some(h) = e.header() {
                    self.track_seq(h.seq);
                }
            }
        }
        result
    }

    fn track_seq(&mut self, seq: u16) {
        if let Some(last) = self.last_seq {
            let delta = seq.wrapping_sub(last);
            if delta == 0 || delta >= SEQ_GAP_WINDOW {
                self.stats.seq_resets += 1;
            } else {
                self.stats.seq_gaps += u64::from(delta - 1);
            }
        }
        self.last_seq = Some(seq);
    }

    pub fn stats(&self) -> &DecoderStats {
        &self.stats
    }

    pub fn reset_stats(&mut self) {
        self.stats = DecoderStats::default();
    }

    /// Bytes of the partial frame held; never more than [`MAX_ENCODED_LEN`].
    pub fn buffered_len(&self) -> usize {
        self.len
    }

    /// Sequence number of the last CRC-valid frame.
    pub fn last_seq(&self) -> Option<u16> {
        self.last_seq
    }

    /// Forget the partial frame and the sequence history (e.g. after
    /// reopening the port); counters are kept.
    pub fn reset(&mut self) {
        self.len = 0;
        self.skipping = false;
        self.last_seq = None;
    }
}

/// Iterator returned by [`FrameDecoder::push`].
pub struct Frames<'a, M: Message> {
    dec: &'a mut FrameDecoder<M>,
    bytes: &'a [u8],
}

impl<M: Message> Iterator for Frames<'_, M> {
    type Item = Decoded<M>;

    fn next(&mut self) -> Option<Self::Item> {
        while let Some((&b, rest)) = self.bytes.split_first() {
            self.bytes = rest;
            if let Some(item) = self.dec.push_byte(b) {
                return Some(item);
            }
        }
        None
    }
}

impl<M: Message> Drop for Frames<'_, M> {
    fn drop(&mut self) {
        for _ in self.by_ref() {}
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::board::protocol::golden::{self, DRIVE_WIRE, HELLO_WIRE, TELEMETRY_WIRE};
    use crate::board::protocol::{encode, strategies, Drive};
    use proptest::prelude::*;

    fn collect<M: Message>(dec: &mut FrameDecoder<M>, bytes: &[u8]) -> Vec<Decoded<M>> {
        dec.push(bytes).collect()
    }

    fn oks<M: Message + Clone>(items: &[Decoded<M>]) -> Vec<M> {
        items
            .iter()
            .filter_map(|r| r.as_ref().ok().map(|(_, m)| m.clone()))
            .collect()
    }

    /// `0x00 COBS(body) 0x00`
    fn frame_body(body: &[u8]) -> Vec<u8> {
        let mut out = vec![0u8; cobs::max_encoded_len(body.len()) + 2];
        let n = cobs::encode(body, &mut out[1..]).unwrap();
        out.truncate(n + 2);
        out[n + 1] = 0;
        out
    }

    fn body_of(wire: &[u8]) -> Vec<u8> {
        let mut out = vec![0u8; wire.len()];
        let n = cobs::decode(&wire[1..wire.len() - 1], &mut out).unwrap();
        out.truncate(n);
        out
    }

    #[test]
    fn golden_frames_in_one_stream_byte_by_byte() {
        let stream = [HELLO_WIRE, DRIVE_WIRE].concat();
        let mut dec = ToBoardDecoder::new();
        let mut got = Vec::new();
        for &b in &stream {
            if let Some(r) = dec.push_byte(b) {
                got.push(r.unwrap());
            }
        }
        assert_eq!(got.len(), 2);
        assert_eq!(got[0].1, golden::hello());
        assert_eq!((got[1].0.seq, got[1].1.msg_type()), (7, 0x02));
        let s = dec.stats();
        assert_eq!(s.frames_ok, 2);
        assert_eq!(s.seq_gaps, 6); // seq 0 then 7
        assert_eq!(s.bytes_discarded, 0);
    }

    #[test]
    fn frames_split_across_pushes() {
        let stream = [TELEMETRY_WIRE, TELEMETRY_WIRE].concat();
        let mut dec = FromBoardDecoder::new();
        let mut got = Vec::new();
        for chunk in stream.chunks(5) {
            got.extend(collect(&mut dec, chunk));
        }
        assert_eq!(oks(&got), vec![golden::telemetry_decoded(); 2]);
        assert_eq!(dec.stats().seq_resets, 1); // same seq twice
    }

    #[test]
    fn trailing_delimiter_only_frames_are_accepted() {
        // A sender that omits the leading delimiter still works after a
        // delimiter (or at stream start).
        let stream = [&DRIVE_WIRE[1..], &DRIVE_WIRE[1..]].concat();
        let mut dec = ToBoardDecoder::new();
        let got = collect(&mut dec, &stream);
        assert_eq!(oks(&got).len(), 2);
    }

    #[test]
    fn oversize_garbage_is_dropped_and_decoding_recovers() {
        let mut stream = vec![0x55u8; 1000];
        stream.extend_from_slice(DRIVE_WIRE);
        let mut dec = ToBoardDecoder::new();
        let got = collect(&mut dec, &stream);
        assert_eq!(got.len(), 2);
        assert_eq!(
            got[0],
            Err(DecodeError::Oversize {
                max: MAX_ENCODED_LEN
            })
        );
        assert!(got[1].is_ok());
        let s = dec.stats();
        assert_eq!(s.framing_errors, 1);
        assert_eq!(s.bytes_discarded, 1000);
        assert_eq!(s.frames_ok, 1);
    }

    #[test]
    fn counters() {
        let mut dec = ToBoardDecoder::new();
        let mut bad_crc = DRIVE_WIRE.to_vec();
        bad_crc[11] ^= 0x01;
        let mut stream = Vec::new();
        stream.extend(encode(&ToBoard::Ping, 10));
        stream.extend(&bad_crc); // seq 7 but CRC fails: not used for seq tracking
        stream.extend([0x00, 0x05, 0x00]); // COBS code past the end
        stream.extend([0x00, 0x02, 0x11, 0x00]); // too short
        stream.extend(encode(&golden::hello_ack(), 11)); // wrong direction
        stream.extend(encode(&ToBoard::ClearFaults, 14)); // two lost
        stream.extend(encode(&ToBoard::Ping, 3)); // peer restarted
        stream.extend(encode(&ToBoard::Ping, 4));
        let got = collect(&mut dec, &stream);
        assert_eq!(got.len(), 8);
        assert!(matches!(got[1], Err(DecodeError::Crc { .. })));
        assert!(matches!(got[2], Err(DecodeError::Cobs(_))));
        assert!(matches!(got[3], Err(DecodeError::TooShort { len: 1 })));
        assert!(matches!(got[4], Err(DecodeError::UnknownType { .. })));
        let s = *dec.stats();
        assert_eq!(
            s,
            DecoderStats {
                frames_ok: 4,
                crc_errors: 1,
                framing_errors: 2,
                unknown_type: 1,
                version_errors: 0,
                malformed: 0,
                bytes_discarded: (bad_crc.len() - 2) as u64
                    + 1
                    + 2
                    + (encode(&golden::hello_ack(), 11).len() - 2) as u64,
                seq_gaps: 2,
                seq_resets: 1,
            }
        );
        assert_eq!(dec.last_seq(), Some(4));
        dec.reset();
        dec.reset_stats();
        assert_eq!(dec.last_seq(), None);
        assert_eq!(*dec.stats(), DecoderStats::default());
    }

    #[test]
    fn sequence_wraps_without_gap() {
        let mut dec = ToBoardDecoder::new();
        let stream = [encode(&ToBoard::Ping, 65535), encode(&ToBoard::Ping, 0)].concat();
        assert_eq!(oks(&collect(&mut dec, &stream)).len(), 2);
        assert_eq!(dec.stats().seq_gaps, 0);
        assert_eq!(dec.stats().seq_resets, 0);
    }

    #[test]
    fn dropping_the_iterator_consumes_the_input() {
        let stream = [DRIVE_WIRE, DRIVE_WIRE, DRIVE_WIRE].concat();
        let mut dec = ToBoardDecoder::new();
        let first = dec.push(&stream).next();
        assert!(matches!(first, Some(Ok(_))));
        assert_eq!(dec.stats().frames_ok, 3);
        assert_eq!(dec.buffered_len(), 0);
    }

    /// Every single-byte corruption of a golden frame, delimiters included,
    /// loses that frame only: it never decodes, and the next one does.
    #[test]
    fn every_single_byte_corruption_is_contained() {
        let next = encode(
            &ToBoard::Drive(Drive {
                duty: -0.75,
                steer_cmd: 0.125,
                armed: false,
                ext_telemetry: false,
            }),
            8,
        );
        for wire in [HELLO_WIRE, DRIVE_WIRE] {
            for pos in 0..wire.len() {
                for v in 0..=255u8 {
                    if v == wire[pos] {
                        continue;
                    }
                    let mut bad = wire.to_vec();
                    bad[pos] = v;
                    let mut dec = ToBoardDecoder::new();
                    let got = collect(&mut dec, &[bad.as_slice(), &next].concat());
                    let ok: Vec<_> = got.iter().filter_map(|r| r.as_ref().ok()).collect();
                    assert_eq!(ok.len(), 1, "pos {pos} value {v:#04x}: {got:?}");
                    assert_eq!(ok[0].0.seq, 8);
                }
            }
        }
        let next = encode(&golden::hello_ack(), 257);
        for pos in 0..TELEMETRY_WIRE.len() {
            for v in 0..=255u8 {
                if v == TELEMETRY_WIRE[pos] {
                    continue;
                }
                let mut bad = TELEMETRY_WIRE.to_vec();
                bad[pos] = v;
                let mut dec = FromBoardDecoder::new();
                let got = collect(&mut dec, &[bad.as_slice(), &next].concat());
                let ok: Vec<_> = got.iter().filter_map(|r| r.as_ref().ok()).collect();
                assert_eq!(ok.len(), 1, "pos {pos} value {v:#04x}: {got:?}");
                assert_eq!(ok[0].0.seq, 257);
            }
        }
    }

    fn garbage() -> impl Strategy<Value = Vec<u8>> {
        // Zero-heavy and long runs both matter: mix uniform bytes, zeros and
        // runs past the buffer size.
        prop_oneof![
            proptest::collection::vec(any::<u8>(), 0..40),
            proptest::collection::vec(prop_oneof![Just(0u8), Just(1u8), any::<u8>()], 0..40),
            proptest::collection::vec(1u8..=255, 60..200),
        ]
    }

    proptest! {
        /// (1) Any byte stream, in any chunking, decodes without panic and
        /// the partial-frame buffer stays bounded.
        #[test]
        fn arbitrary_bytes_never_panic(
            bytes in proptest::collection::vec(any::<u8>(), 0..3000),
            chunk in 1usize..100,
        ) {
            let mut to = ToBoardDecoder::new();
            let mut from = FromBoardDecoder::new();
            for c in bytes.chunks(chunk) {
                for &b in c {
                    let _ = to.push_byte(b);
                    prop_assert!(to.buffered_len() <= MAX_ENCODED_LEN);
                }
                for _ in from.push(c) {}
                prop_assert!(to.buffered_len() <= MAX_ENCODED_LEN);
                prop_assert!(from.buffered_len() <= MAX_ENCODED_LEN);
            }
            prop_assert!(to.stats().bytes_discarded <= bytes.len() as u64);
        }

        /// (2) Valid frames embedded in arbitrary garbage (which may contain
        /// delimiters) are all recovered, in order. Each frame starts with
        /// its own delimiter, which ends whatever garbage came before.
        #[test]
        fn frames_survive_garbage(
            items in proptest::collection::vec(
                (garbage(), strategies::from_board(), any::<bool>()),
                1..12,
            ),
            tail in garbage(),
            chunk in 1usize..64,
        ) {
            let mut stream = Vec::new();
            let mut sent = Vec::new();
            for (i, (g, m, lead)) in items.iter().enumerate() {
                let wire = encode(m, i as u16);
                if *lead {
                    stream.extend_from_slice(g);
                    stream.extend(wire);
                } else {
                    // No garbage and no leading delimiter: the frame follows
                    // the previous frame's trailing delimiter, or starts the
                    // stream.
                    stream.extend_from_slice(&wire[1..]);
                }
                sent.push((i as u16, *m));
            }
            stream.extend_from_slice(&tail);
            let mut dec = FromBoardDecoder::new();
            let mut got = Vec::new();
            for c in stream.chunks(chunk) {
                got.extend(dec.push(c).filter_map(Result::ok).map(|(h, m)| (h.seq, m)));
            }
            // `sent` must be a subsequence of `got` (garbage could, in
            // principle, contain a valid frame of its own).
            let mut it = got.iter();
            for s in &sent {
                prop_assert!(it.any(|g| g == s), "lost {:?}", s);
            }
        }

        /// (3) A frame with any single corrupted body byte fails the CRC and
        /// does not prevent the next frame from decoding.
        #[test]
        fn corrupted_frame_is_rejected_next_survives(
            a in strategies::to_board(),
            b in strategies::to_board(),
            pos in any::<prop::sample::Index>(),
            flip in 1u8..=255,
        ) {
            let mut body = body_of(&encode(&a, 1));
            let i = pos.index(body.len());
            body[i] ^= flip;
            let stream = [frame_body(&body), encode(&b, 2)].concat();
            let mut dec = ToBoardDecoder::new();
            let got = collect(&mut dec, &stream);
            prop_assert_eq!(got.len(), 2);
            prop_assert!(matches!(got[0], Err(DecodeError::Crc { .. })), "{:?}", got[0]);
            prop_assert_eq!(got[1].clone(), Ok((
                FrameHeader { version: 1, msg_type: b.msg_type(), seq: 2 },
                b,
            )));
            prop_assert_eq!(dec.stats().crc_errors, 1);
        }
    }
}
