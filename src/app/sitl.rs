//! `trikepilot sitl`: the whole autopilot against the simulator, paced to
//! the wall clock (or faster), serving MAVLink the way ArduPilot's SITL
//! does: a TCP server on 5760+10·N and UDP to 14550+10·N.

use super::board::SimBackend;
use super::runtime::{BootOptions, Runtime, TickOutcome};
use super::service::{Pacer, StateError, MAX_FRAMES_PER_TICK};
use super::shutdown::Shutdown;
use crate::io::links::{self, LinkArg, LinkEvent, LinkSpec};
use crate::navigation::geo::GeoPoint;
use crate::params::P;
use std::path::PathBuf;
use thiserror::Error;
use tokio::sync::mpsc;

#[derive(Debug, Error)]
pub enum SitlError {
    #[error("{0}")]
    Config(String),
    #[error("cannot open link {spec}: {source}")]
    Link {
        spec: String,
        source: std::io::Error,
    },
    #[error(transparent)]
    State(#[from] StateError),
    #[error("simulator: {0}")]
    Sim(#[from] crate::control::lti::LtiError),
}

/// Where the simulated rover starts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Home {
    pub point: GeoPoint,
    pub heading_deg: f64,
}

impl std::str::FromStr for Home {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let v: Vec<f64> = s
            .split(',')
            .map(|p| {
                p.trim()
                    .parse::<f64>()
                    .map_err(|_| format!("--home {s:?}: {p:?} is not a number"))
            })
            .collect::<Result<_, _>>()?;
        if v.len() != 4 {
            return Err(format!("--home {s:?}: expected LAT,LON,ALT,HEADING"));
        }
        let point = GeoPoint::new(v[0], v[1], v[2]);
        if !point.is_valid() || !v[3].is_finite() {
            return Err(format!("--home {s:?}: out of range"));
        }
        Ok(Home {
            point,
            heading_deg: v[3],
        })
    }
}

impl Default for Home {
    /// The paper's campus (IIT Kharagpur), heading North.
    fn default() -> Self {
        Home {
            point: GeoPoint::new(22.3190, 87.3091, 40.0),
            heading_deg: 0.0,
        }
    }
}

#[derive(Debug, Clone)]
pub struct SitlOptions {
    pub instance: u16,
    /// Simulated seconds per wall second; `None` runs as fast as the CPU allows.
    pub speedup: Option<f64>,
    pub home: Home,
    pub state_dir: PathBuf,
    pub defaults: Option<PathBuf>,
    pub links: Vec<LinkArg>,
    pub wipe: bool,
    /// A mission file loaded at start (replaces the stored mission).
    pub mission: Option<PathBuf>,
    /// Record the MAVLink traffic to this `.tlog` file.
    pub tlog: Option<PathBuf>,
    /// Log the loop's pacing (tick lateness, period error) every this many
    /// wall seconds (a diagnostic; `None`: off).
    pub pacing_log_s: Option<f64>,
}

/// Parse a mission file given on the command line.
fn read_mission_file(f: &std::path::Path) -> Result<Vec<crate::mission::MissionItem>, SitlError> {
    let text = std::fs::read_to_string(f)
        .map_err(|e| SitlError::Config(format!("cannot read {}: {e}", f.display())))?;
    crate::mission::wpl::parse(&text).map_err(|errs| {
        SitlError::Config(
            errs.iter()
                .map(|e| format!("{}: {e}", f.display()))
                .collect::<Vec<_>>()
                .join("\n"),
        )
    })
}

/// Instances get system id N + 1; the highest is 253 (id 254), since 255
/// is the usual ground station's id and above it ids do not exist: two
/// instances must never share an id, nor one take the ground station's.
pub const MAX_INSTANCE: u16 = 253;

/// The system id of a fresh state dir of instance `instance`.
pub fn instance_sysid(instance: u16) -> Result<u8, SitlError> {
    if instance > MAX_INSTANCE {
        return Err(SitlError::Config(format!(
            "--instance {instance}: the system id would be {}, but instances run from 0 to \
             {MAX_INSTANCE} (system ids 1 to 254; 255 is the ground station's)",
            u32::from(instance) + 1
        )));
    }
    Ok((instance + 1) as u8)
}

/// Run SITL until the process is stopped.
pub async fn run(opts: SitlOptions) -> Result<(), SitlError> {
    let offset = 10 * opts.instance as u32;
    let tcp_port = 5760 + offset;
    let udp_port = 14550 + offset;
    if tcp_port > u16::MAX as u32 || udp_port > u16::MAX as u32 {
        return Err(SitlError::Config(format!(
            "--instance {} puts the ports out of range",
            opts.instance
        )));
    }
    let sysid = instance_sysid(opts.instance)?;
    let start_mission = opts.mission.as_deref().map(read_mission_file).transpose()?;
    let (ev_tx, mut ev_rx) = mpsc::channel::<LinkEvent>(1024);
    let mut rt = Runtime::boot(
        BootOptions {
            state_dir: opts.state_dir.clone(),
            defaults: opts.defaults.clone(),
            wipe: opts.wipe,
            default_sysid: sysid,
            home: opts.home,
            mission: start_mission,
            tlog: opts.tlog.clone(),
            clock_restarts_on_reboot: true,
        },
        ev_tx.clone(),
    )?;
    let mut specs: Vec<LinkArg> = vec![
        LinkSpec::TcpIn(format!("127.0.0.1:{tcp_port}")).into(),
        LinkSpec::UdpOut(format!("127.0.0.1:{udp_port}")).into(),
    ];
    specs.extend(opts.links.iter().cloned());
    for s in &specs {
        links::start_arg(s, ev_tx.clone())
            .await
            .map_err(|e| SitlError::Link {
                spec: s.to_string(),
                source: e,
            })?;
    }
    drop(ev_tx);
    let names: Vec<String> = specs.iter().map(|s| s.to_string()).collect();
    tracing::info!(
        "trikepilot sitl: system id {}, links [{}], state dir {}, parameters from {}, speed-up {}",
        rt.endpoint.autopilot().params().get(P::SYSID_THISMAV),
        names.join(", "),
        opts.state_dir.display(),
        rt.params_source,
        opts.speedup
            .map(|s| format!("{s}×"))
            .unwrap_or_else(|| "max".into())
    );
    let heading_rad = opts.home.heading_deg.to_radians();
    let mut sim = SimBackend::boot(rt.endpoint.autopilot().params(), heading_rad, 0.0)?;
    let shutdown = Shutdown::listen();
    let mut pacer = Pacer::new(opts.speedup);
    pacer.stop_on(shutdown.clone());
    // Vehicle time: simulated seconds since the last (re)boot; the pacer's
    // clock runs on across reboots.
    let mut time_s = 0.0;
    let mut pace_s = 0.0;
    if opts.speedup.is_some() {
        let short = super::pacing::request_short_slice();
        tracing::debug!("short scheduler slice for the loop: {short}");
    }
    let mut pacing = opts
        .pacing_log_s
        .filter(|s| *s > 0.0 && opts.speedup.is_some())
        .map(|s| {
            (
                super::pacing::PacingStats::new(),
                std::time::Duration::from_secs_f64(s),
            )
        });
    loop {
        if shutdown.requested() {
            tracing::info!("stopping: saving state");
            rt.save_now();
            return Ok(());
        }
        let period_s = rt.endpoint.period_s();
        let due = pacer.due(pace_s);
        let handled_before = rt.endpoint.frames_handled();
        loop {
            // A backlog of received frames (a flood) is worked through in
            // slices until shortly before the tick, within a budget.
            let budget_left =
                |rt: &Runtime| rt.endpoint.frames_handled() - handled_before < MAX_FRAMES_PER_TICK;
            while rt.endpoint.backlog() > 0 && !pacer.is_near(pace_s) && budget_left(&rt) {
                rt.drain_events(time_s, &mut ev_rx);
                rt.respond(time_s);
            }
            let answer = budget_left(&rt);
            let answer_late = rt.endpoint.backlog() == 0;
            let Some(ev) = pacer.wait(pace_s, &mut ev_rx, answer, answer_late).await else {
                break;
            };
            rt.take_event(time_s, ev);
            rt.drain_events(time_s, &mut ev_rx);
            rt.respond(time_s);
            if shutdown.requested() {
                break;
            }
        }
        if shutdown.requested() {
            // Stop at once, without the tick that was due.
            continue;
        }
        if let (Some((stats, every)), Some(due), Some(x)) = (pacing.as_mut(), due, opts.speedup) {
            let period = std::time::Duration::from_secs_f64(period_s / x);
            stats.record(due, std::time::Instant::now(), period);
            if stats.window() >= *every {
                tracing::info!("pacing: {}", stats.take());
            }
        }
        rt.drain_events(time_s, &mut ev_rx);
        sim.exchange(&mut rt.endpoint, time_s, period_s);
        time_s += period_s;
        pace_s += period_s;
        if rt.tick(time_s)? == TickOutcome::Rebooted {
            time_s = 0.0;
            sim = SimBackend::boot(rt.endpoint.autopilot().params(), heading_rad, 0.0)?;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn instances_never_share_a_system_id_nor_take_the_ground_stations() {
        assert_eq!(instance_sysid(0).unwrap(), 1);
        assert_eq!(instance_sysid(MAX_INSTANCE).unwrap(), 254);
        let ids: std::collections::HashSet<u8> = (0..=MAX_INSTANCE)
            .map(|i| instance_sysid(i).unwrap())
            .collect();
        assert_eq!(ids.len(), usize::from(MAX_INSTANCE) + 1);
        assert!(!ids.contains(&255));
        for bad in [254, 255, 1000, u16::MAX] {
            let e = instance_sysid(bad).unwrap_err().to_string();
            assert!(e.contains(&format!("--instance {bad}")), "{e}");
            assert!(e.contains("0 to 253"), "{e}");
        }
    }
}
