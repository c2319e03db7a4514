//! The GNSS receiver's serial port in `run` (`io::gnss_port`), joined to
//! the vehicle endpoint, which holds the sans-IO driver: bytes and port
//! events go in, configuration and RTCM corrections come out, and the port
//! follows the driver's baud search.

use crate::endpoint::VehicleEndpoint;
use crate::io::gnss_port::{self, GnssPort, GnssPortSpec, PortEvent};
use tokio::sync::mpsc;

pub struct GnssEdge {
    port: GnssPort,
    last_problem: Option<crate::gnss::GnssProblem>,
}

impl GnssEdge {
    /// Start the port at the given baud (or the first of the search) and
    /// return its event stream, which the caller's loop waits on.
    pub fn spawn(
        spec: &GnssPortSpec,
        vehicle: &mut VehicleEndpoint,
    ) -> (Self, mpsc::Receiver<PortEvent>) {
        vehicle.set_gnss_baud(spec.baud);
        let mut port = gnss_port::spawn(spec.path.clone(), vehicle.gnss_driver().baud());
        let (tx, rx) = mpsc::channel(1);
        let events = std::mem::replace(&mut port.events, rx);
        drop(tx);
        (
            GnssEdge {
                port,
                last_problem: None,
            },
            events,
        )
    }

    pub fn on_event(
        &mut self,
        now_s: f64,
        at_s: Option<f64>,
        ev: PortEvent,
        vehicle: &mut VehicleEndpoint,
    ) {
        match ev {
            PortEvent::Opened => vehicle.gnss_port_opened(now_s),
            PortEvent::Bytes { bytes, .. } => {
                vehicle.handle_gnss_bytes(at_s.unwrap_or(now_s), &bytes)
            }
            PortEvent::Closed { why } => vehicle.gnss_port_closed(now_s, why),
        }
    }

    /// Once per loop iteration: what the driver has for the port, and the
    /// receiver's state in the log when it changes.
    pub fn service(&mut self, now_s: f64, vehicle: &mut VehicleEndpoint) {
        if let Some(b) = vehicle.poll_gnss_baud() {
            tracing::debug!("GNSS: trying {b} baud");
            self.port.set_baud(b);
        }
        while let Some(bytes) = vehicle.poll_gnss_transmit(now_s) {
            self.port.send(bytes);
        }
        let driver = vehicle.gnss_driver();
        let problem = driver.problem(now_s);
        if problem != self.last_problem {
            match (&problem, driver.detected()) {
                (Some(p), _) => tracing::warn!("{p}; {:?}", driver.stats()),
                (None, Some((proto, baud))) => {
                    tracing::info!("GNSS: {proto} receiver at {baud} baud, fix")
                }
                (None, None) => {}
            }
            self.last_problem = problem;
        }
    }
}
