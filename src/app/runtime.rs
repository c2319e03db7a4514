//! The one runtime around a [`VehicleEndpoint`], shared by `run` (the
//! rover) and `sitl`: boot from the state directory, MAVLink links, the
//! state writer, the telemetry log and the loop log, reboots. The two
//! commands differ only in their backends — where board bytes come from
//! (a serial port, or the simulated board in memory) and what clocks the
//! loop (the board's telemetry and the wall clock, or the lockstep pacer).

use super::service::{load_fence, load_mission, load_rally, load_signing, load_state, StateError};
use super::sitl::Home;
use crate::endpoint::RuntimeRequest;
use crate::endpoint::{goes_to, StateFile, VehicleEndpoint};
use crate::gcs::server::{Dest, LinkId, Outgoing, Traffic};
use crate::io::links::LinkEvent;
use crate::io::looplog::{LoopLogger, LoopRecord};
use crate::io::persist::{Persister, Report, Ticket};
use crate::mission::MissionItem;
use crate::params::{ParamStore, P};
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::Instant;
use tokio::sync::mpsc;

/// Buffers a link may have waiting before frames forwarded for other
/// systems are dropped for it (a reader keeping up has one or two).
const FORWARD_QUEUE_MAX: usize = 16;

/// Link events taken per drain, so that a flood cannot keep the loop there
/// (each only moves frames into the endpoint's per-link queues, which are
/// bounded; taking many keeps an operator's frame from waiting in the
/// channel behind an attacker's).
const MAX_EVENTS_PER_DRAIN: usize = 256;

/// How a runtime boots.
#[derive(Debug, Clone)]
pub struct BootOptions {
    pub state_dir: PathBuf,
    /// Parameter defaults for a fresh state dir (`sitl --defaults`).
    pub defaults: Option<PathBuf>,
    /// Start from the defaults, forgetting stored parameters and mission.
    pub wipe: bool,
    /// The system id of a fresh state dir.
    pub default_sysid: u8,
    pub home: Home,
    /// A mission loaded at start, replacing the stored one.
    pub mission: Option<Vec<MissionItem>>,
    /// Record the MAVLink traffic here.
    pub tlog: Option<PathBuf>,
    /// Vehicle time starts again at 0 after a reboot (SITL, as a real
    /// autopilot's boot time does); on the rover it is the wall clock since
    /// the process started.
    pub clock_restarts_on_reboot: bool,
}

/// What a tick asks of the backend.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TickOutcome {
    Ran,
    /// The vehicle rebooted: a simulated board restarts too, and with
    /// `clock_restarts_on_reboot` vehicle time starts again at 0.
    Rebooted,
}

pub struct Runtime {
    pub endpoint: VehicleEndpoint,
    opts: BootOptions,
    link_tx: HashMap<LinkId, mpsc::Sender<Arc<Vec<u8>>>>,
    persister: Persister,
    /// Writer reports that found the loop's channel full.
    overflow: Arc<Mutex<Vec<Report>>>,
    tlog: Option<crate::io::tlog::TlogWriter>,
    loop_log: Option<LoopLogger>,
    unix_epoch_us: u64,
    started: Instant,
    /// Vehicle time of the latest tick or answer (s), for tlog stamps.
    now_s: f64,
    /// Where parameters came from, for the start-up line.
    pub params_source: String,
}

fn unix_now_us() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_micros() as u64)
        .unwrap_or(0)
}

/// The loop-rate log in `<state dir>/logs`, if `LOG_LOOP` asks for it: the
/// same on the rover and in SITL, since the paper's pipeline needs both.
pub fn start_loop_log(state_dir: &Path, p: &ParamStore) -> Option<LoopLogger> {
    if p.get(P::LOG_LOOP) == 0.0 {
        return None;
    }
    let max = (p.get(P::LOG_MAX_MB) * 1e6) as u64;
    match LoopLogger::start(&state_dir.join("logs"), max) {
        Ok(l) => Some(l),
        Err(e) => {
            tracing::warn!("loop log disabled: {e}");
            None
        }
    }
}

impl Runtime {
    /// Boot from the state directory. `events` is the channel the links
    /// feed; the state writer reports on it too.
    pub fn boot(opts: BootOptions, events: mpsc::Sender<LinkEvent>) -> Result<Runtime, StateError> {
        std::fs::create_dir_all(&opts.state_dir).map_err(|e| {
            StateError::Config(format!(
                "cannot create state dir {}: {e}",
                opts.state_dir.display()
            ))
        })?;
        let loaded = load_state(
            &opts.state_dir,
            opts.defaults.as_deref(),
            opts.wipe,
            opts.default_sysid,
        )?;
        let (params, source) = (loaded.store, loaded.source);
        if opts.wipe {
            for f in [StateFile::Mission, StateFile::Fence, StateFile::Rally] {
                let _ = std::fs::remove_file(opts.state_dir.join(f.file_name()));
            }
        }
        let signing = load_signing(&opts.state_dir)?;
        if signing.is_some() {
            tracing::info!(
                "MAVLink signing: on (key in {})",
                opts.state_dir
                    .join(StateFile::Signing.file_name())
                    .display()
            );
        }
        let tlog = match &opts.tlog {
            Some(path) => {
                let w = crate::io::tlog::TlogWriter::create(path).map_err(|e| {
                    StateError::Config(format!("cannot create {}: {e}", path.display()))
                })?;
                tracing::info!("telemetry log: {}", path.display());
                Some(w)
            }
            None => None,
        };
        let loop_log = start_loop_log(&opts.state_dir, &params);
        let unix_epoch_us = unix_now_us();
        let mut endpoint = VehicleEndpoint::new(
            params,
            opts.home.point,
            opts.home.heading_deg.to_radians(),
            unix_epoch_us,
        );
        endpoint.set_signing(signing);
        endpoint.boot_problem(loaded.warning, loaded.unreadable);
        endpoint.record_traffic(tlog.is_some());
        match &opts.mission {
            Some(items) => {
                tracing::info!(
                    "mission: {} items given at start",
                    items.len().saturating_sub(1)
                );
                endpoint.set_mission(items.clone());
            }
            None => {
                if let Some(items) = load_mission(&opts.state_dir) {
                    tracing::info!(
                        "mission: {} items from the state dir",
                        items.len().saturating_sub(1)
                    );
                    endpoint.load_mission(items);
                }
            }
        }
        let (fence, rally) = (load_fence(&opts.state_dir), load_rally(&opts.state_dir));
        if let Some(f) = &fence {
            tracing::info!("fence: {} items from the state dir", f.len());
        }
        if let Some(r) = &rally {
            tracing::info!("rally points: {} from the state dir", r.len());
        }
        endpoint.load_fence_and_rally(fence, rally);
        let overflow: Arc<Mutex<Vec<Report>>> = Arc::default();
        let spill = overflow.clone();
        let persister = Persister::spawn_reporting(Box::new(move |report| {
            // On the loop's channel, so that it wakes for it; never blocking
            // the writer (the loop may itself wait for the writer): if the
            // channel is full, the report waits aside for the next tick.
            if let Err(mpsc::error::TrySendError::Full(LinkEvent::Saved(r))) =
                events.try_send(LinkEvent::Saved(report))
            {
                if let Ok(mut v) = spill.lock() {
                    v.push(r);
                }
            }
        }));
        Ok(Runtime {
            endpoint,
            opts,
            link_tx: HashMap::new(),
            persister,
            overflow,
            tlog,
            loop_log,
            unix_epoch_us,
            started: Instant::now(),
            now_s: 0.0,
            params_source: source,
        })
    }

    pub fn state_dir(&self) -> &Path {
        &self.opts.state_dir
    }

    /// Take one link event (or a state writer's report).
    pub fn take_event(&mut self, now_s: f64, e: LinkEvent) {
        match e {
            LinkEvent::Up {
                link,
                tx,
                trusted,
                budget_msgs_per_s,
                ..
            } => {
                self.link_tx.insert(link, tx);
                if let Some(b) = budget_msgs_per_s {
                    self.endpoint.set_link_budget(link, b);
                }
                self.endpoint.link_up(link, trusted);
            }
            LinkEvent::Down { link } => {
                self.link_tx.remove(&link);
                self.endpoint.link_down(link);
            }
            LinkEvent::Frames { link, frames } => {
                for f in frames {
                    self.endpoint.handle_link_frame(now_s, link, f);
                }
            }
            LinkEvent::Saved(r) => {
                self.endpoint
                    .persist_done(r.ticket.id, r.ticket.file, r.result);
            }
        }
    }

    /// Take the events already queued (a bounded number).
    pub fn drain_events(&mut self, now_s: f64, events: &mut mpsc::Receiver<LinkEvent>) {
        for _ in 0..MAX_EVENTS_PER_DRAIN {
            match events.try_recv() {
                Ok(e) => self.take_event(now_s, e),
                Err(_) => break,
            }
        }
    }

    fn wall_s(&self) -> f64 {
        self.started.elapsed().as_secs_f64()
    }

    /// Answer what arrived between ticks, at vehicle time `now_s`.
    pub fn respond(&mut self, now_s: f64) {
        self.now_s = now_s;
        let wall = self.wall_s();
        self.endpoint.set_link_clock(wall);
        self.endpoint.respond(now_s);
        self.flush_outputs();
    }

    /// One control tick at vehicle time `now_s`.
    pub fn tick(&mut self, now_s: f64) -> Result<TickOutcome, StateError> {
        self.now_s = now_s;
        let wall = self.wall_s();
        self.endpoint.set_link_clock(wall);
        self.endpoint.step(now_s);
        if let Some(l) = &self.loop_log {
            l.log(LoopRecord::from_autopilot(self.endpoint.autopilot()));
        }
        self.flush_outputs();
        let mut outcome = TickOutcome::Ran;
        while let Some(e) = self.endpoint.poll_request() {
            match e {
                RuntimeRequest::Reboot => {
                    self.save_now();
                    tracing::info!(
                        "rebooting the autopilot from {}",
                        self.opts.state_dir.display()
                    );
                    let loaded =
                        load_state(&self.opts.state_dir, None, false, self.opts.default_sysid)?;
                    let mission = load_mission(&self.opts.state_dir);
                    let boot_s = if self.opts.clock_restarts_on_reboot {
                        0.0
                    } else {
                        now_s
                    };
                    self.endpoint.reboot(
                        loaded.store,
                        mission,
                        self.opts.home.point,
                        self.opts.home.heading_deg.to_radians(),
                        unix_now_us(),
                        boot_s,
                    );
                    self.endpoint.load_fence_and_rally(
                        load_fence(&self.opts.state_dir),
                        load_rally(&self.opts.state_dir),
                    );
                    self.endpoint
                        .boot_problem(loaded.warning, loaded.unreadable);
                    outcome = TickOutcome::Rebooted;
                }
            }
        }
        Ok(outcome)
    }

    /// The telemetry log's time stamp for vehicle time `now_s` (µs since 1970).
    fn tlog_stamp_us(&self) -> u64 {
        self.unix_epoch_us + (self.now_s.max(0.0) * 1e6) as u64
    }

    /// Persist everything now and wait until it is on disk.
    pub fn save_now(&mut self) {
        self.endpoint.persist_all();
        self.flush_outputs();
        self.persister.flush();
    }

    /// Frames to the links (one buffer per link), state to the writer.
    pub fn flush_outputs(&mut self) {
        let spilled = self
            .overflow
            .lock()
            .map(|mut v| std::mem::take(&mut *v))
            .unwrap_or_default();
        for r in spilled {
            self.endpoint
                .persist_done(r.ticket.id, r.ticket.file, r.result);
        }
        if let Some(out) = self.endpoint.poll_link_transmit() {
            if let Some(t) = &self.tlog {
                let stamp = self.tlog_stamp_us();
                for o in &out {
                    t.log(stamp, &o.bytes);
                }
            }
            dispatch(&self.link_tx, &out);
        }
        if let Some(t) = &self.tlog {
            let stamp = self.tlog_stamp_us();
            for raw in self.endpoint.poll_traffic_in() {
                t.log(stamp, &raw);
            }
        }
        while let Some(req) = self.endpoint.poll_persist() {
            let path = self.opts.state_dir.join(req.file.file_name());
            let ticket = Ticket {
                id: req.id,
                file: req.file,
            };
            if let Some(r) = self.persister.queue(path, req.contents, Some(ticket)) {
                self.endpoint
                    .persist_done(r.ticket.id, r.ticket.file, r.result);
            }
        }
    }
}

/// Send each link one buffer holding all its frames, in order, so that
/// each link task wakes once per tick (or per answer) instead of once per
/// frame. When every frame goes to every link (telemetry), the links share
/// one buffer. A full queue means a slow client: it loses those frames.
fn dispatch(link_tx: &HashMap<LinkId, mpsc::Sender<Arc<Vec<u8>>>>, out: &[Outgoing]) {
    if out.is_empty() {
        return;
    }
    // A link that is behind gets no more forwarded frames (more than a few
    // buffers waiting) and then no more telemetry (three quarters full)
    // until it drains, so that replies always find room.
    let queued = |tx: &mpsc::Sender<Arc<Vec<u8>>>| tx.max_capacity() - tx.capacity();
    let keeps = |tx: &mpsc::Sender<Arc<Vec<u8>>>, class: Traffic| match class {
        Traffic::Reply => true,
        Traffic::Telemetry => tx.capacity() * 4 >= tx.max_capacity(),
        Traffic::Forwarded => queued(tx) <= FORWARD_QUEUE_MAX,
    };
    let crowded = |tx: &mpsc::Sender<Arc<Vec<u8>>>| queued(tx) > FORWARD_QUEUE_MAX;
    if out.iter().all(|o| o.dest == Dest::All) && !link_tx.values().any(crowded) {
        if !link_tx.is_empty() {
            let buf = Arc::new(concat(out.iter()));
            for tx in link_tx.values() {
                let _ = tx.try_send(buf.clone());
            }
        }
    } else {
        for (id, tx) in link_tx {
            let buf = concat(
                out.iter()
                    .filter(|o| goes_to(o.dest, *id) && keeps(tx, o.class)),
            );
            if !buf.is_empty() {
                let _ = tx.try_send(Arc::new(buf));
            }
        }
    }
}

/// The frames' bytes, back to back, in one allocation.
fn concat<'a>(frames: impl Iterator<Item = &'a Outgoing> + Clone) -> Vec<u8> {
    let len = frames.clone().map(|o| o.bytes.len()).sum();
    let mut buf = Vec::with_capacity(len);
    for o in frames {
        buf.extend_from_slice(&o.bytes);
    }
    buf
}

#[cfg(test)]
mod tests {
    use super::*;

    type Links = HashMap<LinkId, mpsc::Sender<Arc<Vec<u8>>>>;

    fn up(links: &mut Links, link: LinkId, depth: usize) -> mpsc::Receiver<Arc<Vec<u8>>> {
        let (tx, rx) = mpsc::channel(depth);
        links.insert(link, tx);
        rx
    }

    fn out(dest: Dest, bytes: &[u8]) -> Outgoing {
        Outgoing {
            dest,
            bytes: bytes.to_vec(),
            class: Traffic::Reply,
        }
    }

    #[test]
    fn a_filling_queue_loses_telemetry_before_replies() {
        let mut links = Links::new();
        let mut rx = up(&mut links, 3, 8);
        let mut fast = up(&mut links, 4, 64);
        let tm = |b: &[u8]| Outgoing {
            class: Traffic::Telemetry,
            ..out(Dest::All, b)
        };
        // Seven buffers waiting on link 3: fewer than a quarter free.
        for _ in 0..7 {
            dispatch(&links, &[tm(b"hb.")]);
        }
        dispatch(
            &links,
            &[tm(b"pos."), out(Dest::Link(3), b"ack."), tm(b"att.")],
        );
        let got: Vec<Vec<u8>> =
            std::iter::from_fn(|| rx.try_recv().ok().map(|b| b.to_vec())).collect();
        assert_eq!(got.len(), 8);
        assert_eq!(
            got[7],
            b"ack.".to_vec(),
            "the reply got through, the telemetry did not"
        );
        // A link with room still gets everything.
        let all: Vec<Vec<u8>> =
            std::iter::from_fn(|| fast.try_recv().ok().map(|b| b.to_vec())).collect();
        assert_eq!(all.last().map(|v| v.as_slice()), Some(&b"pos.att."[..]));
    }

    #[test]
    fn a_link_that_is_behind_loses_forwarded_frames_first() {
        let mut links = Links::new();
        let mut rx = up(&mut links, 5, 64);
        let fwd = |b: &[u8]| Outgoing {
            class: Traffic::Forwarded,
            ..out(Dest::AllExcept(9), b)
        };
        for _ in 0..(FORWARD_QUEUE_MAX + 4) {
            dispatch(&links, &[fwd(b"flood.")]);
        }
        dispatch(&links, &[fwd(b"more."), out(Dest::Link(5), b"ack.")]);
        let got: Vec<Vec<u8>> =
            std::iter::from_fn(|| rx.try_recv().ok().map(|b| b.to_vec())).collect();
        assert_eq!(
            got.len(),
            FORWARD_QUEUE_MAX + 2,
            "forwarding stopped once behind"
        );
        assert_eq!(got.last().unwrap(), &b"ack.".to_vec());
    }

    #[test]
    fn dispatch_sends_each_link_one_buffer_of_its_frames() {
        let mut links = Links::new();
        let mut a = up(&mut links, 100, 16);
        let mut b = up(&mut links, 101, 16);
        let mut c = up(&mut links, 102, 16);
        dispatch(
            &links,
            &[
                out(Dest::All, b"all1."),
                out(Dest::Link(101), b"to101."),
                out(Dest::AllExcept(101), b"not101."),
                out(Dest::All, b"all2."),
                out(Dest::Link(102), b"to102."),
            ],
        );
        assert_eq!(a.try_recv().unwrap().as_slice(), b"all1.not101.all2.");
        assert_eq!(b.try_recv().unwrap().as_slice(), b"all1.to101.all2.");
        assert_eq!(c.try_recv().unwrap().as_slice(), b"all1.not101.all2.to102.");
        // One buffer each, per dispatch.
        assert!(a.try_recv().is_err() && b.try_recv().is_err() && c.try_recv().is_err());

        // Telemetry (every frame to every link): one shared buffer.
        dispatch(&links, &[out(Dest::All, b"hb."), out(Dest::All, b"att.")]);
        let (x, y) = (a.try_recv().unwrap(), b.try_recv().unwrap());
        assert_eq!(x.as_slice(), b"hb.att.");
        assert!(Arc::ptr_eq(&x, &y));
        assert!(Arc::ptr_eq(&x, &c.try_recv().unwrap()));

        // Only frames for another link: nothing for this one.
        dispatch(&links, &[out(Dest::Link(100), b"only100.")]);
        assert_eq!(a.try_recv().unwrap().as_slice(), b"only100.");
        assert!(b.try_recv().is_err() && c.try_recv().is_err());
        // Nothing queued: nothing sent.
        dispatch(&links, &[]);
        assert!(a.try_recv().is_err());
    }

    #[test]
    fn a_full_queue_drops_without_blocking() {
        let mut links = Links::new();
        let mut rx = up(&mut links, 7, 2);
        for k in 0..5u8 {
            dispatch(&links, &[out(Dest::All, &[k])]);
        }
        assert_eq!(rx.try_recv().unwrap().as_slice(), [0]);
        assert_eq!(rx.try_recv().unwrap().as_slice(), [1]);
        assert!(rx.try_recv().is_err());
    }
}
