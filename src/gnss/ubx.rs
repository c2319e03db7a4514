//! u-blox UBX: decoding of NAV-PVT and NAV-RELPOSNED into [`GnssFix`] on
//! the `ublox` crate's parser (protocol 27, the generation-9 receivers such
//! as the ZED-F9P), the CFG-VALSET that configures a receiver at start, and
//! an encoder of NAV-PVT for the simulated receiver.
//!
//! Only raw field accessors of the crate are used for flags: its decoded
//! carrier-solution accessor panics on the reserved value 3, and a byte
//! from the wire must never panic the vehicle.

use ublox::cfg_val::CfgVal;
use ublox::nav_pvt::proto27_31::NavPvtRef;
use ublox::packets::cfg_val::{CfgLayerSet, CfgValSetBuilder};
use ublox::proto27::{PacketRef, Proto27};
use ublox::{FixedBuffer, Parser, ParserError, UbxPacket};

use crate::interfaces::{FixType, GnssFix};
use crate::navigation::geo::GeoPoint;

/// The two sync characters that start every UBX frame.
pub const SYNC: [u8; 2] = [0xB5, 0x62];
/// Class and id of the frames handled here.
pub const CLASS_NAV: u8 = 0x01;
pub const ID_NAV_PVT: u8 = 0x07;
pub const ID_NAV_RELPOSNED: u8 = 0x3C;
pub const CLASS_ACK: u8 = 0x05;
pub const CLASS_CFG: u8 = 0x06;
pub const ID_CFG_VALSET: u8 = 0x8A;
/// NAV-PVT payload length (bytes).
pub const NAV_PVT_LEN: usize = 92;

/// Largest frame kept while it arrives: NAV-PVT, NAV-RELPOSNED and ACKs
/// are far shorter; longer frames (NAV-SAT, MON-VER …) are skipped, so the
/// decoder's memory is fixed whatever comes in.
const BUFFER_BYTES: usize = 1024;

/// A moving-base heading is attached to a NAV-PVT at most this far apart
/// in GPS time of week (ms): NAV-RELPOSNED of an epoch follows its NAV-PVT.
const HEADING_MATCH_MS: u32 = 1000;
const WEEK_MS: u32 = 604_800_000;

/// What one decoded frame meant.
#[derive(Debug, Clone, PartialEq)]
pub enum UbxEvent {
    /// A navigation solution (NAV-PVT). `time_s` is left 0: the caller
    /// stamps the arrival time.
    Fix { fix: GnssFix, itow_ms: u32 },
    /// The receiver accepted (`ack`) or refused a configuration message.
    Ack { class: u8, id: u8, ack: bool },
}

/// Frame counters.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct UbxStats {
    /// Frames with a good checksum (of any class).
    pub frames_ok: u64,
    pub checksum_errors: u64,
    /// Frames with a good checksum but a wrong length or field.
    pub malformed: u64,
    /// Frames longer than the decoder keeps, skipped.
    pub oversized: u64,
}

/// Streaming UBX decoder with fixed memory.
pub struct UbxDecoder {
    parser: Parser<FixedBuffer<BUFFER_BYTES>, Proto27>,
    stats: UbxStats,
    /// Latest valid moving-base heading: (iTOW ms, rad).
    heading: Option<(u32, f64)>,
}

impl Default for UbxDecoder {
    fn default() -> Self {
        Self::new()
    }
}

impl UbxDecoder {
    pub fn new() -> Self {
        UbxDecoder {
            parser: Parser::with_fixed_buffer(),
            stats: UbxStats::default(),
            heading: None,
        }
    }

    pub fn stats(&self) -> UbxStats {
        self.stats
    }

    /// Feed received bytes (any split); decoded events are appended to `out`.
    pub fn on_bytes(&mut self, bytes: &[u8], out: &mut Vec<UbxEvent>) {
        let mut it = self.parser.consume_ubx(bytes);
        while let Some(item) = it.next() {
            match item {
                Ok(UbxPacket::Proto27(p)) => {
                    self.stats.frames_ok += 1;
                    match p {
                        PacketRef::NavPvt(pvt) => {
                            let itow_ms = pvt.itow();
                            let mut fix = pvt_to_fix(&pvt);
                            if let Some((t, h)) = self.heading {
                                if tow_diff_ms(itow_ms, t) <= HEADING_MATCH_MS {
                                    fix.heading_rad = Some(h);
                                }
                            }
                            out.push(UbxEvent::Fix { fix, itow_ms });
                        }
                        PacketRef::NavRelPosNed(r) => {
                            self.heading = relposned_heading(
                                r.version(),
                                r.flags_raw(),
                                r.rel_pos_heading_degrees(),
                            )
                            .map(|h| (r.itow(), h));
                        }
                        PacketRef::AckAck(a) => out.push(UbxEvent::Ack {
                            class: a.class(),
                            id: a.msg_id(),
                            ack: true,
                        }),
                        PacketRef::AckNak(a) => out.push(UbxEvent::Ack {
                            class: a.class(),
                            id: a.msg_id(),
                            ack: false,
                        }),
                        _ => {}
                    }
                }
                // Only protocol 27 is compiled in.
                #[allow(unreachable_patterns)]
                Ok(_) => self.stats.frames_ok += 1,
                Err(ParserError::InvalidChecksum { .. }) => self.stats.checksum_errors += 1,
                Err(ParserError::OutOfMemory { .. }) => self.stats.oversized += 1,
                Err(_) => self.stats.malformed += 1,
            }
        }
    }
}

/// Distance between two GPS times of week (ms), across the week boundary.
fn tow_diff_ms(a: u32, b: u32) -> u32 {
    let d = a.abs_diff(b) % WEEK_MS;
    d.min(WEEK_MS - d)
}

/// Fix type from NAV-PVT's raw `fixType`, `flags` and `flags3`.
pub fn pvt_fix_type(fix_type: u8, flags: u8, flags3: u16) -> FixType {
    let gnss_fix_ok = flags & 0x01 != 0;
    let invalid_llh = flags3 & 0x01 != 0;
    if !gnss_fix_ok || invalid_llh {
        return FixType::NoFix;
    }
    match fix_type {
        2 => FixType::Fix2d,
        // 3D, or GNSS + dead reckoning.
        3 | 4 => match (flags >> 6) & 0x03 {
            1 => FixType::RtkFloat,
            2 => FixType::RtkFixed,
            _ if flags & 0x02 != 0 => FixType::Dgps,
            _ => FixType::Fix3d,
        },
        _ => FixType::NoFix,
    }
}

/// Upper bound (s) of NAV-PVT's `lastCorrectionAge` bucket; `None` when
/// the receiver has no corrections.
pub fn correction_age_s(bucket: u8) -> Option<f64> {
    const UPPER_S: [f64; 12] = [
        1.0, 2.0, 5.0, 10.0, 15.0, 20.0, 30.0, 45.0, 60.0, 90.0, 120.0, 120.0,
    ];
    match bucket {
        0 => None,
        b => Some(UPPER_S[usize::from(b - 1).min(UPPER_S.len() - 1)]),
    }
}

fn pvt_to_fix(p: &NavPvtRef<'_>) -> GnssFix {
    let flags = p.flags_raw();
    // flags3 is two bytes on the wire; the crate reads the low one, which
    // holds invalidLlh and lastCorrectionAge.
    let flags3 = u16::from(p.flags3_raw());
    let fix_type = pvt_fix_type(p.fix_type_raw(), flags, flags3);
    let pdop = p.pdop();
    GnssFix {
        time_s: 0.0,
        fix_type,
        position: GeoPoint::new(p.latitude(), p.longitude(), p.height_msl()),
        vel_ne_mps: fix_type
            .has_position()
            .then(|| (p.vel_north(), p.vel_east())),
        h_acc_m: Some(p.horizontal_accuracy()),
        v_acc_m: Some(p.vertical_accuracy()),
        speed_acc_mps: Some(p.speed_accuracy()),
        // NAV-PVT carries only the position DOP; like ArduPilot without
        // NAV-DOP, it stands in for the horizontal one (≥ HDOP).
        hdop: (pdop > 0.0).then_some(pdop),
        satellites: p.num_satellites(),
        correction_age_s: correction_age_s(((flags3 >> 1) & 0x0F) as u8),
        heading_rad: None,
    }
}

/// Heading (rad, clockwise from North, in [0, 2π)) of a NAV-RELPOSNED
/// version 1 when the receiver says it is valid with fixed ambiguities.
fn relposned_heading(version: u8, flags: u32, heading_deg: f64) -> Option<f64> {
    let gnss_fix_ok = flags & 0x01 != 0;
    let rel_pos_valid = flags & 0x04 != 0;
    let carr_fixed = (flags >> 3) & 0x03 == 2;
    let heading_valid = flags & 0x100 != 0;
    (version >= 1 && gnss_fix_ok && rel_pos_valid && carr_fixed && heading_valid)
        .then(|| heading_deg.to_radians().rem_euclid(std::f64::consts::TAU))
        .filter(|h| h.is_finite())
}

/// The 8-bit Fletcher checksum of UBX over class, id, length and payload.
pub fn checksum(data: &[u8]) -> [u8; 2] {
    let (mut a, mut b) = (0u8, 0u8);
    for &x in data {
        a = a.wrapping_add(x);
        b = b.wrapping_add(a);
    }
    [a, b]
}

/// One complete UBX frame. A payload longer than 65535 bytes is cut (no
/// caller sends one).
pub fn frame(class: u8, id: u8, payload: &[u8]) -> Vec<u8> {
    let len = payload.len().min(usize::from(u16::MAX));
    let mut f = Vec::with_capacity(len + 8);
    f.extend_from_slice(&SYNC);
    f.push(class);
    f.push(id);
    f.extend_from_slice(&(len as u16).to_le_bytes());
    f.extend_from_slice(&payload[..len]);
    let ck = checksum(&f[2..]);
    f.extend_from_slice(&ck);
    f
}

/// CFG-VALSET (RAM layer) for a generation-9 receiver: navigation at
/// `rate_hz`, NAV-PVT and NAV-RELPOSNED on every epoch on UART1 and USB,
/// UBX output and RTCM 3 input enabled on both, so that corrections from
/// the ground station reach it.
pub fn config_valset(rate_hz: f64) -> Vec<u8> {
    let rate_hz = if rate_hz.is_finite() { rate_hz } else { 5.0 };
    let meas_ms = (1000.0 / rate_hz.clamp(0.1, 25.0)).round() as u16;
    let items = [
        CfgVal::RateMeas(meas_ms),
        CfgVal::RateNav(1),
        CfgVal::MsgOutUbxNavPvtUart1(1),
        CfgVal::MsgOutUbxNavPvtUsb(1),
        CfgVal::MsgOutUbxNavRelposNedUart1(1),
        CfgVal::MsgOutUbxNavRelposNedUsb(1),
        CfgVal::Uart1OutProtUbx(true),
        CfgVal::UsbOutProtUbx(true),
        CfgVal::Uart1InProtRtcm3x(true),
        CfgVal::UsbInProtRtcm3x(true),
    ];
    let mut out = Vec::new();
    CfgValSetBuilder {
        version: 0,
        layers: CfgLayerSet::RAM,
        reserved1: 0,
        cfg_data: &items,
    }
    .extend_to(&mut out);
    out
}

/// The receiver's UTC time of a NAV-PVT, for the encoder.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct UtcTime {
    pub year: u16,
    pub month: u8,
    pub day: u8,
    pub hour: u8,
    pub min: u8,
    pub sec: u8,
}

fn mm(v: f64) -> i32 {
    (v * 1e3)
        .round()
        .clamp(f64::from(i32::MIN), f64::from(i32::MAX)) as i32
}

fn umm(v: Option<f64>) -> u32 {
    v.map_or(u32::MAX, |x| {
        (x * 1e3).round().clamp(0.0, f64::from(u32::MAX)) as u32
    })
}

/// Encode a [`GnssFix`] as a NAV-PVT frame (what a receiver would send),
/// for the simulated receiver.
pub fn encode_nav_pvt(fix: &GnssFix, itow_ms: u32, utc: UtcTime) -> Vec<u8> {
    let mut p = [0u8; NAV_PVT_LEN];
    let put = |p: &mut [u8; NAV_PVT_LEN], at: usize, b: &[u8]| {
        if let Some(dst) = p.get_mut(at..at + b.len()) {
            dst.copy_from_slice(b);
        }
    };
    put(&mut p, 0, &itow_ms.to_le_bytes());
    put(&mut p, 4, &utc.year.to_le_bytes());
    put(&mut p, 6, &[utc.month, utc.day, utc.hour, utc.min, utc.sec]);
    // validDate | validTime | fullyResolved
    put(&mut p, 11, &[0x07]);
    put(&mut p, 12, &50u32.to_le_bytes());
    let has = fix.fix_type.has_position() || fix.fix_type == FixType::Fix2d;
    let (fix_type, mut flags) = match fix.fix_type {
        FixType::NoGps | FixType::NoFix => (0u8, 0u8),
        FixType::Fix2d => (2, 0x01),
        FixType::Fix3d => (3, 0x01),
        FixType::Dgps => (3, 0x03),
        FixType::RtkFloat => (3, 0x03 | 0x40),
        FixType::RtkFixed => (3, 0x03 | 0x80),
    };
    if fix.heading_rad.is_some() {
        flags |= 0x20;
    }
    put(&mut p, 20, &[fix_type, flags, 0, fix.satellites]);
    let deg7 = |d: f64| {
        (d * 1e7)
            .round()
            .clamp(f64::from(i32::MIN), f64::from(i32::MAX)) as i32
    };
    put(&mut p, 24, &deg7(fix.position.lon_deg).to_le_bytes());
    put(&mut p, 28, &deg7(fix.position.lat_deg).to_le_bytes());
    put(&mut p, 32, &mm(fix.position.alt_m).to_le_bytes());
    put(&mut p, 36, &mm(fix.position.alt_m).to_le_bytes());
    put(&mut p, 40, &umm(fix.h_acc_m).to_le_bytes());
    put(&mut p, 44, &umm(fix.v_acc_m).to_le_bytes());
    let (vn, ve) = fix.vel_ne_mps.unwrap_or((0.0, 0.0));
    put(&mut p, 48, &mm(vn).to_le_bytes());
    put(&mut p, 52, &mm(ve).to_le_bytes());
    put(&mut p, 56, &0i32.to_le_bytes());
    put(&mut p, 60, &mm(vn.hypot(ve)).to_le_bytes());
    let head_mot = ve.atan2(vn).to_degrees().rem_euclid(360.0);
    put(&mut p, 64, &((head_mot * 1e5).round() as i32).to_le_bytes());
    put(&mut p, 68, &umm(fix.speed_acc_mps).to_le_bytes());
    put(&mut p, 72, &1_000_000u32.to_le_bytes());
    let pdop = fix
        .hdop
        .map_or(9999u16, |d| (d * 100.0).round().clamp(0.0, 9999.0) as u16);
    put(&mut p, 76, &pdop.to_le_bytes());
    let bucket = fix.correction_age_s.map_or(0u16, |a| {
        const UPPER_S: [f64; 11] = [
            1.0, 2.0, 5.0, 10.0, 15.0, 20.0, 30.0, 45.0, 60.0, 90.0, 120.0,
        ];
        UPPER_S
            .iter()
            .position(|&u| a < u)
            .map_or(12, |i| i as u16 + 1)
    });
    let flags3 = if has { 0 } else { 0x01 } | (bucket << 1);
    put(&mut p, 78, &flags3.to_le_bytes());
    let head_veh = fix
        .heading_rad
        .map_or(head_mot, |h| h.to_degrees().rem_euclid(360.0));
    put(&mut p, 84, &((head_veh * 1e5).round() as i32).to_le_bytes());
    frame(CLASS_NAV, ID_NAV_PVT, &p)
}

/// ACK-ACK (or ACK-NAK) of a configuration message, for the simulated
/// receiver.
pub fn encode_ack(class: u8, id: u8, ack: bool) -> Vec<u8> {
    frame(CLASS_ACK, u8::from(ack), &[class, id])
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn decode(bytes: &[u8]) -> (Vec<UbxEvent>, UbxStats) {
        let mut d = UbxDecoder::new();
        let mut out = Vec::new();
        d.on_bytes(bytes, &mut out);
        (out, d.stats())
    }

    fn sample_fix() -> GnssFix {
        GnssFix {
            time_s: 0.0,
            fix_type: FixType::RtkFixed,
            position: GeoPoint::new(47.397_742_1, 8.545_594_3, 488.123),
            vel_ne_mps: Some((1.234, -0.567)),
            h_acc_m: Some(0.014),
            v_acc_m: Some(0.021),
            speed_acc_mps: Some(0.05),
            hdop: Some(0.87),
            satellites: 23,
            correction_age_s: Some(0.6),
            heading_rad: None,
        }
    }

    /// A NAV-PVT built byte by byte from the interface description
    /// (offsets of UBX-NAV-PVT), independent of the encoder.
    fn golden_nav_pvt() -> Vec<u8> {
        let mut p = vec![0u8; 92];
        p[0..4].copy_from_slice(&123_456_000u32.to_le_bytes());
        p[20] = 3; // 3D
        p[21] = 0x01 | 0x02 | 0x40; // gnssFixOK, diffSoln, carrSoln = float
        p[23] = 17;
        p[24..28].copy_from_slice(&85_455_943i32.to_le_bytes()); // lon 8.5455943
        p[28..32].copy_from_slice(&473_977_421i32.to_le_bytes()); // lat 47.3977421
        p[36..40].copy_from_slice(&488_500i32.to_le_bytes()); // hMSL 488.5 m
        p[40..44].copy_from_slice(&120u32.to_le_bytes()); // hAcc 0.12 m
        p[44..48].copy_from_slice(&250u32.to_le_bytes());
        p[48..52].copy_from_slice(&1500i32.to_le_bytes()); // velN 1.5
        p[52..56].copy_from_slice(&(-250i32).to_le_bytes()); // velE -0.25
        p[68..72].copy_from_slice(&80u32.to_le_bytes());
        p[76..78].copy_from_slice(&150u16.to_le_bytes()); // pDOP 1.5
        p[78..80].copy_from_slice(&(3u16 << 1).to_le_bytes()); // corrections 2-5 s old
        let mut f = vec![0xB5, 0x62, 0x01, 0x07, 92, 0];
        f.extend_from_slice(&p);
        let (mut a, mut b) = (0u8, 0u8);
        for &x in &f[2..] {
            a = a.wrapping_add(x);
            b = b.wrapping_add(a);
        }
        f.push(a);
        f.push(b);
        f
    }

    fn fix_of(events: &[UbxEvent]) -> Vec<GnssFix> {
        events
            .iter()
            .filter_map(|e| match e {
                UbxEvent::Fix { fix, .. } => Some(*fix),
                _ => None,
            })
            .collect()
    }

    #[test]
    fn golden_nav_pvt_decodes() {
        let (ev, st) = decode(&golden_nav_pvt());
        assert_eq!(st.frames_ok, 1);
        let fixes = fix_of(&ev);
        assert_eq!(fixes.len(), 1);
        let f = fixes[0];
        assert_eq!(f.fix_type, FixType::RtkFloat);
        assert!((f.position.lat_deg - 47.397_742_1).abs() < 1e-9);
        assert!((f.position.lon_deg - 8.545_594_3).abs() < 1e-9);
        assert!((f.position.alt_m - 488.5).abs() < 1e-9);
        assert_eq!(f.satellites, 17);
        let (vn, ve) = f.vel_ne_mps.unwrap();
        assert!((vn - 1.5).abs() < 1e-9 && (ve + 0.25).abs() < 1e-9);
        assert!((f.h_acc_m.unwrap() - 0.12).abs() < 1e-9);
        assert!((f.hdop.unwrap() - 1.5).abs() < 1e-9);
        assert_eq!(f.correction_age_s, Some(5.0));
        assert!(matches!(
            ev[0],
            UbxEvent::Fix {
                itow_ms: 123_456_000,
                ..
            }
        ));
    }

    #[test]
    fn the_encoder_agrees_with_the_golden_checksum_rule() {
        let f = encode_nav_pvt(&sample_fix(), 1000, UtcTime::default());
        assert_eq!(f.len(), 100);
        assert_eq!(&f[..6], &[0xB5, 0x62, 0x01, 0x07, 92, 0]);
        assert_eq!(
            checksum(&golden_nav_pvt()[2..98]),
            [golden_nav_pvt()[98], golden_nav_pvt()[99]]
        );
    }

    #[test]
    fn encoded_fix_round_trips() {
        for fix_type in [
            FixType::NoFix,
            FixType::Fix3d,
            FixType::Dgps,
            FixType::RtkFloat,
            FixType::RtkFixed,
        ] {
            let fix = GnssFix {
                fix_type,
                ..sample_fix()
            };
            let (ev, _) = decode(&encode_nav_pvt(&fix, 5, UtcTime::default()));
            let got = fix_of(&ev);
            assert_eq!(got.len(), 1, "{fix_type:?}");
            let g = got[0];
            assert_eq!(g.fix_type, fix_type);
            if fix_type.has_position() {
                assert!((g.position.lat_deg - fix.position.lat_deg).abs() < 1e-7);
                assert!((g.position.lon_deg - fix.position.lon_deg).abs() < 1e-7);
                assert!((g.position.alt_m - fix.position.alt_m).abs() < 1e-3);
                let (vn, ve) = g.vel_ne_mps.unwrap();
                assert!((vn - 1.234).abs() < 1e-3 && (ve + 0.567).abs() < 1e-3);
                assert_eq!(g.correction_age_s, Some(1.0));
            } else {
                assert_eq!(g.vel_ne_mps, None);
            }
        }
    }

    #[test]
    fn input_split_at_every_byte_gives_the_same_fix() {
        let mut stream = golden_nav_pvt();
        stream.extend(encode_nav_pvt(&sample_fix(), 2000, UtcTime::default()));
        let (whole, _) = decode(&stream);
        assert_eq!(whole.len(), 2);
        for cut in 0..=stream.len() {
            let mut d = UbxDecoder::new();
            let mut out = Vec::new();
            d.on_bytes(&stream[..cut], &mut out);
            d.on_bytes(&stream[cut..], &mut out);
            assert_eq!(out, whole, "cut at {cut}");
        }
        // One byte at a time.
        let mut d = UbxDecoder::new();
        let mut out = Vec::new();
        for b in &stream {
            d.on_bytes(std::slice::from_ref(b), &mut out);
        }
        assert_eq!(out, whole);
    }

    #[test]
    fn a_corrupted_byte_is_a_checksum_error_and_the_next_frame_survives() {
        let good = golden_nav_pvt();
        for at in 6..good.len() {
            let mut bad = good.clone();
            bad[at] ^= 0x10;
            let mut stream = b"garbage\xb5".to_vec();
            stream.extend(&bad);
            stream.extend(&good);
            let (ev, st) = decode(&stream);
            assert_eq!(fix_of(&ev).len(), 1, "corrupted byte {at}");
            assert_eq!(st.checksum_errors, 1, "corrupted byte {at}");
        }
    }

    #[test]
    fn acks_and_naks() {
        let mut s = encode_ack(CLASS_CFG, ID_CFG_VALSET, true);
        s.extend(encode_ack(CLASS_CFG, ID_CFG_VALSET, false));
        let (ev, _) = decode(&s);
        assert_eq!(
            ev,
            vec![
                UbxEvent::Ack {
                    class: CLASS_CFG,
                    id: ID_CFG_VALSET,
                    ack: true
                },
                UbxEvent::Ack {
                    class: CLASS_CFG,
                    id: ID_CFG_VALSET,
                    ack: false
                },
            ]
        );
    }

    fn relposned(itow: u32, heading_deg: f64, flags: u32) -> Vec<u8> {
        let mut p = vec![0u8; 64];
        p[0] = 1;
        p[4..8].copy_from_slice(&itow.to_le_bytes());
        p[24..28].copy_from_slice(&((heading_deg * 1e5) as i32).to_le_bytes());
        p[60..64].copy_from_slice(&flags.to_le_bytes());
        frame(CLASS_NAV, ID_NAV_RELPOSNED, &p)
    }

    #[test]
    fn moving_base_heading_is_attached_when_valid_and_fixed() {
        let ok_flags = 0x01 | 0x04 | (2 << 3) | 0x100;
        let mut s = relposned(1000, 90.0, ok_flags);
        s.extend(encode_nav_pvt(&sample_fix(), 1200, UtcTime::default()));
        let (ev, _) = decode(&s);
        let h = fix_of(&ev)[0].heading_rad.unwrap();
        assert!((h - std::f64::consts::FRAC_PI_2).abs() < 1e-6);
        // Float ambiguities, reserved carrier value 3, or no heading-valid
        // bit: no heading (and no panic on the reserved value).
        for flags in [
            0x01 | 0x04 | (1 << 3) | 0x100,
            0x01 | 0x04 | (3 << 3) | 0x100,
            0x01 | 0x04 | (2 << 3),
        ] {
            let mut s = relposned(1000, 90.0, flags);
            s.extend(encode_nav_pvt(&sample_fix(), 1200, UtcTime::default()));
            let (ev, _) = decode(&s);
            assert_eq!(fix_of(&ev)[0].heading_rad, None, "flags {flags:#x}");
        }
        // Too old a heading is not attached.
        let mut s = relposned(1000, 90.0, ok_flags);
        s.extend(encode_nav_pvt(&sample_fix(), 5000, UtcTime::default()));
        let (ev, _) = decode(&s);
        assert_eq!(fix_of(&ev)[0].heading_rad, None);
    }

    #[test]
    fn fix_type_rules() {
        assert_eq!(pvt_fix_type(3, 0x00, 0), FixType::NoFix, "gnssFixOK clear");
        assert_eq!(pvt_fix_type(3, 0x01, 1), FixType::NoFix, "invalidLlh");
        assert_eq!(pvt_fix_type(2, 0x01, 0), FixType::Fix2d);
        assert_eq!(pvt_fix_type(4, 0x01, 0), FixType::Fix3d);
        assert_eq!(
            pvt_fix_type(1, 0x01, 0),
            FixType::NoFix,
            "dead reckoning only"
        );
        assert_eq!(pvt_fix_type(5, 0x01, 0), FixType::NoFix, "time only");
        assert_eq!(pvt_fix_type(3, 0x03, 0), FixType::Dgps);
        assert_eq!(
            pvt_fix_type(3, 0xC3, 0),
            FixType::Dgps,
            "reserved carrier value"
        );
        assert_eq!(correction_age_s(0), None);
        assert_eq!(correction_age_s(1), Some(1.0));
        assert_eq!(correction_age_s(15), Some(120.0));
    }

    #[test]
    fn valset_is_a_valid_frame_with_the_rate() {
        let v = config_valset(5.0);
        assert_eq!(&v[..4], &[0xB5, 0x62, CLASS_CFG, ID_CFG_VALSET]);
        let n = v.len();
        assert_eq!(checksum(&v[2..n - 2]), [v[n - 2], v[n - 1]]);
        let len = usize::from(u16::from_le_bytes([v[4], v[5]]));
        assert_eq!(len + 8, n);
        // CFG-RATE-MEAS (0x30210001) = 200 ms, little endian key then value.
        let key = 0x3021_0001u32.to_le_bytes();
        let at = v.windows(4).position(|w| w == key).unwrap();
        assert_eq!(&v[at + 4..at + 6], &200u16.to_le_bytes());
    }

    #[test]
    fn an_oversized_frame_is_skipped_with_bounded_memory() {
        let big = frame(0x02, 0x15, &vec![0u8; 3000]);
        let mut s = big.clone();
        s.extend(golden_nav_pvt());
        let mut d = UbxDecoder::new();
        let mut out = Vec::new();
        for chunk in s.chunks(100) {
            d.on_bytes(chunk, &mut out);
        }
        assert_eq!(fix_of(&out).len(), 1);
    }

    proptest! {
        #[test]
        fn never_panics_on_arbitrary_bytes(chunks in proptest::collection::vec(proptest::collection::vec(any::<u8>(), 0..300), 0..8)) {
            let mut d = UbxDecoder::new();
            let mut out = Vec::new();
            for c in &chunks {
                d.on_bytes(c, &mut out);
            }
        }

        #[test]
        fn never_panics_on_frames_with_arbitrary_payloads(class in any::<u8>(), id in any::<u8>(), payload in proptest::collection::vec(any::<u8>(), 0..120)) {
            let mut d = UbxDecoder::new();
            let mut out = Vec::new();
            d.on_bytes(&frame(class, id, &payload), &mut out);
            // NAV-PVT / RELPOSNED with exactly their lengths and random content.
            let mut p = payload.clone();
            p.resize(92, 0);
            d.on_bytes(&frame(CLASS_NAV, ID_NAV_PVT, &p), &mut out);
            p.resize(64, 0);
            d.on_bytes(&frame(CLASS_NAV, ID_NAV_RELPOSNED, &p), &mut out);
        }
    }
}
