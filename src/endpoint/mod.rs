//! The whole vehicle as one sans-IO endpoint: the autopilot, its MAVLink
//! side and the motor-board link, driven like quinn-proto's `Connection`.
//!
//! Inputs carry the time: [`VehicleEndpoint::handle_link_frame`],
//! [`VehicleEndpoint::handle_board_bytes`], [`VehicleEndpoint::step`],
//! [`VehicleEndpoint::persist_done`]. Outputs are polled: frames per link
//! ([`VehicleEndpoint::poll_link_transmit`]), board bytes
//! ([`VehicleEndpoint::poll_board_transmit`]), state to persist
//! ([`VehicleEndpoint::poll_persist`]), requests to the runtime
//! ([`VehicleEndpoint::poll_request`]) and the next time it wants a tick
//! ([`VehicleEndpoint::poll_timeout`]). No clock, socket, thread or file
//! inside: the rover's runtime and SITL drive exactly this type, and tests
//! drive it on virtual time.
//!
//! A confirmation is a promise: a PARAM_VALUE echo or a MISSION_ACK that
//! answers a change of the stored state is held back until the runtime
//! reports that the change is on disk ([`VehicleEndpoint::persist_done`]).

use crate::board::{BoardLink, LinkConfig};
use crate::gcs::frame::Frame;
use crate::gcs::server::{Dest, Effect, GcsServer, LinkId, Outgoing};

/// What the vehicle asks of the runtime that drives it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RuntimeRequest {
    /// Save, then restart the autopilot from its persisted state.
    Reboot,
}
use crate::gcs::signing::{Signing, SigningKey};
use crate::gnss::{GnssDriver, GpsType};
use crate::interfaces::SensorSample;
use crate::mission::{wpl, MissionItem};
use crate::navigation::geo::GeoPoint;
use crate::params::{file, ParamStore, P};
use crate::vehicle::{Announcement, Applied, Autopilot, BoardStatus, Refusal, VehicleCommand};
use mavlink::MavHeader;
use std::collections::{HashMap, HashSet, VecDeque};

/// How often the signing timestamp is saved while running (s of vehicle time).
const SIGNING_SAVE_S: f64 = 30.0;
/// Frames handled per tick and per answer between ticks: bounds on the time
/// a MAVLink flood can take from the loop.
const TICK_BUDGET: usize = 256;
const RESPOND_BUDGET: usize = 64;
/// Received frames kept waiting per link at most; under a flood that
/// link's oldest go first.
const MAX_BACKLOG_PER_LINK: usize = 4096;

/// Received frames waiting to be handled, one queue per link, taken in
/// turn: a link that floods delays its own frames, not another link's (an
/// operator's PARAM_REQUEST_READ is answered while an attacker floods).
#[derive(Debug, Default)]
struct Inbox {
    queues: HashMap<LinkId, VecDeque<Frame>>,
    /// Links with frames waiting, in the order they are served.
    turn: VecDeque<LinkId>,
    len: usize,
}

impl Inbox {
    /// Queue a frame; true if the link's oldest frame had to go.
    fn push(&mut self, link: LinkId, frame: Frame) -> bool {
        let q = self.queues.entry(link).or_default();
        if q.is_empty() {
            self.turn.push_back(link);
        }
        q.push_back(frame);
        self.len += 1;
        if q.len() > MAX_BACKLOG_PER_LINK {
            q.pop_front();
            self.len -= 1;
            return true;
        }
        false
    }

    /// The next frame, from the next link in turn.
    fn pop(&mut self) -> Option<(LinkId, Frame)> {
        while let Some(link) = self.turn.pop_front() {
            let Some(q) = self.queues.get_mut(&link) else {
                continue;
            };
            let Some(frame) = q.pop_front() else {
                continue;
            };
            self.len -= 1;
            if q.is_empty() {
                self.queues.remove(&link);
            } else {
                self.turn.push_back(link);
            }
            return Some((link, frame));
        }
        None
    }

    fn len(&self) -> usize {
        self.len
    }

    fn clear(&mut self) {
        *self = Inbox::default();
    }
}

/// A state file the vehicle keeps across restarts (the vehicle names it
/// in its announcements).
pub use crate::vehicle::StateFile;

/// New contents of a state file, to be written crash-safely (write, fsync,
/// rename) and reported back with [`VehicleEndpoint::persist_done`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PersistRequest {
    /// Increasing; completing a request completes every earlier one of the
    /// same file (each holds the whole file).
    pub id: u64,
    pub file: StateFile,
    /// `None`: remove the file.
    pub contents: Option<Vec<u8>>,
}

/// Replies held until a state change is durable.
#[derive(Debug)]
struct Held {
    /// The writes (request id, file) that must be durable first: every
    /// file the message changed (MISSION_CLEAR_ALL of all lists changes
    /// three).
    waiting: Vec<(u64, StateFile)>,
    frames: Vec<Outgoing>,
    /// Who asked (a failed mission save is answered with an error to them).
    link: LinkId,
    header: MavHeader,
}

/// Time a newly opened GNSS port gets to find its receiver and a fix before
/// the vehicle reports it unhealthy (s); a cold receiver can take longer,
/// and is then reported.
pub const GNSS_GRACE_S: f64 = 3.0;

/// Link settings of the motor board for a control loop of period
/// `period_s`, the same on the rover and in SITL.
pub fn board_link_config(period_s: f64) -> LinkConfig {
    LinkConfig::for_loop_period(period_s)
}

pub struct VehicleEndpoint {
    ap: Autopilot,
    gcs: GcsServer,
    board: BoardLink,
    /// The GNSS receiver's driver (its port, if any, is the runtime's).
    gnss: GnssDriver,
    /// The GNSS port's fixed baud (`--gnss DEVICE:BAUD`); `None`: search.
    gnss_baud: Option<u32>,
    gnss_port_open: bool,
    /// When the GNSS port last opened (`None`: the runtime has none): a
    /// receiver gets [`GNSS_GRACE_S`] to be found and report a fix before
    /// it is called unhealthy.
    gnss_opened_s: Option<f64>,
    inbox: Inbox,
    trusted: HashSet<LinkId>,
    out: Vec<Outgoing>,
    requests: VecDeque<RuntimeRequest>,
    persist: VecDeque<PersistRequest>,
    held: Vec<Held>,
    next_persist_id: u64,
    /// Why a state file could not be saved, until a later save succeeds.
    save_errors: Vec<(StateFile, String)>,
    /// When failed saves are tried again (vehicle time).
    retry_save_at_s: Option<f64>,
    /// No stored parameter set could be read at boot: arming is refused
    /// until the operator's next parameter change is saved.
    params_unreadable: bool,
    next_signing_save_s: f64,
    /// Record accepted incoming frames for the telemetry log.
    record_traffic: bool,
    traffic_in: Vec<Vec<u8>>,
    frames_handled: u64,
    inbox_dropped: u64,
    last_tick_s: Option<f64>,
}

impl VehicleEndpoint {
    /// A vehicle booted with `params` at `home`, its signing clock starting
    /// at `unix_epoch_us` (the wall clock when vehicle time was 0).
    pub fn new(params: ParamStore, home: GeoPoint, heading_rad: f64, unix_epoch_us: u64) -> Self {
        let period_s = params.get(P::LOOP_PERIOD);
        let ap = Autopilot::new(params, home, heading_rad);
        VehicleEndpoint {
            gnss: GnssDriver::new(ap.config().gnss),
            gnss_baud: None,
            gnss_port_open: false,
            gnss_opened_s: None,
            ap,
            gcs: GcsServer::new(unix_epoch_us),
            board: BoardLink::new(board_link_config(period_s)),
            inbox: Inbox::default(),
            trusted: HashSet::new(),
            out: Vec::with_capacity(64),
            requests: VecDeque::new(),
            persist: VecDeque::new(),
            held: Vec::new(),
            next_persist_id: 1,
            save_errors: Vec::new(),
            retry_save_at_s: None,
            params_unreadable: false,
            next_signing_save_s: SIGNING_SAVE_S,
            record_traffic: false,
            traffic_in: Vec::new(),
            frames_handled: 0,
            inbox_dropped: 0,
            last_tick_s: None,
        }
    }

    /// Restart the autopilot from freshly loaded state (MAV_CMD_PREFLIGHT_REBOOT):
    /// a new autopilot and MAVLink state, the signing key kept, a fresh
    /// handshake with the board (which applies a new loop period).
    pub fn reboot(
        &mut self,
        params: ParamStore,
        mission: Option<Vec<MissionItem>>,
        home: GeoPoint,
        heading_rad: f64,
        unix_now_us: u64,
        now_s: f64,
    ) {
        let period_s = params.get(P::LOOP_PERIOD);
        self.ap = Autopilot::new(params, home, heading_rad);
        if let Some(items) = mission {
            self.ap.load_mission(items);
        }
        let signing = std::mem::take(&mut self.gcs.signing);
        let links = self.gcs.links();
        let budgets = self.gcs.link_budget_config();
        self.gcs = GcsServer::new(unix_now_us.saturating_sub((now_s.max(0.0) * 1e6) as u64));
        self.gcs.signing = signing;
        for (l, b) in budgets {
            self.gcs.set_link_budget(l, b);
        }
        for l in links {
            self.gcs.link_up(l);
        }
        self.board = BoardLink::new(board_link_config(period_s));
        self.board.port_opened(now_s);
        let mut gnss_cfg = self.ap.config().gnss;
        gnss_cfg.baud = self.gnss_baud;
        self.gnss = GnssDriver::new(gnss_cfg);
        if self.gnss_port_open {
            self.gnss.on_port_opened(now_s);
        }
        self.next_signing_save_s = now_s + SIGNING_SAVE_S;
        self.inbox.clear();
        self.last_tick_s = None;
    }

    // ----- configuration at start --------------------------------------

    /// Install the persisted signing key; its timestamp continues from the
    /// later of the saved one and the vehicle's clock, so none is reused.
    pub fn set_signing(&mut self, key: Option<SigningKey>) {
        let now = self.gcs.signing_now(0.0);
        self.gcs.signing = Signing::restore(key, now);
    }

    /// What loading the stored state found: a warning for the operator
    /// (repeated as STATUSTEXT), and whether no stored parameter set could
    /// be read (then arming is refused until a parameter is saved).
    pub fn boot_problem(&mut self, warning: Option<String>, params_unreadable: bool) {
        if let Some(w) = warning {
            self.ap.announce(Announcement::StateLoadProblem(w));
        }
        self.params_unreadable = params_unreadable;
        self.ap.set_state_save_problem(self.save_problem());
    }

    /// Keep a copy of every accepted incoming frame for the telemetry log
    /// ([`VehicleEndpoint::poll_traffic_in`]).
    pub fn record_traffic(&mut self, on: bool) {
        self.record_traffic = on;
    }

    /// The ground station's clock (s, any origin) for protocol timers; see
    /// [`GcsServer::set_link_clock`].
    pub fn set_link_clock(&mut self, wall_s: f64) {
        self.gcs.set_link_clock(wall_s);
    }

    /// Load a mission at start (not saved again: it came from the store).
    pub fn load_mission(&mut self, items: Vec<MissionItem>) {
        self.ap.load_mission(items);
    }

    /// Load the stored fence and rally lists at start (not saved again).
    pub fn load_fence_and_rally(
        &mut self,
        fence: Option<Vec<MissionItem>>,
        rally: Option<Vec<MissionItem>>,
    ) {
        if let Some(items) = fence {
            self.ap.load_fence(items);
        }
        if let Some(items) = rally {
            self.ap.load_rally(items);
        }
    }

    /// Replace the mission at start (saved: it came from elsewhere).
    pub fn set_mission(&mut self, items: Vec<MissionItem>) {
        let _ = self.ap.set_mission(items);
    }

    // ----- inputs --------------------------------------------------------

    /// A link came up (`trusted`: exempt from message signing).
    pub fn link_up(&mut self, link: LinkId, trusted: bool) {
        self.gcs.link_up(link);
        if trusted {
            self.trusted.insert(link);
        } else {
            self.trusted.remove(&link);
        }
    }

    /// Limit the periodic telemetry of `link` to `msgs_per_s` messages per
    /// wall second (a slow radio, `--link SPEC,budget=N`); answers are
    /// never thinned.
    pub fn set_link_budget(&mut self, link: LinkId, msgs_per_s: f64) {
        self.gcs.set_link_budget(link, msgs_per_s);
    }

    /// The telemetry budget of `link`, if it is up.
    pub fn link_budget(&self, link: LinkId) -> Option<&crate::gcs::budget::LinkBudget> {
        self.gcs.link_budget(link)
    }

    pub fn link_down(&mut self, link: LinkId) {
        self.gcs.link_down(link);
        self.trusted.remove(&link);
    }

    /// A MAVLink frame from `link`. It is handled at the next
    /// [`VehicleEndpoint::step`] or [`VehicleEndpoint::respond`].
    pub fn handle_link_frame(&mut self, _now_s: f64, link: LinkId, frame: Frame) {
        if self.inbox.push(link, frame) {
            self.inbox_dropped += 1;
        }
    }

    /// Bytes from the motor board's serial line.
    pub fn handle_board_bytes(&mut self, now_s: f64, bytes: &[u8]) {
        self.board.on_bytes(now_s, bytes);
    }

    /// The GNSS port's fixed baud, if the rover's configuration gives one
    /// (else the driver searches, as ArduPilot's `GPS_TYPE` 1 does).
    pub fn set_gnss_baud(&mut self, baud: Option<u32>) {
        self.gnss_baud = baud;
        self.refresh_gnss_config();
    }

    /// The driver's settings from the parameters and the port's baud (the
    /// driver ignores an unchanged configuration).
    fn refresh_gnss_config(&mut self) {
        let mut cfg = self.ap.config().gnss;
        cfg.baud = self.gnss_baud;
        self.gnss.set_config(cfg);
    }

    /// Bytes read from the GNSS receiver's port at `now_s`.
    pub fn handle_gnss_bytes(&mut self, now_s: f64, bytes: &[u8]) {
        self.gnss.on_bytes(now_s, bytes);
    }

    pub fn gnss_port_opened(&mut self, now_s: f64) {
        self.gnss_port_open = true;
        self.gnss_opened_s = Some(now_s);
        self.gnss.on_port_opened(now_s);
    }

    pub fn gnss_port_closed(&mut self, now_s: f64, why: impl Into<String>) {
        self.gnss_port_open = false;
        self.gnss.on_port_closed(now_s, &why.into());
    }

    pub fn board_port_opened(&mut self, now_s: f64) {
        self.board.port_opened(now_s);
    }

    pub fn board_port_closed(&mut self, now_s: f64, why: impl Into<String>) {
        self.board.port_closed(now_s, why);
    }

    /// The runtime wrote (or failed to write) persist request `id` of `file`.
    pub fn persist_done(&mut self, id: u64, file: StateFile, result: Result<(), String>) {
        // Replies that waited for this write: on success, released once
        // every file they wait for is durable; on failure, answered now.
        let ok = result.is_ok();
        let mut done = Vec::new();
        for mut h in std::mem::take(&mut self.held) {
            let this = |(i, f): &(u64, StateFile)| *f == file && *i <= id;
            if !h.waiting.iter().any(this) {
                self.held.push(h);
            } else if !ok {
                done.push(h);
            } else {
                h.waiting.retain(|w| !this(w));
                if h.waiting.is_empty() {
                    done.push(h);
                } else {
                    self.held.push(h);
                }
            }
        }
        match result {
            Ok(()) => {
                let had_error = self.save_errors.iter().any(|(f, _)| *f == file);
                self.save_errors.retain(|(f, _)| *f != file);
                if file == StateFile::Params && !done.is_empty() {
                    // The operator's own change is stored: a parameter set again.
                    self.params_unreadable = false;
                }
                if had_error {
                    self.ap.announce(Announcement::StateSaved(file));
                }
                for h in done {
                    self.out.extend(h.frames);
                }
            }
            Err(why) => {
                let first = !self.save_errors.iter().any(|(f, _)| *f == file);
                self.save_errors.retain(|(f, _)| *f != file);
                self.save_errors.push((file, why.clone()));
                if first || done.iter().any(|h| !h.frames.is_empty()) {
                    // Said once per failure, not at every retry.
                    self.ap.announce(Announcement::StateNotSaved { file, why });
                }
                for h in done {
                    match file {
                        // The value is in use but will not survive a restart:
                        // the echo goes out with the error above.
                        StateFile::Params | StateFile::Signing => self.out.extend(h.frames),
                        StateFile::Mission | StateFile::Fence | StateFile::Rally => {
                            use crate::gcs::mav::MavMissionType as T;
                            let t = match file {
                                StateFile::Fence => T::MAV_MISSION_TYPE_FENCE,
                                StateFile::Rally => T::MAV_MISSION_TYPE_RALLY,
                                _ => T::MAV_MISSION_TYPE_MISSION,
                            };
                            self.gcs.mission_save_failed(
                                &self.ap,
                                h.link,
                                h.header,
                                t,
                                &mut self.out,
                            )
                        }
                    }
                }
            }
        }
        self.ap.set_state_save_problem(self.save_problem());
    }

    fn save_problem(&self) -> Option<String> {
        if self.params_unreadable {
            return Some("no stored parameter set could be read".into());
        }
        self.save_errors
            .first()
            .map(|(f, why)| format!("cannot save {}: {why}", f.file_name()))
    }

    /// Try the saves that failed again every few seconds, so that the
    /// state is stored as soon as the disk has room again.
    fn retry_failed_saves(&mut self, now_s: f64) {
        const RETRY_S: f64 = 5.0;
        if self.save_errors.is_empty() {
            self.retry_save_at_s = None;
            return;
        }
        match self.retry_save_at_s {
            None => self.retry_save_at_s = Some(now_s + RETRY_S),
            Some(t) if now_s >= t => {
                self.retry_save_at_s = Some(now_s + RETRY_S);
                let files: Vec<StateFile> = self.save_errors.iter().map(|(f, _)| *f).collect();
                for f in files {
                    let contents = match f {
                        StateFile::Params => Some(params_bytes(&self.ap)),
                        StateFile::Mission => mission_bytes(&self.ap),
                        StateFile::Signing => self.signing_bytes(),
                        StateFile::Fence => list_bytes(self.ap.fence_items()),
                        StateFile::Rally => list_bytes(self.ap.rally_items()),
                    };
                    self.request(f, contents);
                }
            }
            Some(_) => {}
        }
    }

    /// Handle what arrived between ticks, at most a small budget of frames,
    /// so that a mission upload (one round trip per item) need not wait for
    /// the next tick.
    pub fn respond(&mut self, now_s: f64) {
        self.process_frames(now_s, RESPOND_BUDGET);
    }

    /// One control tick at `now_s`: the frames received since the last
    /// tick, the GNSS receiver's fixes, then the board link's health and
    /// latest sample into the autopilot, its command back to the link,
    /// then telemetry.
    pub fn step(&mut self, now_s: f64) {
        self.process_frames(now_s, TICK_BUDGET);
        self.service_gnss(now_s);
        control_tick(&mut self.ap, &mut self.board, now_s);
        self.gcs.tick(now_s, &mut self.ap, &mut self.out);
        self.collect_persistence(None);
        self.save_signing_if_due(now_s);
        self.retry_failed_saves(now_s);
        self.last_tick_s = Some(now_s);
    }

    // ----- outputs ---------------------------------------------------------

    /// Frames to send, each addressed to a link (or all), in order.
    pub fn poll_link_transmit(&mut self) -> Option<Vec<Outgoing>> {
        if self.out.is_empty() {
            None
        } else {
            Some(std::mem::take(&mut self.out))
        }
    }

    /// Bytes for the motor board.
    pub fn poll_board_transmit(&mut self, now_s: f64) -> Option<Vec<u8>> {
        self.board.poll_transmit(now_s)
    }

    /// Bytes for the GNSS receiver (its configuration, RTCM corrections).
    pub fn poll_gnss_transmit(&mut self, now_s: f64) -> Option<Vec<u8>> {
        self.gnss.poll_transmit(now_s)
    }

    /// The baud the GNSS port should switch to (the driver's search).
    pub fn poll_gnss_baud(&mut self) -> Option<u32> {
        self.gnss.poll_baud()
    }

    /// State to write to disk (then report with [`VehicleEndpoint::persist_done`]).
    pub fn poll_persist(&mut self) -> Option<PersistRequest> {
        self.persist.pop_front()
    }

    /// Requests to the runtime (a reboot).
    pub fn poll_request(&mut self) -> Option<RuntimeRequest> {
        self.requests.pop_front()
    }

    /// Accepted incoming frames since the last call (when recording).
    pub fn poll_traffic_in(&mut self) -> Vec<Vec<u8>> {
        std::mem::take(&mut self.traffic_in)
    }

    /// When the next tick is due (vehicle time), one loop period after the
    /// last; `None` before the first.
    pub fn poll_timeout(&self) -> Option<f64> {
        self.last_tick_s.map(|t| t + self.period_s())
    }

    /// Stopping: disarm and tell the board duty 0, disarmed.
    pub fn stop_motors(&mut self) {
        let _ = self.ap.disarm(true);
        self.board.set_drive(0.0, 0.0, false);
    }

    /// Everything the vehicle holds, to be written now (at shutdown or a reboot).
    pub fn persist_all(&mut self) {
        self.request(StateFile::Params, Some(params_bytes(&self.ap)));
        self.request(StateFile::Mission, mission_bytes(&self.ap));
        self.request(StateFile::Fence, list_bytes(self.ap.fence_items()));
        self.request(StateFile::Rally, list_bytes(self.ap.rally_items()));
        if self.gcs.signing.enabled() {
            let bytes = self.signing_bytes();
            self.request(StateFile::Signing, bytes);
        }
    }

    // ----- state -------------------------------------------------------------

    pub fn autopilot(&self) -> &Autopilot {
        &self.ap
    }

    /// Where a simulated rover really is (SITL's own world), published with
    /// the telemetry so that figures can be taken against the truth; nothing
    /// in the vehicle decides on it.
    pub fn handle_ground_truth(&mut self, truth: crate::interfaces::GroundTruth) {
        self.ap.set_ground_truth(truth);
    }

    /// A typed command from outside the MAVLink layer (a test, a script),
    /// decided by the vehicle as one from a ground station would be.
    pub fn apply(&mut self, cmd: VehicleCommand) -> Result<Applied, Refusal> {
        self.ap.apply(cmd)
    }

    pub fn board_link(&self) -> &BoardLink {
        &self.board
    }

    pub fn gnss_driver(&self) -> &GnssDriver {
        &self.gnss
    }

    /// The receiver's settings follow the parameters; corrections and
    /// `GPS_INPUT` fixes from the ground station go to the driver, its
    /// fixes and health to the autopilot.
    fn service_gnss(&mut self, now_s: f64) {
        self.refresh_gnss_config();
        self.gnss.update(now_s);
        while let Some(fix) = self.gnss.poll_fix() {
            // The latency the driver stamped it with: where the filter's
            // own measurement of it starts.
            self.ap.set_gnss_stamp_delay_s(self.gnss.delay_s());
            self.ap.gnss_fix(&fix);
        }
        let by_mavlink = self.gnss.config().gps_type == GpsType::Mav;
        let has_port = self.gnss_opened_s.is_some();
        if (has_port || by_mavlink) && self.gnss.config().gps_type != GpsType::None {
            let healthy = self.gnss.health(now_s).is_healthy();
            // Just plugged in: no alarm before the receiver had time to
            // be found and to report (a closed port is reported at once).
            let settling =
                self.gnss_port_open && self.gnss_opened_s.is_some_and(|t| now_s - t < GNSS_GRACE_S);
            if healthy || !settling {
                self.ap.gnss_status(healthy, self.gnss.problem(now_s));
            }
        }
    }

    pub fn gcs(&self) -> &GcsServer {
        &self.gcs
    }

    pub fn period_s(&self) -> f64 {
        self.ap.params().get(P::LOOP_PERIOD)
    }

    /// Frames handled since start.
    pub fn frames_handled(&self) -> u64 {
        self.frames_handled
    }

    /// Frames received and not handled yet.
    pub fn backlog(&self) -> usize {
        self.inbox.len()
    }

    /// Frames dropped unhandled because the backlog was full.
    pub fn frames_dropped(&self) -> u64 {
        self.inbox_dropped
    }

    /// Replies waiting for a state change to be durable.
    pub fn replies_held(&self) -> usize {
        self.held.iter().map(|h| h.frames.len()).sum()
    }

    // ----- internals -----------------------------------------------------------

    /// The ground station's GNSS data to the receiver's driver (configured
    /// from the parameters as they are now); the rest to the runtime.
    fn take_effects(&mut self, effects: Vec<Effect>) {
        for e in effects {
            match e {
                Effect::GnssCorrection(bytes) => {
                    self.refresh_gnss_config();
                    self.gnss.queue_rtcm(&bytes);
                }
                Effect::GnssFix(fix) => {
                    self.refresh_gnss_config();
                    self.gnss.on_gps_input(fix);
                }
                Effect::Reboot => self.requests.push_back(RuntimeRequest::Reboot),
            }
        }
    }

    fn process_frames(&mut self, now_s: f64, budget: usize) {
        let our_sysid = self.ap.params().get(P::SYSID_THISMAV) as u8;
        for _ in 0..budget {
            let Some((link, frame)) = self.inbox.pop() else {
                break;
            };
            self.frames_handled += 1;
            if let Err(why) = self.gcs.signing.check(&frame, self.trusted.contains(&link)) {
                tracing::debug!(
                    "link {link}: dropped message {} from {}/{}: {why:?}",
                    frame.msgid,
                    frame.header.system_id,
                    frame.header.component_id
                );
                continue;
            }
            if self.record_traffic {
                self.traffic_in.push(frame.raw.clone());
            }
            let first_reply = self.out.len();
            let mut effects = Vec::new();
            self.gcs.dispatch(
                now_s,
                link,
                &frame,
                our_sysid,
                &mut self.ap,
                &mut self.out,
                &mut effects,
            );
            self.take_effects(effects);
            self.collect_persistence(Some((link, frame.header, first_reply)));
        }
    }

    /// Queue what changed for the disk. With `replies`, the frames sent in
    /// answer to that message (from the index given) wait until it is durable.
    fn collect_persistence(&mut self, replies: Option<(LinkId, MavHeader, usize)>) {
        let mut changed = Vec::new();
        if self.ap.take_params_dirty() {
            let bytes = params_bytes(&self.ap);
            changed.push(self.request(StateFile::Params, Some(bytes)));
        }
        if self.ap.take_mission_dirty() {
            let bytes = mission_bytes(&self.ap);
            changed.push(self.request(StateFile::Mission, bytes));
        }
        if self.ap.take_fence_dirty() {
            let bytes = list_bytes(self.ap.fence_items());
            changed.push(self.request(StateFile::Fence, bytes));
        }
        if self.ap.take_rally_dirty() {
            let bytes = list_bytes(self.ap.rally_items());
            changed.push(self.request(StateFile::Rally, bytes));
        }
        if let (Some((link, header, first)), false) = (replies, changed.is_empty()) {
            let frames: Vec<Outgoing> = self.out.drain(first.min(self.out.len())..).collect();
            if !frames.is_empty() {
                self.held.push(Held {
                    waiting: changed,
                    frames,
                    link,
                    header,
                });
            }
        }
    }

    fn request(&mut self, file: StateFile, contents: Option<Vec<u8>>) -> (u64, StateFile) {
        let id = self.next_persist_id;
        self.next_persist_id += 1;
        self.persist
            .push_back(PersistRequest { id, file, contents });
        (id, file)
    }

    fn signing_bytes(&self) -> Option<Vec<u8>> {
        // A little ahead of the last timestamp used, so that after a crash
        // the restarted vehicle never reuses one.
        self.gcs.signing.key().map(|k| {
            SigningKey {
                timestamp: k.timestamp + (SIGNING_SAVE_S * 1e5) as u64,
                ..*k
            }
            .render()
            .into_bytes()
        })
    }

    fn save_signing_if_due(&mut self, now_s: f64) {
        if self.gcs.signing.take_dirty()
            || self.gcs.signing.take_seen_save_due()
            || (self.gcs.signing.enabled() && now_s >= self.next_signing_save_s)
        {
            self.next_signing_save_s = now_s + SIGNING_SAVE_S;
            let bytes = self.signing_bytes();
            self.request(StateFile::Signing, bytes);
        }
    }
}

fn params_bytes(ap: &Autopilot) -> Vec<u8> {
    file::render_state(ap.params().values()).into_bytes()
}

/// The stored mission, or `None` (remove the file) when there is none: an
/// empty file would not parse back.
fn mission_bytes(ap: &Autopilot) -> Option<Vec<u8>> {
    (ap.mission().len() > 1).then(|| wpl::render(ap.mission(), 0).into_bytes())
}

/// A stored fence or rally list, or `None` (remove the file) when empty.
fn list_bytes(items: &[MissionItem]) -> Option<Vec<u8>> {
    (!items.is_empty()).then(|| wpl::render_list(items).into_bytes())
}

/// One control tick at `now_s`: the link's health goes to the autopilot,
/// the latest sample (if a fresh one arrived) runs the loops, and the
/// resulting command goes back to the link (which sends duty 0, disarmed,
/// unless the board is healthy).
pub fn control_tick(ap: &mut Autopilot, link: &mut BoardLink, now_s: f64) {
    link.update(now_s);
    let mut status = board_status(link, now_s);
    status.lost = link.take_loss();
    ap.board_status(status);
    let sample: Option<SensorSample> = link.take_sample();
    let act = ap.step(now_s, sample.as_ref());
    link.set_drive(act.duty, act.steer_cmd, ap.armed());
}

/// The autopilot's view of the board link at `now_s`.
pub fn board_status(link: &BoardLink, now_s: f64) -> BoardStatus {
    let stats = link.stats(now_s);
    let info = link.board_info();
    BoardStatus {
        healthy: link.healthy(),
        problem: link.problem(),
        identity: info.copied(),
        encoder_cpr: info.map(|i| i.encoder_cpr),
        can_reverse: info.map(|i| i.can_reverse()),
        errors_comm: stats.receive_errors(),
        drop_rate: stats.drop_rate,
        lost: None,
    }
}

/// Whether a frame for `dest` goes out on `link`.
pub fn goes_to(dest: Dest, link: LinkId) -> bool {
    match dest {
        Dest::All => true,
        Dest::Link(l) => l == link,
        Dest::AllExcept(l) => l != link,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gcs::frame::FrameParser;

    fn frame(seq: u8) -> Frame {
        let msg = crate::gcs::mav::MavMessage::HEARTBEAT(Default::default());
        let h = MavHeader {
            system_id: 255,
            component_id: 190,
            sequence: seq,
        };
        let mut out = Vec::new();
        FrameParser::new().push(&crate::gcs::frame::encode(h, &msg), &mut out);
        out.remove(0)
    }

    #[test]
    fn the_inbox_serves_links_in_turn_and_bounds_each() {
        let mut inbox = Inbox::default();
        for k in 0..10 {
            assert!(!inbox.push(7, frame(k)));
        }
        inbox.push(3, frame(100));
        // Link 3's one frame comes second, not eleventh.
        let order: Vec<(LinkId, u8)> = std::iter::from_fn(|| inbox.pop())
            .map(|(l, f)| (l, f.header.sequence))
            .take(3)
            .collect();
        assert_eq!(order, vec![(7, 0), (3, 100), (7, 1)]);
        let mut dropped = 0;
        for k in 0..(MAX_BACKLOG_PER_LINK + 5) {
            if inbox.push(9, frame(k as u8)) {
                dropped += 1;
            }
        }
        assert!(dropped >= 5);
        assert!(inbox.len() <= 8 + MAX_BACKLOG_PER_LINK);
    }
}
