//! The rover's one configuration file, `trikepilot run --config rover.toml`:
//! the motor board's port, the GNSS receiver's, the MAVLink links with their
//! signing exemptions, the state directory and the log settings, so that a
//! service unit needs one argument. `trikepilot config check FILE` reads it
//! the same way and reports every problem with its line and column.
//!
//! Parameters (gains, failsafes, `GPS_TYPE` …) stay in the state directory,
//! where the ground station changes them; this file holds only what the
//! process needs before it can talk to anything.

use std::path::{Path, PathBuf};

use serde::Deserialize;
use toml::Spanned;

use crate::app::sitl::Home;
use crate::io::board_port::PortSpec;
use crate::io::gnss_port::GnssPortSpec;
use crate::io::links::LinkArg;

/// Largest configuration file read (a rover file is a few hundred bytes).
const MAX_FILE_BYTES: u64 = 64 * 1024;

/// Log levels `tracing` takes.
const LOG_LEVELS: &[&str] = &["error", "warn", "info", "debug", "trace"];

/// What `run` needs, read and checked from the file.
#[derive(Debug, Clone)]
pub struct RoverConfig {
    pub board: PortSpec,
    pub gnss: Option<GnssPortSpec>,
    pub links: Vec<LinkArg>,
    pub state_dir: Option<PathBuf>,
    pub home: Option<Home>,
    pub tlog: Option<PathBuf>,
    /// `error` … `trace`.
    pub log_level: Option<String>,
}

/// One problem, at a line and column of the file (1-based).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ConfigProblem {
    pub line: usize,
    pub column: usize,
    pub message: String,
}

#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("{path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("{path}: not a regular file of at most {MAX_FILE_BYTES} bytes")]
    NotAFile { path: String },
    #[error("{}", render(.path, .problems))]
    Invalid {
        path: String,
        problems: Vec<ConfigProblem>,
    },
}

fn render(path: &str, problems: &[ConfigProblem]) -> String {
    problems
        .iter()
        .map(|p| format!("{path}:{}:{}: {}", p.line, p.column, p.message))
        .collect::<Vec<_>>()
        .join("\n")
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawConfig {
    board: Option<Spanned<String>>,
    gnss: Option<Spanned<String>>,
    state_dir: Option<Spanned<String>>,
    home: Option<Spanned<String>>,
    #[serde(default)]
    link: Vec<RawLink>,
    log: Option<RawLog>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawLink {
    url: Spanned<String>,
    /// Accepted without a signature when signing is on (a wired console).
    #[serde(default)]
    trusted: bool,
    /// Periodic telemetry per wall second (a slow radio); default: the
    /// loopback-sized budget.
    #[serde(default)]
    budget: Option<Spanned<f64>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawLog {
    level: Option<Spanned<String>>,
    tlog: Option<Spanned<String>>,
}

/// Line and column (1-based) of a byte offset.
fn position(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, column)
}

/// Read and check `path`.
pub fn load(path: &Path) -> Result<RoverConfig, ConfigError> {
    let name = path.display().to_string();
    let meta = std::fs::metadata(path).map_err(|e| ConfigError::Io {
        path: name.clone(),
        source: e,
    })?;
    if !meta.is_file() || meta.len() > MAX_FILE_BYTES {
        return Err(ConfigError::NotAFile { path: name });
    }
    let text = std::fs::read_to_string(path).map_err(|e| ConfigError::Io {
        path: name.clone(),
        source: e,
    })?;
    parse(&text).map_err(|problems| ConfigError::Invalid {
        path: name,
        problems,
    })
}

/// Check a configuration text; every problem found, each with its place.
pub fn parse(text: &str) -> Result<RoverConfig, Vec<ConfigProblem>> {
    let raw: RawConfig = match toml::from_str(text) {
        Ok(r) => r,
        Err(e) => {
            let (line, column) = e.span().map_or((1, 1), |s| position(text, s.start));
            return Err(vec![ConfigProblem {
                line,
                column,
                message: e.message().to_string(),
            }]);
        }
    };
    let mut problems = Vec::new();
    let mut at = |s: &std::ops::Range<usize>, message: String| {
        let (line, column) = position(text, s.start);
        problems.push(ConfigProblem {
            line,
            column,
            message,
        });
    };
    let board = match &raw.board {
        None => {
            at(
                &(0..0),
                "no `board`: the motor board's serial port, PORT[:BAUD]".into(),
            );
            None
        }
        Some(b) => match b.get_ref().parse::<PortSpec>() {
            Ok(p) => Some(p),
            Err(e) => {
                at(&b.span(), format!("board: {e}"));
                None
            }
        },
    };
    let gnss = raw
        .gnss
        .as_ref()
        .and_then(|g| match g.get_ref().parse::<GnssPortSpec>() {
            Ok(p) => Some(p),
            Err(e) => {
                at(&g.span(), format!("gnss: {e}"));
                None
            }
        });
    if let (Some(b), Some(g), Some(gs)) = (&board, &gnss, &raw.gnss) {
        if b.path == g.path {
            at(
                &gs.span(),
                format!("gnss: {} is also the board's port", g.path),
            );
        }
    }
    let mut links: Vec<LinkArg> = Vec::new();
    for l in &raw.link {
        match l.url.get_ref().parse::<crate::io::links::LinkSpec>() {
            Ok(spec) => {
                if links.iter().any(|x| x.spec == spec) {
                    at(&l.url.span(), format!("link {spec} is listed twice"));
                } else {
                    let min = crate::gcs::budget::MIN_BUDGET_MSGS_PER_S;
                    let budget = match &l.budget {
                        Some(b) if !(min..=1e6).contains(b.get_ref()) => {
                            at(
                                &b.span(),
                                format!(
                                    "budget {}: expected messages per second from {min} to 1000000",
                                    b.get_ref()
                                ),
                            );
                            None
                        }
                        Some(b) => Some(*b.get_ref()),
                        None => None,
                    };
                    links.push(LinkArg {
                        spec,
                        trusted: l.trusted,
                        budget_msgs_per_s: budget,
                    });
                }
            }
            Err(e) => at(&l.url.span(), e.to_string()),
        }
    }
    let non_empty =
        |s: &Spanned<String>, what: &str, at: &mut dyn FnMut(&std::ops::Range<usize>, String)| {
            if s.get_ref().trim().is_empty() {
                at(&s.span(), format!("{what}: empty path"));
                None
            } else {
                Some(PathBuf::from(s.get_ref()))
            }
        };
    let state_dir = raw
        .state_dir
        .as_ref()
        .and_then(|s| non_empty(s, "state_dir", &mut at));
    let home = raw
        .home
        .as_ref()
        .and_then(|h| match h.get_ref().parse::<Home>() {
            Ok(v) => Some(v),
            Err(e) => {
                at(&h.span(), format!("home: {e}"));
                None
            }
        });
    let mut tlog = None;
    let mut log_level = None;
    if let Some(log) = &raw.log {
        if let Some(l) = &log.level {
            if LOG_LEVELS.contains(&l.get_ref().as_str()) {
                log_level = Some(l.get_ref().clone());
            } else {
                at(
                    &l.span(),
                    format!(
                        "log.level: `{}` is not one of {}",
                        l.get_ref(),
                        LOG_LEVELS.join(", ")
                    ),
                );
            }
        }
        tlog = log
            .tlog
            .as_ref()
            .and_then(|t| non_empty(t, "log.tlog", &mut at));
    }
    match board {
        Some(board) if problems.is_empty() => Ok(RoverConfig {
            board,
            gnss,
            links,
            state_dir,
            home,
            tlog,
            log_level,
        }),
        _ => Err(problems),
    }
}

impl RoverConfig {
    /// A one-paragraph summary for `config check`.
    pub fn summary(&self) -> String {
        let mut s = format!("board {}", self.board);
        match &self.gnss {
            Some(g) => s += &format!(", GNSS {g}"),
            None => s += ", no GNSS receiver",
        }
        let links: Vec<String> = self.links.iter().map(|l| l.to_string()).collect();
        if links.is_empty() {
            s += ", the default links";
        } else {
            s += &format!(", links [{}]", links.join(", "));
        }
        if let Some(d) = &self.state_dir {
            s += &format!(", state dir {}", d.display());
        }
        if let Some(t) = &self.tlog {
            s += &format!(", tlog {}", t.display());
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = r#"
board = "/dev/ttyAMA0:115200"
gnss = "/dev/serial/by-id/usb-u-blox_AG_-_www.u-blox.com_u-blox_GNSS_receiver-if00"
state_dir = "/var/lib/trikepilot"

[[link]]
url = "udpout:192.168.1.10:14550"

[[link]]
url = "serial:/dev/ttyUSB1:57600"
trusted = true

[log]
level = "info"
tlog = "/var/lib/trikepilot/logs/traffic.tlog"
"#;

    #[test]
    fn a_full_file_is_read() {
        let c = parse(GOOD).unwrap();
        assert_eq!(c.board.to_string(), "/dev/ttyAMA0:115200");
        assert!(c.gnss.is_some());
        assert_eq!(c.links.len(), 2);
        assert!(!c.links[0].trusted && c.links[1].trusted);
        assert_eq!(c.state_dir, Some(PathBuf::from("/var/lib/trikepilot")));
        assert_eq!(c.log_level.as_deref(), Some("info"));
        assert!(c.tlog.is_some());
    }

    #[test]
    fn the_shipped_example_is_valid() {
        let text = include_str!("../../config/rover.toml");
        let c = parse(text).unwrap_or_else(|p| panic!("{p:?}"));
        assert!(c.gnss.is_some());
        assert!(!c.links.is_empty());
    }

    #[test]
    fn problems_name_their_line_and_column() {
        let text = "board = \"/dev/ttyAMA0\"\n\n[[link]]\nurl = \"carrier-pigeon:1\"\n";
        let p = parse(text).unwrap_err();
        assert_eq!(p.len(), 1, "{p:?}");
        assert_eq!((p[0].line, p[0].column), (4, 7), "{p:?}");
        assert!(p[0].message.contains("carrier-pigeon"), "{p:?}");
    }

    #[test]
    fn every_problem_is_reported_not_just_the_first() {
        let text = "board = \"/dev/ttyAMA0\"\nhome = \"north pole\"\n[log]\nlevel = \"loud\"\n";
        let p = parse(text).unwrap_err();
        let lines: Vec<usize> = p.iter().map(|x| x.line).collect();
        assert_eq!(lines, vec![2, 4], "{p:?}");
    }

    #[test]
    fn a_misspelt_key_is_refused_with_its_line() {
        let p = parse("board = \"/dev/ttyAMA0\"\nbaud = 57600\n").unwrap_err();
        assert_eq!(p[0].line, 2, "{p:?}");
        assert!(p[0].message.contains("unknown field"), "{p:?}");
    }

    #[test]
    fn syntax_errors_have_a_place() {
        let p = parse("board = \"/dev/ttyAMA0\nstate_dir = 3\n").unwrap_err();
        assert_eq!(p[0].line, 1, "{p:?}");
    }

    #[test]
    fn the_board_is_required_and_the_gnss_is_another_port() {
        let p = parse("state_dir = \"/tmp/x\"\n").unwrap_err();
        assert!(p[0].message.starts_with("no `board`"), "{p:?}");
        let p = parse("board = \"/dev/ttyUSB0\"\ngnss = \"/dev/ttyUSB0\"\n").unwrap_err();
        assert_eq!(p[0].line, 2, "{p:?}");
        assert!(p[0].message.contains("also the board"), "{p:?}");
    }

    #[test]
    fn a_link_listed_twice_is_refused() {
        let text = "board = \"/dev/ttyAMA0\"\n[[link]]\nurl = \"tcpin:0.0.0.0:5760\"\n[[link]]\nurl = \"tcpin:0.0.0.0:5760\"\n";
        let p = parse(text).unwrap_err();
        assert_eq!(p[0].line, 5, "{p:?}");
    }

    #[test]
    fn oversized_and_special_files_are_refused() {
        assert!(matches!(
            load(Path::new("/dev/zero")),
            Err(ConfigError::NotAFile { .. })
        ));
        assert!(matches!(
            load(Path::new("/nonexistent/rover.toml")),
            Err(ConfigError::Io { .. })
        ));
    }
}
