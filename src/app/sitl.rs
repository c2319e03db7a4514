//! `trikepilot sitl`: the whole autopilot against the simulator, paced to
//! the wall clock (or faster), serving MAVLink the way ArduPilot's SITL
//! does: a TCP server on 5760+10·N and UDP to 14550+10·N.

use crate::gcs::frame::Frame;
use crate::gcs::server::{Dest, Effect, GcsServer, LinkId, Outgoing};
use crate::io::links::{self, LinkEvent, LinkSpec};
use crate::io::persist::Persister;
use crate::navigation::geo::GeoPoint;
use crate::params::{file, ParamStore, P};
use crate::sim::{Actuation, RoverSim, SimConfig};
use crate::vehicle::Autopilot;
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};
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
    #[error("state: {0}")]
    State(#[from] crate::params::ParamError),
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
    pub links: Vec<LinkSpec>,
    pub wipe: bool,
}

pub const PARAMS_FILE: &str = "params.parm";

/// Load the persisted parameters, or build fresh ones from the defaults
/// file. Returns the store and a description of where it came from.
pub fn load_state(
    dir: &Path,
    defaults: Option<&Path>,
    wipe: bool,
    default_sysid: u8,
) -> Result<(ParamStore, String), SitlError> {
    let path = dir.join(PARAMS_FILE);
    if !wipe {
        if let Some((store, warnings)) = ParamStore::load(&path)? {
            for w in warnings {
                tracing::warn!("{}: {w}", path.display());
            }
            return Ok((store, format!("{}", path.display())));
        }
    }
    let mut store = ParamStore::new();
    if default_sysid != 1 {
        let _ = store.set(P::SYSID_THISMAV, default_sysid as f64);
    }
    let mut source = "built-in defaults".to_string();
    if let Some(d) = defaults {
        let text = std::fs::read_to_string(d)
            .map_err(|e| SitlError::Config(format!("cannot read {}: {e}", d.display())))?;
        let errors = store.apply_text(&text);
        if !errors.is_empty() {
            let list: Vec<String> = errors
                .iter()
                .map(|e| format!("{}: {e}", d.display()))
                .collect();
            return Err(SitlError::Config(list.join("\n")));
        }
        source = format!("defaults {}", d.display());
    }
    store.save(&path)?;
    Ok((store, source))
}

/// The simulated world plus the autopilot running on it.
struct World {
    ap: Autopilot,
    sim: RoverSim,
    act: Actuation,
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
        let ap = Autopilot::new(params, home.point, yaw);
        Ok(World {
            ap,
            sim,
            act: Actuation::default(),
            period_s,
            time_s: 0.0,
        })
    }

    fn step(&mut self) {
        let sample = self.sim.step(&self.act, self.period_s);
        self.time_s += self.period_s;
        self.act = self.ap.step(self.time_s, Some(&sample));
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
    let mut specs = vec![
        LinkSpec::TcpIn(format!("127.0.0.1:{tcp_port}")),
        LinkSpec::UdpOut(format!("127.0.0.1:{udp_port}")),
    ];
    specs.extend(opts.links.iter().cloned());
    let (ev_tx, mut ev_rx) = mpsc::channel::<LinkEvent>(1024);
    for s in &specs {
        links::start(s, ev_tx.clone())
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
    let persister = Persister::spawn();
    let params_path = opts.state_dir.join(PARAMS_FILE);
    let unix_us = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_micros() as u64)
        .unwrap_or(0);
    let mut world = World::boot(params, opts.home)?;
    let mut gcs = GcsServer::new(unix_us);
    let mut link_tx: HashMap<LinkId, mpsc::Sender<Arc<Vec<u8>>>> = HashMap::new();
    let mut out: Vec<Outgoing> = Vec::with_capacity(64);
    let mut effects = Vec::new();
    let mut inbox: Vec<(LinkId, Frame)> = Vec::new();
    let mut wall_origin = Instant::now();
    let mut sim_origin = 0.0;
    let mut sim_clock = 0.0; // simulated seconds since start (continuous across reboots)
    loop {
        // Pace: the next tick is due when wall time catches up with simulated time.
        if let Some(x) = opts.speedup {
            let due =
                wall_origin + Duration::from_secs_f64(((sim_clock - sim_origin) / x).max(0.0));
            let now = Instant::now();
            if due > now {
                // Serve links while waiting.
                let deadline = tokio::time::Instant::from_std(due);
                loop {
                    tokio::select! {
                        _ = tokio::time::sleep_until(deadline) => break,
                        ev = ev_rx.recv() => match ev {
                            Some(e) => take_event(e, &mut link_tx, &mut inbox),
                            None => break,
                        },
                    }
                }
            } else if now.duration_since(due) > Duration::from_millis(500) {
                // Far behind (e.g. the machine stalled): do not try to catch up in a burst.
                wall_origin = now;
                sim_origin = sim_clock;
            }
        } else {
            tokio::task::yield_now().await;
        }
        while let Ok(e) = ev_rx.try_recv() {
            take_event(e, &mut link_tx, &mut inbox);
        }
        // Messages first, so commands act on this tick.
        let our_sysid = world.ap.params().get(P::SYSID_THISMAV) as u8;
        for (link, frame) in inbox.drain(..) {
            let msg = frame.decode();
            if gcs.route(link, &frame, msg.as_ref(), our_sysid, &mut out) {
                if let Some(m) = msg {
                    gcs.handle(
                        world.time_s,
                        link,
                        frame.header,
                        &m,
                        &mut world.ap,
                        &mut out,
                        &mut effects,
                    );
                }
            }
        }
        world.step();
        sim_clock += world.period_s;
        gcs.tick(world.time_s, &mut world.ap, &mut out);
        dispatch(&mut out, &link_tx);
        if world.ap.take_params_dirty() {
            persister.write(
                params_path.clone(),
                file::render(world.ap.params().values()).into_bytes(),
            );
        }
        for e in effects.drain(..) {
            match e {
                Effect::Reboot => {
                    persister.write(
                        params_path.clone(),
                        file::render(world.ap.params().values()).into_bytes(),
                    );
                    persister.flush();
                    tracing::info!("rebooting the autopilot from {}", opts.state_dir.display());
                    let (params, _) = load_state(&opts.state_dir, None, false, sysid)?;
                    world = World::boot(params, opts.home)?;
                    gcs = GcsServer::new(unix_us + (sim_clock * 1e6) as u64);
                }
            }
        }
    }
}

fn take_event(
    e: LinkEvent,
    link_tx: &mut HashMap<LinkId, mpsc::Sender<Arc<Vec<u8>>>>,
    inbox: &mut Vec<(LinkId, Frame)>,
) {
    match e {
        LinkEvent::Up { link, tx, .. } => {
            link_tx.insert(link, tx);
        }
        LinkEvent::Down { link } => {
            link_tx.remove(&link);
        }
        LinkEvent::Frames { link, frames } => {
            // Bound the backlog: under a flood, the oldest frames go first.
            const MAX_BACKLOG: usize = 20_000;
            inbox.extend(frames.into_iter().map(|f| (link, f)));
            if inbox.len() > MAX_BACKLOG {
                let excess = inbox.len() - MAX_BACKLOG;
                inbox.drain(..excess);
            }
        }
    }
}

fn dispatch(out: &mut Vec<Outgoing>, link_tx: &HashMap<LinkId, mpsc::Sender<Arc<Vec<u8>>>>) {
    for o in out.drain(..) {
        let bytes = Arc::new(o.bytes);
        for (id, tx) in link_tx {
            let send = match o.dest {
                Dest::All => true,
                Dest::Link(l) => l == *id,
                Dest::AllExcept(l) => l != *id,
            };
            if send {
                // A full queue means a slow client: it loses this frame.
                let _ = tx.try_send(bytes.clone());
            }
        }
    }
}
