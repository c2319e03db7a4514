//! The running vehicle's service layer, shared by `sitl` and `run`: the
//! MAVLink links and GCS state machine around an autopilot, persistence of
//! its state, and pacing of the loop against the wall clock.

use crate::gcs::frame::Frame;
use crate::gcs::server::{Dest, Effect, GcsServer, LinkId, Outgoing};
use crate::io::links::LinkEvent;
use crate::io::persist::Persister;
use crate::params::{file, ParamStore, P};
use crate::vehicle::Autopilot;
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};
use tokio::sync::mpsc;

/// Errors loading the persisted state.
#[derive(Debug, thiserror::Error)]
pub enum StateError {
    #[error("{0}")]
    Config(String),
    #[error("state: {0}")]
    Params(#[from] crate::params::ParamError),
}

pub const PARAMS_FILE: &str = "params.parm";

/// Load the persisted parameters, or build fresh ones from the defaults
/// file. Returns the store and a description of where it came from.
pub fn load_state(
    dir: &Path,
    defaults: Option<&Path>,
    wipe: bool,
    default_sysid: u8,
) -> Result<(ParamStore, String), StateError> {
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
            .map_err(|e| StateError::Config(format!("cannot read {}: {e}", d.display())))?;
        let errors = store.apply_text(&text);
        if !errors.is_empty() {
            let list: Vec<String> = errors
                .iter()
                .map(|e| format!("{}: {e}", d.display()))
                .collect();
            return Err(StateError::Config(list.join("\n")));
        }
        source = format!("defaults {}", d.display());
    }
    store.save(&path)?;
    Ok((store, source))
}

/// Paces simulated time against the wall clock (or not at all), serving
/// link events while it waits.
pub struct Pacer {
    speedup: Option<f64>,
    wall_origin: Instant,
    sim_origin: f64,
}

impl Pacer {
    pub fn new(speedup: Option<f64>) -> Self {
        Pacer {
            speedup,
            wall_origin: Instant::now(),
            sim_origin: 0.0,
        }
    }

    /// Wait until the wall clock reaches simulated time `sim_s`.
    pub async fn wait(
        &mut self,
        sim_s: f64,
        events: &mut mpsc::Receiver<LinkEvent>,
        svc: &mut Service,
    ) {
        let Some(x) = self.speedup else {
            tokio::task::yield_now().await;
            return;
        };
        let due =
            self.wall_origin + Duration::from_secs_f64(((sim_s - self.sim_origin) / x).max(0.0));
        let now = Instant::now();
        if due > now {
            let deadline = tokio::time::Instant::from_std(due);
            loop {
                tokio::select! {
                    _ = tokio::time::sleep_until(deadline) => break,
                    ev = events.recv() => match ev {
                        Some(e) => svc.take_event(e),
                        None => break,
                    },
                }
            }
        } else if now.duration_since(due) > Duration::from_millis(500) {
            // Far behind (the machine stalled): do not catch up in a burst.
            self.wall_origin = now;
            self.sim_origin = sim_s;
        }
    }
}

/// The MAVLink side of a running vehicle: links, the GCS state machine,
/// routing and persistence. Shared by `sitl` and `run`.
pub struct Service {
    pub gcs: GcsServer,
    link_tx: HashMap<LinkId, mpsc::Sender<Arc<Vec<u8>>>>,
    inbox: Vec<(LinkId, Frame)>,
    out: Vec<Outgoing>,
    effects: Vec<Effect>,
    persister: Persister,
    state_dir: PathBuf,
    unix_epoch_us: u64,
    started: Instant,
}

impl Service {
    pub fn new(state_dir: PathBuf) -> Self {
        let unix_epoch_us = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_micros() as u64)
            .unwrap_or(0);
        Service {
            gcs: GcsServer::new(unix_epoch_us),
            link_tx: HashMap::new(),
            inbox: Vec::new(),
            out: Vec::with_capacity(64),
            effects: Vec::new(),
            persister: Persister::spawn(),
            state_dir,
            unix_epoch_us,
            started: Instant::now(),
        }
    }

    /// A fresh GCS state machine after an autopilot reboot.
    pub fn reset_gcs(&mut self) {
        let elapsed = self.started.elapsed().as_micros() as u64;
        self.gcs = GcsServer::new(self.unix_epoch_us + elapsed);
    }

    pub fn take_event(&mut self, e: LinkEvent) {
        match e {
            LinkEvent::Up { link, tx, .. } => {
                self.link_tx.insert(link, tx);
            }
            LinkEvent::Down { link } => {
                self.link_tx.remove(&link);
            }
            LinkEvent::Frames { link, frames } => {
                // Bound the backlog: under a flood, the oldest frames go first.
                const MAX_BACKLOG: usize = 20_000;
                self.inbox.extend(frames.into_iter().map(|f| (link, f)));
                if self.inbox.len() > MAX_BACKLOG {
                    let excess = self.inbox.len() - MAX_BACKLOG;
                    self.inbox.drain(..excess);
                }
            }
        }
    }

    pub fn drain_events(&mut self, events: &mut mpsc::Receiver<LinkEvent>) {
        while let Ok(e) = events.try_recv() {
            self.take_event(e);
        }
    }

    /// Route and handle every frame received since the last tick.
    pub fn process_inbox(&mut self, now_s: f64, ap: &mut Autopilot) {
        let our_sysid = ap.params().get(P::SYSID_THISMAV) as u8;
        let inbox = std::mem::take(&mut self.inbox);
        for (link, frame) in &inbox {
            let msg = frame.decode();
            if self
                .gcs
                .route(*link, frame, msg.as_ref(), our_sysid, &mut self.out)
            {
                if let Some(m) = msg {
                    self.gcs.handle(
                        now_s,
                        *link,
                        frame.header,
                        &m,
                        ap,
                        &mut self.out,
                        &mut self.effects,
                    );
                }
            }
        }
        self.inbox = inbox;
        self.inbox.clear();
    }

    /// Telemetry, status texts and persistence after a control step.
    pub fn after_step(&mut self, now_s: f64, ap: &mut Autopilot) {
        self.gcs.tick(now_s, ap, &mut self.out);
        self.dispatch();
        if ap.take_params_dirty() {
            self.persister.write(
                self.state_dir.join(PARAMS_FILE),
                file::render(ap.params().values()).into_bytes(),
            );
        }
    }

    pub fn take_effects(&mut self) -> Vec<Effect> {
        std::mem::take(&mut self.effects)
    }

    /// Persist everything now and wait until it is on disk.
    pub fn save_now(&mut self, ap: &Autopilot) {
        self.persister.write(
            self.state_dir.join(PARAMS_FILE),
            file::render(ap.params().values()).into_bytes(),
        );
        self.persister.flush();
    }

    fn dispatch(&mut self) {
        for o in self.out.drain(..) {
            let bytes = Arc::new(o.bytes);
            for (id, tx) in &self.link_tx {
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
}
