//! The running vehicle's service layer, shared by `sitl` and `run`: the
//! MAVLink links and GCS state machine around an autopilot, persistence of
//! its state, and pacing of the loop against the wall clock.

use crate::gcs::frame::Frame;
use crate::gcs::server::{Dest, Effect, GcsServer, LinkId, Outgoing};
use crate::gcs::signing::{Signing, SigningKey};
use crate::io::links::LinkEvent;
use crate::io::persist::Persister;
use crate::mission::{wpl, MissionItem};
use crate::params::{file, ParamStore, P};
use crate::vehicle::Autopilot;
use std::collections::HashMap;
use std::collections::HashSet;
use std::collections::VecDeque;
use std::future::Future;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::task::{Context, Poll, Wake, Waker};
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
/// The stored mission, in QGC WPL 110 (full 1e-7° precision).
pub const MISSION_FILE: &str = "mission.waypoints";
/// The MAVLink signing key and last timestamp.
pub const SIGNING_FILE: &str = "signing.key";
/// How often the signing timestamp is saved while running (s of vehicle time).
const SIGNING_SAVE_S: f64 = 30.0;

/// Load the signing key, if one is installed.
pub fn load_signing(dir: &Path) -> Result<Option<SigningKey>, StateError> {
    let path = dir.join(SIGNING_FILE);
    match std::fs::read_to_string(&path) {
        Ok(t) => SigningKey::parse(&t)
            .map(Some)
            .map_err(|e| StateError::Config(format!("{}: {e}", path.display()))),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(StateError::Config(format!(
            "cannot read {}: {e}",
            path.display()
        ))),
    }
}

/// Load the stored mission, if any. A file that does not parse is kept
/// aside as `mission.waypoints.bad` (never overwritten silently) and the
/// vehicle starts without a mission.
pub fn load_mission(dir: &Path) -> Option<Vec<MissionItem>> {
    let path = dir.join(MISSION_FILE);
    let text = match std::fs::read_to_string(&path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return None,
        Err(e) => {
            tracing::error!(
                "cannot read {}: {e}; starting without a mission",
                path.display()
            );
            return None;
        }
    };
    match wpl::parse(&text) {
        Ok(items) => Some(items),
        Err(errors) => {
            for e in &errors {
                tracing::error!("{}: {e}", path.display());
            }
            let bad = dir.join(format!("{MISSION_FILE}.bad"));
            match std::fs::rename(&path, &bad) {
                Ok(()) => tracing::error!(
                    "stored mission is invalid: kept as {}; starting without a mission",
                    bad.display()
                ),
                Err(e) => {
                    tracing::error!("stored mission is invalid and cannot be moved aside: {e}")
                }
            }
            None
        }
    }
}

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
    /// Wakes the waiting thread when a link event arrives.
    waker: Option<(std::thread::ThreadId, Waker)>,
}

/// A waker that unparks a thread, for waiting on the event channel and a
/// precise deadline at once.
struct ThreadWaker(std::thread::Thread);

impl Wake for ThreadWaker {
    fn wake(self: Arc<Self>) {
        self.0.unpark();
    }
    fn wake_by_ref(self: &Arc<Self>) {
        self.0.unpark();
    }
}

impl Pacer {
    pub fn new(speedup: Option<f64>) -> Self {
        Pacer {
            speedup,
            wall_origin: Instant::now(),
            sim_origin: 0.0,
            waker: None,
        }
    }

    /// When simulated time `sim_s` is due on the wall clock (`None`: unpaced).
    pub fn due(&self, sim_s: f64) -> Option<Instant> {
        let x = self.speedup?;
        Some(self.wall_origin + Duration::from_secs_f64(((sim_s - self.sim_origin) / x).max(0.0)))
    }

    /// Whether the tick at simulated time `sim_s` is due or about to be
    /// (within `FINE_WAIT`; always when unpaced).
    pub fn is_near(&self, sim_s: f64) -> bool {
        self.due(sim_s)
            .is_none_or(|d| Instant::now() + FINE_WAIT >= d)
    }

    /// The waker of the calling thread.
    fn thread_waker(&mut self) -> Waker {
        let me = std::thread::current();
        match &self.waker {
            Some((id, w)) if *id == me.id() => w.clone(),
            _ => {
                let id = me.id();
                let w = Waker::from(Arc::new(ThreadWaker(me)));
                self.waker = Some((id, w.clone()));
                w
            }
        }
    }

    /// Wait until the wall clock reaches simulated time `sim_s`, or until a
    /// link event arrives first (returned, so that the caller can answer
    /// messages at once instead of at the next tick: a mission upload is one
    /// round trip per item). `None` means the tick is due.
    ///
    /// Events are handed over only with `answer` (until the last `FINE_WAIT`
    /// before the tick) and `answer_late` (then too): under a flood the loop
    /// sleeps up to its tick instead of staying busy, so it wakes on time.
    ///
    /// The wait blocks the calling thread (the loop's own, outside the
    /// runtime's workers) until the deadline itself, precise to tens of µs,
    /// and is cut short by a link event: two wake-ups per tick when nothing
    /// arrives (`WAKE_LEAD`). (The runtime's timer fires on whole
    /// milliseconds, up to a couple late.)
    pub async fn wait(
        &mut self,
        sim_s: f64,
        events: &mut mpsc::Receiver<LinkEvent>,
        answer: bool,
        answer_late: bool,
    ) -> Option<LinkEvent> {
        let Some(x) = self.speedup else {
            tokio::task::yield_now().await;
            return None;
        };
        let due =
            self.wall_origin + Duration::from_secs_f64(((sim_s - self.sim_origin) / x).max(0.0));
        let now = Instant::now();
        if due <= now {
            if now.duration_since(due) > Duration::from_millis(500) {
                // Far behind (the machine stalled): do not catch up in a burst.
                self.wall_origin = now;
                self.sim_origin = sim_s;
            }
            return None;
        }
        let events_until = match (answer, answer_late) {
            (false, _) => now,
            (true, false) => due.checked_sub(FINE_WAIT).unwrap_or(now),
            (true, true) => due,
        };
        let waker = self.thread_waker();
        let mut cx = Context::from_waker(&waker);
        // Polled outside the runtime's cooperative budget: this loop never
        // yields to the runtime, so a budget would run out.
        let mut recv = std::pin::pin!(tokio::task::unconstrained(std::future::poll_fn(|cx| {
            events.poll_recv(cx)
        })));
        let mut open = true;
        loop {
            let now = Instant::now();
            if now >= due {
                return None;
            }
            // Two steps: to shortly before the tick, then to the tick: on a
            // virtual machine a thread that slept for the whole period woke
            // about 60 µs later (median) than one that slept 0.5 ms.
            let stop = if due - now > WAKE_LEAD {
                due - WAKE_LEAD
            } else {
                due
            };
            if open && now < events_until {
                match recv.as_mut().poll(&mut cx) {
                    Poll::Ready(Some(e)) => return Some(e),
                    Poll::Ready(None) => open = false,
                    // Woken by the next event, or at the end of the step.
                    Poll::Pending => std::thread::park_timeout(stop.min(events_until) - now),
                }
            } else {
                std::thread::sleep(stop - now);
            }
        }
    }
}

/// How long before a tick the loop stops working through a backlog of
/// received frames, and stops answering while there is one.
const FINE_WAIT: Duration = Duration::from_micros(2000);
/// The pacer's last sleep before a tick.
const WAKE_LEAD: Duration = Duration::from_micros(500);

/// The MAVLink side of a running vehicle: links, the GCS state machine,
/// routing and persistence. Shared by `sitl` and `run`.
pub struct Service {
    pub gcs: GcsServer,
    link_tx: HashMap<LinkId, mpsc::Sender<Arc<Vec<u8>>>>,
    inbox: VecDeque<(LinkId, Frame)>,
    out: Vec<Outgoing>,
    effects: Vec<Effect>,
    persister: Persister,
    state_dir: PathBuf,
    unix_epoch_us: u64,
    started: Instant,
    trusted: HashSet<LinkId>,
    tlog: Option<crate::io::tlog::TlogWriter>,
    /// Vehicle time of the latest tick or message (s), for tlog stamps.
    now_s: f64,
    next_signing_save_s: f64,
    /// Frames dropped by signing checks (logged in batches).
    signing_drops_logged: u64,
    /// Received frames dropped unhandled because the backlog was full.
    inbox_dropped: u64,
    inbox_dropped_logged: u64,
    next_drop_log_s: f64,
    frames_handled: u64,
}

/// Link events taken per drain, frames handled per tick and per answer
/// between ticks: bounds on the time a MAVLink flood can take from the loop.
const MAX_EVENTS_PER_DRAIN: usize = 16;
const TICK_BUDGET: usize = 256;
const RESPOND_BUDGET: usize = 64;
/// Frames handled between two ticks: beyond, the loop sleeps to its tick
/// and a flood's excess frames are dropped, so that a flood takes a bounded
/// share of the CPU and the loop stays on time (ample for a mission
/// transfer: 40,000 frames per second at the default rate).
pub const MAX_FRAMES_PER_TICK: u64 = 2048;

impl Service {
    pub fn new(state_dir: PathBuf) -> Self {
        let unix_epoch_us = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_micros() as u64)
            .unwrap_or(0);
        Service {
            gcs: GcsServer::new(unix_epoch_us),
            link_tx: HashMap::new(),
            inbox: VecDeque::new(),
            out: Vec::with_capacity(64),
            effects: Vec::new(),
            persister: Persister::spawn(),
            state_dir,
            unix_epoch_us,
            started: Instant::now(),
            trusted: HashSet::new(),
            tlog: None,
            now_s: 0.0,
            next_signing_save_s: SIGNING_SAVE_S,
            signing_drops_logged: 0,
            inbox_dropped: 0,
            inbox_dropped_logged: 0,
            next_drop_log_s: 0.0,
            frames_handled: 0,
        }
    }

    /// Record every frame sent and accepted to a `.tlog` file.
    pub fn set_tlog(&mut self, w: crate::io::tlog::TlogWriter) {
        self.tlog = Some(w);
    }

    fn tlog_stamp_us(&self) -> u64 {
        self.unix_epoch_us + (self.now_s.max(0.0) * 1e6) as u64
    }

    /// Install the persisted signing key (at start).
    pub fn set_signing(&mut self, key: Option<SigningKey>) {
        let now = self.gcs.signing_now(0.0);
        self.gcs.signing = Signing::restore(key, now);
    }

    /// A fresh GCS state machine after an autopilot reboot.
    pub fn reset_gcs(&mut self) {
        let elapsed = self.started.elapsed().as_micros() as u64;
        let signing = std::mem::take(&mut self.gcs.signing);
        self.gcs = GcsServer::new(self.unix_epoch_us + elapsed);
        self.gcs.signing = signing;
        self.next_signing_save_s = SIGNING_SAVE_S;
    }

    pub fn take_event(&mut self, e: LinkEvent) {
        match e {
            LinkEvent::Up {
                link, tx, trusted, ..
            } => {
                self.link_tx.insert(link, tx);
                if trusted {
                    self.trusted.insert(link);
                }
            }
            LinkEvent::Down { link } => {
                self.link_tx.remove(&link);
                self.trusted.remove(&link);
            }
            LinkEvent::Frames { link, frames } => {
                // Bound the backlog: under a flood, the oldest frames go first.
                const MAX_BACKLOG: usize = 20_000;
                self.inbox.extend(frames.into_iter().map(|f| (link, f)));
                if self.inbox.len() > MAX_BACKLOG {
                    let excess = self.inbox.len() - MAX_BACKLOG;
                    self.inbox.drain(..excess);
                    self.inbox_dropped += excess as u64;
                }
            }
        }
    }

    /// Take the link events already queued (at most `MAX_EVENTS_PER_DRAIN`,
    /// so that a flood cannot keep the loop here).
    pub fn drain_events(&mut self, events: &mut mpsc::Receiver<LinkEvent>) {
        for _ in 0..MAX_EVENTS_PER_DRAIN {
            match events.try_recv() {
                Ok(e) => self.take_event(e),
                Err(_) => break,
            }
        }
    }

    /// Frames handled since start (counted as they are taken from the backlog).
    pub fn frames_handled(&self) -> u64 {
        self.frames_handled
    }

    /// Frames received and not handled yet.
    pub fn backlog(&self) -> usize {
        self.inbox.len()
    }

    /// Route and handle the frames received since the last tick, oldest
    /// first, at most `TICK_BUDGET` of them (the rest wait for the time
    /// between ticks): a flood delays its own frames, not the loop.
    pub fn process_inbox(&mut self, now_s: f64, ap: &mut Autopilot) {
        self.process_frames(now_s, ap, TICK_BUDGET);
    }

    fn process_frames(&mut self, now_s: f64, ap: &mut Autopilot, budget: usize) {
        self.now_s = now_s;
        // The ground station answers in wall-clock time, whatever the speed-up.
        self.gcs
            .set_link_clock(self.started.elapsed().as_secs_f64());
        let our_sysid = ap.params().get(P::SYSID_THISMAV) as u8;
        for _ in 0..budget {
            let Some((link, frame)) = self.inbox.pop_front() else {
                break;
            };
            self.frames_handled += 1;
            let link = &link;
            let frame = &frame;
            if let Err(why) = self.gcs.signing.check(frame, self.trusted.contains(link)) {
                tracing::debug!(
                    "link {link}: dropped message {} from {}/{}: {why:?}",
                    frame.msgid,
                    frame.header.system_id,
                    frame.header.component_id
                );
                continue;
            }
            if let Some(t) = &self.tlog {
                t.log(self.tlog_stamp_us(), &frame.raw);
            }
            self.gcs.dispatch(
                now_s,
                *link,
                frame,
                our_sysid,
                ap,
                &mut self.out,
                &mut self.effects,
            );
        }
        if self.inbox_dropped > self.inbox_dropped_logged && now_s >= self.next_drop_log_s {
            self.next_drop_log_s = now_s + 10.0;
            tracing::warn!(
                "MAVLink flood: {} received frame(s) dropped unhandled so far",
                self.inbox_dropped
            );
            self.inbox_dropped_logged = self.inbox_dropped;
        }
    }

    /// Telemetry, status texts and persistence after a control step.
    pub fn after_step(&mut self, now_s: f64, ap: &mut Autopilot) {
        self.now_s = now_s;
        self.gcs
            .set_link_clock(self.started.elapsed().as_secs_f64());
        self.gcs.tick(now_s, ap, &mut self.out);
        self.dispatch();
        if ap.take_params_dirty() {
            self.persister.write(
                self.state_dir.join(PARAMS_FILE),
                file::render(ap.params().values()).into_bytes(),
            );
        }
        if ap.take_mission_dirty() {
            self.save_mission(ap);
        }
        let rejected = self.gcs.signing.rejected;
        if rejected >= self.signing_drops_logged + 100
            || (rejected > self.signing_drops_logged && self.signing_drops_logged == 0)
        {
            tracing::warn!(
                "signing: {rejected} unsigned, badly signed or replayed message(s) dropped so far"
            );
            self.signing_drops_logged = rejected;
        }
        if self.gcs.signing.take_dirty()
            || self.gcs.signing.take_seen_save_due()
            || (self.gcs.signing.enabled() && now_s >= self.next_signing_save_s)
        {
            self.next_signing_save_s = now_s + SIGNING_SAVE_S;
            self.save_signing();
        }
    }

    fn save_signing(&self) {
        let path = self.state_dir.join(SIGNING_FILE);
        match self.gcs.signing.key() {
            // A little ahead of the last timestamp used, so that after a crash
            // the restarted vehicle never reuses one.
            Some(k) => {
                let ahead = SigningKey {
                    timestamp: k.timestamp + (SIGNING_SAVE_S * 1e5) as u64,
                    ..*k
                };
                self.persister.write(path, ahead.render().into_bytes());
            }
            None => self.persister.remove(path),
        }
    }

    fn save_mission(&self, ap: &Autopilot) {
        let path = self.state_dir.join(MISSION_FILE);
        if ap.mission().len() <= 1 {
            // No mission: an empty file would not parse back, so remove it.
            self.persister.remove(path);
        } else {
            self.persister
                .write(path, wpl::render(ap.mission(), 0).into_bytes());
        }
    }

    /// Answer what arrived between ticks: handle it at the current time and
    /// send the replies now (telemetry still goes out with the tick).
    pub fn respond(&mut self, now_s: f64, ap: &mut Autopilot) {
        self.process_frames(now_s, ap, RESPOND_BUDGET);
        self.dispatch();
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
        self.save_mission(ap);
        if self.gcs.signing.enabled() {
            self.save_signing();
        }
        self.persister.flush();
    }

    /// Send what the GCS queued: one buffer per link holding all the frames
    /// for it, in order, so that each link task wakes once per tick (or per
    /// answer) instead of once per frame. When every frame goes to every
    /// link (telemetry), the links share one buffer.
    fn dispatch(&mut self) {
        if self.out.is_empty() {
            return;
        }
        if let Some(t) = &self.tlog {
            let stamp = self.tlog_stamp_us();
            for o in &self.out {
                t.log(stamp, &o.bytes);
            }
        }
        if self.out.iter().all(|o| o.dest == Dest::All) {
            if !self.link_tx.is_empty() {
                let buf = Arc::new(concat(self.out.iter()));
                for tx in self.link_tx.values() {
                    // A full queue means a slow client: it loses this tick's frames.
                    let _ = tx.try_send(buf.clone());
                }
            }
        } else {
            for (id, tx) in &self.link_tx {
                let buf = concat(self.out.iter().filter(|o| goes_to(o.dest, *id)));
                if !buf.is_empty() {
                    let _ = tx.try_send(Arc::new(buf));
                }
            }
        }
        self.out.clear();
    }
}

/// Whether a frame for `dest` goes out on `link`.
fn goes_to(dest: Dest, link: LinkId) -> bool {
    match dest {
        Dest::All => true,
        Dest::Link(l) => l == link,
        Dest::AllExcept(l) => l != link,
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

    fn up(svc: &mut Service, link: LinkId) -> mpsc::Receiver<Arc<Vec<u8>>> {
        let (tx, rx) = mpsc::channel(16);
        svc.take_event(LinkEvent::Up {
            link,
            tx,
            name: format!("test link {link}"),
            trusted: false,
        });
        rx
    }

    fn out(dest: Dest, bytes: &[u8]) -> Outgoing {
        Outgoing {
            dest,
            bytes: bytes.to_vec(),
        }
    }

    #[test]
    fn dispatch_sends_each_link_one_buffer_of_its_frames() {
        let dir = tempfile::tempdir().unwrap();
        let mut svc = Service::new(dir.path().to_path_buf());
        let mut a = up(&mut svc, 100);
        let mut b = up(&mut svc, 101);
        let mut c = up(&mut svc, 102);
        svc.out.push(out(Dest::All, b"all1."));
        svc.out.push(out(Dest::Link(101), b"to101."));
        svc.out.push(out(Dest::AllExcept(101), b"not101."));
        svc.out.push(out(Dest::All, b"all2."));
        svc.out.push(out(Dest::Link(102), b"to102."));
        svc.dispatch();
        assert!(svc.out.is_empty());
        assert_eq!(a.try_recv().unwrap().as_slice(), b"all1.not101.all2.");
        assert_eq!(b.try_recv().unwrap().as_slice(), b"all1.to101.all2.");
        assert_eq!(c.try_recv().unwrap().as_slice(), b"all1.not101.all2.to102.");
        // One buffer each, per dispatch.
        assert!(a.try_recv().is_err() && b.try_recv().is_err() && c.try_recv().is_err());

        // Telemetry (every frame to every link): one shared buffer.
        svc.out.push(out(Dest::All, b"hb."));
        svc.out.push(out(Dest::All, b"att."));
        svc.dispatch();
        let (x, y) = (a.try_recv().unwrap(), b.try_recv().unwrap());
        assert_eq!(x.as_slice(), b"hb.att.");
        assert!(Arc::ptr_eq(&x, &y));
        assert!(Arc::ptr_eq(&x, &c.try_recv().unwrap()));

        // Only frames for another link: nothing for this one.
        svc.out.push(out(Dest::Link(100), b"only100."));
        svc.dispatch();
        assert_eq!(a.try_recv().unwrap().as_slice(), b"only100.");
        assert!(b.try_recv().is_err() && c.try_recv().is_err());
        // Nothing queued: nothing sent.
        svc.dispatch();
        assert!(a.try_recv().is_err());
    }

    #[test]
    fn a_full_queue_drops_without_blocking() {
        let dir = tempfile::tempdir().unwrap();
        let mut svc = Service::new(dir.path().to_path_buf());
        let (tx, mut rx) = mpsc::channel(2);
        svc.take_event(LinkEvent::Up {
            link: 7,
            tx,
            name: "slow".into(),
            trusted: false,
        });
        for k in 0..5u8 {
            svc.out.push(out(Dest::All, &[k]));
            svc.dispatch();
        }
        assert_eq!(rx.try_recv().unwrap().as_slice(), [0]);
        assert_eq!(rx.try_recv().unwrap().as_slice(), [1]);
        assert!(rx.try_recv().is_err());
    }
}
