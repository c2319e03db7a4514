//! Consistent Overhead Byte Stuffing (Cheshire & Baker, 1999).
//!
//! COBS rewrites a byte string so that it contains no 0x00, at a cost of one
//! byte plus at most one byte per 254; 0x00 is then free to delimit frames.
//! These functions work on one frame and neither add nor expect the
//! delimiter. The encoder produces the minimal encoding (no trailing 0x01
//! code after a final full 254-byte block), as in the published examples.

use thiserror::Error;

/// Why a COBS operation failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Error)]
pub enum CobsError {
    /// The output buffer cannot hold the result.
    #[error("output buffer too small")]
    BufferTooSmall,
    /// A 0x00 byte inside an encoded frame.
    #[error("zero byte inside a COBS-encoded frame")]
    ZeroByte,
    /// A code byte announces more bytes than the frame holds.
    #[error("COBS code byte runs past the end of the frame")]
    Truncated,
}

/// Worst-case encoded length of `n` input bytes (delimiter not included).
pub const fn max_encoded_len(n: usize) -> usize {
    n + 1 + n / 254
}

/// Encode `src` into `dst`; returns the number of bytes written.
///
/// `dst.len() >= max_encoded_len(src.len())` always suffices.
pub fn encode(src: &[u8], dst: &mut [u8]) -> Result<usize, CobsError> {
    let mut code_idx = 0usize;
    let mut out = 1usize;
    let mut code: u8 = 1;
    put(dst, 0, 0)?; // reserve the first code byte
    for (i, &b) in src.iter().enumerate() {
        if b == 0 {
            put(dst, code_idx, code)?;
            code_idx = out;
            put(dst, code_idx, 0)?;
            out += 1;
            code = 1;
        } else {
            put(dst, out, b)?;
            out += 1;
            code += 1;
            if code == 0xFF && i + 1 < src.len() {
                put(dst, code_idx, code)?;
                code_idx = out;
                put(dst, code_idx, 0)?;
                out += 1;
                code = 1;
            }
        }
    }
    put(dst, code_idx, code)?;
    Ok(out)
}

/// Decode one encoded frame `src` (without its delimiter) into `dst`;
/// returns the number of bytes written. An empty `src` decodes to nothing.
pub fn decode(src: &[u8], dst: &mut [u8]) -> Result<usize, CobsError> {
    let mut i = 0usize;
    let mut out = 0usize;
    while i < src.len() {
        let code = src[i];
        if code == 0 {
            return Err(CobsError::ZeroByte);
        }
        i += 1;
        let n = usize::from(code - 1);
        let block = src.get(i..i + n).ok_or(CobsError::Truncated)?;
        if block.contains(&0) {
            return Err(CobsError::ZeroByte);
        }
        dst.get_mut(out..out + n)
            .ok_or(CobsError::BufferTooSmall)?
            .copy_from_slice(block);
        out += n;
        i += n;
        if code != 0xFF && i < src.len() {
            put(dst, out, 0)?;
            out += 1;
        }
    }
    Ok(out)
}

fn put(dst: &mut [u8], idx: usize, b: u8) -> Result<(), CobsError> {
    *dst.get_mut(idx).ok_or(CobsError::BufferTooSmall)? = b;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn enc(src: &[u8]) -> Vec<u8> {
        let mut dst = vec![0u8; max_encoded_len(src.len())];
        let n = encode(src, &mut dst).unwrap();
        dst.truncate(n);
        dst
    }

    fn dec(src: &[u8]) -> Result<Vec<u8>, CobsError> {
        let mut dst = vec![0u8; src.len()];
        let n = decode(src, &mut dst)?;
        dst.truncate(n);
        Ok(dst)
    }

    /// The published examples, written with their trailing delimiter.
    fn known_vectors() -> Vec<(Vec<u8>, Vec<u8>)> {
        let r1_254: Vec<u8> = (0x01..=0xFE).collect();
        let r0_254: Vec<u8> = (0x00..=0xFE).collect();
        let r1_255: Vec<u8> = (0x01..=0xFF).collect();
        let r2_255_0: Vec<u8> = (0x02..=0xFF).chain([0x00]).collect();
        let r3_255_0_1: Vec<u8> = (0x03..=0xFF).chain([0x00, 0x01]).collect();
        let cat = |parts: &[&[u8]]| parts.concat();
        vec![
            (vec![0x00], vec![0x01, 0x01, 0x00]),
            (vec![0x00, 0x00], vec![0x01, 0x01, 0x01, 0x00]),
            (vec![0x00, 0x11, 0x00], vec![0x01, 0x02, 0x11, 0x01, 0x00]),
            (
                vec![0x11, 0x22, 0x00, 0x33],
                vec![0x03, 0x11, 0x22, 0x02, 0x33, 0x00],
            ),
            (
                vec![0x11, 0x22, 0x33, 0x44],
                vec![0x05, 0x11, 0x22, 0x33, 0x44, 0x00],
            ),
            (
                vec![0x11, 0x00, 0x00, 0x00],
                vec![0x02, 0x11, 0x01, 0x01, 0x01, 0x00],
            ),
            (r1_254.clone(), cat(&[&[0xFF], &r1_254, &[0x00]])),
            (r0_254.clone(), cat(&[&[0x01, 0xFF], &r1_254, &[0x00]])),
            (
                r1_255.clone(),
                cat(&[&[0xFF], &r1_254, &[0x02, 0xFF, 0x00]]),
            ),
            (r2_255_0, cat(&[&[0xFF], &r1_255[1..], &[0x01, 0x01, 0x00]])),
            (
                r3_255_0_1,
                cat(&[&[0xFE], &r1_255[2..], &[0x02, 0x01, 0x00]]),
            ),
        ]
    }

    #[test]
    fn known_vectors_encode_and_decode() {
        for (raw, wire) in known_vectors() {
            let stuffed = &wire[..wire.len() - 1];
            assert_eq!(enc(&raw), stuffed, "encode {raw:02x?}");
            assert_eq!(dec(stuffed).unwrap(), raw, "decode {stuffed:02x?}");
        }
    }

    #[test]
    fn empty_input() {
        assert_eq!(enc(&[]), vec![0x01]);
        assert_eq!(dec(&[0x01]).unwrap(), Vec::<u8>::new());
        assert_eq!(dec(&[]).unwrap(), Vec::<u8>::new());
    }

    #[test]
    fn malformed_input_is_rejected() {
        assert_eq!(dec(&[0x03, 0x11]), Err(CobsError::Truncated));
        assert_eq!(dec(&[0x03, 0x11, 0x00]), Err(CobsError::ZeroByte));
        assert_eq!(dec(&[0x00]), Err(CobsError::ZeroByte));
    }

    #[test]
    fn small_buffers_are_reported() {
        let mut dst = [0u8; 3];
        assert_eq!(encode(&[1, 2, 3], &mut dst), Err(CobsError::BufferTooSmall));
        let mut dst = [0u8; 1];
        assert_eq!(
            decode(&[0x03, 0x11, 0x22], &mut dst),
            Err(CobsError::BufferTooSmall)
        );
        assert_eq!(encode(&[], &mut []), Err(CobsError::BufferTooSmall));
    }

    proptest! {
        #[test]
        fn round_trip(data in proptest::collection::vec(any::<u8>(), 0..700)) {
            let e = enc(&data);
            prop_assert!(!e.contains(&0));
            prop_assert!(e.len() <= max_encoded_len(data.len()));
            prop_assert_eq!(dec(&e).unwrap(), data);
        }

        #[test]
        fn decode_never_panics(data in proptest::collection::vec(any::<u8>(), 0..600)) {
            let mut dst = vec![0u8; 300];
            let _ = decode(&data, &mut dst);
        }
    }
}
