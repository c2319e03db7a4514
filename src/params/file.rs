//! The `NAME VALUE` parameter file format that MAVProxy's `param load` and
//! Mission Planner read: one parameter per line, separated by whitespace or
//! a comma, `#` starts a comment.

use super::table::{self, ParamKind, TABLE};
use std::fmt::Write as _;
use thiserror::Error;

/// A problem on one line of a parameter file.
#[derive(Debug, Clone, Error, PartialEq)]
pub enum ParmLineError {
    #[error("line {line}: expected `NAME VALUE`, got {text:?}")]
    Syntax { line: usize, text: String },
    #[error("line {line}: unknown parameter {name}")]
    Unknown { line: usize, name: String },
    #[error("line {line}: {name} = {value:?} is not a number")]
    NotANumber {
        line: usize,
        name: String,
        value: String,
    },
    #[error("line {line}: {name} = {value} is outside [{min}, {max}]")]
    OutOfRange {
        line: usize,
        name: String,
        value: f64,
        min: f64,
        max: f64,
    },
    #[error("line {line}: {name} must be an integer, got {value}")]
    NotInteger {
        line: usize,
        name: String,
        value: f64,
    },
    #[error("line {line}: {name} is read-only")]
    ReadOnly { line: usize, name: String },
    /// Which value was meant is unclear (MAVProxy would take the last one
    /// silently); the first is kept.
    #[error("line {line}: {name} given again (first on line {first})")]
    Duplicate {
        line: usize,
        name: String,
        first: usize,
    },
    #[error("line {line}: too many errors ({MAX_ERRORS}), stopped reading")]
    TooManyErrors { line: usize },
}

/// Errors reported before reading stops (as for mission files): a file of
/// garbage costs a few lines of log and a few microseconds, not one line
/// per line of the file.
pub const MAX_ERRORS: usize = 20;

/// One parsed, validated assignment.
#[derive(Debug, Clone, PartialEq)]
pub struct ParmEntry {
    pub line: usize,
    pub index: usize,
    pub value: f64,
}

/// Check a value against a parameter's definition.
pub fn validate(index: usize, value: f64) -> Result<f64, ValueError> {
    let def = TABLE.get(index).ok_or(ValueError::Unknown)?;
    if !value.is_finite() {
        return Err(ValueError::NotFinite);
    }
    if value < def.min || value > def.max {
        return Err(ValueError::OutOfRange {
            min: def.min,
            max: def.max,
        });
    }
    if def.kind == ParamKind::Int && value.fract() != 0.0 {
        return Err(ValueError::NotInteger);
    }
    Ok(value)
}

/// Why a value was refused.
#[derive(Debug, Clone, Copy, Error, PartialEq)]
pub enum ValueError {
    #[error("unknown parameter")]
    Unknown,
    #[error("value is not a finite number")]
    NotFinite,
    #[error("value outside [{min}, {max}]")]
    OutOfRange { min: f64, max: f64 },
    #[error("value must be an integer")]
    NotInteger,
    #[error("parameter is read-only")]
    ReadOnly,
}

/// Parse a parameter file. Returns every valid entry and every problem
/// (with its line number); the caller decides whether problems are fatal.
/// Read-only parameters are accepted only if `allow_read_only` (the
/// persisted state file carries them; user files may not change them).
/// A parameter given twice is an error (the first value is kept). After
/// [`MAX_ERRORS`] problems reading stops with
/// [`ParmLineError::TooManyErrors`]: the rest of the file is not read.
pub fn parse(text: &str, allow_read_only: bool) -> (Vec<ParmEntry>, Vec<ParmLineError>) {
    let mut entries = Vec::new();
    let mut errors = Vec::new();
    // The line each parameter was first given on, by table index.
    let mut seen: Vec<Option<usize>> = vec![None; TABLE.len()];
    for (i, raw) in text.lines().enumerate() {
        let line = i + 1;
        if errors.len() >= MAX_ERRORS {
            errors.push(ParmLineError::TooManyErrors { line });
            break;
        }
        let body = raw.split('#').next().unwrap_or("").trim();
        if body.is_empty() {
            continue;
        }
        let mut parts = body
            .split(|c: char| c == ',' || c.is_whitespace())
            .filter(|s| !s.is_empty());
        let (name, value_text) = match (parts.next(), parts.next()) {
            (Some(n), Some(v)) => (n, v),
            _ => {
                errors.push(ParmLineError::Syntax {
                    line,
                    text: raw.to_string(),
                });
                continue;
            }
        };
        let Some(index) = table::find(name) else {
            errors.push(ParmLineError::Unknown {
                line,
                name: name.to_string(),
            });
            continue;
        };
        let def = &TABLE[index];
        let value: f64 = match value_text.parse() {
            Ok(v) => v,
            Err(_) => {
                errors.push(ParmLineError::NotANumber {
                    line,
                    name: name.into(),
                    value: value_text.into(),
                });
                continue;
            }
        };
        if def.read_only && !allow_read_only {
            errors.push(ParmLineError::ReadOnly {
                line,
                name: name.into(),
            });
            continue;
        }
        if let Some(first) = seen[index] {
            errors.push(ParmLineError::Duplicate {
                line,
                name: name.into(),
                first,
            });
            continue;
        }
        seen[index] = Some(line);
        match validate(index, value) {
            Ok(v) => entries.push(ParmEntry {
                line,
                index,
                value: v,
            }),
            Err(ValueError::NotInteger) => errors.push(ParmLineError::NotInteger {
                line,
                name: name.into(),
                value,
            }),
            Err(_) => errors.push(ParmLineError::OutOfRange {
                line,
                name: name.into(),
                value,
                min: def.min,
                max: def.max,
            }),
        }
    }
    (entries, errors)
}

/// Format a value the way it is written to files: integers without a
/// fraction, reals with enough digits to round-trip an f32.
pub fn format_value(kind: ParamKind, value: f64) -> String {
    match kind {
        ParamKind::Int => format!("{}", value as i64),
        ParamKind::Float => {
            let v = value as f32;
            format!("{v}")
        }
    }
}

/// Write values (indexed like the table) as a `.parm` file.
pub fn render(values: &[f64]) -> String {
    let mut out = String::with_capacity(TABLE.len() * 24);
    for (def, v) in TABLE.iter().zip(values) {
        let _ = writeln!(out, "{:<16} {}", def.name, format_value(def.kind, *v));
    }
    out
}

/// The last line of the vehicle's own parameter state file: a file without
/// it, or whose count does not match, was cut short (a truncated or empty
/// file must never silently become the defaults).
const STATE_END: &str = "# end of trikepilot parameters:";

/// The vehicle's parameter state file: [`render`] and an end marker with
/// the number of values.
pub fn render_state(values: &[f64]) -> String {
    let mut out = render(values);
    let _ = writeln!(out, "{STATE_END} {}", values.len().min(TABLE.len()));
    out
}

/// Why a parameter state file cannot be trusted.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum StateFileError {
    #[error("the file is empty")]
    Empty,
    #[error("the file has no end marker (cut short, or not written by the vehicle)")]
    NoEnd,
    #[error("the file ends after {found} of {expected} values")]
    Truncated { found: usize, expected: usize },
    #[error("line {line}: {message}")]
    Damaged { line: usize, message: String },
}

/// Check that a parameter state file is complete, as written by
/// [`render_state`]: non-empty, every line a parameter, and the end marker
/// counting them.
pub fn check_state(text: &str) -> Result<(), StateFileError> {
    if text.trim().is_empty() {
        return Err(StateFileError::Empty);
    }
    let mut values = 0usize;
    let mut expected = None;
    for (i, line) in text.lines().enumerate() {
        let t = line.trim();
        if let Some(rest) = t.strip_prefix(STATE_END) {
            expected = rest.trim().parse::<usize>().ok();
            if expected.is_none() {
                return Err(StateFileError::Damaged {
                    line: i + 1,
                    message: format!("bad end marker {t:?}"),
                });
            }
            continue;
        }
        if t.is_empty() || t.starts_with('#') {
            continue;
        }
        if expected.is_some() {
            return Err(StateFileError::Damaged {
                line: i + 1,
                message: "a value after the end marker".into(),
            });
        }
        let mut parts = t.split([' ', '\t', ',']).filter(|p| !p.is_empty());
        let (Some(_name), Some(value), None) = (parts.next(), parts.next(), parts.next()) else {
            return Err(StateFileError::Damaged {
                line: i + 1,
                message: format!("not NAME VALUE: {t:?}"),
            });
        };
        if value.parse::<f64>().map_or(true, |v| !v.is_finite()) {
            return Err(StateFileError::Damaged {
                line: i + 1,
                message: format!("not a number: {value:?}"),
            });
        }
        values += 1;
    }
    match expected {
        None => Err(StateFileError::NoEnd),
        Some(n) if n != values => Err(StateFileError::Truncated {
            found: values,
            expected: n,
        }),
        Some(_) => Ok(()),
    }
}

/// Write values as a `.parm` file for users (`trikepilot params export`):
/// like [`render`], with read-only parameters commented out, since no
/// file may set them (MAVProxy's `param load` skips unchanged values anyway).
pub fn render_export(values: &[f64]) -> String {
    let mut out = String::from(
        "# trikepilot parameters, written by `trikepilot params export`.\n\
         # Load with MAVProxy's `param load FILE`, or `trikepilot sitl --defaults FILE`.\n",
    );
    for (def, v) in TABLE.iter().zip(values) {
        let prefix = if def.read_only { "# " } else { "" };
        let _ = writeln!(
            out,
            "{prefix}{:<16} {}",
            def.name,
            format_value(def.kind, *v)
        );
    }
    out
}

/// Every parameter at its default, each preceded by a comment with its
/// meaning, units, range and flags: the shipped `params/defaults.parm`.
pub fn render_documented() -> String {
    let mut out = String::from(
        "# trikepilot parameters at their built-in defaults.\n\
         # Generated by `trikepilot params defaults`; a test checks it matches the code.\n\
         # Format: NAME VALUE (as MAVProxy's `param save` writes it); # starts a comment.\n",
    );
    for def in TABLE {
        let units = if def.units.is_empty() {
            String::new()
        } else {
            format!(" [{}]", def.units)
        };
        let mut flags = String::new();
        if def.read_only {
            flags.push_str(", read-only");
        }
        if def.reboot_required {
            flags.push_str(", needs a reboot");
        }
        let _ = writeln!(
            out,
            "\n# {}{} (range {} .. {}{})",
            def.description,
            units,
            format_value(def.kind, def.min),
            format_value(def.kind, def.max),
            flags
        );
        // Read-only values cannot be loaded from a file: shown, commented out.
        let prefix = if def.read_only { "# " } else { "" };
        let _ = writeln!(
            out,
            "{prefix}{:<16} {}",
            def.name,
            format_value(def.kind, def.default)
        );
    }
    out
}

/// A Markdown table of every parameter, for `docs/parameters.md`.
pub fn render_markdown() -> String {
    let mut out = String::from(
        "# Parameters\n\nGenerated by `trikepilot params doc`; a test checks it matches the code.\n\n\
         | Name | Default | Range | Units | Description |\n|---|---|---|---|---|\n",
    );
    for def in TABLE {
        let mut desc = def.description.replace('|', "\\|");
        if def.read_only {
            desc.push_str(" (read-only)");
        }
        if def.reboot_required {
            desc.push_str(" (needs a reboot)");
        }
        let _ = writeln!(
            out,
            "| `{}` | {} | {} .. {} | {} | {} |",
            def.name,
            format_value(def.kind, def.default),
            format_value(def.kind, def.min),
            format_value(def.kind, def.max),
            def.units,
            desc
        );
    }
    out
}

#[cfg(test)]
mod state_file_tests {
    use super::*;

    #[test]
    fn a_complete_state_file_checks_and_every_cut_is_caught() {
        let values: Vec<f64> = TABLE.iter().map(|d| d.default).collect();
        let text = render_state(&values);
        assert_eq!(check_state(&text), Ok(()));
        assert_eq!(check_state(""), Err(StateFileError::Empty));
        assert_eq!(check_state("\n  \n"), Err(StateFileError::Empty));
        // Cut anywhere short of the end: never accepted.
        for cut in (1..text.len() - 1).step_by(7) {
            assert!(check_state(&text[..cut]).is_err(), "cut at {cut} accepted");
        }
        // A line lost in the middle.
        let mut lines: Vec<&str> = text.lines().collect();
        lines.remove(10);
        assert!(matches!(
            check_state(&lines.join("\n")),
            Err(StateFileError::Truncated { .. })
        ));
        // The user-facing export is not a state file.
        assert_eq!(check_state(&render(&values)), Err(StateFileError::NoEnd));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::P;

    #[test]
    fn parses_mavproxy_format() {
        let text = "# comment\nVEL_KP 12.5\nCRUISE_SPEED,1.5\n\nSYSID_THISMAV   3 # trailing\n";
        let (entries, errors) = parse(text, false);
        assert!(errors.is_empty(), "{errors:?}");
        assert_eq!(entries.len(), 3);
        assert_eq!(
            entries[0],
            ParmEntry {
                line: 2,
                index: P::VEL_KP as usize,
                value: 12.5
            }
        );
        assert_eq!(entries[2].line, 5);
    }

    #[test]
    fn reports_each_bad_line() {
        let text = "VEL_KP\nNOPE 1\nVEL_KI abc\nVEL_KP 1e9\nSYSID_THISMAV 1.5\nFORMAT_VERSION 1\nVEL_KD nan\n";
        let (entries, errors) = parse(text, false);
        assert!(entries.is_empty());
        assert_eq!(errors.len(), 7);
        assert!(matches!(errors[0], ParmLineError::Syntax { line: 1, .. }));
        assert!(matches!(errors[1], ParmLineError::Unknown { line: 2, .. }));
        assert!(matches!(
            errors[2],
            ParmLineError::NotANumber { line: 3, .. }
        ));
        assert!(matches!(
            errors[3],
            ParmLineError::OutOfRange { line: 4, .. }
        ));
        assert!(matches!(
            errors[4],
            ParmLineError::NotInteger { line: 5, .. }
        ));
        assert!(matches!(errors[5], ParmLineError::ReadOnly { line: 6, .. }));
        assert!(matches!(
            errors[6],
            ParmLineError::OutOfRange { line: 7, .. }
        ));
    }

    #[test]
    fn a_parameter_given_twice_is_an_error_naming_both_lines() {
        let text = "VEL_KP 1\nVEL_KI 0.5\n# VEL_KP 7\nVEL_KP 2\n";
        let (entries, errors) = parse(text, false);
        assert_eq!(
            errors,
            vec![ParmLineError::Duplicate {
                line: 4,
                name: "VEL_KP".into(),
                first: 1
            }]
        );
        assert_eq!(
            errors[0].to_string(),
            "line 4: VEL_KP given again (first on line 1)"
        );
        // The first value is kept.
        assert!(entries
            .iter()
            .any(|e| e.index == P::VEL_KP as usize && e.value == 1.0));
        assert_eq!(entries.len(), 2);
    }

    #[test]
    fn errors_are_bounded_and_reading_stops() {
        // 8 MB of bad lines, the largest state file read: a bounded number
        // of errors, and quickly.
        let mut text = String::new();
        while text.len() < 8 << 20 {
            text.push_str("NO_SUCH_PARAM 1\n");
        }
        let t0 = std::time::Instant::now();
        let (entries, errors) = parse(&text, true);
        let took = t0.elapsed();
        assert!(entries.is_empty());
        assert_eq!(errors.len(), MAX_ERRORS + 1, "{:?}", errors.last());
        assert_eq!(
            errors.last(),
            Some(&ParmLineError::TooManyErrors {
                line: MAX_ERRORS + 1
            })
        );
        assert!(took < std::time::Duration::from_millis(100), "{took:?}");
        // A valid line repeated: duplicates count as errors too.
        let text = "VEL_KP 1\n".repeat(500_000);
        let (entries, errors) = parse(&text, false);
        assert_eq!(entries.len(), 1);
        assert_eq!(errors.len(), MAX_ERRORS + 1);
    }

    #[test]
    fn export_reads_back_as_a_user_file() {
        let mut values: Vec<f64> = TABLE.iter().map(|d| d.default).collect();
        values[P::CRUISE_SPEED as usize] = 1.25;
        let (entries, errors) = parse(&render_export(&values), false);
        assert!(errors.is_empty(), "{errors:?}");
        assert_eq!(entries.len(), TABLE.iter().filter(|d| !d.read_only).count());
        assert!(entries
            .iter()
            .any(|e| e.index == P::CRUISE_SPEED as usize && e.value == 1.25));
    }

    #[test]
    fn render_round_trips_defaults() {
        let defaults: Vec<f64> = TABLE.iter().map(|d| d.default).collect();
        let (entries, errors) = parse(&render(&defaults), true);
        assert!(errors.is_empty(), "{errors:?}");
        assert_eq!(entries.len(), TABLE.len());
        for e in entries {
            assert!((e.value - defaults[e.index]).abs() <= 1e-6 * defaults[e.index].abs().max(1.0));
        }
    }
}
