//! Glue between the motor-board link and the autopilot, shared by `sitl`
//! and `run`.

use crate::board::{BoardLink, LinkStats};
use crate::vehicle::BoardStatus;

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

/// One log line of link statistics.
pub fn stats_line(s: &LinkStats) -> String {
    let ms = |v: Option<f64>| {
        v.map(|x| format!("{:.1} ms", x * 1e3))
            .unwrap_or_else(|| "-".into())
    };
    format!(
        "board link: {} telemetry, {} CRC errors, {} framing errors, {} malformed, {} dropped (seq gaps), drop rate {:.1} %, {} nacks, command latency p50 {} max {}, telemetry age {}, {} handshakes, {} losses",
        s.telemetry,
        s.decoder.crc_errors,
        s.decoder.framing_errors,
        s.decoder.malformed + s.decoder.unknown_type + s.decoder.version_errors,
        s.decoder.seq_gaps,
        s.drop_rate * 100.0,
        s.nacks,
        ms(s.latency_p50_s),
        ms(s.latency_max_s),
        ms(s.telemetry_age_s),
        s.handshakes,
        s.losses,
    )
}
