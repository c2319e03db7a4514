//! Reassembly of RTCM corrections from MAVLink `GPS_RTCM_DATA` (#233).
//!
//! Per the MAVLink definition: `flags` bit 0 set means the message is
//! fragmented, bits 1-2 are the fragment id (0-3, the order in the
//! buffer), bits 3-7 the sequence id (which message the fragment belongs
//! to). A message is complete when all four fragments are there, or all
//! fragments up to the first one whose payload is shorter than the full
//! 180 bytes. Only complete messages go to the receiver: half a correction
//! would corrupt its RTCM stream.
//!
//! Fragments may arrive out of order and sequences interleaved; a few
//! messages are assembled at once in fixed slots, and the oldest
//! unfinished one is dropped when a new sequence needs room, so memory is
//! bounded whatever arrives.

use std::collections::VecDeque;

/// Payload of one `GPS_RTCM_DATA` (bytes).
pub const FRAGMENT_LEN: usize = 180;
/// Fragments per message.
pub const MAX_FRAGMENTS: usize = 4;
/// Messages assembled at once.
const SLOTS: usize = 4;
/// Sequences remembered as finished, so that a repeated fragment of a
/// finished message is not sent twice.
const DONE_MEMORY: usize = 4;
/// An unfinished message is given up once this many newer sequences have
/// started: its missing fragment is not coming, and the 5-bit sequence id
/// wraps after 32 messages.
const STALE_AFTER: u64 = 8;

/// Reassembly counters.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RtcmStats {
    /// Complete messages handed on.
    pub messages: u64,
    pub fragments: u64,
    /// Fragments already received (or of a finished message), ignored.
    pub duplicates: u64,
    /// Unfinished messages given up (a fragment never came).
    pub incomplete_dropped: u64,
    /// `len` of 0 or above 180, or a fragment after the short last one.
    pub invalid: u64,
}

#[derive(Debug, Clone)]
struct Slot {
    seq: u8,
    /// Arrival order, to find the oldest slot.
    born: u64,
    lens: [Option<u8>; MAX_FRAGMENTS],
    data: [[u8; FRAGMENT_LEN]; MAX_FRAGMENTS],
}

impl Slot {
    fn new(seq: u8, born: u64) -> Self {
        Slot {
            seq,
            born,
            lens: [None; MAX_FRAGMENTS],
            data: [[0; FRAGMENT_LEN]; MAX_FRAGMENTS],
        }
    }

    /// Number of fragments of the complete message, if it is complete.
    fn complete(&self) -> Option<usize> {
        for (i, l) in self.lens.iter().enumerate() {
            match l {
                None => return None,
                Some(n) if usize::from(*n) < FRAGMENT_LEN => return Some(i + 1),
                Some(_) => {}
            }
        }
        Some(MAX_FRAGMENTS)
    }

    fn assemble(&self, n: usize) -> Vec<u8> {
        let mut out = Vec::with_capacity(n * FRAGMENT_LEN);
        for (l, d) in self.lens.iter().zip(self.data.iter()).take(n) {
            let len = usize::from(l.unwrap_or(0)).min(FRAGMENT_LEN);
            out.extend_from_slice(&d[..len]);
        }
        out
    }
}

/// `GPS_RTCM_DATA` fragments in, complete RTCM messages out.
#[derive(Debug, Default)]
pub struct RtcmReassembler {
    slots: Vec<Slot>,
    done: VecDeque<u8>,
    born: u64,
    stats: RtcmStats,
}

impl RtcmReassembler {
    pub fn new() -> Self {
        Self::default()
    }

    pub fn stats(&self) -> RtcmStats {
        self.stats
    }

    /// One `GPS_RTCM_DATA`: its `flags` and the first `len` bytes of its
    /// `data`. Returns the complete message when this fragment finishes one.
    pub fn on_fragment(&mut self, flags: u8, data: &[u8]) -> Option<Vec<u8>> {
        self.stats.fragments += 1;
        let fragmented = flags & 0x01 != 0;
        // An empty fragment ends a message of two or three full ones.
        if data.len() > FRAGMENT_LEN || (data.is_empty() && !fragmented) {
            self.stats.invalid += 1;
            return None;
        }
        if !fragmented {
            self.stats.messages += 1;
            return Some(data.to_vec());
        }
        let frag = usize::from((flags >> 1) & 0x03);
        let seq = flags >> 3;
        if self.done.contains(&seq) {
            self.stats.duplicates += 1;
            return None;
        }
        let idx = match self.slots.iter().position(|s| s.seq == seq) {
            Some(i) => i,
            None => {
                let before = self.slots.len();
                let born = self.born;
                self.slots.retain(|s| s.born + STALE_AFTER > born);
                self.stats.incomplete_dropped += (before - self.slots.len()) as u64;
                if self.slots.len() >= SLOTS {
                    if let Some(oldest) = self
                        .slots
                        .iter()
                        .enumerate()
                        .min_by_key(|(_, s)| s.born)
                        .map(|(i, _)| i)
                    {
                        self.slots.swap_remove(oldest);
                        self.stats.incomplete_dropped += 1;
                    }
                }
                self.born += 1;
                self.slots.push(Slot::new(seq, self.born));
                self.slots.len() - 1
            }
        };
        let slot = self.slots.get_mut(idx)?;
        // A fragment after a short one cannot belong to this message.
        let after_short = slot
            .lens
            .iter()
            .take(frag)
            .any(|l| l.is_some_and(|n| usize::from(n) < FRAGMENT_LEN));
        let later_present = slot.lens.iter().skip(frag + 1).any(Option::is_some);
        if after_short || (data.len() < FRAGMENT_LEN && later_present) {
            self.stats.invalid += 1;
            return None;
        }
        let (Some(len_slot), Some(buf)) = (slot.lens.get_mut(frag), slot.data.get_mut(frag)) else {
            return None;
        };
        if len_slot.is_some() {
            self.stats.duplicates += 1;
            return None;
        }
        buf[..data.len()].copy_from_slice(data);
        *len_slot = Some(data.len() as u8);
        let n = slot.complete()?;
        let msg = slot.assemble(n);
        self.slots.swap_remove(idx);
        if self.done.len() >= DONE_MEMORY {
            self.done.pop_front();
        }
        self.done.push_back(seq);
        self.stats.messages += 1;
        Some(msg)
    }
}

/// The `flags` of a fragment, for senders and tests.
pub fn fragment_flags(fragmented: bool, fragment: u8, sequence: u8) -> u8 {
    u8::from(fragmented) | ((fragment & 0x03) << 1) | ((sequence & 0x1F) << 3)
}

/// Cut an RTCM message into `GPS_RTCM_DATA` payloads as MAVProxy does: one
/// unfragmented payload if it fits, else up to four fragments of 180 bytes
/// with the same sequence id, and an empty fragment after two or three
/// full ones (so the end is known). `None` for a message longer than 720
/// bytes (it cannot be sent).
pub fn fragment(msg: &[u8], sequence: u8) -> Option<Vec<(u8, Vec<u8>)>> {
    if msg.len() <= FRAGMENT_LEN {
        return Some(vec![(fragment_flags(false, 0, sequence), msg.to_vec())]);
    }
    if msg.len() > FRAGMENT_LEN * MAX_FRAGMENTS {
        return None;
    }
    let mut out: Vec<(u8, Vec<u8>)> = msg
        .chunks(FRAGMENT_LEN)
        .enumerate()
        .map(|(i, c)| (fragment_flags(true, i as u8, sequence), c.to_vec()))
        .collect();
    if out.len() < MAX_FRAGMENTS && msg.len() % FRAGMENT_LEN == 0 {
        out.push((fragment_flags(true, out.len() as u8, sequence), Vec::new()));
    }
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn msg(n: usize, seed: u8) -> Vec<u8> {
        (0..n)
            .map(|i| (i as u8).wrapping_mul(31).wrapping_add(seed))
            .collect()
    }

    #[test]
    fn unfragmented_passes_through() {
        let mut r = RtcmReassembler::new();
        assert_eq!(
            r.on_fragment(0, &[0xD3, 0, 1, 2]),
            Some(vec![0xD3, 0, 1, 2])
        );
        assert_eq!(r.stats().messages, 1);
    }

    #[test]
    fn in_order_fragments_reassemble() {
        for len in [181, 360, 361, 540, 600, 719, 720] {
            let m = msg(len, 7);
            let mut r = RtcmReassembler::new();
            let frags = fragment(&m, 3).unwrap();
            let mut got = None;
            for (i, (f, d)) in frags.iter().enumerate() {
                let out = r.on_fragment(*f, d);
                if i + 1 < frags.len() {
                    assert_eq!(out, None, "len {len} fragment {i}");
                } else {
                    got = out;
                }
            }
            assert_eq!(got.as_ref(), Some(&m), "len {len}");
        }
    }

    #[test]
    fn out_of_order_fragments_reassemble() {
        let m = msg(500, 1);
        let frags = fragment(&m, 9).unwrap();
        assert_eq!(frags.len(), 3);
        let mut r = RtcmReassembler::new();
        assert_eq!(r.on_fragment(frags[2].0, &frags[2].1), None);
        assert_eq!(r.on_fragment(frags[0].0, &frags[0].1), None);
        assert_eq!(r.on_fragment(frags[1].0, &frags[1].1), Some(m));
    }

    #[test]
    fn interleaved_sequences_both_complete() {
        let a = msg(400, 1);
        let b = msg(300, 2);
        let fa = fragment(&a, 1).unwrap();
        let fb = fragment(&b, 2).unwrap();
        let mut r = RtcmReassembler::new();
        assert_eq!(r.on_fragment(fa[0].0, &fa[0].1), None);
        assert_eq!(r.on_fragment(fb[0].0, &fb[0].1), None);
        assert_eq!(r.on_fragment(fa[1].0, &fa[1].1), None);
        assert_eq!(r.on_fragment(fb[1].0, &fb[1].1), Some(b));
        assert_eq!(r.on_fragment(fa[2].0, &fa[2].1), Some(a));
    }

    #[test]
    fn a_missing_fragment_never_sends_a_partial_message_and_is_evicted() {
        let m = msg(500, 3);
        let frags = fragment(&m, 4).unwrap();
        let mut r = RtcmReassembler::new();
        assert_eq!(r.on_fragment(frags[0].0, &frags[0].1), None);
        assert_eq!(r.on_fragment(frags[2].0, &frags[2].1), None);
        // Many later messages arrive; the unfinished one is dropped.
        for seq in 5..20u8 {
            let m2 = msg(200, seq);
            let f2 = fragment(&m2, seq).unwrap();
            let mut out = None;
            for (f, d) in &f2 {
                out = r.on_fragment(*f, d);
            }
            assert_eq!(out, Some(m2));
        }
        assert_eq!(r.stats().incomplete_dropped, 1);
        assert!(r.slots.len() <= SLOTS);
        // The missing fragment, far too late: no partial message comes out.
        assert_eq!(r.on_fragment(frags[1].0, &frags[1].1), None);
    }

    #[test]
    fn duplicates_are_ignored() {
        let m = msg(300, 5);
        let frags = fragment(&m, 6).unwrap();
        let mut r = RtcmReassembler::new();
        assert_eq!(r.on_fragment(frags[0].0, &frags[0].1), None);
        assert_eq!(r.on_fragment(frags[0].0, &frags[0].1), None);
        assert_eq!(r.on_fragment(frags[1].0, &frags[1].1), Some(m));
        // A resent fragment of the finished message is not sent again.
        assert_eq!(r.on_fragment(frags[1].0, &frags[1].1), None);
        assert_eq!(r.stats().duplicates, 2);
        assert_eq!(r.stats().messages, 1);
    }

    #[test]
    fn bad_lengths_and_inconsistent_fragments() {
        let mut r = RtcmReassembler::new();
        assert_eq!(r.on_fragment(0, &[]), None);
        assert_eq!(r.on_fragment(0, &[0u8; 181]), None);
        assert_eq!(r.on_fragment(fragment_flags(true, 0, 1), &[0u8; 181]), None);
        // Fragment 0 short, then fragment 1 of the same sequence.
        let f0 = fragment_flags(true, 1, 8);
        let short = fragment_flags(true, 0, 8);
        assert_eq!(r.on_fragment(f0, &[1u8; 180]), None);
        assert_eq!(
            r.on_fragment(short, &[2u8; 10]),
            None,
            "later fragment already present"
        );
        assert_eq!(r.stats().invalid, 4);
    }

    #[test]
    fn two_full_fragments_end_with_an_empty_one() {
        let m = msg(360, 4);
        let frags = fragment(&m, 2).unwrap();
        assert_eq!(frags.len(), 3);
        assert!(frags[2].1.is_empty());
        let mut r = RtcmReassembler::new();
        assert_eq!(r.on_fragment(frags[0].0, &frags[0].1), None);
        assert_eq!(
            r.on_fragment(frags[1].0, &frags[1].1),
            None,
            "not known to be complete"
        );
        assert_eq!(r.on_fragment(frags[2].0, &frags[2].1), Some(m));
    }

    #[test]
    fn four_full_fragments_complete() {
        let m = msg(720, 9);
        let frags = fragment(&m, 31).unwrap();
        assert_eq!(frags.len(), 4);
        let mut r = RtcmReassembler::new();
        let mut out = None;
        for (f, d) in frags.iter().rev() {
            out = r.on_fragment(*f, d);
        }
        assert_eq!(out, Some(m));
        assert!(fragment(&[0u8; 721], 0).is_none());
    }

    proptest! {
        #[test]
        fn arbitrary_fragments_never_panic_and_stay_bounded(frags in proptest::collection::vec((any::<u8>(), proptest::collection::vec(any::<u8>(), 0..200)), 0..64)) {
            let mut r = RtcmReassembler::new();
            for (f, d) in &frags {
                if let Some(m) = r.on_fragment(*f, d) {
                    prop_assert!(m.len() <= FRAGMENT_LEN * MAX_FRAGMENTS);
                }
                prop_assert!(r.slots.len() <= SLOTS);
            }
        }

        #[test]
        fn any_order_of_one_message_reassembles(len in 181usize..=720, order in Just(vec![0usize, 1, 2, 3]).prop_shuffle()) {
            let m = msg(len, 11);
            let frags = fragment(&m, 17).unwrap();
            let mut r = RtcmReassembler::new();
            let mut got = None;
            for &i in order.iter().filter(|&&i| i < frags.len()) {
                if let Some(x) = r.on_fragment(frags[i].0, &frags[i].1) {
                    got = Some(x);
                }
            }
            prop_assert_eq!(got, Some(m));
        }
    }
}
