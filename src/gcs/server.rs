#![allow(deprecated)]

//! The vehicle's MAVLink side as a sans-IO state machine: frames from links
//! go in with the time, the autopilot is driven through its operations, and
//! encoded frames come out addressed to links. It also routes: a message
//! for another system or component is forwarded, not acted on.

use super::budget::{LinkBudget, Thinning};
use super::command::{self, CmdArgs, Rejected};
use super::frame::Frame;
use super::gnss_inject::GnssInjection;
use super::guided;
use super::mav::*;
use super::mission::{self, MissionService, WireItem};
use super::params;
use super::streams::{data_stream_group, Streams};
use super::telemetry as tm;
use super::texts::EdgeTexts;
use super::undecoded::{unsupported_ack, RawCommand};
use crate::params::{P, TABLE};
use crate::vehicle::{
    Applied, Autopilot, FenceStatus, Mode, Severity, StatusReport, VehicleCommand,
};
use mavlink::MavHeader;
use std::collections::HashMap;

pub use super::link::{Dest, LinkId, Outgoing, Reply, Traffic};

/// What the MAVLink layer hands to the rest of the vehicle besides the
/// autopilot: the runtime (a reboot), the GNSS receiver's driver (the
/// ground station's corrections and fixes).
#[derive(Debug, Clone, PartialEq)]
pub enum Effect {
    /// Restart the autopilot from its persisted state.
    Reboot,
    /// A whole RTCM correction for the receiver.
    GnssCorrection(Vec<u8>),
    /// A fix from a companion computer (`GPS_INPUT`), for `GPS_TYPE` 14.
    GnssFix(crate::interfaces::GnssFix),
}

fn mark_telemetry(frames: &mut [Outgoing]) {
    for f in frames {
        f.class = Traffic::Telemetry;
    }
}

/// Our component id: the autopilot.
pub const COMPONENT_ID: u8 = 1;

pub struct GcsServer {
    seq: u8,
    /// The stream rates of every link that has not asked for its own.
    streams: Streams,
    /// Links that set their own rates (REQUEST_DATA_STREAM,
    /// SET_MESSAGE_INTERVAL): rates belong to the link that asked, as in
    /// ArduPilot, so no client can silence another's telemetry.
    link_streams: HashMap<LinkId, Streams>,
    /// Links up now (from the I/O edge), for per-link telemetry.
    links: std::collections::BTreeSet<LinkId>,
    /// Each link's telemetry budget per wall second (see `gcs::budget`).
    budgets: HashMap<LinkId, LinkBudget>,
    /// Budgets configured for links (a slow radio), by link, kept across
    /// the link going down and up again.
    budget_config: HashMap<LinkId, f64>,
    /// Scratch: the links a periodic message goes to this tick.
    admitted: Vec<LinkId>,
    last_state_generation: Option<u64>,
    next_heartbeat_s: f64,
    /// Where each (system, component) was last heard from.
    routes: HashMap<(u8, u8), LinkId>,
    unix_epoch_us: u64,
    statustext_id: u16,
    due: Vec<u32>,
    /// The mission protocol's transfers.
    mission: MissionService,
    /// MAVLink 2 signing: checks incoming frames (by the service) and signs ours.
    pub signing: super::signing::Signing,
    /// The ground station's clock (s), for protocol retries and timeouts;
    /// `None`: vehicle time. See [`GcsServer::set_link_clock`].
    link_clock_s: Option<f64>,
    /// The MAVLink layer's own status texts, sent with the vehicle's
    /// announcements at the next tick.
    texts: EdgeTexts,
    /// Corrections and fixes from the ground station, for the receiver.
    gnss: GnssInjection,
    /// The identity settings and the parameter generation they were read at.
    identity: (Option<u64>, Identity),
}

/// Who we are and whom we obey on MAVLink, from the SYSID_* parameters.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Identity {
    /// SYSID_THISMAV: our system id.
    pub system_id: u8,
    /// SYSID_MYGCS: the ground station that may control us…
    pub gcs_system_id: u8,
    /// …when SYSID_ENFORCE is on; otherwise anyone may.
    pub enforce_gcs: bool,
}

impl Identity {
    pub fn from_params(p: &crate::params::ParamStore) -> Self {
        Identity {
            system_id: p.get(P::SYSID_THISMAV) as u8,
            gcs_system_id: p.get(P::SYSID_MYGCS) as u8,
            enforce_gcs: p.get(P::SYSID_ENFORCE) != 0.0,
        }
    }

    /// With SYSID_ENFORCE, only SYSID_MYGCS may control the vehicle
    /// (ArduPilot's MAV_GCS_SYSID enforcement); anyone may still read it.
    pub fn may_control(&self, from: MavHeader) -> bool {
        !self.enforce_gcs || from.system_id == u32::from(self.gcs_system_id)
    }
}

impl GcsServer {
    pub fn new(unix_epoch_us: u64) -> Self {
        GcsServer {
            seq: 0,
            streams: Streams::new(),
            link_streams: HashMap::new(),
            links: Default::default(),
            budgets: HashMap::new(),
            budget_config: HashMap::new(),
            admitted: Vec::with_capacity(8),
            last_state_generation: None,
            next_heartbeat_s: 0.0,
            routes: HashMap::new(),
            unix_epoch_us,
            statustext_id: 0,
            due: Vec::with_capacity(16),
            mission: Default::default(),
            signing: Default::default(),
            link_clock_s: None,
            texts: EdgeTexts::default(),
            gnss: GnssInjection::default(),
            identity: (
                None,
                Identity::from_params(&crate::params::ParamStore::new()),
            ),
        }
    }

    /// Time as the ground station lives it (s, any origin), given by the
    /// I/O edge before each batch of frames and each tick. Protocol retries
    /// and timeouts (the mission upload's) run on it: a ground station
    /// answers in its own time, so in a SITL running 4,000 times faster than
    /// real time a 6 s timeout in vehicle time would be 1.5 ms of the
    /// ground station's, and every upload would fail. Without it (tests,
    /// lockstep) they run on vehicle time.
    pub fn set_link_clock(&mut self, now_s: f64) {
        if now_s.is_finite() {
            self.link_clock_s = Some(now_s);
        }
    }

    /// Give `link` a telemetry budget of `msgs_per_s` periodic messages
    /// per wall second (a slow radio); it applies from now on and whenever
    /// the link comes up again.
    pub fn set_link_budget(&mut self, link: LinkId, msgs_per_s: f64) {
        self.budget_config.insert(link, msgs_per_s);
        if self.links.contains(&link) {
            self.budgets.insert(link, LinkBudget::new(msgs_per_s));
        }
    }

    /// The budgets configured for links (to carry across a reboot).
    pub fn link_budget_config(&self) -> Vec<(LinkId, f64)> {
        let mut v: Vec<(LinkId, f64)> = self.budget_config.iter().map(|(l, b)| (*l, *b)).collect();
        v.sort_by_key(|(l, _)| *l);
        v
    }

    /// The budget of `link`, if it is up.
    pub fn link_budget(&self, link: LinkId) -> Option<&LinkBudget> {
        self.budgets.get(&link)
    }

    /// The links among `candidates` whose budget lets a periodic message
    /// out now (`admit` asks each), into `self.admitted`. Without a link
    /// clock (tests, headless runs) every candidate.
    fn admit(&mut self, candidates: &[LinkId], mut admit: impl FnMut(&mut LinkBudget) -> bool) {
        self.admitted.clear();
        for l in candidates {
            let ok = match (self.link_clock_s, self.budgets.get_mut(l)) {
                (Some(_), Some(b)) => admit(b),
                _ => true,
            };
            if ok {
                self.admitted.push(*l);
            }
        }
    }

    /// Close each link's budget window; announce once per link when its
    /// telemetry starts being thinned.
    fn roll_budgets(&mut self, ap: &Autopilot, out: &mut Vec<Outgoing>) {
        let Some(wall) = self.link_clock_s else {
            return;
        };
        let mut announce: Vec<(LinkId, Thinning)> = Vec::new();
        for (l, b) in self.budgets.iter_mut() {
            if let Some(t) = b.roll(wall) {
                announce.push((*l, t));
            }
        }
        announce.sort_by_key(|(l, _)| *l);
        for (l, t) in announce {
            let text = format!(
                "Telemetry thinned to {:.0}% ({:.0} msg/s asked, budget {:.0})",
                t.stream_keep * 100.0,
                t.demand_msgs_per_s,
                t.budget_msgs_per_s
            );
            tracing::warn!(
                link = l,
                "telemetry on link {l} thinned: each stream keeps {:.1} % and the heartbeat {:.1} % ({:.0} messages a wall second asked, budget {:.0})",
                t.stream_keep * 100.0,
                t.heartbeat_keep * 100.0,
                t.demand_msgs_per_s,
                t.budget_msgs_per_s
            );
            self.statustext_to(ap, Dest::Link(l), Severity::Warning, &text, out);
        }
    }

    /// A link came up: it streams the shared rates until it asks for its own.
    pub fn link_up(&mut self, link: LinkId) {
        self.links.insert(link);
        let budget = self
            .budget_config
            .get(&link)
            .map(|b| LinkBudget::new(*b))
            .unwrap_or_default();
        self.budgets.insert(link, budget);
    }

    /// The links up now.
    pub fn links(&self) -> Vec<LinkId> {
        self.links.iter().copied().collect()
    }

    pub fn link_down(&mut self, link: LinkId) {
        self.links.remove(&link);
        self.link_streams.remove(&link);
        self.budgets.remove(&link);
    }

    /// The stream rates of `link`, made its own from the shared ones.
    fn streams_of_mut(&mut self, link: LinkId) -> &mut Streams {
        let shared = &self.streams;
        self.link_streams
            .entry(link)
            .or_insert_with(|| shared.clone())
    }

    fn streams_of(&self, link: LinkId) -> &Streams {
        self.link_streams.get(&link).unwrap_or(&self.streams)
    }

    /// The clock protocol timers run on (see [`GcsServer::set_link_clock`]).
    pub(super) fn protocol_time(&self, vehicle_now_s: f64) -> f64 {
        self.link_clock_s.unwrap_or(vehicle_now_s)
    }

    /// The identity settings, taken again from the parameters when they
    /// changed (a SYSID_* set over MAVLink takes effect on the next frame).
    fn identity(&mut self, ap: &Autopilot) -> Identity {
        let generation = ap.params().generation();
        if self.identity.0 != Some(generation) {
            self.identity = (Some(generation), Identity::from_params(ap.params()));
        }
        self.identity.1
    }

    pub(super) fn header(&mut self, ap: &Autopilot) -> MavHeader {
        let h = MavHeader {
            system_id: u32::from(self.identity(ap).system_id),
            component_id: COMPONENT_ID,
            sequence: self.seq,
        };
        self.seq = self.seq.wrapping_add(1);
        h
    }

    pub(super) fn send(
        &mut self,
        ap: &Autopilot,
        dest: Dest,
        msg: &MavMessage,
        out: &mut Vec<Outgoing>,
    ) {
        let h = self.header(ap);
        out.push(Outgoing {
            dest,
            bytes: self.signing.encode(h, msg),
            class: Traffic::Reply,
        });
    }

    fn system_status(r: &StatusReport) -> MavState {
        if r.failsafe_active {
            MavState::MAV_STATE_CRITICAL
        } else if r.snapshot.armed {
            MavState::MAV_STATE_ACTIVE
        } else {
            MavState::MAV_STATE_STANDBY
        }
    }

    fn heartbeat(&mut self, ap: &Autopilot, dest: Dest, out: &mut Vec<Outgoing>) {
        let r = ap.status_report();
        let msg = tm::heartbeat(&r.snapshot, Self::system_status(&r));
        self.send(ap, dest, &msg, out);
    }

    /// The periodic heartbeat, to every link whose budget lets it out.
    fn periodic_heartbeat(&mut self, ap: &Autopilot, out: &mut Vec<Outgoing>) {
        let links: Vec<LinkId> = self.links.iter().copied().collect();
        self.admit(&links, |b| b.admit_heartbeat());
        let first = out.len();
        if self.admitted.len() == links.len() {
            self.heartbeat(ap, Dest::All, out);
        } else {
            let admitted = std::mem::take(&mut self.admitted);
            for l in &admitted {
                self.heartbeat(ap, Dest::Link(*l), out);
            }
            self.admitted = admitted;
        }
        mark_telemetry(&mut out[first..]);
    }

    fn current_mode(&mut self, ap: &Autopilot, dest: Dest, out: &mut Vec<Outgoing>) {
        let m = ap.mode();
        let msg = MavMessage::CURRENT_MODE(CURRENT_MODE_DATA {
            custom_mode: m.custom_mode(),
            intended_custom_mode: m.custom_mode(),
            standard_mode: standard_mode(m),
        });
        self.send(ap, dest, &msg, out);
    }

    /// Send a status text on every link (split into chunks above 50 characters).
    pub fn statustext(
        &mut self,
        ap: &Autopilot,
        severity: Severity,
        text: &str,
        out: &mut Vec<Outgoing>,
    ) {
        self.statustext_to(ap, Dest::All, severity, text, out);
    }

    /// A status text to `dest` (split into chunks above 50 characters).
    fn statustext_to(
        &mut self,
        ap: &Autopilot,
        dest: Dest,
        severity: Severity,
        text: &str,
        out: &mut Vec<Outgoing>,
    ) {
        let sev = match severity {
            Severity::Emergency => MavSeverity::MAV_SEVERITY_EMERGENCY,
            Severity::Alert => MavSeverity::MAV_SEVERITY_ALERT,
            Severity::Critical => MavSeverity::MAV_SEVERITY_CRITICAL,
            Severity::Error => MavSeverity::MAV_SEVERITY_ERROR,
            Severity::Warning => MavSeverity::MAV_SEVERITY_WARNING,
            Severity::Notice => MavSeverity::MAV_SEVERITY_NOTICE,
            Severity::Info => MavSeverity::MAV_SEVERITY_INFO,
            Severity::Debug => MavSeverity::MAV_SEVERITY_DEBUG,
        };
        let bytes = text.as_bytes();
        let chunks: Vec<&[u8]> = if bytes.is_empty() {
            vec![&[][..]]
        } else {
            bytes.chunks(50).collect()
        };
        let id = if chunks.len() > 1 {
            self.statustext_id = self.statustext_id.wrapping_add(1).max(1);
            self.statustext_id
        } else {
            0
        };
        for (i, c) in chunks.iter().enumerate() {
            let mut buf = [0u8; 50];
            buf[..c.len()].copy_from_slice(c);
            let msg = MavMessage::STATUSTEXT(STATUSTEXT_DATA {
                severity: sev,
                text: buf.into(),
                id,
                chunk_seq: i as u8,
            });
            self.send(ap, dest, &msg, out);
        }
    }

    /// With SYSID_ENFORCE = 1, only SYSID_MYGCS may control the vehicle
    /// (ArduPilot's MAV_GCS_SYSID enforcement); anyone may still read it.
    pub(super) fn control_allowed(&mut self, header: MavHeader, ap: &Autopilot) -> bool {
        self.identity(ap).may_control(header)
    }

    /// The signing clock at vehicle time `now_s` (10 µs units since 2015).
    pub fn signing_now(&self, now_s: f64) -> u64 {
        super::signing::timestamp_from_unix_us(self.unix_epoch_us + (now_s.max(0.0) * 1e6) as u64)
    }

    /// What the next tick sends as STATUSTEXT: the vehicle's announcements
    /// and this layer's own texts, in the order they were queued.
    pub fn drain_texts(&mut self, ap: &mut Autopilot) -> Vec<(Severity, String)> {
        self.texts.drain(ap)
    }

    /// Periodic work: heartbeats, streams, status texts. Call once per tick.
    pub fn tick(&mut self, now_s: f64, ap: &mut Autopilot, out: &mut Vec<Outgoing>) {
        let stamp = self.signing_now(now_s);
        self.signing.tick(stamp);
        for (severity, text) in self.drain_texts(ap) {
            tracing::info!(target: "statustext", ?severity, "{text}");
            self.statustext(ap, severity, &text, out);
        }
        self.roll_budgets(ap, out);
        let generation = ap.state_generation();
        if self.last_state_generation != Some(generation) {
            if self.last_state_generation.is_some() {
                self.current_mode(ap, Dest::All, out);
            }
            self.last_state_generation = Some(generation);
            self.heartbeat(ap, Dest::All, out);
            self.next_heartbeat_s = now_s + 1.0;
        } else if now_s + 1e-9 >= self.next_heartbeat_s {
            self.periodic_heartbeat(ap, out);
            self.next_heartbeat_s = (self.next_heartbeat_s + 1.0).max(now_s + 0.5);
        }
        let t = self.protocol_time(now_s);
        self.mission_do(ap, out, |ms, ap, tx, r| ms.tick(t, ap, tx, r));
        let first_stream = out.len();
        let mut due = std::mem::take(&mut self.due);
        due.clear();
        self.streams.due(now_s, &mut due);
        // The vehicle's state, read once for every stream due this tick.
        let report = if due.is_empty() && self.link_streams.is_empty() {
            None
        } else {
            Some(ap.status_report())
        };
        if let Some(report) = &report {
            self.send_streams(now_s, &mut due, ap, report, out);
        }
        mark_telemetry(&mut out[first_stream..]);
        self.due = due;
    }

    /// The streams due this tick, to the links that asked for them.
    fn send_streams(
        &mut self,
        now_s: f64,
        due: &mut Vec<u32>,
        ap: &Autopilot,
        report: &StatusReport,
        out: &mut Vec<Outgoing>,
    ) {
        // The links that stream the shared rates: one frame for all when
        // every link does and every budget lets it out.
        let shared: Vec<LinkId> = self
            .links
            .iter()
            .copied()
            .filter(|l| !self.link_streams.contains_key(l))
            .collect();
        let everyone_shared = self.link_streams.is_empty();
        for id in due.iter() {
            self.admit(&shared, |b| b.admit_stream(*id));
            if everyone_shared && self.admitted.len() == shared.len() {
                self.send_message_from(*id, 0, Dest::All, ap, report, out);
            } else {
                let admitted = std::mem::take(&mut self.admitted);
                for l in &admitted {
                    self.send_message_from(*id, 0, Dest::Link(*l), ap, report, out);
                }
                self.admitted = admitted;
            }
        }
        let own: Vec<LinkId> = self.link_streams.keys().copied().collect();
        for l in own {
            due.clear();
            if let Some(st) = self.link_streams.get_mut(&l) {
                st.due(now_s, due);
            }
            for id in due.iter() {
                self.admit(&[l], |b| b.admit_stream(*id));
                if !self.admitted.is_empty() {
                    self.send_message_from(*id, 0, Dest::Link(l), ap, report, out);
                }
            }
        }
    }

    /// Send one message by id (a stream or a REQUEST_MESSAGE). Returns
    /// false if we cannot produce it.
    fn send_message(
        &mut self,
        msgid: u32,
        index: u32,
        dest: Dest,
        ap: &Autopilot,
        out: &mut Vec<Outgoing>,
    ) -> bool {
        let r = ap.status_report();
        self.send_message_from(msgid, index, dest, ap, &r, out)
    }

    /// `send_message` with the vehicle's state already read (once per
    /// tick for all the streams due).
    fn send_message_from(
        &mut self,
        msgid: u32,
        index: u32,
        dest: Dest,
        ap: &Autopilot,
        r: &StatusReport,
        out: &mut Vec<Outgoing>,
    ) -> bool {
        let s = r.snapshot;
        let msgs: Vec<MavMessage> = match msgid {
            0 => vec![tm::heartbeat(&s, Self::system_status(r))],
            1 => vec![Self::sys_status(r)],
            2 => vec![tm::system_time(&s, self.unix_epoch_us)],
            24 => vec![tm::gps_raw_int(&s)],
            127 => match tm::gps_rtk(&s) {
                Some(m) => vec![m],
                None => return false,
            },
            30 => vec![tm::attitude(&s)],
            32 => vec![tm::local_position_ned(&s)],
            33 => vec![tm::global_position_int(&s)],
            36 => vec![tm::servo_output_raw(&s)],
            42 => vec![mission::current_msg(ap)],
            62 => vec![tm::nav_controller_output(&r.nav)],
            74 => vec![tm::vfr_hud(&s)],
            147 => vec![tm::battery_status(&s)],
            148 => vec![autopilot_version()],
            194 => tm::pid_tuning(&s).to_vec(),
            245 => vec![MavMessage::EXTENDED_SYS_STATE(EXTENDED_SYS_STATE_DATA {
                vtol_state: MavVtolState::MAV_VTOL_STATE_UNDEFINED,
                landed_state: MavLandedState::MAV_LANDED_STATE_ON_GROUND,
            })],
            242 => match tm::home_position(&s) {
                Some(m) => vec![m],
                None => return false,
            },
            435 => return self.available_modes(index, dest, ap, out),
            436 => {
                self.current_mode(ap, dest, out);
                return true;
            }
            9000 => vec![tm::wheel_distance(&s)],
            193 => vec![tm::ekf_status_report(&r.estimate)],
            162 => match Self::fence_status_msg(&r.fence) {
                Some(m) => vec![m],
                None => return false,
            },
            164 => match &s.truth {
                Some(t) => vec![tm::simstate(t)],
                None => return false,
            },
            108 => match &s.truth {
                Some(t) => vec![tm::sim_state(t)],
                None => return false,
            },
            _ => return false,
        };
        for m in &msgs {
            self.send(ap, dest, m, out);
        }
        true
    }

    fn available_modes(
        &mut self,
        index: u32,
        dest: Dest,
        ap: &Autopilot,
        out: &mut Vec<Outgoing>,
    ) -> bool {
        let n = Mode::ALL.len() as u32;
        if index > n {
            return false;
        }
        for (i, m) in Mode::ALL.iter().enumerate() {
            let i = i as u32 + 1;
            if index != 0 && index != i {
                continue;
            }
            let mut properties = MavModeProperty::empty();
            if m.is_autonomous() {
                properties |= MavModeProperty::MAV_MODE_PROPERTY_AUTO_MODE;
            }
            let msg = MavMessage::AVAILABLE_MODES(AVAILABLE_MODES_DATA {
                custom_mode: m.custom_mode(),
                properties,
                number_modes: n as u8,
                mode_index: i as u8,
                standard_mode: standard_mode(*m),
                mode_name: m.name().into(),
            });
            self.send(ap, dest, &msg, out);
        }
        true
    }

    /// FENCE_STATUS while the geofence is enforced (ArduPilot sends it
    /// only then).
    fn fence_status_msg(f: &FenceStatus) -> Option<MavMessage> {
        let (breached, count) = (f.breached, f.breaches);
        if !f.enforced {
            return None;
        }
        Some(MavMessage::FENCE_STATUS(FENCE_STATUS_DATA {
            breach_time: f
                .last_breach_s
                .map(|t| (t * 1000.0).clamp(0.0, f64::from(u32::MAX)) as u32)
                .unwrap_or(0),
            breach_count: count,
            breach_status: u8::from(breached),
            breach_type: if count > 0 {
                FenceBreach::FENCE_BREACH_BOUNDARY
            } else {
                FenceBreach::FENCE_BREACH_NONE
            },
            breach_mitigation: FenceMitigate::FENCE_MITIGATE_NONE,
        }))
    }

    fn sys_status(r: &StatusReport) -> MavMessage {
        use MavSysStatusSensor as S;
        let snap = &r.snapshot;
        let board = r.board_healthy;
        let (fence_on, fence_breached) = (r.fence.enforced, r.fence.breached);
        let mut present = S::MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
            | S::MAV_SYS_STATUS_AHRS
            | S::MAV_SYS_STATUS_SENSOR_YAW_POSITION
            | S::MAV_SYS_STATUS_SENSOR_BATTERY
            | S::MAV_SYS_STATUS_SENSOR_RC_RECEIVER
            | S::MAV_SYS_STATUS_PREARM_CHECK
            // The vehicle's state store (parameters, mission): unhealthy
            // while a save fails, as ArduPilot shows its storage/logging.
            | S::MAV_SYS_STATUS_LOGGING;
        if fence_on {
            present |= S::MAV_SYS_STATUS_GEOFENCE;
        }
        // Healthy unless breached, also without a fence: ArduPilot reports
        // it so, and MAVProxy announces "fence breach" for a vehicle that
        // does not.
        let mut health = S::MAV_SYS_STATUS_GEOFENCE;
        if fence_breached {
            health.remove(S::MAV_SYS_STATUS_GEOFENCE);
        }
        if board {
            health |= S::MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS;
            // The attitude and heading come from the odometry (and the
            // filter): healthy while the board reports and, with GNSS
            // fusion, while the estimate is usable and not glitching.
            if r.estimate.healthy() {
                health |= S::MAV_SYS_STATUS_AHRS | S::MAV_SYS_STATUS_SENSOR_YAW_POSITION;
            }
        }
        if snap.board.bus_voltage_v.is_some() && board {
            health |= S::MAV_SYS_STATUS_SENSOR_BATTERY;
        }
        if r.operator_input_fresh {
            health |= S::MAV_SYS_STATUS_SENSOR_RC_RECEIVER;
        }
        if r.state_saved {
            health |= S::MAV_SYS_STATUS_LOGGING;
        }
        if r.gnss_present {
            present |= S::MAV_SYS_STATUS_SENSOR_GPS;
            if r.gnss_healthy {
                health |= S::MAV_SYS_STATUS_SENSOR_GPS;
            }
        }
        if r.prearm_ok {
            health |= S::MAV_SYS_STATUS_PREARM_CHECK;
        }
        MavMessage::SYS_STATUS(SYS_STATUS_DATA {
            onboard_control_sensors_present: present,
            onboard_control_sensors_enabled: present,
            onboard_control_sensors_health: health,
            load: 0,
            voltage_battery: snap
                .board
                .bus_voltage_v
                .map(|v| (v * 1000.0).clamp(0.0, 65534.0) as u16)
                .unwrap_or(u16::MAX),
            current_battery: -1,
            battery_remaining: -1,
            errors_comm: snap.board.errors_comm,
            drop_rate_comm: snap.board.drop_rate_comm,
            ..Default::default()
        })
    }

    /// Route one received (and signature-checked) frame and act on it if
    /// it is for us: mission items from their raw payload, other messages
    /// decoded, and commands the dialect cannot decode answered as
    /// unsupported.
    #[allow(clippy::too_many_arguments)]
    pub fn dispatch(
        &mut self,
        now_s: f64,
        link: LinkId,
        frame: &Frame,
        our_sysid: u8,
        ap: &mut Autopilot,
        out: &mut Vec<Outgoing>,
        effects: &mut Vec<Effect>,
    ) {
        let msg = frame.decode();
        if !self.route(link, frame, msg.as_ref(), our_sysid, out) {
            return;
        }
        if let Some(w) = WireItem::parse(frame) {
            self.handle_mission_item(now_s, link, frame.header, &w, ap, out);
        } else if let Some(m) = msg {
            self.handle(now_s, link, frame.header, &m, ap, out, effects);
        } else {
            self.handle_undecoded(link, frame, ap, out);
        }
    }

    /// A frame addressed to us that the dialect could not decode: a
    /// command is answered as unsupported, anything else ignored.
    fn handle_undecoded(
        &mut self,
        link: LinkId,
        frame: &Frame,
        ap: &Autopilot,
        out: &mut Vec<Outgoing>,
    ) {
        let Some(cmd) = RawCommand::parse(frame) else {
            return;
        };
        if !self.control_allowed(frame.header, ap) {
            return;
        }
        tracing::debug!(
            "command {} from {}/{} is outside the dialect: unsupported",
            cmd.command,
            frame.header.system_id,
            frame.header.component_id
        );
        let ours = self.header(ap);
        out.push(Outgoing {
            dest: Dest::Link(link),
            bytes: unsupported_ack(&cmd, frame.header, ours, &mut self.signing),
            class: Traffic::Reply,
        });
    }

    /// Decide where a frame goes: returns true if we should act on it.
    /// Forwarding (router behaviour) is appended to `out`.
    pub fn route(
        &mut self,
        link: LinkId,
        frame: &Frame,
        msg: Option<&MavMessage>,
        our_sysid: u8,
        out: &mut Vec<Outgoing>,
    ) -> bool {
        let src = (frame.header.system_id as u8, frame.header.component_id);
        if src.0 != our_sysid {
            self.routes.insert(src, link);
        }
        let (ts, tc) = frame.target(msg);
        let ts = ts.unwrap_or(0);
        let tc = tc.unwrap_or(0);
        let for_us = (ts == 0 || ts == our_sysid) && (tc == 0 || tc == COMPONENT_ID || ts == 0);
        let broadcast = ts == 0;
        if broadcast || !for_us {
            // Forward to the link where the target lives, or to all others if unknown.
            let dest = match self.routes.get(&(ts, tc)) {
                Some(l) if !broadcast && *l != link => Some(Dest::Link(*l)),
                Some(_) if !broadcast => None,
                _ => {
                    if ts == our_sysid && tc != COMPONENT_ID && tc != 0 {
                        // Another component of our own system, location unknown.
                        Some(Dest::AllExcept(link))
                    } else if broadcast || ts != our_sysid {
                        Some(Dest::AllExcept(link))
                    } else {
                        None
                    }
                }
            };
            if let Some(d) = dest {
                out.push(Outgoing {
                    dest: d,
                    bytes: frame.raw.clone(),
                    class: Traffic::Forwarded,
                });
            }
        }
        for_us
    }

    /// Act on one message addressed to us (or broadcast).
    pub fn handle(
        &mut self,
        now_s: f64,
        link: LinkId,
        header: MavHeader,
        msg: &MavMessage,
        ap: &mut Autopilot,
        out: &mut Vec<Outgoing>,
        effects: &mut Vec<Effect>,
    ) {
        let reply = Dest::Link(link);
        if is_control(msg) && !self.control_allowed(header, ap) {
            // A stranger asking for telemetry rates hears no, rather than
            // waiting and retrying; other control messages are ignored.
            if let MavMessage::COMMAND_LONG(c) = msg {
                if c.command == MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL {
                    let ack = MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
                        command: c.command,
                        result: MavResult::MAV_RESULT_DENIED,
                        target_system: header.system_id as u8,
                        target_component: header.component_id,
                        ..Default::default()
                    });
                    self.send(ap, reply, &ack, out);
                }
            }
            tracing::debug!(
                "ignored {} from system {}: SYSID_ENFORCE",
                mavlink::Message::message_name(msg),
                header.system_id
            );
            return;
        }
        match msg {
            MavMessage::HEARTBEAT(hb) => {
                if hb.mavtype == MavType::MAV_TYPE_GCS && self.identity(ap).may_control(header) {
                    let _ = ap.apply(VehicleCommand::GroundStationHeartbeat { now_s });
                }
            }
            MavMessage::PARAM_REQUEST_LIST(_) => {
                let mut r = Vec::with_capacity(TABLE.len());
                params::request_list(ap, reply, &mut r);
                self.send_replies(ap, r, out);
            }
            MavMessage::PARAM_REQUEST_READ(m) => {
                let mut r = Vec::new();
                params::request_read(ap, reply, header, m, &mut r);
                self.send_replies(ap, r, out);
            }
            MavMessage::PARAM_SET(m) => {
                let mut r = Vec::new();
                params::set(ap, &mut self.texts, reply, header, m, &mut r);
                self.send_replies(ap, r, out);
            }
            MavMessage::COMMAND_LONG(c) => {
                let mut ctx = CommandCtx {
                    now_s,
                    link,
                    args: CmdArgs::from_long(c),
                    ap,
                    out,
                    effects,
                };
                let result = self.command(c.command, &mut ctx);
                self.ack(ap, reply, header, c.command, result, out);
            }
            MavMessage::COMMAND_INT(c) => {
                let mut ctx = CommandCtx {
                    now_s,
                    link,
                    args: CmdArgs::from_int(c),
                    ap,
                    out,
                    effects,
                };
                let result = self.command(c.command, &mut ctx);
                self.ack(ap, reply, header, c.command, result, out);
            }
            MavMessage::SET_MODE(m) => match Mode::from_custom_mode(m.custom_mode) {
                Some(mode) => {
                    let _ = ap.apply(VehicleCommand::SetMode(mode));
                }
                None => {
                    let text = format!("Unknown mode {}", m.custom_mode);
                    self.texts.say(ap, Severity::Warning, text)
                }
            },
            MavMessage::MANUAL_CONTROL(m) => {
                let axis = |v: i16| {
                    if v == i16::MAX {
                        None
                    } else {
                        Some(v as f64 / 1000.0)
                    }
                };
                // MAVLink: y is steering (positive right), z is thrust in [−1000, 1000].
                let throttle = axis(m.z).unwrap_or(0.0);
                let steer = -axis(m.y).unwrap_or(0.0);
                let _ = ap.apply(VehicleCommand::OperatorInput {
                    throttle,
                    steering: steer,
                });
            }
            MavMessage::RC_CHANNELS_OVERRIDE(rc) => {
                let norm = |pwm: u16| {
                    if pwm == 0 || pwm == u16::MAX {
                        None
                    } else {
                        Some((pwm as f64 - 1500.0) / 500.0)
                    }
                };
                if let (Some(steer), Some(thr)) = (norm(rc.chan1_raw), norm(rc.chan3_raw)) {
                    let _ = ap.apply(VehicleCommand::OperatorInput {
                        throttle: thr,
                        steering: -steer,
                    });
                }
            }
            MavMessage::REQUEST_DATA_STREAM(r) => {
                let group = data_stream_group(r.req_stream_id as u8);
                let rate = if r.start_stop == 0 {
                    0.0
                } else {
                    r.req_message_rate as f64
                };
                self.streams_of_mut(link).set_rate_hz(group, rate, now_s);
            }
            MavMessage::TIMESYNC(t) => {
                if t.tc1 == 0 {
                    let m = MavMessage::TIMESYNC(TIMESYNC_DATA {
                        tc1: (now_s * 1e9) as i64 + 1,
                        ts1: t.ts1,
                        target_system: header.system_id as u8,
                        target_component: header.component_id,
                    });
                    self.send(ap, reply, &m, out);
                }
            }
            MavMessage::FILE_TRANSFER_PROTOCOL(f) => self.ftp_nak(ap, reply, header, f, out),
            MavMessage::MISSION_COUNT(m) => {
                let t = self.protocol_time(now_s);
                self.mission_do(ap, out, |ms, ap, tx, r| {
                    ms.count(t, link, header, m, ap, tx, r)
                })
            }
            MavMessage::MISSION_REQUEST_LIST(m) => self.mission_do(ap, out, |ms, ap, _, r| {
                ms.request_list(link, header, m.mission_type, ap, r)
            }),
            MavMessage::MISSION_REQUEST_INT(m) => self.mission_do(ap, out, |ms, ap, _, r| {
                ms.request(link, header, m.seq, m.mission_type, true, ap, r)
            }),
            MavMessage::MISSION_REQUEST(m) => self.mission_do(ap, out, |ms, ap, _, r| {
                ms.request(link, header, m.seq, m.mission_type, false, ap, r)
            }),
            MavMessage::MISSION_CLEAR_ALL(m) => self.mission_do(ap, out, |ms, ap, tx, r| {
                ms.clear_all(link, header, m.mission_type, ap, tx, r)
            }),
            MavMessage::MISSION_SET_CURRENT(m) => {
                self.mission_set_current(m.seq, ap, out);
            }
            MavMessage::MISSION_ACK(m) => self.mission.ack_in(header, m),
            MavMessage::SETUP_SIGNING(m) => {
                if ap.armed() {
                    self.texts.say(
                        ap,
                        Severity::Warning,
                        "Signing setup refused: vehicle is armed",
                    );
                } else {
                    let now = self.signing_now(now_s);
                    self.signing
                        .set_key(Some(m.secret_key), m.initial_timestamp, now);
                    if self.signing.enabled() {
                        self.texts.say(ap, Severity::Notice, "Signing enabled");
                    } else {
                        self.texts.say(ap, Severity::Notice, "Signing disabled");
                    }
                }
            }
            MavMessage::SET_POSITION_TARGET_GLOBAL_INT(t) => {
                guided::position_target_global(t, ap, &mut self.texts)
            }
            MavMessage::SET_POSITION_TARGET_LOCAL_NED(t) => {
                guided::position_target_local(t, ap, &mut self.texts)
            }
            MavMessage::GPS_RTCM_DATA(d) => {
                if let Some(correction) = self.gnss.on_rtcm_data(d) {
                    effects.push(Effect::GnssCorrection(correction));
                }
            }
            MavMessage::GPS_INPUT(d) => {
                let first = self.gnss.gps_input_refused() == 0;
                match self.gnss.on_gps_input(now_s, d) {
                    Ok(fix) => effects.push(Effect::GnssFix(fix)),
                    // Once, not at the companion's rate.
                    Err(e) if first => {
                        self.texts
                            .say(ap, Severity::Warning, format!("{e}; dropped"))
                    }
                    Err(_) => {}
                }
            }
            _ => {}
        }
    }

    /// The mission protocol's state.
    pub fn mission(&self) -> &MissionService {
        &self.mission
    }

    /// Let the mission service answer, and send what it answered with.
    fn mission_do(
        &mut self,
        ap: &mut Autopilot,
        out: &mut Vec<Outgoing>,
        f: impl FnOnce(&mut MissionService, &mut Autopilot, &mut EdgeTexts, &mut Vec<Reply>),
    ) {
        let mut replies = Vec::new();
        f(&mut self.mission, ap, &mut self.texts, &mut replies);
        self.send_replies(ap, replies, out);
    }

    /// Encode and send what a service answered with, in order.
    fn send_replies(&mut self, ap: &Autopilot, replies: Vec<Reply>, out: &mut Vec<Outgoing>) {
        for (dest, msg) in replies {
            self.send(ap, dest, &msg, out);
        }
    }

    /// MISSION_ITEM or MISSION_ITEM_INT, parsed from the raw frame.
    pub fn handle_mission_item(
        &mut self,
        now_s: f64,
        link: LinkId,
        header: MavHeader,
        w: &WireItem,
        ap: &mut Autopilot,
        out: &mut Vec<Outgoing>,
    ) {
        if !self.control_allowed(header, ap) {
            return;
        }
        let t = self.protocol_time(now_s);
        self.mission_do(ap, out, |ms, ap, tx, r| {
            ms.item(t, link, header, w, ap, tx, r)
        });
    }

    /// The list (mission, fence or rally points) an upload delivered could
    /// not be saved: its uploader hears MISSION_ACK ERROR.
    pub fn mission_save_failed(
        &mut self,
        ap: &Autopilot,
        link: LinkId,
        from: MavHeader,
        mission_type: MavMissionType,
        out: &mut Vec<Outgoing>,
    ) {
        let mut replies = Vec::new();
        self.mission
            .save_failed(ap, link, from, mission_type, &mut replies);
        self.send_replies(ap, replies, out);
    }

    /// MISSION_SET_CURRENT and DO_SET_MISSION_CURRENT.
    fn mission_set_current(
        &mut self,
        seq: u16,
        ap: &mut Autopilot,
        out: &mut Vec<Outgoing>,
    ) -> bool {
        let mut ok = false;
        self.mission_do(ap, out, |ms, ap, _, r| ok = ms.set_current(seq, ap, r));
        ok
    }

    /// We do not serve files: answer every MAVLink FTP request with a NAK
    /// (FileNotFound for opens, UnknownCommand otherwise) so that ground
    /// stations fall back to the parameter protocol at once.
    fn ftp_nak(
        &mut self,
        ap: &Autopilot,
        dest: Dest,
        header: MavHeader,
        f: &FILE_TRANSFER_PROTOCOL_DATA,
        out: &mut Vec<Outgoing>,
    ) {
        let p = &f.payload;
        let seq = u16::from_le_bytes([p[0], p[1]]);
        let opcode = p[3];
        let mut payload = [0u8; 251];
        payload[0..2].copy_from_slice(&seq.wrapping_add(1).to_le_bytes());
        payload[2] = p[2];
        let (reply_op, err) = match opcode {
            // TerminateSession, ResetSessions: nothing to do, acknowledge.
            1 | 2 => (128u8, None),
            // OpenFileRO, OpenFileWO, CreateFile, ListDirectory.
            3 | 4 | 6 | 11 => (129, Some(10u8)),
            _ => (129, Some(7u8)),
        };
        payload[3] = reply_op;
        payload[5] = opcode;
        if let Some(e) = err {
            payload[4] = 1;
            payload[12] = e;
        }
        let msg = MavMessage::FILE_TRANSFER_PROTOCOL(FILE_TRANSFER_PROTOCOL_DATA {
            target_network: 0,
            target_system: header.system_id as u8,
            target_component: header.component_id,
            payload,
        });
        self.send(ap, dest, &msg, out);
    }

    fn ack(
        &mut self,
        ap: &Autopilot,
        dest: Dest,
        header: MavHeader,
        command: MavCmd,
        result: MavResult,
        out: &mut Vec<Outgoing>,
    ) {
        let msg = MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
            command,
            result,
            progress: 0,
            result_param2: 0,
            target_system: header.system_id as u8,
            target_component: header.component_id,
        });
        self.send(ap, dest, &msg, out);
    }

    /// One COMMAND_LONG / COMMAND_INT: translated through the table into a
    /// vehicle command the vehicle decides on, or answered here if it is
    /// protocol only. Returns the COMMAND_ACK result.
    fn command(&mut self, cmd: MavCmd, c: &mut CommandCtx<'_>) -> MavResult {
        let outcome = if let Some(translate) = command::translator(cmd) {
            match translate(&c.args) {
                Ok(Some(vc)) => return self.apply(vc, c),
                Ok(None) => Ok(()),
                Err(r) => Err(r),
            }
        } else if let Some(answer) = protocol_handler(cmd) {
            answer(self, c)
        } else {
            Err(Rejected::Unsupported(cmd))
        };
        match outcome {
            Ok(()) => MavResult::MAV_RESULT_ACCEPTED,
            Err(r) => {
                if let Some(severity) = r.severity() {
                    self.texts.say(c.ap, severity, r.to_string());
                }
                r.result()
            }
        }
    }

    /// The vehicle decides; its answer becomes the ACK's result and what
    /// ground stations should hear of the change. The vehicle has told the
    /// operator why it refused.
    fn apply(&mut self, vc: VehicleCommand, c: &mut CommandCtx<'_>) -> MavResult {
        match c.ap.apply(vc) {
            Ok(Applied::Done) => {}
            Ok(Applied::HomeSet) => {
                if let Some(m) = tm::home_position(&c.ap.snapshot()) {
                    self.send(c.ap, Dest::All, &m, c.out);
                }
            }
            Ok(Applied::ParamChanged { index, value }) => {
                self.send(c.ap, Dest::All, &params::value_msg(index, value), c.out);
            }
            // The vehicle announced the results.
            Ok(Applied::PrearmChecked(_)) => {}
            Err(r) => {
                tracing::debug!("refused: {r}");
                return command::refusal_result(&r);
            }
        }
        MavResult::MAV_RESULT_ACCEPTED
    }

    /// MAV_CMD_REQUEST_MESSAGE: param1 the message id, param2 its index.
    fn request_message(&mut self, c: &mut CommandCtx<'_>) -> Result<(), Rejected> {
        let id = c.args.p[0];
        if !id.is_finite() || id < 0.0 {
            return Err(Rejected::InvalidArgument);
        }
        let index = c.args.p[1].max(0.0) as u32;
        if self.send_message(id as u32, index, c.reply(), c.ap, c.out) {
            Ok(())
        } else {
            Err(Rejected::Unavailable)
        }
    }

    fn request_autopilot_capabilities(&mut self, c: &mut CommandCtx<'_>) -> Result<(), Rejected> {
        self.send(c.ap, c.reply(), &autopilot_version(), c.out);
        Ok(())
    }

    /// MAV_CMD_SET_MESSAGE_INTERVAL: param1 the message id, param2 the
    /// interval (µs; −1 off, 0 default), for the link that asked.
    fn set_message_interval(&mut self, c: &mut CommandCtx<'_>) -> Result<(), Rejected> {
        let (id, interval_us) = (c.args.p[0], c.args.p[1]);
        if !(id.is_finite() && id >= 0.0 && id.fract() == 0.0 && interval_us.is_finite()) {
            // Not a question of what can be streamed: the request itself
            // is invalid (a NaN, an infinity, a fraction).
            return Err(Rejected::InvalidInterval { id, interval_us });
        }
        if self
            .streams_of_mut(c.link)
            .set_interval_us(id as u32, f64::from(interval_us), c.now_s)
        {
            Ok(())
        } else {
            Err(Rejected::NotStreamable(id))
        }
    }

    fn get_message_interval(&mut self, c: &mut CommandCtx<'_>) -> Result<(), Rejected> {
        let id = c.args.p[0].max(0.0) as u32;
        // What is really sent: the asked interval, stretched while the
        // link's budget thins its streams.
        let mut asked = self.streams_of(c.link).interval_us(id);
        // A stream goes out at most once a control tick.
        let tick_us = (c.ap.params().get(P::LOOP_PERIOD) * 1e6).round() as i32;
        if asked > 0 && asked < tick_us {
            asked = tick_us;
        }
        let interval_us = match self.budgets.get(&c.link) {
            Some(b) if self.link_clock_s.is_some() => b.effective_interval_us(asked),
            _ => asked,
        };
        let msg = MavMessage::MESSAGE_INTERVAL(MESSAGE_INTERVAL_DATA {
            interval_us,
            message_id: id as u16,
        });
        self.send(c.ap, c.reply(), &msg, c.out);
        Ok(())
    }

    fn get_home_position(&mut self, c: &mut CommandCtx<'_>) -> Result<(), Rejected> {
        if self.send_message(242, 0, c.reply(), c.ap, c.out) {
            Ok(())
        } else {
            Err(Rejected::NoHome)
        }
    }

    /// MAV_CMD_DO_SET_MISSION_CURRENT: the mission protocol's, as
    /// MISSION_SET_CURRENT.
    fn do_set_mission_current(&mut self, c: &mut CommandCtx<'_>) -> Result<(), Rejected> {
        let seq = c.args.p[0];
        if !seq.is_finite() || seq < 0.0 || seq > f32::from(u16::MAX) {
            return Err(Rejected::InvalidArgument);
        }
        if self.mission_set_current(seq as u16, c.ap, c.out) {
            Ok(())
        } else {
            Err(Rejected::RefusedByVehicle)
        }
    }

    /// MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN: param1 1 reboots the autopilot
    /// (disarmed only), 0 does nothing; the runtime carries it out.
    fn preflight_reboot_shutdown(&mut self, c: &mut CommandCtx<'_>) -> Result<(), Rejected> {
        match c.args.p[0] as i32 {
            0 => return Ok(()),
            1 => {}
            _ => return Err(Rejected::OnlyAutopilotReboot),
        }
        if c.ap.armed() {
            return Err(Rejected::RebootArmed);
        }
        self.texts.say(c.ap, Severity::Notice, "Rebooting");
        c.effects.push(Effect::Reboot);
        Ok(())
    }
}

/// What a protocol-only command is answered with.
struct CommandCtx<'a> {
    now_s: f64,
    link: LinkId,
    args: CmdArgs,
    ap: &'a mut Autopilot,
    out: &'a mut Vec<Outgoing>,
    effects: &'a mut Vec<Effect>,
}

impl CommandCtx<'_> {
    fn reply(&self) -> Dest {
        Dest::Link(self.link)
    }
}

/// A command the MAVLink layer answers itself.
type ProtocolHandler = fn(&mut GcsServer, &mut CommandCtx<'_>) -> Result<(), Rejected>;

/// The table of protocol-only commands (the vehicle commands' table is
/// [`command::translator`]).
fn protocol_handler(cmd: MavCmd) -> Option<ProtocolHandler> {
    use MavCmd::*;
    Some(match cmd {
        MAV_CMD_REQUEST_MESSAGE => GcsServer::request_message,
        MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES => GcsServer::request_autopilot_capabilities,
        MAV_CMD_SET_MESSAGE_INTERVAL => GcsServer::set_message_interval,
        MAV_CMD_GET_MESSAGE_INTERVAL => GcsServer::get_message_interval,
        MAV_CMD_GET_HOME_POSITION => GcsServer::get_home_position,
        MAV_CMD_DO_SET_MISSION_CURRENT => GcsServer::do_set_mission_current,
        MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN => GcsServer::preflight_reboot_shutdown,
        _ => return None,
    })
}

/// Messages that change the vehicle (as opposed to reading it).
fn is_control(msg: &MavMessage) -> bool {
    matches!(
        msg,
        MavMessage::COMMAND_LONG(_)
            | MavMessage::COMMAND_INT(_)
            | MavMessage::SET_MODE(_)
            | MavMessage::PARAM_SET(_)
            | MavMessage::MANUAL_CONTROL(_)
            | MavMessage::RC_CHANNELS_OVERRIDE(_)
            | MavMessage::MISSION_COUNT(_)
            | MavMessage::MISSION_CLEAR_ALL(_)
            | MavMessage::MISSION_SET_CURRENT(_)
            | MavMessage::SET_POSITION_TARGET_GLOBAL_INT(_)
            | MavMessage::SET_POSITION_TARGET_LOCAL_NED(_)
            | MavMessage::SETUP_SIGNING(_)
    )
}

fn standard_mode(m: Mode) -> MavStandardMode {
    match m {
        Mode::Hold => MavStandardMode::MAV_STANDARD_MODE_POSITION_HOLD,
        Mode::Rtl => MavStandardMode::MAV_STANDARD_MODE_SAFE_RECOVERY,
        Mode::Auto => MavStandardMode::MAV_STANDARD_MODE_MISSION,
        _ => MavStandardMode::MAV_STANDARD_MODE_NON_STANDARD,
    }
}

/// AUTOPILOT_VERSION with the capabilities we really have.
pub fn autopilot_version() -> MavMessage {
    use MavProtocolCapability as C;
    let v = env!("CARGO_PKG_VERSION")
        .split('.')
        .map(|p| p.parse::<u32>().unwrap_or(0))
        .collect::<Vec<_>>();
    let ver = |i: usize| v.get(i).copied().unwrap_or(0);
    MavMessage::AUTOPILOT_VERSION(AUTOPILOT_VERSION_DATA {
        capabilities: C::MAV_PROTOCOL_CAPABILITY_MISSION_INT
            | C::MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
            | C::MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
            | C::MAV_PROTOCOL_CAPABILITY_COMMAND_INT
            | C::MAV_PROTOCOL_CAPABILITY_MAVLINK2
            | C::MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
            | C::MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
            // The FENCE and RALLY lists over the mission protocol.
            | C::MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
            | C::MAV_PROTOCOL_CAPABILITY_MISSION_RALLY,
        uid: 0x7472_696b_6570_696c,
        // ArduPilot's layout: major << 24 | minor << 16 | patch << 8 | type (255 = official).
        flight_sw_version: (ver(0) << 24) | (ver(1) << 16) | (ver(2) << 8) | 255,
        ..Default::default()
    })
}
