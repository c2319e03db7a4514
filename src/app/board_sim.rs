//! `trikepilot sim-board --pty`: the simulated motor board (the rover
//! simulator behind the board protocol, `board::SimBoard`) on a
//! pseudo-terminal, in real time, so that `trikepilot run --board
//! /dev/pts/N` runs exactly as on the rover.
//!
//! Standard output is line-oriented for scripts: the first line is
//! `PTY <device path>`, then `EVENT t=<s> …` lines (handshake, arming,
//! watchdog trips, injected faults) and a `STATUS t=<s> …` line every
//! half second. `t` is the board's clock (s since start). Commands on
//! standard input, one per line, change the injected faults while running:
//! `disconnect`, `connect`, `stall`, `unstall`, `drop F`, `corrupt F`,
//! `status`.
//!
//! With `--gnss-pty` a second terminal carries a simulated GNSS receiver on
//! the same simulated rover (`GNSS_PTY <device path>` follows the `PTY`
//! line), so that `run --board … --gnss …` navigates on fixes that follow
//! the rover; `gnss-disconnect`, `gnss-connect` (which prints the new
//! `GNSS_PTY`), `gnss-nofix`, `gnss-fix` and `gnss-status` (a `GNSS_STATUS`
//! line) act on it.

use crate::board::{FaultInjection, SimBoard, SimBoardConfig};
use crate::params::ParamStore;
use crate::sim::{RoverSim, SimConfig};
use serialport::{ClearBuffer, SerialPort, TTYPort};
use std::io::{BufRead, Read, Write};
use std::path::PathBuf;
use std::sync::mpsc;
use std::time::{Duration, Instant};
use thiserror::Error;

#[derive(Debug, Error)]
pub enum BoardSimError {
    #[error("pseudo-terminal: {0}")]
    Pty(#[from] serialport::Error),
    #[error("{0}")]
    Io(#[from] std::io::Error),
    #[error("simulator: {0}")]
    Sim(#[from] crate::control::lti::LtiError),
    #[error("{0}")]
    Config(String),
}

/// A fault that starts at `after_s` and lasts `for_s` (forever if `None`).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Window {
    pub after_s: Option<f64>,
    pub for_s: Option<f64>,
}

impl Window {
    fn active(&self, t: f64) -> Option<bool> {
        let start = self.after_s?;
        Some(t >= start && self.for_s.is_none_or(|d| t < start + d))
    }
}

#[derive(Debug, Clone, Default)]
pub struct BoardSimOptions {
    /// Instance number: offsets the board id and the random seed.
    pub instance: u16,
    /// Fraction of frames lost / probability of a corrupted byte, each
    /// direction; `None`: the `SIM_BRD_*` parameters.
    pub drop: Option<f64>,
    pub corrupt: Option<f64>,
    /// Telemetry stops (the board still obeys commands).
    pub stall: Window,
    /// The cable is pulled (nothing either way; the board's watchdog trips).
    pub disconnect: Window,
    /// Also make the device reachable under this path (a symbolic link),
    /// so a restarted simulated board keeps the same name.
    pub symlink: Option<PathBuf>,
    /// A simulated GNSS receiver on a second terminal.
    pub gnss: Option<BoardGnss>,
    /// The simulated rover's true heading at the start (rad, clockwise from
    /// North), from `--home`, so that it faces where `run --home` says.
    pub start_heading_rad: f64,
}

/// The GNSS receiver riding on the simulated rover.
#[derive(Debug, Clone)]
pub struct BoardGnss {
    pub receiver: crate::sim::gnss_receiver::SimReceiverConfig,
    /// Where the rover's simulated North/East origin is on Earth.
    pub home: crate::navigation::geo::GeoPoint,
    /// Also reachable under this path (re-pointed on every re-plug).
    pub symlink: Option<PathBuf>,
}

/// Status lines are printed this often (s).
const STATUS_INTERVAL_S: f64 = 0.5;
/// Longest wait for bytes from the autopilot per iteration.
const POLL: Duration = Duration::from_millis(2);
/// More unread bytes than this waiting on the terminal means nobody is
/// listening: they are thrown away, as on a cable with no one at the end.
const MAX_BACKLOG: u32 = 1024;

fn check_fraction(name: &str, v: Option<f64>) -> Result<(), BoardSimError> {
    match v {
        Some(x) if !(x.is_finite() && (0.0..=1.0).contains(&x)) => Err(BoardSimError::Config(
            format!("--{name} {x}: expected a fraction in [0, 1]"),
        )),
        _ => Ok(()),
    }
}

/// The simulated rover at its start: at the origin, facing `--home`'s
/// heading.
fn start_rover(opts: &BoardSimOptions, params: &ParamStore) -> Result<RoverSim, BoardSimError> {
    let mut sim = RoverSim::new(SimConfig::for_board(params))?;
    if opts.start_heading_rad.is_finite() {
        sim.set_pose(0.0, 0.0, opts.start_heading_rad);
    }
    Ok(sim)
}

/// Run the simulated board until the process is stopped. `out` receives
/// the `PTY`, `EVENT` and `STATUS` lines.
pub fn run(
    opts: &BoardSimOptions,
    params: &ParamStore,
    out: &mut dyn Write,
) -> Result<(), BoardSimError> {
    check_fraction("drop", opts.drop)?;
    check_fraction("corrupt", opts.corrupt)?;
    for (name, w) in [("stall", &opts.stall), ("disconnect", &opts.disconnect)] {
        let bad = |v: Option<f64>| v.is_some_and(|x| !(x.is_finite() && x >= 0.0));
        if bad(w.after_s) || bad(w.for_s) {
            return Err(BoardSimError::Config(format!(
                "--{name}-after / --{name}-for: expected seconds ≥ 0"
            )));
        }
    }
    let mut cfg = SimBoardConfig::from_params(params);
    cfg.board_id = cfg.board_id.wrapping_add(u32::from(opts.instance));
    cfg.seed ^= u64::from(opts.instance) << 32;
    if let Some(d) = opts.drop {
        cfg.faults.drop = d;
    }
    if let Some(c) = opts.corrupt {
        cfg.faults.corrupt = c;
    }
    let base_faults = cfg.faults;
    let sim = start_rover(opts, params)?;
    let mut board = SimBoard::new(sim, cfg);

    let (mut master, slave) = TTYPort::pair()?;
    let path = slave
        .name()
        .ok_or_else(|| BoardSimError::Config("the pseudo-terminal has no name".into()))?;
    master.set_timeout(POLL)?;
    if let Some(link) = &opts.symlink {
        // Replace a link left by an earlier run.
        if std::fs::symlink_metadata(link).is_ok_and(|m| m.file_type().is_symlink()) {
            std::fs::remove_file(link)?;
        }
        symlink(&path, link)?;
    }
    writeln!(out, "PTY {path}")?;
    let mut gnss = match &opts.gnss {
        Some(g) => {
            super::gnss_sim::check_faults(&g.receiver.faults)
                .map_err(|e| BoardSimError::Config(e.to_string()))?;
            let rx = crate::sim::gnss_receiver::SimReceiver::new(
                g.receiver,
                Box::new(crate::sim::gnss_receiver::IdealReceiver::default()),
            );
            let pty = super::gnss_sim::GnssPty::open(rx, g.symlink.clone())
                .map_err(|e| BoardSimError::Config(e.to_string()))?;
            writeln!(out, "GNSS_PTY {}", pty.path())?;
            Some((pty, g.home))
        }
        None => None,
    };
    out.flush()?;
    tracing::info!(
        "simulated motor board {:#010x} on {path}{}",
        board.config().board_id,
        opts.symlink
            .as_ref()
            .map(|l| format!(" (also {})", l.display()))
            .unwrap_or_default()
    );

    let commands = spawn_stdin_reader();
    // A real board's microcontroller sends on time whatever the host does:
    // the short scheduler slice keeps this one close (see `sitl`).
    let short = super::pacing::request_short_slice();
    tracing::debug!("short scheduler slice for the simulated board: {short}");
    let t0 = Instant::now();
    let mut manual = base_faults;
    let mut injected = base_faults;
    let mut prev = Observed::of(&board);
    let mut next_status = 0.0;
    let mut buf = [0u8; 1024];
    loop {
        let now = t0.elapsed().as_secs_f64();
        while let Ok(line) = commands.try_recv() {
            if let Some(rest) = line.trim().strip_prefix("gnss-") {
                match gnss.as_mut() {
                    Some((pty, _)) => {
                        let t = board.time_s();
                        let status = super::gnss_sim::command(rest, pty, out, t)
                            .map_err(|e| BoardSimError::Config(e.to_string()))?;
                        if status {
                            writeln!(out, "{}", super::gnss_sim::status_line(t, pty))?;
                        }
                    }
                    None => writeln!(out, "ERR no --gnss-pty")?,
                }
                out.flush()?;
                continue;
            }
            match command(&line, &mut manual) {
                Ok(()) => {}
                Err(e) => writeln!(out, "ERR {e}")?,
            }
            if line.trim() == "status" {
                next_status = 0.0;
            }
        }
        let mut f = manual;
        if let Some(on) = opts.disconnect.active(now) {
            f.disconnected |= on;
        }
        if let Some(on) = opts.stall.active(now) {
            f.stall_telemetry |= on;
        }
        if f != injected {
            let t = board.time_s();
            if f.disconnected != injected.disconnected {
                let what = if f.disconnected {
                    "disconnect"
                } else {
                    "connect"
                };
                writeln!(out, "EVENT t={t:.3} {what}")?;
            }
            if f.stall_telemetry != injected.stall_telemetry {
                let what = if f.stall_telemetry {
                    "stall"
                } else {
                    "unstall"
                };
                writeln!(out, "EVENT t={t:.3} {what}")?;
            }
            if f.drop != injected.drop || f.corrupt != injected.corrupt {
                writeln!(out, "EVENT t={t:.3} drop={} corrupt={}", f.drop, f.corrupt)?;
            }
            out.flush()?;
            board.set_faults(f);
            injected = f;
        }

        board.advance_to(now);
        // Wake for the next Telemetry, so that it goes out on time rather
        // than up to a poll late.
        let wait = board
            .next_telemetry_s()
            .map(|t| Duration::from_secs_f64((t - t0.elapsed().as_secs_f64()).clamp(0.0, 1.0)))
            .unwrap_or(POLL)
            .min(POLL);
        master.set_timeout(wait)?;
        match master.read(&mut buf) {
            Ok(n) => {
                board.advance_to(t0.elapsed().as_secs_f64());
                board.on_bytes(&buf[..n]);
            }
            Err(e) if e.kind() == std::io::ErrorKind::TimedOut => {}
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            // No autopilot has the terminal open (or it just closed it).
            Err(_) => std::thread::sleep(POLL),
        }
        board.advance_to(t0.elapsed().as_secs_f64());
        let bytes = board.take_output();
        if !bytes.is_empty() {
            if slave.bytes_to_read().unwrap_or(0) > MAX_BACKLOG {
                let _ = slave.clear(ClearBuffer::Input);
            }
            // A full terminal loses the frame, as a board skips a frame
            // while its transmitter is busy.
            let _ = master.write_all(&bytes);
        }

        if let Some((pty, home)) = gnss.as_mut() {
            let t = board.sim().truth();
            let truth = crate::sim::gnss_receiver::ReceiverTruth {
                position: home.offset(t.north_m, t.east_m),
                vel_ne_mps: (t.speed_mps * t.yaw_rad.cos(), t.speed_mps * t.yaw_rad.sin()),
            };
            pty.service(board.time_s(), &truth)
                .map_err(|e| BoardSimError::Config(e.to_string()))?;
        }

        let now_obs = Observed::of(&board);
        prev.report(&now_obs, &board, out)?;
        prev = now_obs;
        if board.time_s() >= next_status {
            next_status = board.time_s() + STATUS_INTERVAL_S;
            let truth = board.sim().truth();
            let s = board.stats();
            writeln!(
                out,
                "STATUS t={:.3} configured={} armed={} duty={:.3} speed={:.3} north={:.2} east={:.2} faults={:#06x} rx_ok={} rx_crc_errors={} sent={} dropped={} corrupted_bytes={} watchdog_trips={}",
                board.time_s(),
                u8::from(board.configured()),
                u8::from(board.armed()),
                board.duty_applied(),
                truth.speed_mps,
                truth.north_m,
                truth.east_m,
                board.fault_flags().bits(),
                s.decoder.frames_ok,
                s.decoder.crc_errors,
                s.frames_sent,
                s.frames_dropped,
                s.bytes_corrupted,
                s.watchdog_trips,
            )?;
            out.flush()?;
        }
    }
}

#[cfg(unix)]
fn symlink(target: &str, link: &std::path::Path) -> std::io::Result<()> {
    std::os::unix::fs::symlink(target, link)
}

#[cfg(not(unix))]
fn symlink(_target: &str, _link: &std::path::Path) -> std::io::Result<()> {
    Err(std::io::Error::other("symbolic links need a Unix system"))
}

/// Apply one command line to the injected faults.
fn command(line: &str, f: &mut FaultInjection) -> Result<(), String> {
    let mut words = line.split_whitespace();
    let Some(cmd) = words.next() else {
        return Ok(());
    };
    let fraction = |w: Option<&str>| {
        w.and_then(|v| v.parse::<f64>().ok())
            .filter(|x| x.is_finite() && (0.0..=1.0).contains(x))
            .ok_or_else(|| format!("{cmd}: expected a fraction in [0, 1]"))
    };
    match cmd {
        "disconnect" => f.disconnected = true,
        "connect" | "reconnect" => f.disconnected = false,
        "stall" => f.stall_telemetry = true,
        "unstall" => f.stall_telemetry = false,
        "drop" => f.drop = fraction(words.next())?,
        "corrupt" => f.corrupt = fraction(words.next())?,
        "status" => {}
        other => return Err(format!("unknown command {other:?}")),
    }
    Ok(())
}

fn spawn_stdin_reader() -> mpsc::Receiver<String> {
    let (tx, rx) = mpsc::channel();
    std::thread::Builder::new()
        .name("stdin".into())
        .spawn(move || {
            let stdin = std::io::stdin();
            for line in stdin.lock().lines() {
                let Ok(line) = line else { break };
                if tx.send(line).is_err() {
                    break;
                }
            }
        })
        .ok();
    rx
}

/// What the board's state looked like after the last iteration, to print
/// the changes.
#[derive(Debug, Clone, Copy)]
struct Observed {
    armed: bool,
    handshakes: u64,
    watchdog_trips: u64,
}

impl Observed {
    fn of(b: &SimBoard) -> Self {
        let s = b.stats();
        Observed {
            armed: b.armed(),
            handshakes: s.handshakes,
            watchdog_trips: s.watchdog_trips,
        }
    }

    fn report(&self, now: &Observed, b: &SimBoard, out: &mut dyn Write) -> std::io::Result<()> {
        let t = b.time_s();
        let mut any = false;
        if now.handshakes != self.handshakes {
            writeln!(
                out,
                "EVENT t={t:.3} hello timeout_ms={:.0} rate_hz={:.0}",
                b.cmd_timeout_s() * 1e3,
                1.0 / b.telemetry_period_s()
            )?;
            any = true;
        }
        if now.watchdog_trips != self.watchdog_trips {
            writeln!(
                out,
                "EVENT t={t:.3} watchdog tripped: no Drive for {:.0} ms (timeout {:.0} ms), motor cut, duty={:.3}",
                (t - b.last_drive_s()) * 1e3,
                b.cmd_timeout_s() * 1e3,
                b.duty_applied()
            )?;
            any = true;
        }
        if now.armed != self.armed {
            let what = if now.armed { "armed" } else { "disarmed" };
            writeln!(out, "EVENT t={t:.3} {what}")?;
            any = true;
        }
        if any {
            out.flush()?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `sim-board --home …,90` starts the simulated rover facing East, as
    /// `run --home …,90` believes it does.
    #[test]
    fn the_simulated_rover_faces_the_home_heading() {
        let opts = BoardSimOptions {
            start_heading_rad: 90f64.to_radians(),
            ..Default::default()
        };
        let sim = start_rover(&opts, &crate::params::World::Ideal.params()).unwrap();
        assert!((sim.truth().yaw_rad - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        let north = start_rover(&BoardSimOptions::default(), &ParamStore::new()).unwrap();
        assert_eq!(north.truth().yaw_rad, 0.0);
    }

    #[test]
    fn commands_change_the_faults() {
        let mut f = FaultInjection::default();
        command("disconnect", &mut f).unwrap();
        assert!(f.disconnected);
        command("connect", &mut f).unwrap();
        assert!(!f.disconnected);
        command("stall", &mut f).unwrap();
        assert!(f.stall_telemetry);
        command("drop 0.25", &mut f).unwrap();
        assert_eq!(f.drop, 0.25);
        assert!(command("drop 2", &mut f).is_err());
        assert!(command("corrupt x", &mut f).is_err());
        assert!(command("explode", &mut f).is_err());
        command("   ", &mut f).unwrap();
    }

    #[test]
    fn windows() {
        let w = Window {
            after_s: Some(2.0),
            for_s: Some(1.0),
        };
        assert_eq!(w.active(1.0), Some(false));
        assert_eq!(w.active(2.5), Some(true));
        assert_eq!(w.active(3.5), Some(false));
        let forever = Window {
            after_s: Some(2.0),
            for_s: None,
        };
        assert_eq!(forever.active(100.0), Some(true));
        assert_eq!(Window::default().active(1.0), None);
    }
}
