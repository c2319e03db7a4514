//! The motor board's serial port at the edge: two threads (the port is
//! blocking I/O) that feed the core through channels. The reader opens the
//! port, passes every chunk of received bytes on with its arrival time, and
//! when the port fails (cable pulled, adapter unplugged, the peer of a
//! pseudo-terminal gone) reports it closed and keeps trying to reopen it.
//! The writer writes what the core sends; bytes sent while the port is
//! closed are lost, as on a pulled cable.

use std::io::Write;
use std::sync::mpsc as std_mpsc;
use std::time::{Duration, Instant};
use thiserror::Error;
use tokio::sync::mpsc;

/// Default baud rate of the motor board (protocol document, section 1).
pub const DEFAULT_BAUD: u32 = 115_200;

/// Interval between attempts to (re)open the port.
pub(crate) const REOPEN_INTERVAL: Duration = Duration::from_millis(250);
/// Read timeout: the longest a read blocks, so the reader notices a
/// closed channel.
const READ_TIMEOUT: Duration = Duration::from_millis(20);

/// `PORT[:BAUD]` as given to `--board`. What follows the last `:` is the
/// baud when it is made of letters and digits only (`115200`; `abc` and
/// `115k` are refused as bad baud rates, not taken as part of the path).
/// Anything else after a `:` (a `/`, `-`, `.` or `_`, as in
/// `/dev/serial/by-path/pci-0000:00:14.0-usb-0:1:1.0-port0`) is part of
/// the path. A path that itself ends in `:word` is given with its baud:
/// `PATH:word:115200`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PortSpec {
    pub path: String,
    pub baud: u32,
}

#[derive(Debug, Error, PartialEq, Eq)]
pub enum PortSpecError {
    #[error("board port {0:?}: empty device path")]
    Empty(String),
    #[error("board port {spec:?}: bad baud rate {baud:?} (expected a whole number of bits per second, e.g. 115200)")]
    Baud { spec: String, baud: String },
}

/// `PATH[:BAUD]` split for a serial port option: letters and digits after
/// the last ':' are the baud and must be a positive whole number (`PATH:abc`
/// is an error, `Err(baud text)`); a ':' followed by anything else stays in
/// the path, as in `/dev/serial/by-path/…-usb-0:1.2:1.0-port0`. Shared by
/// the board's and the GNSS receiver's ports, so both read alike.
pub(crate) fn split_path_and_baud(s: &str) -> Result<(&str, Option<u32>), &str> {
    match s.rsplit_once(':') {
        Some((p, b)) if !b.is_empty() && b.bytes().all(|c| c.is_ascii_alphanumeric()) => {
            match b.parse::<u32>().ok().filter(|&v| v > 0) {
                Some(baud) => Ok((p, Some(baud))),
                None => Err(b),
            }
        }
        _ => Ok((s, None)),
    }
}

impl std::str::FromStr for PortSpec {
    type Err = PortSpecError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let (path, baud) = split_path_and_baud(s).map_err(|b| PortSpecError::Baud {
            spec: s.into(),
            baud: b.into(),
        })?;
        if path.is_empty() {
            return Err(PortSpecError::Empty(s.into()));
        }
        Ok(PortSpec {
            path: path.into(),
            baud: baud.unwrap_or(DEFAULT_BAUD),
        })
    }
}

impl std::fmt::Display for PortSpec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}:{}", self.path, self.baud)
    }
}

/// What the port tells the core.
#[derive(Debug)]
pub enum PortEvent {
    /// The port is open (again).
    Opened,
    /// Bytes received, with the time the read returned.
    Bytes { at: Instant, bytes: Vec<u8> },
    /// The port failed and was closed; reopening is under way.
    Closed { why: String },
}

/// The core's handle on the port.
pub struct BoardPort {
    pub events: mpsc::Receiver<PortEvent>,
    tx: mpsc::UnboundedSender<Vec<u8>>,
}

impl BoardPort {
    /// Queue bytes for the port (complete frames).
    pub fn send(&self, bytes: Vec<u8>) {
        // The writer only stops when the process does.
        let _ = self.tx.send(bytes);
    }
}

/// Start the port threads. Opening failures are not errors: the reader
/// keeps trying (the board may be plugged in later).
pub fn spawn(spec: PortSpec) -> BoardPort {
    let (ev_tx, ev_rx) = mpsc::channel::<PortEvent>(256);
    let (out_tx, out_rx) = mpsc::unbounded_channel::<Vec<u8>>();
    let (port_tx, port_rx) = std_mpsc::channel::<Option<Box<dyn serialport::SerialPort>>>();
    // Both threads are on the loop's path (telemetry in, the tick's command
    // out): they get the loop's short scheduler slice.
    std::thread::Builder::new()
        .name("board-rx".into())
        .spawn(move || {
            super::sched::request_short_slice();
            reader(spec, ev_tx, port_tx)
        })
        .ok();
    std::thread::Builder::new()
        .name("board-tx".into())
        .spawn(move || {
            super::sched::request_short_slice();
            writer(out_rx, port_rx)
        })
        .ok();
    BoardPort {
        events: ev_rx,
        tx: out_tx,
    }
}

/// A serial port, 8N1 without flow control, reads timing out after
/// [`READ_TIMEOUT`] so the reader notices a closed event channel.
fn open_8n1(path: &str, baud: u32) -> serialport::Result<Box<dyn serialport::SerialPort>> {
    serialport::new(path, baud)
        .data_bits(serialport::DataBits::Eight)
        .parity(serialport::Parity::None)
        .stop_bits(serialport::StopBits::One)
        .flow_control(serialport::FlowControl::None)
        .timeout(READ_TIMEOUT)
        .open()
}

/// The channel on which a reader hands the writer its half of the port
/// (`None`: the port closed, let go of it).
pub(crate) type WriterHandoff = std_mpsc::Sender<Option<Box<dyn serialport::SerialPort>>>;

/// What one attempt to (re)open a port gave its reader.
pub(crate) enum Attempt {
    Open(Box<dyn serialport::SerialPort>),
    /// Not there (yet): waited [`REOPEN_INTERVAL`], try again.
    Retry,
    /// The vehicle is gone: the reader ends.
    Stop,
}

/// One attempt of a reader thread (`what` names the port in the log): the
/// device path resolved again, opened, stale bytes dropped, the writer
/// given its half and the vehicle told. A failure is logged once per outage.
pub(crate) fn reopen(
    what: &str,
    label: &dyn std::fmt::Display,
    path: &str,
    baud: u32,
    device: &mut Option<std::path::PathBuf>,
    warned: &mut bool,
    to_writer: &WriterHandoff,
    events: &mpsc::Sender<PortEvent>,
) -> Attempt {
    let port = match resolve_device(path, device)
        .and_then(|_| open_8n1(path, baud).map_err(std::io::Error::from))
    {
        Ok(p) => p,
        Err(e) => {
            if !*warned {
                tracing::warn!("{what} {label}: {e}; retrying");
                *warned = true;
            }
            std::thread::sleep(REOPEN_INTERVAL);
            return Attempt::Retry;
        }
    };
    *warned = false;
    // Whatever the driver still holds is from before: drop it.
    let _ = port.clear(serialport::ClearBuffer::All);
    match port.try_clone() {
        Ok(w) => {
            if to_writer.send(Some(w)).is_err() {
                return Attempt::Stop;
            }
        }
        Err(e) => {
            tracing::warn!("{what} {label}: cannot share the port: {e}");
            std::thread::sleep(REOPEN_INTERVAL);
            return Attempt::Retry;
        }
    }
    tracing::info!("{what} {label} open");
    if events.blocking_send(PortEvent::Opened).is_err() {
        return Attempt::Stop;
    }
    Attempt::Open(port)
}

/// What one read of an open port gave its reader.
pub(crate) enum ReadOutcome {
    /// Bytes passed on, or nothing within the timeout: read on.
    More,
    /// The port failed: close it, with the reason.
    Failed(String),
    Stop,
}

/// One read: bytes go to the vehicle stamped with the time it returned.
pub(crate) fn read_once(
    port: &mut dyn serialport::SerialPort,
    buf: &mut [u8],
    events: &mpsc::Sender<PortEvent>,
) -> ReadOutcome {
    match port.read(buf) {
        // A read that polls readable and returns nothing: hang-up.
        Ok(0) => ReadOutcome::Failed("end of file (hang-up)".to_string()),
        Ok(n) => {
            let ev = PortEvent::Bytes {
                at: Instant::now(),
                bytes: buf[..n].to_vec(),
            };
            if events.blocking_send(ev).is_err() {
                ReadOutcome::Stop
            } else {
                ReadOutcome::More
            }
        }
        Err(e) if e.kind() == std::io::ErrorKind::TimedOut => {
            if events.is_closed() {
                ReadOutcome::Stop
            } else {
                ReadOutcome::More
            }
        }
        Err(e) if e.kind() == std::io::ErrorKind::Interrupted => ReadOutcome::More,
        Err(e) => ReadOutcome::Failed(e.to_string()),
    }
}

/// The port failed: the writer lets go of its handle too, so the device
/// can be reopened (ports are opened exclusively), and the vehicle is
/// told. Returns false when the reader should end.
pub(crate) fn closed(
    what: &str,
    label: &dyn std::fmt::Display,
    why: String,
    to_writer: &WriterHandoff,
    events: &mpsc::Sender<PortEvent>,
) -> bool {
    if to_writer.send(None).is_err() {
        return false;
    }
    tracing::warn!("{what} {label} closed: {why}");
    if events.blocking_send(PortEvent::Closed { why }).is_err() {
        return false;
    }
    std::thread::sleep(REOPEN_INTERVAL);
    true
}

/// Resolve `path` (a `/dev/serial/by-id/…` link, or any device path) to
/// the device it names now, logging when that changed since `last`. Called
/// before every (re)open: a USB adapter that re-enumerates under another
/// name is found again through its stable link, and the log says which
/// device the link led to. A path that names nothing is an error (the
/// device is unplugged).
pub fn resolve_device(
    path: &str,
    last: &mut Option<std::path::PathBuf>,
) -> std::io::Result<std::path::PathBuf> {
    let dev = std::fs::canonicalize(path)?;
    if last.as_ref() != Some(&dev) {
        if dev.as_os_str() != path {
            tracing::info!("serial port {path} is {}", dev.display());
        }
        *last = Some(dev.clone());
    }
    Ok(dev)
}

fn reader(spec: PortSpec, events: mpsc::Sender<PortEvent>, to_writer: WriterHandoff) {
    const WHAT: &str = "motor board port";
    let mut warned = false;
    let mut device = None;
    loop {
        if events.is_closed() {
            return;
        }
        let attempt = reopen(
            WHAT,
            &spec,
            &spec.path,
            spec.baud,
            &mut device,
            &mut warned,
            &to_writer,
            &events,
        );
        let mut port = match attempt {
            Attempt::Open(p) => p,
            Attempt::Retry => continue,
            Attempt::Stop => return,
        };
        let mut buf = [0u8; 512];
        let why = loop {
            match read_once(port.as_mut(), &mut buf, &events) {
                ReadOutcome::More => {}
                ReadOutcome::Failed(why) => break why,
                ReadOutcome::Stop => return,
            }
        };
        drop(port);
        if !closed(WHAT, &spec, why, &to_writer, &events) {
            return;
        }
    }
}

/// The write half of a serial port (the board's or the GNSS receiver's):
/// bytes from the loop, to whichever port the reader last opened.
pub(crate) fn writer(
    mut out: mpsc::UnboundedReceiver<Vec<u8>>,
    ports: std_mpsc::Receiver<Option<Box<dyn serialport::SerialPort>>>,
) {
    let mut port: Option<Box<dyn serialport::SerialPort>> = None;
    while let Some(bytes) = out.blocking_recv() {
        // The reader hands over every port it opens, and `None` when the
        // port failed.
        while let Ok(p) = ports.try_recv() {
            port = p;
        }
        if let Some(p) = port.as_mut() {
            if p.write_all(&bytes).and_then(|_| p.flush()).is_err() {
                // The reader notices too and reopens.
                port = None;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_port_specs() {
        assert_eq!(
            "/dev/ttyUSB0".parse(),
            Ok(PortSpec {
                path: "/dev/ttyUSB0".into(),
                baud: 115_200
            })
        );
        assert_eq!(
            "/dev/ttyUSB0:57600".parse(),
            Ok(PortSpec {
                path: "/dev/ttyUSB0".into(),
                baud: 57_600
            })
        );
        assert_eq!(
            "COM3".parse::<PortSpec>().map(|p| p.path),
            Ok("COM3".to_string())
        );
        assert!("/dev/ttyUSB0:0".parse::<PortSpec>().is_err());
        assert!("/dev/ttyUSB0:99999999999".parse::<PortSpec>().is_err());
        assert!(":115200".parse::<PortSpec>().is_err());
        assert!("".parse::<PortSpec>().is_err());
    }

    #[test]
    fn a_bad_baud_after_the_colon_is_an_error_not_a_path() {
        for (spec, baud) in [
            ("/dev/null:abc", "abc"),
            ("/dev/ttyUSB0:115k", "115k"),
            ("/dev/ttyUSB0:0", "0"),
        ] {
            assert_eq!(
                spec.parse::<PortSpec>(),
                Err(PortSpecError::Baud {
                    spec: spec.into(),
                    baud: baud.into()
                })
            );
        }
        let e = "/dev/null:abc".parse::<PortSpec>().unwrap_err().to_string();
        assert!(e.contains("bad baud rate \"abc\""), "{e}");
        // Colons inside a device path stay part of it.
        let by_path = "/dev/serial/by-path/pci-0000:00:14.0-usb-0:1:1.0-port0";
        assert_eq!(
            by_path.parse(),
            Ok(PortSpec {
                path: by_path.into(),
                baud: DEFAULT_BAUD
            })
        );
        assert_eq!(
            format!("{by_path}:57600")
                .parse::<PortSpec>()
                .map(|p| p.path),
            Ok(by_path.to_string())
        );
        // A path that ends in `:word` is given with its baud.
        assert_eq!(
            "/dev/odd:abc:9600".parse(),
            Ok(PortSpec {
                path: "/dev/odd:abc".into(),
                baud: 9600
            })
        );
    }

    #[test]
    fn a_link_is_resolved_again_on_every_open() {
        let dir = tempfile::tempdir().unwrap();
        let a = dir.path().join("ttyUSB0");
        let b = dir.path().join("ttyUSB1");
        std::fs::write(&a, b"").unwrap();
        std::fs::write(&b, b"").unwrap();
        let link = dir.path().join("usb-FTDI_board-if00-port0");
        std::os::unix::fs::symlink(&a, &link).unwrap();
        let link_s = link.to_str().unwrap();
        let mut last = None;
        assert_eq!(
            resolve_device(link_s, &mut last).unwrap(),
            a.canonicalize().unwrap()
        );
        // Unplugged: the link is gone.
        std::fs::remove_file(&link).unwrap();
        assert!(resolve_device(link_s, &mut last).is_err());
        // Re-plugged under another name: the new link leads there.
        std::os::unix::fs::symlink(&b, &link).unwrap();
        assert_eq!(
            resolve_device(link_s, &mut last).unwrap(),
            b.canonicalize().unwrap()
        );
        assert_eq!(last, Some(b.canonicalize().unwrap()));
    }
}
