//! NMEA 0183: sentences split out of the byte stream with bounded memory,
//! checked and parsed with the `nmea` crate (GGA, RMC, VTG, GST), and
//! merged into one [`GnssFix`] per receiver epoch; plus an encoder of
//! those sentences for the simulated receiver.
//!
//! An epoch ends with its GGA (position, fix quality, satellites, HDOP,
//! age of corrections). Velocity comes from the RMC or VTG received since
//! the previous GGA (u-blox sends RMC, VTG, GGA in that order) and the
//! accuracy from the latest GST (sent after GGA, so it describes the epoch
//! before: good enough for an accuracy figure).

use nmea::sentences::FixType as NmeaFixType;
use nmea::ParseResult;

use crate::interfaces::{FixType, GnssFix};
use crate::navigation::geo::GeoPoint;

/// Longest sentence kept (bytes, from `$` to the checksum), the `nmea`
/// crate's limit; longer lines are dropped as garbage.
pub const MAX_SENTENCE: usize = nmea::SENTENCE_MAX_LEN;
const KNOT_MPS: f64 = 1852.0 / 3600.0;
/// A GST older than this many epochs is not used.
const GST_MAX_AGE_EPOCHS: u32 = 2;

/// Sentence counters.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct NmeaStats {
    /// Sentences with a good checksum (of any type).
    pub sentences_ok: u64,
    pub checksum_errors: u64,
    /// Lines that are not sentences: no checksum, bad characters, too long.
    pub garbage: u64,
    /// Sentences with a good checksum whose fields did not parse.
    pub parse_errors: u64,
}

/// One checked line: what [`SentenceSplitter`] hands on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Line {
    /// Checksum matches; the text between `$` and the end of the checksum.
    Valid,
    ChecksumError,
    Garbage,
}

/// Splits a byte stream into `$…*hh` lines with fixed memory.
#[derive(Debug, Default)]
pub struct SentenceSplitter {
    line: Vec<u8>,
    in_line: bool,
    overlong: bool,
}

impl SentenceSplitter {
    /// Feed bytes; `each` gets every complete line (without CR/LF) and
    /// whether it is a valid sentence.
    pub fn on_bytes(&mut self, bytes: &[u8], mut each: impl FnMut(&str, Line)) {
        for &b in bytes {
            match b {
                b'$' => {
                    if self.in_line && !self.line.is_empty() {
                        each("", Line::Garbage);
                    }
                    self.line.clear();
                    self.line.push(b);
                    self.in_line = true;
                    self.overlong = false;
                }
                b'\r' | b'\n' => {
                    if self.in_line {
                        self.in_line = false;
                        if self.overlong {
                            each("", Line::Garbage);
                        } else {
                            let line = std::mem::take(&mut self.line);
                            match std::str::from_utf8(&line) {
                                Ok(s) => each(s, check(s)),
                                Err(_) => each("", Line::Garbage),
                            }
                            self.line = line;
                        }
                        self.line.clear();
                    }
                }
                _ if self.in_line => {
                    if self.line.len() >= MAX_SENTENCE {
                        self.overlong = true;
                    } else {
                        self.line.push(b);
                    }
                }
                _ => {}
            }
        }
    }
}

/// Checksum check of one line (`$` … `*hh`).
fn check(line: &str) -> Line {
    if !line.is_ascii() {
        return Line::Garbage;
    }
    let Some((body, ck)) = line.strip_prefix('$').and_then(|l| l.rsplit_once('*')) else {
        return Line::Garbage;
    };
    let Ok(found) = u8::from_str_radix(ck, 16) else {
        return Line::Garbage;
    };
    if ck.len() != 2 || body.len() < 6 {
        return Line::Garbage;
    }
    if checksum(body) == found {
        Line::Valid
    } else {
        Line::ChecksumError
    }
}

/// XOR of the characters between `$` and `*`.
pub fn checksum(body: &str) -> u8 {
    body.bytes().fold(0, |c, x| c ^ x)
}

#[derive(Debug, Clone, Copy, Default)]
struct Gst {
    h_acc_m: Option<f64>,
    v_acc_m: Option<f64>,
    epoch: u32,
}

/// Streaming NMEA decoder: bytes in, one fix per GGA out.
#[derive(Debug, Default)]
pub struct NmeaDecoder {
    splitter: SentenceSplitter,
    stats: NmeaStats,
    /// Velocity (m/s North, East) since the last GGA.
    vel_ne_mps: Option<(f64, f64)>,
    gst: Option<Gst>,
    epochs: u32,
}

impl NmeaDecoder {
    pub fn new() -> Self {
        Self::default()
    }

    pub fn stats(&self) -> NmeaStats {
        self.stats
    }

    /// Feed received bytes (any split); complete fixes are appended to
    /// `out` with `time_s` left 0 for the caller to stamp.
    pub fn on_bytes(&mut self, bytes: &[u8], out: &mut Vec<GnssFix>) {
        let mut splitter = std::mem::take(&mut self.splitter);
        splitter.on_bytes(bytes, |line, kind| match kind {
            Line::Garbage => self.stats.garbage += 1,
            Line::ChecksumError => self.stats.checksum_errors += 1,
            Line::Valid => {
                self.stats.sentences_ok += 1;
                self.sentence(line, out);
            }
        });
        self.splitter = splitter;
    }

    fn sentence(&mut self, line: &str, out: &mut Vec<GnssFix>) {
        let parsed = match nmea::parse_str(line) {
            Ok(p) => p,
            // Other sentence types (GSA, GSV, TXT …) are fine to ignore.
            Err(nmea::Error::Unsupported(_))
            | Err(nmea::Error::DisabledSentence)
            | Err(nmea::Error::Unknown(_)) => return,
            Err(_) => {
                self.stats.parse_errors += 1;
                return;
            }
        };
        match parsed {
            ParseResult::RMC(r) => {
                if let Some(v) = velocity(r.speed_over_ground, r.true_course) {
                    self.vel_ne_mps = Some(v);
                }
            }
            ParseResult::VTG(v) => {
                if let Some(v) = velocity(v.speed_over_ground, v.true_course) {
                    self.vel_ne_mps = Some(v);
                }
            }
            ParseResult::GST(g) => {
                let h = match (g.lat_sd, g.long_sd) {
                    (Some(a), Some(b)) => Some(f64::from(a).hypot(f64::from(b))),
                    _ => None,
                };
                self.gst = Some(Gst {
                    h_acc_m: h.filter(|x| x.is_finite()),
                    v_acc_m: g.alt_sd.map(f64::from).filter(|x| x.is_finite()),
                    epoch: self.epochs,
                });
            }
            ParseResult::GGA(g) => {
                let fix_type = match g.fix_type {
                    Some(NmeaFixType::Gps) => FixType::Fix3d,
                    Some(NmeaFixType::DGps | NmeaFixType::Pps) => FixType::Dgps,
                    Some(NmeaFixType::Rtk) => FixType::RtkFixed,
                    Some(NmeaFixType::FloatRtk) => FixType::RtkFloat,
                    _ => FixType::NoFix,
                };
                let pos = match (g.latitude, g.longitude) {
                    (Some(lat), Some(lon)) if lat.is_finite() && lon.is_finite() => {
                        Some(GeoPoint::new(lat, lon, g.altitude.map_or(0.0, f64::from)))
                    }
                    _ => None,
                };
                let fix_type = if pos.is_some() {
                    fix_type
                } else {
                    FixType::NoFix
                };
                let gst = self
                    .gst
                    .filter(|s| self.epochs.wrapping_sub(s.epoch) < GST_MAX_AGE_EPOCHS);
                let vel = self.vel_ne_mps.take();
                self.epochs = self.epochs.wrapping_add(1);
                out.push(GnssFix {
                    time_s: 0.0,
                    fix_type,
                    position: pos.unwrap_or_default(),
                    vel_ne_mps: vel.filter(|_| fix_type.has_position()),
                    h_acc_m: gst.and_then(|s| s.h_acc_m),
                    v_acc_m: gst.and_then(|s| s.v_acc_m),
                    speed_acc_mps: None,
                    hdop: g.hdop.map(f64::from).filter(|d| d.is_finite() && *d > 0.0),
                    satellites: g.fix_satellites.map_or(0, |n| n.min(255) as u8),
                    correction_age_s: gga_correction_age_s(line),
                    heading_rad: None,
                });
            }
            _ => {}
        }
    }
}

fn velocity(speed_kn: Option<f32>, course_deg: Option<f32>) -> Option<(f64, f64)> {
    let v = f64::from(speed_kn?) * KNOT_MPS;
    if !v.is_finite() {
        return None;
    }
    match course_deg.map(f64::from).filter(|c| c.is_finite()) {
        Some(c) => {
            let c = c.to_radians();
            Some((v * c.cos(), v * c.sin()))
        }
        // No course: only a standstill gives a velocity.
        None => (v.abs() < 1e-3).then_some((0.0, 0.0)),
    }
}

/// GGA field 13, the age of the differential corrections (s), which the
/// `nmea` crate does not keep.
fn gga_correction_age_s(line: &str) -> Option<f64> {
    let body = line.rsplit_once('*').map_or(line, |(b, _)| b);
    body.split(',')
        .nth(13)
        .and_then(|f| f.trim().parse::<f64>().ok())
        .filter(|a| a.is_finite() && *a >= 0.0)
}

/// Frame a sentence body (`GPGGA,…`) as `$body*hh\r\n`.
pub fn sentence(body: &str) -> String {
    format!("${body}*{:02X}\r\n", checksum(body))
}

fn lat_field(lat: f64) -> String {
    let h = if lat < 0.0 { 'S' } else { 'N' };
    let a = lat.abs().min(90.0);
    let d = a.floor();
    format!("{:02}{:08.5},{h}", d as u32, (a - d) * 60.0)
}

fn lon_field(lon: f64) -> String {
    let h = if lon < 0.0 { 'W' } else { 'E' };
    let a = lon.abs().min(180.0);
    let d = a.floor();
    format!("{:03}{:08.5},{h}", d as u32, (a - d) * 60.0)
}

fn time_field(utc_s_of_day: f64) -> String {
    let t = if utc_s_of_day.is_finite() {
        utc_s_of_day.rem_euclid(86_400.0)
    } else {
        0.0
    };
    let cs = (t * 100.0).round() as u64 % 8_640_000;
    format!(
        "{:02}{:02}{:02}.{:02}",
        cs / 360_000,
        cs / 6000 % 60,
        cs / 100 % 60,
        cs % 100
    )
}

/// One epoch as a receiver sends it: RMC, VTG, GST (when accuracies are
/// known) and GGA, at `utc_s_of_day` on `date_ddmmyy`.
pub fn encode_epoch(fix: &GnssFix, utc_s_of_day: f64, date_ddmmyy: &str) -> String {
    let time = time_field(utc_s_of_day);
    let has = fix.fix_type.has_position() || fix.fix_type == FixType::Fix2d;
    let (lat, lon) = if has {
        (
            lat_field(fix.position.lat_deg),
            lon_field(fix.position.lon_deg),
        )
    } else {
        (",".to_string(), ",".to_string())
    };
    let (vn, ve) = fix.vel_ne_mps.unwrap_or((0.0, 0.0));
    let speed_kn = vn.hypot(ve) / KNOT_MPS;
    let course = ve.atan2(vn).to_degrees().rem_euclid(360.0);
    let mode = match fix.fix_type {
        FixType::NoGps | FixType::NoFix => 'N',
        FixType::Fix2d | FixType::Fix3d => 'A',
        FixType::Dgps => 'D',
        FixType::RtkFixed => 'R',
        FixType::RtkFloat => 'F',
    };
    let status = if has { 'A' } else { 'V' };
    let mut s = String::new();
    s += &sentence(&format!(
        "GPRMC,{time},{status},{lat},{lon},{speed_kn:.3},{course:.2},{date_ddmmyy},,,{mode}"
    ));
    s += &sentence(&format!(
        "GPVTG,{course:.2},T,,M,{speed_kn:.3},N,{:.3},K,{mode}",
        speed_kn * 1.852
    ));
    if let Some(h) = fix.h_acc_m {
        let sd = h / std::f64::consts::SQRT_2;
        let v = fix.v_acc_m.map(|v| format!("{v:.3}")).unwrap_or_default();
        s += &sentence(&format!(
            "GPGST,{time},{h:.3},{h:.3},{h:.3},0.0,{sd:.3},{sd:.3},{v}"
        ));
    }
    let quality = match fix.fix_type {
        FixType::NoGps | FixType::NoFix => 0,
        FixType::Fix2d | FixType::Fix3d => 1,
        FixType::Dgps => 2,
        FixType::RtkFixed => 4,
        FixType::RtkFloat => 5,
    };
    let hdop = fix.hdop.map(|d| format!("{d:.2}")).unwrap_or_default();
    let alt = if has {
        format!("{:.3}", fix.position.alt_m)
    } else {
        String::new()
    };
    let age = fix
        .correction_age_s
        .map(|a| format!("{a:.1}"))
        .unwrap_or_default();
    let station = if fix.correction_age_s.is_some() {
        "0000"
    } else {
        ""
    };
    s += &sentence(&format!(
        "GPGGA,{time},{lat},{lon},{quality},{:02},{hdop},{alt},M,0.0,M,{age},{station}",
        fix.satellites
    ));
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    // Sentences from a u-blox receiver (checksums as sent).
    const RMC: &str = "$GPRMC,083559.00,A,4717.11437,N,00833.91522,E,0.004,77.52,091202,,,A*57\r\n";
    const VTG: &str = "$GPVTG,77.52,T,,M,0.004,N,0.008,K,A*06\r\n";
    const GGA: &str =
        "$GPGGA,092725.00,4717.11399,N,00833.91590,E,1,08,1.01,499.6,M,48.0,M,,*5B\r\n";
    const GST: &str = "$GPGST,082356.00,1.8,,,,1.7,1.3,2.2*7E\r\n";
    // An RTK-fixed GGA with a 1.2 s correction age and station 0042.
    const GGA_RTK: &str =
        "GPGGA,092725.00,4717.11399,N,00833.91590,E,4,18,0.61,499.6,M,48.0,M,1.2,0042";

    fn decode(s: &[u8]) -> (Vec<GnssFix>, NmeaStats) {
        let mut d = NmeaDecoder::new();
        let mut out = Vec::new();
        d.on_bytes(s, &mut out);
        (out, d.stats())
    }

    #[test]
    fn golden_sentences_have_good_checksums() {
        for s in [RMC, VTG, GGA, GST] {
            let line = s.trim_end();
            assert_eq!(check(line), Line::Valid, "{line}");
        }
    }

    #[test]
    fn a_ublox_epoch_gives_one_fix() {
        let stream = format!("{RMC}{VTG}{GST}{GGA}");
        let (fixes, st) = decode(stream.as_bytes());
        assert_eq!(st.sentences_ok, 4);
        assert_eq!(fixes.len(), 1);
        let f = fixes[0];
        assert_eq!(f.fix_type, FixType::Fix3d);
        assert!((f.position.lat_deg - (47.0 + 17.11399 / 60.0)).abs() < 1e-7);
        assert!((f.position.lon_deg - (8.0 + 33.91590 / 60.0)).abs() < 1e-7);
        assert!((f.position.alt_m - 499.6).abs() < 1e-3);
        assert_eq!(f.satellites, 8);
        assert!((f.hdop.unwrap() - 1.01).abs() < 1e-6);
        let (vn, ve) = f.vel_ne_mps.unwrap();
        assert!(vn.hypot(ve) < 0.01);
        assert!((f.h_acc_m.unwrap() - 1.7f64.hypot(1.3)).abs() < 1e-5);
        assert!((f.v_acc_m.unwrap() - 2.2).abs() < 1e-5);
        assert_eq!(f.correction_age_s, None);
    }

    #[test]
    fn rtk_quality_and_correction_age() {
        let (fixes, _) = decode(sentence(GGA_RTK).as_bytes());
        assert_eq!(fixes[0].fix_type, FixType::RtkFixed);
        assert_eq!(fixes[0].correction_age_s, Some(1.2));
        let float = GGA_RTK.replace(",E,4,", ",E,5,");
        assert_eq!(
            decode(sentence(&float).as_bytes()).0[0].fix_type,
            FixType::RtkFloat
        );
        let dgps = GGA_RTK.replace(",E,4,", ",E,2,");
        assert_eq!(
            decode(sentence(&dgps).as_bytes()).0[0].fix_type,
            FixType::Dgps
        );
        let none = GGA_RTK.replace(",E,4,", ",E,0,");
        assert_eq!(
            decode(sentence(&none).as_bytes()).0[0].fix_type,
            FixType::NoFix
        );
    }

    #[test]
    fn checksum_errors_are_counted_and_skipped() {
        let bad = GGA.replace("*5B", "*5C");
        let flipped = GGA.replace("499.6", "499.7");
        let stream = format!("{bad}{flipped}{GGA}");
        let (fixes, st) = decode(stream.as_bytes());
        assert_eq!(fixes.len(), 1);
        assert_eq!(st.checksum_errors, 2);
    }

    #[test]
    fn split_at_every_byte() {
        let stream = format!("{RMC}{VTG}{GST}{GGA}{RMC}{GGA}");
        let (whole, _) = decode(stream.as_bytes());
        assert_eq!(whole.len(), 2);
        let b = stream.as_bytes();
        for cut in 0..=b.len() {
            let mut d = NmeaDecoder::new();
            let mut out = Vec::new();
            d.on_bytes(&b[..cut], &mut out);
            d.on_bytes(&b[cut..], &mut out);
            assert_eq!(out, whole, "cut at {cut}");
        }
    }

    #[test]
    fn garbage_and_overlong_lines_are_dropped() {
        let long = format!("${}\r\n", "A".repeat(500));
        let mut stream = b"\x00\xff junk ".to_vec();
        stream.extend(long.as_bytes());
        stream.extend(b"$GPGGA,tr\xe9s*00\r\n$GPG");
        stream.extend(GGA.as_bytes());
        let (fixes, st) = decode(&stream);
        assert_eq!(fixes.len(), 1);
        assert!(st.garbage >= 2, "{st:?}");
    }

    #[test]
    fn encoder_round_trips() {
        let fix = GnssFix {
            time_s: 0.0,
            fix_type: FixType::RtkFloat,
            position: GeoPoint::new(-33.856_784, 151.215_297, 12.5),
            vel_ne_mps: Some((0.8, -0.6)),
            h_acc_m: Some(0.25),
            v_acc_m: Some(0.4),
            speed_acc_mps: None,
            hdop: Some(0.9),
            satellites: 14,
            correction_age_s: Some(2.0),
            heading_rad: None,
        };
        let s = encode_epoch(&fix, 3723.5, "171226");
        assert!(s.contains("$GPGGA,010203.50,"), "{s}");
        let (fixes, st) = decode(s.as_bytes());
        assert_eq!(st.checksum_errors + st.garbage + st.parse_errors, 0, "{s}");
        assert_eq!(fixes.len(), 1);
        let g = fixes[0];
        assert_eq!(g.fix_type, FixType::RtkFloat);
        // 1e-5 arc-minute ≈ 2 cm.
        assert!((g.position.lat_deg - fix.position.lat_deg).abs() < 1e-6);
        assert!((g.position.lon_deg - fix.position.lon_deg).abs() < 1e-6);
        let (vn, ve) = g.vel_ne_mps.unwrap();
        assert!(
            (vn - 0.8).abs() < 2e-3 && (ve + 0.6).abs() < 2e-3,
            "{vn} {ve}"
        );
        assert!((g.h_acc_m.unwrap() - 0.25).abs() < 2e-3);
        assert_eq!(g.correction_age_s, Some(2.0));
        assert_eq!(g.satellites, 14);
        let nofix = encode_epoch(&GnssFix::default(), 0.0, "171226");
        let (f, st) = decode(nofix.as_bytes());
        assert_eq!(st.parse_errors, 0, "{nofix}");
        assert_eq!(f[0].fix_type, FixType::NoFix);
    }

    proptest! {
        #[test]
        fn never_panics_on_arbitrary_bytes(chunks in proptest::collection::vec(proptest::collection::vec(any::<u8>(), 0..200), 0..8)) {
            let mut d = NmeaDecoder::new();
            let mut out = Vec::new();
            for c in &chunks {
                d.on_bytes(c, &mut out);
            }
        }

        #[test]
        fn never_panics_on_checksummed_nonsense(body in "GP(GGA|RMC|VTG|GST),[0-9A-Za-z.,+-]{0,80}") {
            let mut d = NmeaDecoder::new();
            let mut out = Vec::new();
            d.on_bytes(sentence(&body).as_bytes(), &mut out);
            prop_assert_eq!(d.stats().checksum_errors, 0);
        }
    }
}
