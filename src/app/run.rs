//! `trikepilot run`: the autopilot on the rover. The motor board's
//! telemetry clocks the control loop: every Telemetry that arrives runs one
//! tick (at most one per half loop period), whose command goes straight
//! back to the board. Without telemetry a fallback timer keeps the loop,
//! the failsafes and the handshake going. The serial port and the MAVLink
//! links are tasks at the edge that feed the synchronous core through
//! channels (`io::board_port`, `io::links`).

use super::board::{board_status, control_tick, stats_line};
use super::service::{load_mission, load_state, Service, StateError};
use super::shutdown::Shutdown;
use super::sitl::Home;
use crate::board::{BoardLink, LinkConfig, LinkState, MAX_CMD_TIMEOUT_MS};
use crate::gcs::server::Effect;
use crate::io::board_port::{self, PortEvent, PortSpec};
use crate::io::links::{self, LinkArg, LinkEvent};
use crate::params::P;
use crate::vehicle::Autopilot;
use std::path::PathBuf;
use std::time::{Duration, Instant};
use thiserror::Error;
use tokio::sync::mpsc;

#[derive(Debug, Error)]
pub enum RunError {
    #[error("{0}")]
    Config(String),
    #[error("cannot open link {spec}: {source}")]
    Link {
        spec: String,
        source: std::io::Error,
    },
    #[error(transparent)]
    State(#[from] StateError),
}

#[derive(Debug, Clone)]
pub struct RunOptions {
    /// The motor board's serial port.
    pub board: PortSpec,
    /// The GNSS receiver's serial port, if any.
    pub gnss: Option<crate::io::gnss_port::GnssPortSpec>,
    /// MAVLink links.
    pub links: Vec<LinkArg>,
    /// Where parameters and other state persist.
    pub state_dir: PathBuf,
    /// The odometry's origin and initial heading.
    pub home: Home,
    /// Record the MAVLink traffic to this `.tlog` file.
    pub tlog: Option<PathBuf>,
    /// Log the loop's pacing every this many wall seconds (a diagnostic;
    /// `None`: off): how late each tick started after the telemetry that
    /// clocks it arrived, and how far each interval between two ticks was
    /// from the loop period.
    pub pacing_log_s: Option<f64>,
}

/// Without telemetry, a tick runs this many loop periods after the last.
const FALLBACK_PERIODS: f64 = 1.5;
/// Link statistics go to the log this often (s).
const STATS_LOG_S: f64 = 10.0;

/// Link settings for a loop clocked by telemetry: one Telemetry per loop
/// period (10 … 100 Hz), and a command timeout of four periods, at least
/// the protocol's default 200 ms.
pub fn link_config(period_s: f64) -> LinkConfig {
    let period_s = if period_s.is_finite() && period_s > 0.0 {
        period_s
    } else {
        0.05
    };
    let rate = (1.0 / period_s).round().clamp(10.0, 100.0);
    let timeout_ms = (4.0 * period_s * 1000.0).clamp(200.0, f64::from(MAX_CMD_TIMEOUT_MS));
    LinkConfig {
        telemetry_rate_hz: rate as u16,
        cmd_timeout_ms: timeout_ms.round() as u16,
        ..LinkConfig::default()
    }
}

/// Run on the rover until stopped by a signal.
pub async fn run(opts: RunOptions) -> Result<(), RunError> {
    std::fs::create_dir_all(&opts.state_dir).map_err(|e| {
        RunError::Config(format!(
            "cannot create state dir {}: {e}",
            opts.state_dir.display()
        ))
    })?;
    let (params, source) = load_state(&opts.state_dir, None, false, 1)?;
    // The sender is kept so that the channel stays open without any link.
    let (ev_tx, mut ev_rx) = mpsc::channel::<LinkEvent>(1024);
    for s in &opts.links {
        links::start_arg(s, ev_tx.clone())
            .await
            .map_err(|e| RunError::Link {
                spec: s.to_string(),
                source: e,
            })?;
    }
    if opts.links.is_empty() {
        tracing::warn!("no --link given: no ground station can reach this vehicle");
    }
    let names: Vec<String> = opts.links.iter().map(|s| s.to_string()).collect();
    let period = params.get(P::LOOP_PERIOD);
    tracing::info!(
        "trikepilot run: board {}, system id {}, links [{}], state dir {}, parameters from {}, loop period {} s",
        opts.board,
        params.get(P::SYSID_THISMAV),
        names.join(", "),
        opts.state_dir.display(),
        source,
        period
    );
    let mut port = board_port::spawn(opts.board.clone());
    let (mut gnss, mut gnss_events) = match &opts.gnss {
        Some(spec) => {
            tracing::info!("GNSS receiver on {spec}");
            let (g, ev) = super::gnss::GnssEdge::spawn(spec);
            (Some(g), Some(ev))
        }
        None => (None, None),
    };
    let yaw = opts.home.heading_deg.to_radians();
    let mut ap = Autopilot::new(params, opts.home.point, yaw);
    if let Some(items) = load_mission(&opts.state_dir) {
        tracing::info!(
            "mission: {} items from the state dir",
            items.len().saturating_sub(1)
        );
        ap.load_mission(items);
    }
    let mut link = BoardLink::new(link_config(period));
    let mut svc = Service::new(opts.state_dir.clone());
    svc.set_signing(super::service::load_signing(&opts.state_dir)?);
    if let Some(path) = &opts.tlog {
        match crate::io::tlog::TlogWriter::create(path) {
            Ok(w) => svc.set_tlog(w),
            // The rover drives without a telemetry log rather than not at all.
            Err(e) => tracing::error!("cannot create {}: {e}; no telemetry log", path.display()),
        }
    }
    let t0 = Instant::now();
    let secs = |i: Instant| i.saturating_duration_since(t0).as_secs_f64();
    let mut period = period;
    let mut last_tick = 0.0;
    let mut last_state = String::new();
    let mut next_stats = STATS_LOG_S;
    let short = super::pacing::request_short_slice();
    tracing::debug!("short scheduler slice for the loop: {short}");
    let shutdown = Shutdown::listen();
    let mut pacing = opts.pacing_log_s.filter(|s| *s > 0.0).map(|s| {
        (
            super::pacing::PacingStats::new(),
            Duration::from_secs_f64(s),
        )
    });
    // When the latest bytes from the board arrived (a tick clocked by
    // telemetry is due then).
    let mut bytes_at = None;
    while !shutdown.requested() {
        let wait_s = if link.has_sample() {
            0.5
        } else {
            FALLBACK_PERIODS
        } * period;
        let wake = t0 + Duration::from_secs_f64(last_tick + wait_s);
        tokio::select! {
            ev = port.events.recv() => match ev {
                Some(PortEvent::Bytes { at, bytes }) => {
                    bytes_at = Some(at);
                    link.on_bytes(secs(at), &bytes);
                }
                Some(PortEvent::Opened) => link.port_opened(secs(Instant::now())),
                Some(PortEvent::Closed { why }) => link.port_closed(secs(Instant::now()), why),
                None => return Err(RunError::Config("the motor board port stopped".into())),
            },
            Some(ev) = ev_rx.recv() => {
                // Answer at once (a mission upload is one round trip per
                // item); telemetry still goes out with the tick.
                svc.take_event(ev);
                svc.drain_events(&mut ev_rx);
                svc.respond(secs(Instant::now()), &mut ap);
            }
            Some(ev) = next_gnss_event(&mut gnss_events) => {
                if let (Some(g), ev) = (gnss.as_mut(), ev) {
                    let at = match &ev {
                        PortEvent::Bytes { at, .. } => Some(secs(*at)),
                        _ => None,
                    };
                    g.on_event(secs(Instant::now()), at, ev);
                }
            }
            _ = tokio::time::sleep_until(tokio::time::Instant::from_std(wake)) => {}
        }
        if let Some(g) = gnss.as_mut() {
            g.service(secs(Instant::now()), &mut ap);
        }
        let started = Instant::now();
        let now = secs(started);
        let since = now - last_tick;
        let clocked = link.has_sample() && since >= 0.5 * period;
        if clocked || since >= FALLBACK_PERIODS * period {
            if let Some((stats, every)) = pacing.as_mut() {
                // Due when the telemetry arrived, or (without) at the fallback time.
                let due = match bytes_at {
                    Some(at) if clocked => at,
                    _ => wake,
                };
                let period = Duration::from_secs_f64(period.clamp(1e-3, 1.0));
                stats.record(due, started, period);
                if stats.window() >= *every {
                    tracing::info!("pacing: {}", stats.take());
                }
            }
            svc.drain_events(&mut ev_rx);
            // Messages first, so commands act on this tick.
            svc.process_inbox(now, &mut ap);
            control_tick(&mut ap, &mut link, now);
            last_tick = now;
            svc.after_step(now, &mut ap);
            for e in svc.take_effects() {
                match e {
                    Effect::Reboot => {
                        svc.save_now(&ap);
                        tracing::info!("rebooting the autopilot from {}", opts.state_dir.display());
                        let (params, _) = load_state(&opts.state_dir, None, false, 1)?;
                        period = params.get(P::LOOP_PERIOD);
                        ap = Autopilot::new(params, opts.home.point, yaw);
                        if let Some(items) = load_mission(&opts.state_dir) {
                            ap.load_mission(items);
                        }
                        // A fresh handshake applies the new loop period.
                        link = BoardLink::new(link_config(period));
                        link.port_opened(now);
                        svc.reset_gcs();
                    }
                }
            }
        }
        if let Some(bytes) = link.poll_transmit(now) {
            port.send(bytes);
        }
        let state = link.state().to_string();
        if state != last_state {
            let s = link.stats(now);
            match link.state() {
                LinkState::Connected(_) => {
                    tracing::info!("motor board {state}");
                    // From now on the telemetry clocks the loop.
                    if let Some((stats, _)) = pacing.as_mut() {
                        let _ = stats.take();
                    }
                }
                LinkState::Connecting if last_state.is_empty() => {
                    tracing::info!("motor board: handshake")
                }
                _ => tracing::warn!("motor board {state}; {}", stats_line(&s)),
            }
            last_state = state;
        }
        if now >= next_stats {
            next_stats = now + STATS_LOG_S;
            let st = board_status(&link, now);
            tracing::info!(
                "{}; {}",
                stats_line(&link.stats(now)),
                st.problem.as_deref().unwrap_or("healthy")
            );
        }
    }
    // Stopping: disarm, tell the board (duty 0, disarmed), save.
    tracing::info!("stopping: disarming and releasing the motor board");
    let _ = ap.disarm(true);
    let now = secs(Instant::now());
    link.set_drive(0.0, 0.0, false);
    if let Some(bytes) = link.poll_transmit(now) {
        port.send(bytes);
    }
    svc.save_now(&ap);
    // Let the writer put the last frames on the wire.
    tokio::time::sleep(Duration::from_millis(50)).await;
    drop(ev_tx);
    Ok(())
}

/// The next event of the GNSS port; never, without one.
async fn next_gnss_event(rx: &mut Option<mpsc::Receiver<PortEvent>>) -> Option<PortEvent> {
    match rx {
        Some(r) => r.recv().await,
        None => std::future::pending().await,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn link_config_follows_the_loop_period() {
        let c = link_config(0.05);
        assert_eq!(c.telemetry_rate_hz, 20);
        assert_eq!(c.cmd_timeout_ms, 200);
        let c = link_config(0.1);
        assert_eq!(c.telemetry_rate_hz, 10);
        assert_eq!(c.cmd_timeout_ms, 400);
        let c = link_config(0.005);
        assert_eq!(c.telemetry_rate_hz, 100);
        assert_eq!(c.cmd_timeout_ms, 200);
        let c = link_config(f64::NAN);
        assert_eq!(c.telemetry_rate_hz, 20);
    }
}
