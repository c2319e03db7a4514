//! Glue between the motor-board link and the autopilot, shared by `sitl`
//! and `run`, and the in-memory byte pipe that joins the link to a
//! simulated board in lockstep.

use crate::board::{BoardLink, LinkStats, SimBoard, SimBoardConfig};
use crate::control::lti::LtiError;
use crate::endpoint::VehicleEndpoint;
use crate::params::{ParamStore, P};
use crate::sim::{RoverSim, SimConfig};

pub use crate::endpoint::{board_status, control_tick};

/// A [`BoardLink`] and a [`SimBoard`] joined by an in-memory byte pipe and
/// run in lockstep: deterministic, no clock, no thread. The board's clock
/// starts when the board is plugged in ([`BoardPipe::replace_board`]).
#[derive(Debug, Clone)]
pub struct BoardPipe {
    pub link: BoardLink,
    pub board: SimBoard,
    /// Link time at which the board's clock read 0 (s).
    board_epoch_s: f64,
}

impl BoardPipe {
    pub fn new(link: BoardLink, board: SimBoard) -> Self {
        BoardPipe {
            link,
            board,
            board_epoch_s: 0.0,
        }
    }

    /// A freshly powered board takes the old one's place at `now_s` (a
    /// board reset or swap, as seen from the autopilot).
    pub fn replace_board(&mut self, board: SimBoard, now_s: f64) {
        self.board = board;
        self.board_epoch_s = now_s;
    }

    /// One period from `now_s`: what the link has to send reaches the
    /// board at `now_s`, the board runs to `now_s + period_s`, and what it
    /// sent reaches the link at `now_s + period_s`.
    pub fn exchange(&mut self, now_s: f64, period_s: f64) {
        if let Some(bytes) = self.link.poll_transmit(now_s) {
            self.board.advance_to(now_s - self.board_epoch_s);
            self.board.on_bytes(&bytes);
        }
        let end = now_s + period_s;
        self.board.advance_to(end - self.board_epoch_s);
        let out = self.board.take_output();
        self.link.on_bytes(end, &out);
    }
}

/// SITL's board backend: the simulated rover behind the real motor-board
/// protocol, in memory, exchanging bytes with a [`VehicleEndpoint`] in
/// lockstep every tick. (The rover's backend is a serial port.)
#[derive(Debug)]
pub struct SimBackend {
    pub board: SimBoard,
    /// The simulated GNSS receiver, on the rover's true position, wired to
    /// the vehicle's driver in memory.
    gnss: Option<crate::sim::gnss_receiver::WiredGnss>,
    /// Vehicle time at which the board's clock read 0 (s).
    epoch_s: f64,
}

impl SimBackend {
    /// A freshly powered board with the rover at home facing
    /// `heading_rad`, plugged in at vehicle time `now_s`.
    pub fn boot(params: &ParamStore, heading_rad: f64, now_s: f64) -> Result<Self, LtiError> {
        let mut sim = RoverSim::new(SimConfig::for_board(params))?;
        sim.set_pose(0.0, 0.0, heading_rad);
        Ok(SimBackend {
            board: SimBoard::new(sim, SimBoardConfig::from_params(params)),
            gnss: None,
            epoch_s: now_s,
        })
    }

    /// One period from `now_s`: the vehicle's command reaches the board,
    /// the board runs to `now_s + period_s`, and its telemetry reaches the
    /// vehicle then. The simulator's live settings (fault injection, the
    /// battery) are read from the vehicle's parameters every time.
    pub fn exchange(&mut self, vehicle: &mut VehicleEndpoint, now_s: f64, period_s: f64) {
        let p = vehicle.autopilot().params();
        let sim = self.board.sim_mut();
        sim.set_faults(crate::sim::SimFaults::from_bits(p.get(P::SIM_FAULT) as u32));
        sim.set_bus_voltage(p.get(P::SIM_BATT_V));
        if let Some(bytes) = vehicle.poll_board_transmit(now_s) {
            self.board.advance_to(now_s - self.epoch_s);
            self.board.on_bytes(&bytes);
        }
        let end = now_s + period_s;
        self.board.advance_to(end - self.epoch_s);
        let out = self.board.take_output();
        vehicle.handle_board_bytes(end, &out);
        // The receiver sees where the rover truly is; it speaks UBX to the
        // vehicle's GNSS driver, as a receiver on the rover's port does.
        let gnss = match &mut self.gnss {
            Some(g) => g,
            None => {
                let ap = vehicle.autopilot();
                let g = crate::sim::gnss_receiver::WiredGnss::new(
                    crate::sim::GnssConfig::from_params(ap.params()),
                    ap.snapshot().origin,
                );
                if g.present() {
                    vehicle.gnss_port_opened(now_s);
                }
                self.gnss.insert(g)
            }
        };
        if gnss.present() {
            while let Some(b) = vehicle.poll_gnss_transmit(now_s) {
                gnss.on_bytes(&b);
            }
            for (at_s, bytes) in gnss.step(end, self.board.sim().truth()) {
                vehicle.handle_gnss_bytes(at_s, &bytes);
            }
        }
        let t = *self.board.sim().truth();
        let origin = vehicle.autopilot().snapshot().origin;
        vehicle.handle_ground_truth(crate::interfaces::GroundTruth {
            position: origin.offset(t.north_m, t.east_m),
            yaw_rad: t.yaw_rad,
            speed_mps: t.speed_mps,
            yaw_rate_cw_rps: -t.yaw_rate_ccw_rps,
        });
    }
}

/// One log line of link statistics.
pub fn stats_line(s: &LinkStats) -> String {
    let ms = |v: Option<f64>| {
        v.map(|x| format!("{:.1} ms", x * 1e3))
            .unwrap_or_else(|| "-".into())
    };
    format!(
        "board link: {} telemetry, {} CRC errors, {} framing errors, {} malformed, {} dropped (seq gaps), drop rate {:.1} %, {} nacks, command age p50 {} max {}, round trip p50 {} max {}, telemetry age {}, {} handshakes, {} losses",
        s.telemetry,
        s.decoder.crc_errors,
        s.decoder.framing_errors,
        s.decoder.malformed + s.decoder.unknown_type + s.decoder.version_errors,
        s.decoder.seq_gaps,
        s.drop_rate * 100.0,
        s.nacks,
        ms(s.latency_p50_s),
        ms(s.latency_max_s),
        ms(s.rtt_p50_s),
        ms(s.rtt_max_s),
        ms(s.telemetry_age_s),
        s.handshakes,
        s.losses,
    )
}
