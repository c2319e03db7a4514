//! The GNSS receiver's serial port at the edge, as `io::board_port` is the
//! motor board's: a reader thread that opens the port, passes received
//! bytes on with their arrival time, reports the port closed when it fails
//! and keeps reopening it; a writer thread for configuration and RTCM
//! corrections. The baud changes on the driver's request (the receiver's
//! baud is searched for). The path is resolved again on every (re)open, so
//! a `/dev/serial/by-id/…` link finds a USB adapter that came back under
//! another name.

use std::sync::mpsc as std_mpsc;
use thiserror::Error;
use tokio::sync::mpsc;

pub use super::board_port::resolve_device;

// The write half and the reopen interval are the board port's.
use super::board_port::{closed, read_once, reopen, writer, Attempt, ReadOutcome, WriterHandoff};

/// `DEVICE[:BAUD]` as given to `--gnss`; without a baud it is searched for.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct GnssPortSpec {
    pub path: String,
    pub baud: Option<u32>,
}

#[derive(Debug, Error, PartialEq, Eq)]
pub enum GnssPortSpecError {
    #[error("GNSS port {0:?}: empty device path")]
    Empty(String),
    #[error("GNSS port {spec:?}: bad baud rate {baud:?} (expected a whole number of bits per second, e.g. 115200, or no ':BAUD' to search for it)")]
    Baud { spec: String, baud: String },
}

impl std::str::FromStr for GnssPortSpec {
    type Err = GnssPortSpecError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let (path, baud) =
            super::board_port::split_path_and_baud(s).map_err(|b| GnssPortSpecError::Baud {
                spec: s.into(),
                baud: b.into(),
            })?;
        if path.is_empty() {
            return Err(GnssPortSpecError::Empty(s.into()));
        }
        Ok(GnssPortSpec {
            path: path.into(),
            baud,
        })
    }
}

impl std::fmt::Display for GnssPortSpec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.baud {
            Some(b) => write!(f, "{}:{b}", self.path),
            None => write!(f, "{} (baud searched)", self.path),
        }
    }
}

pub use super::board_port::PortEvent;

/// The core's handle on the port.
pub struct GnssPort {
    pub events: mpsc::Receiver<PortEvent>,
    tx: mpsc::UnboundedSender<Vec<u8>>,
    baud: std_mpsc::Sender<u32>,
}

impl GnssPort {
    /// Queue bytes for the port.
    pub fn send(&self, bytes: Vec<u8>) {
        // The writer only stops when the process does.
        let _ = self.tx.send(bytes);
    }

    /// Switch the port to this baud (now, and on every reopen).
    pub fn set_baud(&self, baud: u32) {
        let _ = self.baud.send(baud);
    }
}

/// Start the port threads at `baud`. Opening failures are not errors: the
/// reader keeps trying (the receiver may be plugged in later).
pub fn spawn(path: String, baud: u32) -> GnssPort {
    let (ev_tx, ev_rx) = mpsc::channel::<PortEvent>(256);
    let (out_tx, out_rx) = mpsc::unbounded_channel::<Vec<u8>>();
    let (baud_tx, baud_rx) = std_mpsc::channel::<u32>();
    let (port_tx, port_rx) = std_mpsc::channel::<Option<Box<dyn serialport::SerialPort>>>();
    let spec = Spec { path, baud };
    std::thread::Builder::new()
        .name("gnss-rx".into())
        .spawn(move || reader(spec, ev_tx, port_tx, baud_rx))
        .ok();
    std::thread::Builder::new()
        .name("gnss-tx".into())
        .spawn(move || writer(out_rx, port_rx))
        .ok();
    GnssPort {
        events: ev_rx,
        tx: out_tx,
        baud: baud_tx,
    }
}

struct Spec {
    path: String,
    baud: u32,
}

impl std::fmt::Display for Spec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}:{}", self.path, self.baud)
    }
}

fn reader(
    mut spec: Spec,
    events: mpsc::Sender<PortEvent>,
    to_writer: WriterHandoff,
    bauds: std_mpsc::Receiver<u32>,
) {
    const WHAT: &str = "GNSS port";
    let mut warned = false;
    let mut device = None;
    loop {
        if events.is_closed() {
            return;
        }
        while let Ok(b) = bauds.try_recv() {
            spec.baud = b;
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
            // The driver's baud search, between reads.
            while let Ok(b) = bauds.try_recv() {
                if b != spec.baud {
                    spec.baud = b;
                    if let Err(e) = port.set_baud_rate(b) {
                        tracing::warn!("{WHAT} {}: cannot set {b} baud: {e}", spec.path);
                    }
                }
            }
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_gnss_port_specs() {
        assert_eq!(
            "/dev/serial/by-id/usb-u-blox_AG_-_www.u-blox.com_u-blox_GNSS_receiver-if00".parse(),
            Ok(GnssPortSpec {
                path: "/dev/serial/by-id/usb-u-blox_AG_-_www.u-blox.com_u-blox_GNSS_receiver-if00"
                    .into(),
                baud: None
            })
        );
        assert_eq!(
            "/dev/ttyACM0:38400".parse(),
            Ok(GnssPortSpec {
                path: "/dev/ttyACM0".into(),
                baud: Some(38_400)
            })
        );
        assert!("/dev/ttyACM0:0".parse::<GnssPortSpec>().is_err());
        assert!(":9600".parse::<GnssPortSpec>().is_err());
        // As for the board: letters after the last ':' are a bad baud, not a
        // path; other characters after a ':' stay in the path.
        assert_eq!(
            "/dev/ttyACM0:abc".parse::<GnssPortSpec>(),
            Err(GnssPortSpecError::Baud {
                spec: "/dev/ttyACM0:abc".into(),
                baud: "abc".into()
            })
        );
        assert_eq!(
            "/dev/serial/by-path/pci-0000:00:14.0-usb-0:1.2:1.0".parse(),
            Ok(GnssPortSpec {
                path: "/dev/serial/by-path/pci-0000:00:14.0-usb-0:1.2:1.0".into(),
                baud: None
            })
        );
    }
}
