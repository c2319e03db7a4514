//! The GNSS receiver in `run`: its serial port (`io::gnss_port`) and the
//! sans-IO driver (`gnss::GnssDriver`) glued to the autopilot: fixes and
//! the receiver's health go in, corrections from the ground station go
//! out to the receiver, and the port follows the driver's baud search.

use crate::gnss::{DriverConfig, GnssDriver};
use crate::io::gnss_port::{self, GnssPort, GnssPortSpec, PortEvent};
use crate::vehicle::Autopilot;
use tokio::sync::mpsc;

pub struct GnssEdge {
    port: GnssPort,
    driver: GnssDriver,
    last_problem: Option<String>,
}

impl GnssEdge {
    /// Start the port at the given baud (or the first of the search) and
    /// return its event stream, which the caller's loop waits on.
    pub fn spawn(spec: &GnssPortSpec) -> (Self, mpsc::Receiver<PortEvent>) {
        let driver = GnssDriver::new(DriverConfig {
            baud: spec.baud,
            ..DriverConfig::default()
        });
        let mut port = gnss_port::spawn(spec.path.clone(), driver.baud());
        let (tx, rx) = mpsc::channel(1);
        let events = std::mem::replace(&mut port.events, rx);
        drop(tx);
        (
            GnssEdge {
                port,
                driver,
                last_problem: None,
            },
            events,
        )
    }

    pub fn on_event(&mut self, now_s: f64, at_s: Option<f64>, ev: PortEvent) {
        match ev {
            PortEvent::Opened => self.driver.on_port_opened(now_s),
            PortEvent::Bytes { bytes, .. } => self.driver.on_bytes(at_s.unwrap_or(now_s), &bytes),
            PortEvent::Closed { why } => self.driver.on_port_closed(now_s, &why),
        }
    }

    /// Once per loop iteration: clock the driver, move bytes and fixes.
    pub fn service(&mut self, now_s: f64, ap: &mut Autopilot) {
        while let Some(m) = ap.gnss_inputs_mut().take_rtcm() {
            self.driver.queue_rtcm(&m);
        }
        self.driver.update(now_s);
        if let Some(b) = self.driver.poll_baud() {
            tracing::debug!("GNSS: trying {b} baud");
            self.port.set_baud(b);
        }
        while let Some(bytes) = self.driver.poll_transmit(now_s) {
            self.port.send(bytes);
        }
        while let Some(fix) = self.driver.poll_fix() {
            ap.gnss_fix(&fix);
        }
        let problem = self.driver.problem(now_s);
        if problem != self.last_problem {
            match (&problem, self.driver.detected()) {
                (Some(p), _) => tracing::warn!("{p}; {:?}", self.driver.stats()),
                (None, Some((proto, baud))) => {
                    tracing::info!("GNSS: {proto} receiver at {baud} baud, fix")
                }
                (None, None) => {}
            }
            self.last_problem = problem.clone();
        }
        ap.gnss_status(self.driver.health(now_s).is_healthy(), problem);
    }
}
