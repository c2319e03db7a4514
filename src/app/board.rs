//! Glue between the motor-board link and the autopilot, shared by `sitl`
//! and `run`, and the in-memory byte pipe that joins the link to a
//! simulated board in lockstep.

use crate::board::{BoardLink, LinkStats, SimBoard};
use crate::vehicle::{Autopilot, BoardStatus};

/// The autopilot's view of the link at `now_s`.
pub fn board_status(link: &BoardLink, now_s: f64) -> BoardStatus {
    let stats = link.stats(now_s);
    let info = link.board_info();
    BoardStatus {
        healthy: link.healthy(),
        problem: link.problem(),
        identity: info.map(|i| i.to_string()),
        encoder_cpr: info.map(|i| i.encoder_cpr),
        errors_comm: stats.receive_errors(),
        drop_rate: stats.drop_rate,
    }
}

/// One control tick at `now_s`: the link's health goes to the autopilot,
/// the latest sample (if a fresh one arrived) runs the loops, and the
/// resulting command goes back to the link (which sends duty 0, disarmed,
/// unless the board is healthy).
pub fn control_tick(ap: &mut Autopilot, link: &mut BoardLink, now_s: f64) {
    link.update(now_s);
    ap.board_status(board_status(link, now_s));
    let sample = link.take_sample();
    let act = ap.step(now_s, sample.as_ref());
    link.set_drive(act.duty, act.steer_cmd, ap.armed());
}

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
