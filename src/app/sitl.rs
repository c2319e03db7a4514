//! `trikepilot sitl`: the whole autopilot against the simulator, paced to
//! the wall clock (or faster), serving MAVLink the way ArduPilot's SITL
//! does: a TCP server on 5760+10·N and UDP to 14550+10·N.

use super::board::{control_tick, BoardPipe};
use super::service::{load_mission, load_state, Pacer, Service, StateError, MAX_FRAMES_PER_TICK};
use super::shutdown::Shutdown;
use crate::board::{BoardLink, LinkConfig, SimBoard, SimBoardConfig};
use crate::gcs::server::Effect;
use crate::io::links::{self, LinkArg, LinkEvent, LinkSpec};
use crate::navigation::geo::GeoPoint;
use crate::params::{ParamStore, P};
use crate::sim::{RoverSim, SimConfig};
use crate::vehicle::Autopilot;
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

/// The simulated world plus the autopilot running on it. The autopilot
/// talks to the simulated motor board through the board protocol, in
/// memory: `BoardLink` ↔ bytes ↔ `SimBoard`, in lockstep every tick.
struct World {
    ap: Autopilot,
    board: BoardPipe,
    period_s: f64,
    /// Simulated time since the last (re)boot.
    time_s: f64,
}

impl World {
    fn boot(params: ParamStore, home: Home) -> Result<Self, SitlError> {
        let period_s = params.get(P::LOOP_PERIOD);
        let mut sim = RoverSim::new(SimConfig::from_params(&params))?;
        let yaw = home.heading_deg.to_radians();
        sim.set_pose(0.0, 0.0, yaw);
        let board = BoardPipe::new(
            BoardLink::new(LinkConfig::for_loop_period(period_s)),
            SimBoard::new(sim, SimBoardConfig::from_params(&params)),
        );
        let ap = Autopilot::new(params, home.point, yaw);
        Ok(World {
            ap,
            board,
            period_s,
            time_s: 0.0,
        })
    }

    fn step(&mut self) {
        // Live simulator settings (fault injection, battery).
        let p = self.ap.params();
        let sim = self.board.board.sim_mut();
        sim.set_faults(crate::sim::SimFaults::from_bits(p.get(P::SIM_FAULT) as u32));
        sim.set_bus_voltage(p.get(P::SIM_BATT_V));
        // The command of the previous tick reaches the board, the board
        // runs one period, its telemetry reaches the link.
        self.board.exchange(self.time_s, self.period_s);
        self.time_s += self.period_s;
        control_tick(&mut self.ap, &mut self.board.link, self.time_s);
    }
}

/// The loop-rate log in `<state dir>/logs`, if `LOG_LOOP` asks for it.
fn start_loop_log(
    state_dir: &std::path::Path,
    p: &ParamStore,
) -> Option<crate::io::looplog::LoopLogger> {
    if p.get(P::LOG_LOOP) == 0.0 {
        return None;
    }
    let max = (p.get(P::LOG_MAX_MB) * 1e6) as u64;
    match crate::io::looplog::LoopLogger::start(&state_dir.join("logs"), max) {
        Ok(l) => Some(l),
        Err(e) => {
            tracing::warn!("loop log disabled: {e}");
            None
        }
    }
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
    let sysid = (opts.instance as u32 + 1).min(255) as u8;
    std::fs::create_dir_all(&opts.state_dir).map_err(|e| {
        SitlError::Config(format!(
            "cannot create state dir {}: {e}",
            opts.state_dir.display()
        ))
    })?;
    let (params, source) = load_state(&opts.state_dir, opts.defaults.as_deref(), opts.wipe, sysid)?;
    let start_mission = match &opts.mission {
        Some(f) => {
            let text = std::fs::read_to_string(f)
                .map_err(|e| SitlError::Config(format!("cannot read {}: {e}", f.display())))?;
            let items = crate::mission::wpl::parse(&text).map_err(|errs| {
                SitlError::Config(
                    errs.iter()
                        .map(|e| format!("{}: {e}", f.display()))
                        .collect::<Vec<_>>()
                        .join("\n"),
                )
            })?;
            Some(items)
        }
        None => None,
    };
    if opts.wipe {
        let _ = std::fs::remove_file(opts.state_dir.join(super::service::MISSION_FILE));
    }
    let mut specs: Vec<LinkArg> = vec![
        LinkSpec::TcpIn(format!("127.0.0.1:{tcp_port}")).into(),
        LinkSpec::UdpOut(format!("127.0.0.1:{udp_port}")).into(),
    ];
    specs.extend(opts.links.iter().cloned());
    let (ev_tx, mut ev_rx) = mpsc::channel::<LinkEvent>(1024);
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
        params.get(P::SYSID_THISMAV),
        names.join(", "),
        opts.state_dir.display(),
        source,
        opts.speedup
            .map(|s| format!("{s}×"))
            .unwrap_or_else(|| "max".into())
    );
    let loop_log = start_loop_log(&opts.state_dir, &params);
    let mut world = World::boot(params, opts.home)?;
    match start_mission {
        Some(items) => {
            tracing::info!(
                "mission: {} items from {}",
                items.len().saturating_sub(1),
                opts.mission
                    .as_ref()
                    .map(|p| p.display().to_string())
                    .unwrap_or_default()
            );
            world.ap.set_mission(items);
        }
        None => {
            if let Some(items) = load_mission(&opts.state_dir) {
                tracing::info!(
                    "mission: {} items from the state dir",
                    items.len().saturating_sub(1)
                );
                world.ap.load_mission(items);
            }
        }
    }
    let shutdown = Shutdown::listen();
    let mut svc = Service::new(opts.state_dir.clone());
    let signing = super::service::load_signing(&opts.state_dir)?;
    if signing.is_some() {
        tracing::info!(
            "MAVLink signing: on (key in {})",
            opts.state_dir.join(super::service::SIGNING_FILE).display()
        );
    }
    svc.set_signing(signing);
    if let Some(path) = &opts.tlog {
        let w = crate::io::tlog::TlogWriter::create(path)
            .map_err(|e| SitlError::Config(format!("cannot create {}: {e}", path.display())))?;
        tracing::info!("telemetry log: {}", path.display());
        svc.set_tlog(w);
    }
    let mut pacer = Pacer::new(opts.speedup);
    let mut sim_clock = 0.0; // simulated seconds since start (continuous across reboots)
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
            svc.save_now(&world.ap);
            return Ok(());
        }
        let due = pacer.due(sim_clock);
        let handled_before = svc.frames_handled();
        loop {
            // A backlog of received frames (a flood) is worked through in
            // slices until shortly before the tick, within a budget.
            let budget_left =
                |svc: &Service| svc.frames_handled() - handled_before < MAX_FRAMES_PER_TICK;
            while svc.backlog() > 0 && !pacer.is_near(sim_clock) && budget_left(&svc) {
                svc.drain_events(&mut ev_rx);
                svc.respond(world.time_s, &mut world.ap);
            }
            let answer = budget_left(&svc);
            let answer_late = svc.backlog() == 0;
            let Some(ev) = pacer.wait(sim_clock, &mut ev_rx, answer, answer_late).await else {
                break;
            };
            svc.take_event(ev);
            svc.drain_events(&mut ev_rx);
            svc.respond(world.time_s, &mut world.ap);
            if shutdown.requested() {
                break;
            }
        }
        if let (Some((stats, every)), Some(due), Some(x)) = (pacing.as_mut(), due, opts.speedup) {
            let period = std::time::Duration::from_secs_f64(world.period_s / x);
            stats.record(due, std::time::Instant::now(), period);
            if stats.window() >= *every {
                tracing::info!("pacing: {}", stats.take());
            }
        }
        svc.drain_events(&mut ev_rx);
        // Messages first, so commands act on this tick.
        svc.process_inbox(world.time_s, &mut world.ap);
        world.step();
        if let Some(l) = &loop_log {
            l.log(crate::io::looplog::LoopRecord::from_autopilot(&world.ap));
        }
        sim_clock += world.period_s;
        svc.after_step(world.time_s, &mut world.ap);
        for e in svc.take_effects() {
            match e {
                Effect::Reboot => {
                    svc.save_now(&world.ap);
                    tracing::info!("rebooting the autopilot from {}", opts.state_dir.display());
                    let (params, _) = load_state(&opts.state_dir, None, false, sysid)?;
                    world = World::boot(params, opts.home)?;
                    if let Some(items) = load_mission(&opts.state_dir) {
                        world.ap.load_mission(items);
                    }
                    svc.reset_gcs();
                }
            }
        }
    }
}
