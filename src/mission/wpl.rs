//! The QGC WPL 110 text format read and written by MAVProxy (`wp load`),
//! Mission Planner and QGroundControl:
//! `QGC WPL 110` then one tab-separated line per item:
//! `seq current frame command p1 p2 p3 p4 x y z autocontinue`,
//! with x/y in degrees. Item 0 is home. A line starting with `#` is a
//! comment (MAVProxy writes an item's comment on the line before it).
//!
//! Two writers: [`render_mavproxy`] writes exactly what MAVProxy's
//! `wp save` writes (every real number with 6 decimals, `%f`), for files
//! users exchange; [`render`] keeps the full 1e-7° the protocol carries and
//! the shortest exact parameters, for the state directory.

use super::item::{MissionItem, FRAME_GLOBAL};
use std::fmt::Write as _;
use thiserror::Error;

#[derive(Debug, Clone, Error, PartialEq)]
pub enum WplError {
    #[error("line 1: expected the header `QGC WPL 110`")]
    Header,
    #[error("line {line}: expected 12 fields, found {found}")]
    Fields { line: usize, found: usize },
    #[error("line {line}: field {field} ({name}) is not a finite number: {text:?}")]
    Number {
        line: usize,
        field: usize,
        name: &'static str,
        text: String,
    },
    #[error("line {line}: sequence number {found}, expected {expected}")]
    Sequence {
        line: usize,
        found: i64,
        expected: usize,
    },
    #[error("line {line}: {reason}")]
    Item { line: usize, reason: String },
    #[error("the file has no items (not even home)")]
    Empty,
    #[error("too many items (more than {0})")]
    TooMany(usize),
    #[error("too many errors, stopped reading")]
    TooManyErrors,
}

/// Errors reported before reading stops: a file of garbage costs a few
/// lines of log, not one per line.
pub const MAX_ERRORS: usize = 20;

const NAMES: [&str; 12] = [
    "seq",
    "current",
    "frame",
    "command",
    "param1",
    "param2",
    "param3",
    "param4",
    "x",
    "y",
    "z",
    "autocontinue",
];

/// Parse a fence or rally list in the WPL layout (no home item; items are
/// checked as a whole by `mission::fence`, not as mission commands).
pub fn parse_list(text: &str) -> Result<Vec<MissionItem>, Vec<WplError>> {
    read(text, false)
}

/// A fence or rally list in the WPL layout, at full precision, for the
/// state directory.
pub fn render_list(items: &[MissionItem]) -> String {
    let mut out = String::from("QGC WPL 110\n");
    for (i, it) in items.iter().enumerate() {
        write_item(&mut out, i, false, it.frame, it);
    }
    out
}

/// Parse a WPL file. Every item is validated with its line number.
pub fn parse(text: &str) -> Result<Vec<MissionItem>, Vec<WplError>> {
    read(text, true)
}

/// Read the items; `mission`: item 0 is home and the rest are validated
/// as mission commands.
fn read(text: &str, mission: bool) -> Result<Vec<MissionItem>, Vec<WplError>> {
    let mut errors = Vec::new();
    let mut items = Vec::new();
    // Windows editors write a byte-order mark (and CRLF, which `lines` takes).
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty() && !l.trim_start().starts_with('#'));
    match lines.next() {
        Some((_, l)) if l.trim().starts_with("QGC WPL 110") => {}
        _ => return Err(vec![WplError::Header]),
    }
    let mut parsed = Vec::new();
    // Counted once per line instead of rescanning the errors for each line.
    let mut non_sequence_errors = 0usize;
    for (i, raw) in lines {
        if errors.len() >= MAX_ERRORS {
            errors.push(WplError::TooManyErrors);
            return Err(errors);
        }
        if parsed.len() >= super::item::MAX_ITEMS {
            // One more item would not fit: stop, whatever the file's size.
            return Err(vec![WplError::TooMany(super::item::MAX_ITEMS)]);
        }
        let line = i + 1;
        let fields: Vec<&str> = raw.split_whitespace().collect();
        if fields.len() != 12 {
            non_sequence_errors += 1;
            errors.push(WplError::Fields {
                line,
                found: fields.len(),
            });
            continue;
        }
        let mut nums = [0f64; 12];
        let mut ok = true;
        for (k, f) in fields.iter().enumerate() {
            // A NaN latitude would become a waypoint on the equator.
            match f.parse::<f64>() {
                Ok(v) if v.is_finite() => nums[k] = v,
                _ => {
                    non_sequence_errors += 1;
                    errors.push(WplError::Number {
                        line,
                        field: k + 1,
                        name: NAMES[k],
                        text: f.to_string(),
                    });
                    ok = false;
                    break;
                }
            }
        }
        if !ok {
            continue;
        }
        let expected = parsed.len() + non_sequence_errors;
        if nums[0] as i64 != expected as i64 || nums[0].fract() != 0.0 {
            errors.push(WplError::Sequence {
                line,
                found: nums[0] as i64,
                expected,
            });
        }
        let deg_to_e7 = |d: f64| (d * 1e7).round().clamp(i32::MIN as f64, i32::MAX as f64) as i32;
        let mut command = nums[3].clamp(0.0, u16::MAX as f64) as u16;
        if mission && parsed.is_empty() && command == 0 {
            // Mission Planner writes home as command 0; MAVProxy reads it as a waypoint.
            command = 16;
        }
        let item = MissionItem {
            command,
            frame: nums[2].clamp(0.0, u8::MAX as f64) as u8,
            params: [
                nums[4] as f32,
                nums[5] as f32,
                nums[6] as f32,
                nums[7] as f32,
            ],
            x: deg_to_e7(nums[8]),
            y: deg_to_e7(nums[9]),
            z: nums[10] as f32,
            autocontinue: nums[11] != 0.0,
        };
        parsed.push((line, item));
    }
    let count = parsed.len();
    if count == 0 && errors.is_empty() {
        return Err(vec![WplError::Empty]);
    }
    for (idx, (line, item)) in parsed.into_iter().enumerate() {
        // Home (item 0) is a position with any frame; the rest is validated fully.
        if errors.len() >= MAX_ERRORS {
            errors.push(WplError::TooManyErrors);
            break;
        }
        if mission && idx > 0 {
            if let Err(e) = item.validate(count) {
                errors.push(WplError::Item {
                    line,
                    reason: e.to_string(),
                });
            }
        }
        items.push(item);
    }
    if errors.is_empty() {
        Ok(items)
    } else {
        Err(errors)
    }
}

/// Parameters and altitude: the shortest text that reads back to the same f32.
fn f(v: f32) -> String {
    format!("{v}")
}

/// Latitude/longitude: 7 decimals, exactly the 1e-7° the protocol carries
/// (MAVProxy writes 6, which would lose up to 5 cm).
fn deg(v: f64) -> String {
    format!("{v:.7}")
}

/// Render items (item 0 = home) as a WPL file.
pub fn render(items: &[MissionItem], current: usize) -> String {
    let mut out = String::from("QGC WPL 110\n");
    for (i, it) in items.iter().enumerate() {
        let frame = if i == 0 { FRAME_GLOBAL } else { it.frame };
        write_item(&mut out, i, i == current, frame, it);
    }
    out
}

/// One item line at full precision, as both writers above write it.
fn write_item(out: &mut String, i: usize, current: bool, frame: u8, it: &MissionItem) {
    let _ = writeln!(
        out,
        "{}\t{}\t{}\t{}\t{}\t{}\t{}\t{}\t{}\t{}\t{}\t{}",
        i,
        u8::from(current),
        frame,
        it.command,
        f(it.params[0]),
        f(it.params[1]),
        f(it.params[2]),
        f(it.params[3]),
        deg(it.lat_deg()),
        deg(it.lon_deg()),
        f(it.z),
        u8::from(it.autocontinue)
    );
}

/// Render items (item 0 = home) exactly as MAVProxy's `wp save` does:
/// `%u` for the integers, `%f` (6 decimals) for every real number.
pub fn render_mavproxy(items: &[MissionItem], current: usize) -> String {
    let mut out = String::from("QGC WPL 110\n");
    for (i, it) in items.iter().enumerate() {
        let r = |v: f32| format!("{:.6}", v as f64);
        let _ = writeln!(
            out,
            "{}\t{}\t{}\t{}\t{}\t{}\t{}\t{}\t{:.6}\t{:.6}\t{}\t{}",
            i,
            u8::from(i == current),
            it.frame,
            it.command,
            r(it.params[0]),
            r(it.params[1]),
            r(it.params[2]),
            r(it.params[3]),
            it.lat_deg(),
            it.lon_deg(),
            r(it.z),
            u8::from(it.autocontinue)
        );
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    const SQUARE: &str = "QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t22.319000\t87.309100\t40.000000\t1\n1\t0\t3\t16\t0\t0\t0\t0\t22.319180\t87.309100\t0.000000\t1\n2\t0\t3\t178\t0\t1.5\t-1\t0\t0\t0\t0\t1\n";

    #[test]
    fn parses_and_renders_identically() {
        let items = parse(SQUARE).unwrap();
        assert_eq!(items.len(), 3);
        assert_eq!(items[1].x, 223_191_800);
        assert_eq!(items[2].command, 178);
        let text = render(&items, 0);
        assert_eq!(parse(&text).unwrap(), items);
        assert!(text.contains("22.3191800\t87.3091000"), "{text}");
    }

    #[test]
    fn mavproxy_format_round_trips_byte_for_byte() {
        let text = "QGC WPL 110\n0\t1\t0\t16\t0.000000\t0.000000\t0.000000\t0.000000\t22.319000\t87.309100\t40.000000\t1\n1\t0\t3\t178\t0.000000\t1.500000\t-1.000000\t0.000000\t0.000000\t0.000000\t0.000000\t1\n2\t0\t3\t16\t0.000000\t0.000000\t0.000000\t0.000000\t-33.861234\t151.209876\t0.000000\t1\n";
        let items = parse(text).unwrap();
        assert_eq!(render_mavproxy(&items, 0), text);
    }

    #[test]
    fn comments_and_mission_planner_home_are_read_as_mavproxy_does() {
        let text = "QGC WPL 110\n0\t1\t0\t0\t0\t0\t0\t0\t22.3\t87.3\t40\t1\n# the first leg\n1\t0\t3\t16\t0\t0\t0\t0\t22.3001\t87.3\t0\t1\n";
        let items = parse(text).unwrap();
        assert_eq!(items.len(), 2);
        assert_eq!(items[0].command, 16);
    }

    #[test]
    fn line_numbered_errors() {
        let text = "QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t22.3\t87.3\t40\t1\n1\t0\t3\t22\t0\t0\t0\t0\t22.3\t87.3\t0\t1\n2\t0\t3\t16\t0\tabc\t0\t0\t22.3\t87.3\t0\t1\n3\t0\t3\t16\n";
        let errs = parse(text).unwrap_err();
        assert!(
            matches!(
                errs[0],
                WplError::Number {
                    line: 4,
                    field: 6,
                    ..
                }
            ),
            "{errs:?}"
        );
        assert!(
            matches!(errs[1], WplError::Fields { line: 5, found: 4 }),
            "{errs:?}"
        );
        assert!(
            errs.iter()
                .any(|e| matches!(e, WplError::Item { line: 3, .. })),
            "{errs:?}"
        );
        assert_eq!(parse("hello"), Err(vec![WplError::Header]));
    }

    #[test]
    fn a_nan_or_infinite_number_is_refused_with_its_line() {
        for (line, bad) in [
            (2, "0\t1\t0\t16\t0\t0\t0\t0\tnan\t87.3\t40\t1"),
            (3, "1\t0\t3\t16\t0\t0\t0\t0\tNaN\t87.3\t0\t1"),
            (3, "1\t0\t3\t16\t0\t0\t0\t0\t22.3\tinf\t0\t1"),
            (3, "1\t0\t3\t16\t0\t0\t0\t0\t22.3\t87.3\t-inf\t1"),
        ] {
            let mut lines = vec!["QGC WPL 110", "0\t1\t0\t16\t0\t0\t0\t0\t22.3\t87.3\t40\t1"];
            if line == 2 {
                lines[1] = bad;
            } else {
                lines.push(bad);
            }
            let errs = parse(&lines.join("\n")).expect_err(bad);
            assert!(
                errs.iter()
                    .any(|e| matches!(e, WplError::Number { line: l, .. } if *l == line)),
                "{bad}: {errs:?}"
            );
        }
    }

    #[test]
    fn errors_are_bounded_and_parsing_stops() {
        let mut text = String::from("QGC WPL 110\n");
        for _ in 0..100_000 {
            text.push_str("bad line\n");
        }
        let errs = parse(&text).unwrap_err();
        assert_eq!(errs.len(), MAX_ERRORS + 1, "{:?}", errs.last());
        assert_eq!(errs.last(), Some(&WplError::TooManyErrors));
        // Far more items than a mission holds: refused without reading on.
        let mut text = String::from("QGC WPL 110\n");
        for i in 0..super::super::item::MAX_ITEMS + 10 {
            text.push_str(&format!("{i}\t0\t3\t16\t0\t0\t0\t0\t22.3\t87.3\t0\t1\n"));
        }
        let errs = parse(&text).unwrap_err();
        assert_eq!(errs, vec![WplError::TooMany(super::super::item::MAX_ITEMS)]);
    }

    #[test]
    fn a_byte_order_mark_and_crlf_line_ends_are_read() {
        let text = "\u{feff}QGC WPL 110\r\n0\t1\t0\t16\t0\t0\t0\t0\t22.3\t87.3\t40\t1\r\n1\t0\t3\t16\t0\t0\t0\t0\t22.3001\t87.3\t0\t1\r\n";
        let items = parse(text).expect("BOM and CRLF");
        assert_eq!(items.len(), 2);
    }
}
