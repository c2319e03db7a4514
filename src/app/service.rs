//! Loading the persisted state (parameters, mission, signing key) and
//! pacing simulated time against the wall clock, for the runtime shared by
//! `sitl` and `run` (`app/runtime.rs`).

use crate::gcs::signing::SigningKey;
use crate::io::links::LinkEvent;
use crate::mission::{wpl, MissionItem};
use crate::params::{ParamStore, P};
use std::future::Future;
use std::path::Path;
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
    Params(#[from] crate::io::param_files::ParamError),
}

pub const PARAMS_FILE: &str = "params.parm";
/// The stored mission, in QGC WPL 110 (full 1e-7° precision).
pub const MISSION_FILE: &str = "mission.waypoints";
/// The stored fence list (MAV_MISSION_TYPE_FENCE), in the WPL layout.
pub const FENCE_FILE: &str = "fence.waypoints";
/// The stored rally points (MAV_MISSION_TYPE_RALLY), in the WPL layout.
pub const RALLY_FILE: &str = "rally.waypoints";
/// The MAVLink signing key and last timestamp.
pub const SIGNING_FILE: &str = "signing.key";

/// Load the signing key, if one is installed.
pub fn load_signing(dir: &Path) -> Result<Option<SigningKey>, StateError> {
    let path = dir.join(SIGNING_FILE);
    match crate::io::state_file::read_state_file(&path, crate::io::state_file::MAX_KEY_FILE_BYTES) {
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
    load_list(dir, MISSION_FILE, "mission", wpl::parse)
}

/// Load the stored fence list, if any (a damaged file is kept aside as
/// `fence.waypoints.bad`, as the mission's). The vehicle checks its shapes.
pub fn load_fence(dir: &Path) -> Option<Vec<MissionItem>> {
    load_list(dir, FENCE_FILE, "fence", wpl::parse_list)
}

/// Load the stored rally points, if any.
pub fn load_rally(dir: &Path) -> Option<Vec<MissionItem>> {
    load_list(dir, RALLY_FILE, "rally points", wpl::parse_list)
}

type ListParser = fn(&str) -> Result<Vec<MissionItem>, Vec<wpl::WplError>>;

fn load_list(dir: &Path, name: &str, what: &str, parse: ListParser) -> Option<Vec<MissionItem>> {
    let path = dir.join(name);
    let text = match crate::io::state_file::read_state_file(
        &path,
        crate::io::state_file::MAX_STATE_FILE_BYTES,
    ) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return None,
        Err(e) => {
            tracing::error!(
                "cannot read {}: {e}; starting without the {what}",
                path.display()
            );
            return None;
        }
    };
    match parse(&text) {
        Ok(items) => Some(items),
        Err(errors) => {
            for e in &errors {
                tracing::error!("{}: {e}", path.display());
            }
            let bad = dir.join(format!("{name}.bad"));
            match std::fs::rename(&path, &bad) {
                Ok(()) => tracing::error!(
                    "stored {what} is invalid: kept as {}; starting without the {what}",
                    bad.display()
                ),
                Err(e) => {
                    tracing::error!("stored {what} is invalid and cannot be moved aside: {e}")
                }
            }
            None
        }
    }
}

/// The persisted parameters as loaded at boot.
#[derive(Debug, Clone)]
pub struct LoadedParams {
    pub store: ParamStore,
    /// Where they came from, for the start-up line.
    pub source: String,
    /// Something the operator must hear about (a damaged file replaced by
    /// the last good copy, or by the defaults).
    pub warning: Option<String>,
    /// A stored parameter set existed but none could be read: the vehicle
    /// runs on defaults and refuses to arm.
    pub unreadable: bool,
}

/// The copy of the last parameter state file that loaded complete.
pub const PARAMS_GOOD_FILE: &str = "params.parm.good";

/// Read a parameter state file and check that it is complete.
fn read_state_params(path: &Path) -> Result<Option<String>, String> {
    match crate::io::state_file::read_state_file(path, crate::io::state_file::MAX_STATE_FILE_BYTES)
    {
        Ok(t) => {
            crate::params::file::check_state(&t).map_err(|e| e.to_string())?;
            // Lines in the right form but not ours (unknown names, values
            // out of range, repeats): a few are a file of another version;
            // so many that reading stopped, a file that cannot be trusted.
            let (_, errors) = crate::params::file::parse(&t, true);
            if let Some(e @ crate::params::file::ParmLineError::TooManyErrors { .. }) =
                errors.last()
            {
                return Err(e.to_string());
            }
            Ok(Some(t))
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(e.to_string()),
    }
}

/// Load the persisted parameters, or build fresh ones from the defaults
/// file. A damaged state file (empty, cut short, garbage) never silently
/// becomes the defaults: it is kept aside as `params.parm.bad`, the last
/// good copy (`params.parm.good`, refreshed at every boot that loads a
/// complete file) is loaded instead, and the operator is told; without a
/// good copy the vehicle runs on the defaults and refuses to arm.
pub fn load_state(
    dir: &Path,
    defaults: Option<&Path>,
    wipe: bool,
    default_sysid: u8,
) -> Result<LoadedParams, StateError> {
    let path = dir.join(PARAMS_FILE);
    let good = dir.join(PARAMS_GOOD_FILE);
    let mut warning = None;
    let mut unreadable = false;
    if !wipe {
        match read_state_params(&path) {
            Ok(Some(text)) => {
                let (store, warnings) = ParamStore::from_state_text(&text);
                for w in warnings {
                    tracing::warn!("{}: {w}", path.display());
                }
                if let Err(e) = crate::io::param_files::atomic_write(&good, text.as_bytes()) {
                    tracing::warn!("cannot keep a good copy as {}: {e}", good.display());
                }
                return Ok(LoadedParams {
                    store,
                    source: format!("{}", path.display()),
                    warning: None,
                    unreadable: false,
                });
            }
            Ok(None) => {}
            Err(why) => {
                let bad = dir.join(format!("{PARAMS_FILE}.bad"));
                let _ = std::fs::rename(&path, &bad);
                tracing::error!(
                    "{} cannot be trusted: {why}; kept as {}",
                    path.display(),
                    bad.display()
                );
                match read_state_params(&good) {
                    Ok(Some(text)) => {
                        let (store, _) = ParamStore::from_state_text(&text);
                        let msg =
                            format!("Stored parameters damaged ({why}): loaded the last good copy");
                        tracing::error!("{msg} ({})", good.display());
                        // Written back at once so that the next boot finds it.
                        crate::io::param_files::save_state(&store, &path)?;
                        return Ok(LoadedParams {
                            store,
                            source: format!("{} (last good copy)", good.display()),
                            warning: Some(msg),
                            unreadable: false,
                        });
                    }
                    other => {
                        let about = match other {
                            Err(e) => format!("the last good copy cannot be used either: {e}"),
                            _ => "no good copy".to_string(),
                        };
                        let msg = format!(
                            "Stored parameters unreadable ({why}; {about}): defaults in use"
                        );
                        tracing::error!("{msg}");
                        warning = Some(msg);
                        unreadable = true;
                    }
                }
            }
        }
    }
    let mut store = ParamStore::new();
    if default_sysid != 1 {
        let _ = store.set(P::SYSID_THISMAV, default_sysid as f64);
    }
    let mut source = "built-in defaults".to_string();
    if let Some(d) = defaults {
        // Bounded like the state files: a link to /dev/zero must not fill
        // the memory.
        let text =
            crate::io::state_file::read_state_file(d, crate::io::state_file::MAX_STATE_FILE_BYTES)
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
    if !unreadable {
        // A damaged file stays aside (as .bad) until the operator changes a
        // parameter; a fresh state dir is written now.
        crate::io::param_files::save_state(&store, &path)?;
    }
    Ok(LoadedParams {
        store,
        source,
        warning,
        unreadable,
    })
}

/// Paces simulated time against the wall clock (or not at all), serving
/// link events while it waits.
pub struct Pacer {
    speedup: Option<f64>,
    wall_origin: Instant,
    sim_origin: f64,
    /// Wakes the waiting thread when a link event arrives.
    waker: Option<(std::thread::ThreadId, Waker)>,
    /// A stop request ends a wait at once, whatever the pacing.
    stop: Option<super::shutdown::Shutdown>,
    /// Since when (wall, simulated) the speed reached is measured, and
    /// when the log last said the machine could not keep up.
    reach: (Instant, f64),
    warned_behind: Option<Instant>,
}

/// How often the log repeats that the machine cannot keep up.
const BEHIND_WARN_EVERY: Duration = Duration::from_secs(10);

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
            stop: None,
            reach: (Instant::now(), 0.0),
            warned_behind: None,
        }
    }

    /// End every wait as soon as `stop` is requested (a slow pacing would
    /// otherwise hold SIGTERM for up to a whole tick).
    pub fn stop_on(&mut self, stop: super::shutdown::Shutdown) {
        self.stop = Some(stop);
    }

    fn stop_requested(&self) -> bool {
        self.stop.as_ref().is_some_and(|s| s.requested())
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

    /// Tell the log (every [`BEHIND_WARN_EVERY`] at most) that the machine
    /// does not reach speed-up `x`, with the speed it does reach.
    fn say_behind(&mut self, x: f64, sim_s: f64, now: Instant) {
        if self
            .warned_behind
            .is_some_and(|t| now.duration_since(t) < BEHIND_WARN_EVERY)
        {
            return;
        }
        let wall = now.duration_since(self.reach.0).as_secs_f64();
        let reached = if wall > 0.0 {
            (sim_s - self.reach.1) / wall
        } else {
            0.0
        };
        tracing::warn!(
            "this machine cannot keep up with --speedup {x}: simulated time runs at about {reached:.0}× real time"
        );
        self.warned_behind = Some(now);
        self.reach = (now, sim_s);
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
                // Far behind (the machine stalled, or cannot run this
                // fast): do not catch up in a burst.
                self.wall_origin = now;
                self.sim_origin = sim_s;
                self.say_behind(x, sim_s, now);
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
        if let Some(stop) = &self.stop {
            stop.wake_this_thread();
        }
        // Polled outside the runtime's cooperative budget: this loop never
        // yields to the runtime, so a budget would run out.
        let mut recv = std::pin::pin!(tokio::task::unconstrained(std::future::poll_fn(|cx| {
            events.poll_recv(cx)
        })));
        let mut open = true;
        loop {
            let now = Instant::now();
            if now >= due || self.stop_requested() {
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
                // Parked rather than asleep: a stop request unparks it.
                std::thread::park_timeout(stop - now);
            }
        }
    }
}

/// How long before a tick the loop stops working through a backlog of
/// received frames, and stops answering while there is one.
const FINE_WAIT: Duration = Duration::from_micros(2000);
/// The pacer's last sleep before a tick.
const WAKE_LEAD: Duration = Duration::from_micros(500);

/// Frames handled between two ticks: beyond, the loop sleeps to its tick
/// and a flood's excess frames are dropped, so that a flood takes a bounded
/// share of the CPU and the loop stays on time (ample for a mission
/// transfer: 40,000 frames per second at the default rate).
pub const MAX_FRAMES_PER_TICK: u64 = 2048;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_stop_request_ends_the_wait_for_a_slow_tick_at_once() {
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .unwrap();
        let (_tx, mut rx) = mpsc::channel::<LinkEvent>(4);
        let stop = super::super::shutdown::Shutdown::default();
        // One tick of 0.2 s at 0.1×: due 2 s after the start.
        let mut pacer = Pacer::new(Some(0.1));
        pacer.stop_on(stop.clone());
        let requester = {
            let stop = stop.clone();
            std::thread::spawn(move || {
                std::thread::sleep(Duration::from_millis(50));
                stop.request();
            })
        };
        let t0 = Instant::now();
        // Without answering events too (a flood's budget spent): the loop
        // sleeps, and must still wake for the stop.
        let got = rt.block_on(pacer.wait(0.2, &mut rx, false, false));
        let took = t0.elapsed();
        requester.join().unwrap();
        assert!(got.is_none());
        assert!(took < Duration::from_millis(500), "{took:?}");
        assert!(stop.requested());
    }

    fn with_fence(dir: &Path) {
        let mut s = ParamStore::new();
        s.set(P::FENCE_ENABLE, 1.0).unwrap();
        crate::io::param_files::save_state(&s, &dir.join(PARAMS_FILE)).unwrap();
    }

    #[test]
    fn a_truncated_state_file_loads_the_last_good_copy_and_says_so() {
        let dir = tempfile::tempdir().unwrap();
        with_fence(dir.path());
        // A boot that reads the complete file keeps it as the good copy.
        let first = load_state(dir.path(), None, false, 1).unwrap();
        assert_eq!(first.store.get(P::FENCE_ENABLE), 1.0);
        assert!(first.warning.is_none() && !first.unreadable);
        assert!(dir.path().join(PARAMS_GOOD_FILE).exists());
        // Cut short at a line boundary before FENCE_ENABLE, and empty.
        let path = dir.path().join(PARAMS_FILE);
        let text = std::fs::read_to_string(&path).unwrap();
        let cut = text.find("FENCE_ENABLE").unwrap();
        for damaged in [&text[..cut], ""] {
            std::fs::write(&path, damaged).unwrap();
            let again = load_state(dir.path(), None, false, 1).unwrap();
            assert_eq!(again.store.get(P::FENCE_ENABLE), 1.0, "not the defaults");
            let w = again.warning.expect("the operator is told");
            assert!(w.contains("last good copy"), "{w}");
            assert!(!again.unreadable);
            assert!(dir.path().join(format!("{PARAMS_FILE}.bad")).exists());
            // The good copy was written back as the state file.
            let fixed = std::fs::read_to_string(&path).unwrap();
            assert!(crate::params::file::check_state(&fixed).is_ok());
        }
    }

    #[test]
    fn without_a_good_copy_the_defaults_run_and_arming_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join(PARAMS_FILE), "FENCE_ENABLE 1\nFENCE_RAD").unwrap();
        let loaded = load_state(dir.path(), None, false, 1).unwrap();
        assert!(loaded.unreadable);
        assert_eq!(loaded.store.get(P::FENCE_ENABLE), 0.0);
        assert!(loaded.warning.unwrap().contains("unreadable"));
    }

    #[test]
    fn a_fresh_state_dir_starts_from_the_defaults_quietly() {
        let dir = tempfile::tempdir().unwrap();
        let loaded = load_state(dir.path(), None, false, 3).unwrap();
        assert!(loaded.warning.is_none() && !loaded.unreadable);
        assert_eq!(loaded.store.get(P::SYSID_THISMAV), 3.0);
        let text = std::fs::read_to_string(dir.path().join(PARAMS_FILE)).unwrap();
        assert!(crate::params::file::check_state(&text).is_ok());
    }

    #[test]
    fn a_state_file_of_many_bad_lines_is_untrusted_and_read_quickly() {
        let dir = tempfile::tempdir().unwrap();
        with_fence(dir.path());
        load_state(dir.path(), None, false, 1).unwrap();
        // The right shape and a matching end marker, but 400,000 unknown
        // names (and one value that matters): it must not cost one log line
        // per line, nor be taken as the stored set.
        let n = 400_000;
        let mut text = String::with_capacity(n * 16);
        for k in 0..n {
            text.push_str(&format!("BAD_{k} 1\n"));
        }
        text.push_str("FENCE_ENABLE 0\n");
        text.push_str(&format!("# end of trikepilot parameters: {}\n", n + 1));
        assert!(crate::params::file::check_state(&text).is_ok());
        std::fs::write(dir.path().join(PARAMS_FILE), &text).unwrap();
        let t0 = Instant::now();
        let loaded = load_state(dir.path(), None, false, 1).unwrap();
        let took = t0.elapsed();
        assert!(took < Duration::from_secs(1), "{took:?}");
        assert_eq!(loaded.store.get(P::FENCE_ENABLE), 1.0, "the last good copy");
        let w = loaded.warning.expect("the operator is told");
        assert!(w.contains("too many errors"), "{w}");
    }

    #[test]
    fn a_defaults_file_of_bad_lines_is_refused_with_a_bounded_message() {
        let dir = tempfile::tempdir().unwrap();
        let defaults = dir.path().join("defaults.parm");
        std::fs::write(
            &defaults,
            "VEL_KP 1\nVEL_KP 2\n".to_string() + &"x\n".repeat(100_000),
        )
        .unwrap();
        let state = dir.path().join("state");
        std::fs::create_dir(&state).unwrap();
        let err = match load_state(&state, Some(&defaults), false, 1) {
            Err(StateError::Config(m)) => m,
            other => panic!("{:?}", other.map(|l| l.source)),
        };
        assert!(
            err.contains("line 2: VEL_KP given again (first on line 1)"),
            "{err}"
        );
        assert!(err.contains("too many errors"), "{err}");
        assert!(
            err.lines().count() <= crate::params::file::MAX_ERRORS + 1,
            "{err}"
        );
    }
}
