//! `trikepilot run`: the autopilot on the rover. The motor board's
//! telemetry clocks the control loop: the first Telemetry that arrives at
//! least 0.9 loop periods after the last tick runs the next one (the board
//! sends two per period), whose command goes straight
//! back to the board. Without telemetry a fallback timer keeps the loop,
//! the failsafes and the handshake going. The serial port and the MAVLink
//! links are tasks at the edge that feed the synchronous core through
//! channels (`io::board_port`, `io::links`).

use super::board::stats_line;
use super::runtime::{BootOptions, Runtime};
use super::service::StateError;
use super::shutdown::Shutdown;
use super::sitl::Home;
use crate::board::LinkState;
use crate::endpoint::board_status;
use crate::io::board_port::{self, PortEvent, PortSpec};
use crate::io::links::{self, LinkArg, LinkEvent};
use crate::params::P;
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

/// A tick clocked by telemetry runs at least this many loop periods after
/// the last (telemetry comes twice a period; the loop runs once).
const TICK_SPACING: f64 = 0.9;
/// Without telemetry, a tick runs this many loop periods after the last.
const FALLBACK_PERIODS: f64 = 1.5;
/// Link statistics go to the log this often (s).
const STATS_LOG_S: f64 = 10.0;

/// Run on the rover until stopped by a signal.
pub async fn run(opts: RunOptions) -> Result<(), RunError> {
    // The sender is kept so that the channel stays open without any link.
    let (ev_tx, mut ev_rx) = mpsc::channel::<LinkEvent>(1024);
    let mut rt = Runtime::boot(
        BootOptions {
            state_dir: opts.state_dir.clone(),
            defaults: None,
            wipe: false,
            default_sysid: 1,
            home: opts.home,
            mission: None,
            tlog: opts.tlog.clone(),
            clock_restarts_on_reboot: false,
        },
        ev_tx.clone(),
    )?;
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
    tracing::info!(
        "trikepilot run: board {}, system id {}, links [{}], state dir {}, parameters from {}, loop period {} s",
        opts.board,
        rt.endpoint.autopilot().params().get(P::SYSID_THISMAV),
        names.join(", "),
        opts.state_dir.display(),
        rt.params_source,
        rt.endpoint.period_s()
    );
    {
        let p = rt.endpoint.autopilot().params();
        let gps_type = p.get(P::GPS_TYPE);
        if opts.gnss.is_none() && p.get(P::EK3_ENABLE) != 0.0 && gps_type != 14.0 {
            tracing::warn!(
                "EK3_ENABLE is 1 (fuse GNSS) but no --gnss receiver is given: AUTO, GUIDED and RTL will be refused; set EK3_ENABLE 0 to navigate on wheel odometry"
            );
        }
    }
    let mut port = board_port::spawn(opts.board.clone());
    let (mut gnss, mut gnss_events) = match &opts.gnss {
        Some(spec) => {
            tracing::info!("GNSS receiver on {spec}");
            let (g, ev) = super::gnss::GnssEdge::spawn(spec, &mut rt.endpoint);
            (Some(g), Some(ev))
        }
        None => (None, None),
    };
    let t0 = Instant::now();
    let secs = |i: Instant| i.saturating_duration_since(t0).as_secs_f64();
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
        let period = rt.endpoint.period_s();
        let wait_s = if rt.endpoint.board_link().has_sample() {
            TICK_SPACING
        } else {
            FALLBACK_PERIODS
        } * period;
        let wake = t0 + Duration::from_secs_f64(last_tick + wait_s);
        tokio::select! {
            ev = port.events.recv() => match ev {
                Some(PortEvent::Bytes { at, bytes }) => {
                    bytes_at = Some(at);
                    rt.endpoint.handle_board_bytes(secs(at), &bytes);
                }
                Some(PortEvent::Opened) => rt.endpoint.board_port_opened(secs(Instant::now())),
                Some(PortEvent::Closed { why }) => rt.endpoint.board_port_closed(secs(Instant::now()), why),
                None => return Err(RunError::Config("the motor board port stopped".into())),
            },
            Some(ev) = ev_rx.recv() => {
                // Answer at once (a mission upload is one round trip per
                // item); telemetry still goes out with the tick.
                let now = secs(Instant::now());
                rt.take_event(now, ev);
                rt.drain_events(now, &mut ev_rx);
                rt.respond(now);
            }
            Some(ev) = next_gnss_event(&mut gnss_events) => {
                if let (Some(g), ev) = (gnss.as_mut(), ev) {
                    let at = match &ev {
                        PortEvent::Bytes { at, .. } => Some(secs(*at)),
                        _ => None,
                    };
                    g.on_event(secs(Instant::now()), at, ev, &mut rt.endpoint);
                }
            }
            _ = tokio::time::sleep_until(tokio::time::Instant::from_std(wake)) => {}
        }
        if let Some(g) = gnss.as_mut() {
            g.service(secs(Instant::now()), &mut rt.endpoint);
        }
        let started = Instant::now();
        let now = secs(started);
        let since = now - last_tick;
        let clocked = rt.endpoint.board_link().has_sample() && since >= TICK_SPACING * period;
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
            rt.drain_events(now, &mut ev_rx);
            rt.tick(now)?;
            last_tick = now;
        }
        if let Some(bytes) = rt.endpoint.poll_board_transmit(now) {
            port.send(bytes);
        }
        let link = rt.endpoint.board_link();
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
            let st = board_status(link, now);
            tracing::info!(
                "{}; {}",
                stats_line(&link.stats(now)),
                st.problem
                    .map_or_else(|| "healthy".to_string(), |p| p.to_string())
            );
        }
    }
    // Stopping: disarm, tell the board (duty 0, disarmed), save.
    tracing::info!("stopping: disarming and releasing the motor board");
    let now = secs(Instant::now());
    rt.endpoint.stop_motors();
    if let Some(bytes) = rt.endpoint.poll_board_transmit(now) {
        port.send(bytes);
    }
    rt.save_now();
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
    use crate::board::LinkConfig;
    use crate::endpoint::board_link_config;

    /// The rover and SITL use one definition of the board link's settings.
    #[test]
    fn link_config_follows_the_loop_period() {
        let c = board_link_config(0.05);
        assert_eq!(c, LinkConfig::for_loop_period(0.05));
        assert_eq!(c.telemetry_rate_hz, 40);
        assert_eq!(c.cmd_timeout_ms, 250);
        let c = board_link_config(0.1);
        assert_eq!(c.telemetry_rate_hz, 20);
        assert_eq!(c.cmd_timeout_ms, 500);
        let c = board_link_config(0.005);
        assert_eq!(c.telemetry_rate_hz, 100);
        assert_eq!(c.cmd_timeout_ms, 200);
        let c = board_link_config(f64::NAN);
        assert_eq!(c.telemetry_rate_hz, 40);
    }
}
