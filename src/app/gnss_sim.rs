//! The simulated GNSS receiver (`sim::gnss_receiver`) on a pseudo-terminal:
//! `trikepilot sim-gnss --pty` (a receiver standing still or driving a
//! straight line from `--home`) and the second terminal of `sim-board
//! --gnss-pty` (a receiver on the simulated rover). The receiver listens
//! at its own baud: when the autopilot has set the terminal to another
//! one, what it reads is garbage, as on a real wire.
//!
//! Pulling the cable is simulated by closing the terminal (the autopilot's
//! reads fail) and re-plugging by opening a new one, which gets a new
//! `/dev/pts/N`; a symbolic link (`--symlink`) follows it, as a udev
//! `/dev/serial/by-id/…` link follows a re-enumerated USB adapter.

use std::io::{BufRead, Read, Write};
use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use rand::rngs::SmallRng;
use rand::SeedableRng;
use serialport::{ClearBuffer, SerialPort, TTYPort};
use thiserror::Error;

use crate::gnss::detect::Protocol;
use crate::navigation::geo::GeoPoint;
use crate::sim::gnss_receiver::{
    at_wrong_baud, FaultWindow, IdealReceiver, ReceiverFaults, ReceiverTruth, SimReceiver,
    SimReceiverConfig,
};

#[derive(Debug, Error)]
pub enum GnssSimError {
    #[error("pseudo-terminal: {0}")]
    Pty(#[from] serialport::Error),
    #[error("{0}")]
    Io(#[from] std::io::Error),
    #[error("{0}")]
    Config(String),
}

/// More unread bytes than this on the terminal means nobody is reading:
/// they are thrown away.
const MAX_BACKLOG: u32 = 4096;
const POLL: Duration = Duration::from_millis(5);

/// The receiver's end of one pseudo-terminal.
pub struct GnssPty {
    master: Option<TTYPort>,
    slave: Option<TTYPort>,
    path: String,
    symlink: Option<PathBuf>,
    receiver: SimReceiver,
    rng: SmallRng,
}

impl GnssPty {
    /// Open a terminal for `receiver`; `symlink` also names it.
    pub fn open(receiver: SimReceiver, symlink: Option<PathBuf>) -> Result<Self, GnssSimError> {
        let mut p = GnssPty {
            master: None,
            slave: None,
            path: String::new(),
            symlink,
            rng: SmallRng::seed_from_u64(receiver.config().seed ^ 0x5eed),
            receiver,
        };
        p.plug()?;
        Ok(p)
    }

    /// The device path of the terminal (changes with every re-plug).
    pub fn path(&self) -> &str {
        &self.path
    }

    pub fn plugged(&self) -> bool {
        self.master.is_some()
    }

    pub fn receiver(&self) -> &SimReceiver {
        &self.receiver
    }

    pub fn receiver_mut(&mut self) -> &mut SimReceiver {
        &mut self.receiver
    }

    /// Open a new terminal (a re-plugged cable); the link follows it.
    pub fn plug(&mut self) -> Result<(), GnssSimError> {
        if self.master.is_some() {
            return Ok(());
        }
        let (master, slave) = TTYPort::pair()?;
        let path = slave
            .name()
            .ok_or_else(|| GnssSimError::Config("the pseudo-terminal has no name".into()))?;
        if let Some(link) = &self.symlink {
            replace_symlink(&path, link)?;
        }
        self.path = path;
        self.master = Some(master);
        self.slave = Some(slave);
        Ok(())
    }

    /// Close the terminal (a pulled cable): the autopilot's reads fail.
    pub fn unplug(&mut self) {
        self.master = None;
        self.slave = None;
        if let Some(link) = &self.symlink {
            let _ = std::fs::remove_file(link);
        }
    }

    /// Read what the autopilot wrote, advance the receiver to `now_s` and
    /// write what it sends.
    pub fn service(&mut self, now_s: f64, truth: &ReceiverTruth) -> Result<(), GnssSimError> {
        let (Some(master), Some(slave)) = (self.master.as_mut(), self.slave.as_ref()) else {
            // Unplugged: the receiver still runs, nobody hears it.
            let _ = self.receiver.step(now_s, truth);
            return Ok(());
        };
        let own = self.receiver.config().baud;
        // The autopilot's side of the terminal sets the baud.
        let port_baud = slave.baud_rate().unwrap_or(own);
        let waiting = master.bytes_to_read().unwrap_or(0);
        if waiting > 0 {
            let mut buf = vec![0u8; waiting.min(8192) as usize];
            if let Ok(n) = master.read(&mut buf) {
                let seen = at_wrong_baud(&buf[..n], port_baud, own, &mut self.rng);
                self.receiver.on_bytes(now_s, &seen);
            }
        }
        let bytes = self.receiver.step(now_s, truth);
        if !bytes.is_empty() {
            if slave.bytes_to_read().unwrap_or(0) > MAX_BACKLOG {
                let _ = slave.clear(ClearBuffer::Input);
            }
            let wire = at_wrong_baud(&bytes, own, port_baud, &mut self.rng);
            let _ = master.write_all(&wire);
        }
        Ok(())
    }
}

impl Drop for GnssPty {
    fn drop(&mut self) {
        if let Some(link) = &self.symlink {
            if std::fs::symlink_metadata(link).is_ok_and(|m| m.file_type().is_symlink()) {
                let _ = std::fs::remove_file(link);
            }
        }
    }
}

fn replace_symlink(target: &str, link: &Path) -> std::io::Result<()> {
    if std::fs::symlink_metadata(link).is_ok_and(|m| m.file_type().is_symlink()) {
        std::fs::remove_file(link)?;
    }
    #[cfg(unix)]
    {
        std::os::unix::fs::symlink(target, link)
    }
    #[cfg(not(unix))]
    {
        let _ = target;
        Err(std::io::Error::other("symbolic links need a Unix system"))
    }
}

/// `--protocol ubx|nmea`.
pub fn parse_protocol(s: &str) -> Result<Protocol, String> {
    match s.to_ascii_lowercase().as_str() {
        "ubx" => Ok(Protocol::Ubx),
        "nmea" => Ok(Protocol::Nmea),
        _ => Err(format!("--protocol {s:?}: expected ubx or nmea")),
    }
}

#[derive(Debug, Clone)]
pub struct GnssSimOptions {
    pub receiver: SimReceiverConfig,
    pub home: GeoPoint,
    /// Straight-line motion from home: speed (m/s) and course (deg).
    pub speed_mps: f64,
    pub course_deg: f64,
    pub symlink: Option<PathBuf>,
}

/// Check the fault flags: times and sizes must be finite and ≥ 0.
pub fn check_faults(f: &ReceiverFaults) -> Result<(), GnssSimError> {
    let bad = |v: Option<f64>| v.is_some_and(|x| !(x.is_finite() && x >= 0.0));
    if bad(f.outage.at_s) || bad(f.outage.for_s) || bad(f.glitch.at_s) || bad(f.glitch.for_s) {
        return Err(GnssSimError::Config(
            "--outage-at/--outage-for/--glitch-at: expected seconds ≥ 0".into(),
        ));
    }
    if !f.glitch_m.is_finite() || !f.garbage_bytes_per_s.is_finite() || f.garbage_bytes_per_s < 0.0
    {
        return Err(GnssSimError::Config(
            "--glitch-m / --garbage: expected a finite number (garbage ≥ 0)".into(),
        ));
    }
    Ok(())
}

/// Apply one command line (`disconnect`, `connect`, `nofix`, `fix`,
/// `status`) to the receiver's terminal; `Ok(true)` asks for a status line.
pub fn command(
    line: &str,
    pty: &mut GnssPty,
    out: &mut dyn Write,
    t: f64,
) -> Result<bool, GnssSimError> {
    match line.split_whitespace().next() {
        None => Ok(false),
        Some("disconnect" | "unplug") => {
            pty.unplug();
            writeln!(out, "EVENT t={t:.3} gnss disconnect")?;
            Ok(false)
        }
        Some("connect" | "plug") => {
            pty.plug()?;
            writeln!(out, "EVENT t={t:.3} gnss connect")?;
            writeln!(out, "GNSS_PTY {}", pty.path())?;
            Ok(false)
        }
        Some("nofix") => {
            let mut f = pty.receiver().config().faults;
            f.no_fix = true;
            pty.receiver_mut().set_faults(f);
            Ok(false)
        }
        Some("fix") => {
            let mut f = pty.receiver().config().faults;
            f.no_fix = false;
            pty.receiver_mut().set_faults(f);
            Ok(false)
        }
        Some("status") => Ok(true),
        Some(other) => {
            writeln!(out, "ERR unknown command {other:?}")?;
            Ok(false)
        }
    }
}

/// A status line of the receiver.
pub fn status_line(t: f64, pty: &GnssPty) -> String {
    let s = pty.receiver().stats();
    let fix = pty.receiver().last_fix();
    format!(
        "GNSS_STATUS t={t:.3} plugged={} fix_type={} epochs={} rtcm_messages={} rtcm_bytes={} config_acks={} garbage_bytes={}",
        u8::from(pty.plugged()),
        fix.map_or(0, |f| f.fix_type.mavlink()),
        s.epochs,
        s.rtcm_messages,
        s.rtcm_bytes,
        s.config_acks,
        s.garbage_bytes
    )
}

/// Run `sim-gnss --pty` until the process is stopped: prints `PTY <path>`,
/// then `EVENT` and `GNSS_STATUS` lines; commands on standard input.
pub fn run(opts: &GnssSimOptions, out: &mut dyn Write) -> Result<(), GnssSimError> {
    check_faults(&opts.receiver.faults)?;
    if !opts.speed_mps.is_finite() || !opts.course_deg.is_finite() || !opts.home.is_valid() {
        return Err(GnssSimError::Config(
            "--home / --speed / --course out of range".into(),
        ));
    }
    let receiver = SimReceiver::new(opts.receiver, Box::new(IdealReceiver::default()));
    let mut pty = GnssPty::open(receiver, opts.symlink.clone())?;
    writeln!(out, "PTY {}", pty.path())?;
    out.flush()?;
    tracing::info!(
        "simulated {} receiver at {} baud on {}",
        opts.receiver.protocol,
        opts.receiver.baud,
        pty.path()
    );
    let commands = spawn_stdin_reader();
    let course = opts.course_deg.to_radians();
    let vel = (opts.speed_mps * course.cos(), opts.speed_mps * course.sin());
    let t0 = Instant::now();
    let mut next_status = 0.0;
    let mut was = (false, false);
    loop {
        let t = t0.elapsed().as_secs_f64();
        while let Ok(line) = commands.try_recv() {
            if command(&line, &mut pty, out, t)? {
                next_status = 0.0;
            }
            out.flush()?;
        }
        let f = pty.receiver().config().faults;
        let now = (f.outage.active(t), f.glitch.active(t));
        if now != was {
            writeln!(
                out,
                "EVENT t={t:.3} outage={} glitch={}",
                u8::from(now.0),
                u8::from(now.1)
            )?;
            out.flush()?;
            was = now;
        }
        let truth = ReceiverTruth {
            position: opts.home.offset(vel.0 * t, vel.1 * t),
            vel_ne_mps: vel,
        };
        pty.service(t, &truth)?;
        if t >= next_status {
            next_status = t + 0.5;
            writeln!(out, "{}", status_line(t, &pty))?;
            out.flush()?;
        }
        std::thread::sleep(POLL);
    }
}

/// Fault flags from their command-line values.
pub fn faults(
    no_fix: bool,
    outage_at: Option<f64>,
    outage_for: Option<f64>,
    glitch_at: Option<f64>,
    glitch_for: Option<f64>,
    glitch_m: f64,
    garbage: f64,
) -> ReceiverFaults {
    ReceiverFaults {
        no_fix,
        outage: FaultWindow {
            at_s: outage_at,
            for_s: outage_for,
        },
        glitch: FaultWindow {
            at_s: glitch_at,
            for_s: glitch_for,
        },
        glitch_m,
        garbage_bytes_per_s: garbage,
    }
}

pub fn spawn_stdin_reader() -> mpsc::Receiver<String> {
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn protocols_and_fault_checks() {
        assert_eq!(parse_protocol("UBX"), Ok(Protocol::Ubx));
        assert_eq!(parse_protocol("nmea"), Ok(Protocol::Nmea));
        assert!(parse_protocol("sirf").is_err());
        assert!(check_faults(&faults(false, Some(1.0), None, None, None, 0.0, 0.0)).is_ok());
        assert!(check_faults(&faults(false, Some(-1.0), None, None, None, 0.0, 0.0)).is_err());
        assert!(check_faults(&faults(false, None, None, None, None, f64::NAN, 0.0)).is_err());
        assert!(check_faults(&faults(false, None, None, None, None, 0.0, -5.0)).is_err());
    }
}
