//! The autopilot: one synchronous `step(now, sensors)` per loop tick that
//! runs odometry, the mode's logic and the control cascade, plus the
//! operations a ground station may ask for (arm, set mode, set a parameter,
//! set home, change speed). No clock, socket or thread: the caller passes
//! the time and the sensor sample, and performs the effects it returns.

use super::announce::Announcement;
use super::cascade::{Cascade, CascadeOutput, Demand};
use super::config::CorridorAction;
use super::config::VehicleConfig;
use super::experiment::{Experiment, ExperimentSpec, Phase as ExperimentPhase};
use super::failsafe::BoardFault;
use super::modes::Mode;
use super::nav::{GuidedTarget, NavEvent, Navigator, Pose, GUIDED_VELOCITY_TIMEOUT_S};
use super::refusal::{
    EstimateProblem, ExperimentBlock, ModeBlock, PrearmFailure, Refusal, RefusalReason,
};
use crate::board::link::{BoardInfo, LinkProblem, LostReason};
use crate::estimation::{Ekf, EkfConfig};
use crate::interfaces::GnssFix;
use crate::interfaces::{Actuation, SensorSample};
use crate::mission::fence::{Fence, FenceError};
use crate::mission::MissionItem;
use crate::navigation::geo::{GeoPoint, LocalFrame};
use crate::params::file::ValueError;
use crate::params::{ParamStore, P};
use crate::vehicle::failsafe::{
    Action as FsAction, Event as FsEvent, Failsafes, Inputs as FsInputs, Kind as FsKind,
};
use std::collections::VecDeque;

/// Severity of a status message (MAVLink's MAV_SEVERITY numbering).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Severity {
    Emergency = 0,
    Alert = 1,
    Critical = 2,
    Error = 3,
    Warning = 4,
    Notice = 5,
    Info = 6,
    Debug = 7,
}

/// The magic number in COMPONENT_ARM_DISARM param2 that forces arming/disarming.
pub const FORCE_ARM_MAGIC: f32 = 21196.0;

/// Operator stick input, normalised.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct OperatorInput {
    /// Throttle in [−1, 1] (positive forward).
    pub throttle: f64,
    /// Steering in [−1, 1] (positive left, counter-clockwise).
    pub steering: f64,
    /// When it arrived (s).
    pub time_s: f64,
}

/// Motor-board link health as the autopilot sees it.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct BoardHealth {
    pub connected: bool,
    /// Time of the last sensor sample (s).
    pub last_sample_s: Option<f64>,
    pub bus_voltage_v: Option<f64>,
    /// The driven wheel's rim speed from the Hall sensors (m/s), with the
    /// last sample, when the board measures it.
    pub drive_mps: Option<f64>,
    /// Receive errors on the board link (SYS_STATUS errors_comm).
    pub errors_comm: u16,
    /// Recent share of board frames lost, in c% (SYS_STATUS drop_rate_comm).
    pub drop_rate_comm: u16,
}

/// The motor-board link's view of the board, passed in every tick by the
/// code that owns the link ([`Autopilot::board_status`]).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct BoardStatus {
    /// Connected, telemetry fresh, no fault.
    pub healthy: bool,
    /// Why not (e.g. lost: telemetry stale).
    pub problem: Option<LinkProblem>,
    /// What the board said about itself once connected (its id, firmware).
    pub identity: Option<BoardInfo>,
    /// Encoder counts per revolution the board reports.
    pub encoder_cpr: Option<u16>,
    /// Receive errors (CRC, framing, malformed) since start.
    pub errors_comm: u64,
    /// Recent share of frames lost or corrupted (0 … 1).
    pub drop_rate: f64,
    /// Whether the board reports `CAN_REVERSE` (`None`: not connected yet).
    pub can_reverse: Option<bool>,
    /// Why a connected board was lost since the previous report, if it
    /// was, even if the link is healthy again (a fresh handshake after a
    /// Nack NotConfigured takes less than a tick).
    pub lost: Option<LostReason>,
}

/// A telemetry snapshot of everything the ground station shows.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Snapshot {
    pub time_s: f64,
    pub mode: Mode,
    pub armed: bool,
    pub position: GeoPoint,
    pub north_m: f64,
    pub east_m: f64,
    pub yaw_rad: f64,
    pub yaw_rate_ccw_rps: f64,
    pub speed_mps: f64,
    pub steer_rad: f64,
    pub home: Option<GeoPoint>,
    pub origin: GeoPoint,
    pub board: BoardHealth,
    pub output: CascadeOutput,
    pub left_distance_m: f64,
    pub right_distance_m: f64,
    /// The GNSS receiver's latest solution, when one arrived.
    pub gnss: Option<GnssFix>,
    /// The simulator's truth (SITL only).
    pub truth: Option<crate::interfaces::GroundTruth>,
}

/// Announcements held until the MAVLink layer takes them.
pub const MAX_ANNOUNCEMENTS: usize = 64;

/// Sensor data older than this counts as stale (s).
const STALE_SAMPLE_S: f64 = 0.5;

pub struct Autopilot {
    params: ParamStore,
    cfg_generation: u64,
    /// Every stage's configuration, refreshed when a parameter changes.
    cfg: VehicleConfig,
    cascade: Cascade,
    mode: Mode,
    armed: bool,
    /// The local frame at the boot position, in which the vehicle navigates.
    frame: LocalFrame,
    home: Option<GeoPoint>,
    /// Home in the local frame (m north, east of the origin), kept with
    /// `home` so that the distance from home needs no trigonometry per tick.
    home_ne_m: Option<(f64, f64)>,
    operator: Option<OperatorInput>,
    /// DO_CHANGE_SPEED override for the autonomous modes (m/s).
    speed_override_mps: Option<f64>,
    board: BoardHealth,
    /// The board link's last report; `None` until the first one.
    board_link: Option<BoardStatus>,
    /// The GNSS receiver's latest fix, health and pending corrections.
    gnss: crate::gnss::GnssInputs,
    last_steer_rad: f64,
    time_s: f64,
    last_step_s: Option<f64>,
    /// Announcements not yet taken by the MAVLink layer (the oldest
    /// dropped beyond [`MAX_ANNOUNCEMENTS`]).
    announcements: VecDeque<Announcement>,
    /// Announcements ever queued, dropped ones included.
    announced: u64,
    params_dirty: bool,
    /// Bumped on every mode or arming change, so links send a heartbeat at once.
    state_generation: u64,
    last_gcs_heartbeat_s: Option<f64>,
    nav: Navigator,
    mission_dirty: bool,
    nav_events: Vec<NavEvent>,
    failsafes: Failsafes,
    /// An open-loop identification experiment in progress (MANUAL mode).
    experiment: Option<Experiment>,
    /// GNSS + odometry fusion; where the vehicle is when `EK3_ENABLE` is 1.
    ekf: Ekf,
    /// The receiver's latest solution (for GPS_RAW_INT), when one arrived.
    last_fix: Option<GnssFix>,
    /// The simulator's truth, published in SITL (SIMSTATE, SIM_STATE).
    truth: Option<crate::interfaces::GroundTruth>,
    /// Missions stopped by the corridor since boot.
    corridor_stops: u32,
    /// Why the vehicle's state cannot be saved (a full or read-only disk):
    /// arming is refused until a save succeeds.
    state_save_problem: Option<String>,
    /// The GNSS latency last announced (ms).
    delay_announced_ms: Option<f64>,
    /// The uploaded fence (MAV_MISSION_TYPE_FENCE), its zones in the local frame.
    fence: Fence,
    /// The uploaded rally list (MAV_MISSION_TYPE_RALLY) and its points.
    rally_items: Vec<MissionItem>,
    rally: Vec<GeoPoint>,
    fence_dirty: bool,
    rally_dirty: bool,
    /// What the mode keeps while it runs (LOITER's point, SmartRTL's way).
    mode_state: super::modes::ModeState,
    /// The mode a failsafe stopped with `HoldThenResume`, to go on in when
    /// that failsafe clears.
    resume_after: Option<(FsKind, Mode)>,
    /// The path driven since arming, for SmartRTL.
    srtl: crate::navigation::srtl::SmartRtlPath,
}

impl Autopilot {
    /// A fresh autopilot at `origin` (the home position at boot).
    pub fn new(params: ParamStore, origin: GeoPoint, initial_yaw_rad: f64) -> Self {
        // No board yet: no negative duty until one reports it can reverse.
        let cfg = VehicleConfig::from_params(&params).for_board(false);
        let mut nav = Navigator::new(origin, cfg.follower);
        nav.set_corridor_config(cfg.corridor);
        let mut cascade = Cascade::new(cfg.cascade);
        let mut ekf = Ekf::new(
            EkfConfig::from_params(&params),
            origin,
            cfg.cascade.odometry.track_m,
        );
        cascade.odometry.set_pose(0.0, 0.0, initial_yaw_rad);
        let srtl = crate::navigation::srtl::SmartRtlPath::new(
            params.get(P::SRTL_POINTS).max(0.0) as usize,
            params.get(P::SRTL_ACCURACY),
        );
        ekf.reset_pose(0.0, 0.0, initial_yaw_rad);
        Autopilot {
            cfg_generation: params.generation(),
            cfg,
            params,
            cascade,
            mode: Mode::Manual,
            armed: false,
            frame: LocalFrame::new(origin),
            home: Some(origin),
            home_ne_m: Some((0.0, 0.0)),
            operator: None,
            speed_override_mps: None,
            board: BoardHealth::default(),
            board_link: None,
            gnss: crate::gnss::GnssInputs::default(),
            last_steer_rad: 0.0,
            time_s: 0.0,
            last_step_s: None,
            announcements: VecDeque::new(),
            announced: 0,
            params_dirty: false,
            state_generation: 0,
            last_gcs_heartbeat_s: None,
            nav,
            mission_dirty: false,
            nav_events: Vec::new(),
            failsafes: Failsafes::new(),
            experiment: None,
            ekf,
            last_fix: None,
            truth: None,
            corridor_stops: 0,
            state_save_problem: None,
            delay_announced_ms: None,
            fence: Fence::default(),
            rally_items: Vec::new(),
            rally: Vec::new(),
            fence_dirty: false,
            rally_dirty: false,
            mode_state: super::modes::ModeState::None,
            resume_after: None,
            srtl,
        }
    }

    /// Missions the corridor stopped since boot.
    pub fn corridor_stops(&self) -> u32 {
        self.corridor_stops
    }

    /// The path navigation follows now (local x East, y North of the
    /// navigation origin), for figures against the truth.
    pub fn nav_path(&self) -> &[crate::navigation::path::Segment] {
        self.nav.path()
    }

    pub fn params(&self) -> &ParamStore {
        &self.params
    }

    /// The next corner of the route round the fence's zones, when the leg
    /// being driven is routed (local metres, East and North of home).
    pub fn nav_route_next(&self) -> Option<(f64, f64)> {
        self.nav.route_next()
    }

    pub fn mode(&self) -> Mode {
        self.mode
    }

    pub fn armed(&self) -> bool {
        self.armed
    }

    pub fn home(&self) -> Option<GeoPoint> {
        self.home
    }

    pub fn state_generation(&self) -> u64 {
        self.state_generation
    }

    pub fn speed_override_mps(&self) -> Option<f64> {
        self.speed_override_mps
    }

    pub fn cascade(&self) -> &Cascade {
        &self.cascade
    }

    /// Queue an announcement for the operator.
    pub fn announce(&mut self, a: Announcement) {
        if self.announcements.len() >= MAX_ANNOUNCEMENTS {
            self.announcements.pop_front();
        }
        self.announcements.push_back(a);
        self.announced += 1;
    }

    /// Take the queued announcements, oldest first.
    pub fn drain_announcements(&mut self) -> impl Iterator<Item = Announcement> + '_ {
        self.announcements.drain(..)
    }

    /// How many announcements were ever queued (taken and dropped ones
    /// included): the MAVLink layer places its own texts between them.
    pub fn announced(&self) -> u64 {
        self.announced
    }

    /// The state store's health, from the runtime that writes it (`None`:
    /// every save succeeds).
    pub fn set_state_save_problem(&mut self, problem: Option<String>) {
        self.state_save_problem = problem;
    }

    pub fn state_save_problem(&self) -> Option<&str> {
        self.state_save_problem.as_deref()
    }

    /// True once after parameters changed: the caller persists them.
    pub fn take_params_dirty(&mut self) -> bool {
        std::mem::take(&mut self.params_dirty)
    }

    // ----- parameters -----------------------------------------------------

    /// Set a parameter by index; the running loops pick it up at once,
    /// without a kick.
    pub fn set_param(&mut self, index: usize, value: f64) -> Result<f64, ValueError> {
        let v = self.params.set_index(index, value)?;
        self.apply_params();
        self.params_dirty = true;
        Ok(v)
    }

    /// Hand every stage its new configuration after a parameter change.
    fn apply_params(&mut self) {
        if self.params.generation() != self.cfg_generation {
            self.cfg_generation = self.params.generation();
            self.refresh_stages();
        }
    }

    /// Rebuild every stage's configuration from the parameters and the board.
    fn refresh_stages(&mut self) {
        let can_reverse = self.board_link.as_ref().and_then(|b| b.can_reverse);
        let cfg = VehicleConfig::from_params(&self.params).for_board(can_reverse == Some(true));
        self.ekf.set_config(cfg.ekf, cfg.cascade.odometry.track_m);
        if cfg.cascade != self.cfg.cascade {
            self.cascade.set_config(cfg.cascade);
        }
        if cfg.follower != self.cfg.follower {
            self.nav.set_config(cfg.follower);
        }
        self.nav.set_corridor_config(cfg.corridor);
        self.cfg = cfg;
        self.refresh_avoidance();
    }

    /// Hand the navigator the zones to route around (`OA_TYPE` 2, the
    /// uploaded zones enforced), after the fence or a parameter changed.
    fn refresh_avoidance(&mut self) {
        let f = &self.cfg.failsafe;
        let on = self.cfg.avoid_routes && f.fence_polygon() && !self.fence.is_empty();
        self.nav
            .set_avoidance(on.then(|| (self.fence.clone(), f.fence_margin_m.max(0.0))));
    }

    /// The configuration built from the parameters now.
    pub fn config(&self) -> &VehicleConfig {
        &self.cfg
    }

    /// The path follower's configuration in use.
    pub fn nav_config(&self) -> &crate::navigation::follower::FollowerConfig {
        self.nav.config()
    }

    /// What each stage runs with now, as the stages hold it (the cascade's
    /// loops, the navigator, the failsafes), for tests that check a
    /// parameter change reached them.
    pub fn stage_configs(&self) -> VehicleConfig {
        VehicleConfig {
            cascade: *self.cascade.config(),
            follower: *self.nav.config(),
            corridor: *self.nav.corridor_config(),
            corridor_action: self.cfg.corridor_action,
            failsafe: self.cfg.failsafe,
            ekf: *self.ekf.config(),
            // The driver lives in the vehicle endpoint, which holds its own
            // copy (`VehicleEndpoint::gnss_driver`).
            gnss: self.cfg.gnss,
            gps_type_unsupported: self.cfg.gps_type_unsupported,
            drive_wheel_radius_m: self.cfg.drive_wheel_radius_m,
            rally: self.cfg.rally,
            loiter_radius_m: self.cfg.loiter_radius_m,
            avoid_routes: self.cfg.avoid_routes,
        }
    }

    // ----- arming and modes ----------------------------------------------

    /// Reasons arming would be refused now (empty: ready).
    pub fn prearm_failures(&self) -> Vec<PrearmFailure> {
        use PrearmFailure as F;
        let mut out = Vec::new();
        let p = &self.params;
        match &self.board_link {
            Some(b) if !b.healthy => out.push(F::BoardUnhealthy {
                problem: b.problem.clone(),
            }),
            _ if !self.board_healthy() => out.push(F::BoardNotConnected),
            _ => {}
        }
        if let Some(cpr) = self.board_link.as_ref().and_then(|b| b.encoder_cpr) {
            if (f64::from(cpr) - p.get(P::ENC_CPR)).abs() > 0.5 {
                out.push(F::EncoderCprMismatch {
                    board_cpr: cpr,
                    param_cpr: p.get(P::ENC_CPR),
                });
            }
        }
        if p.get(P::STR_MAX_DEG) > p.get(P::STR_STOP_DEG) {
            out.push(F::SteeringBeyondStop);
        }
        if p.get(P::VEL_FF_ENABLE) == 0.0 && p.get(P::VEL_KP) == 0.0 && p.get(P::VEL_KI) == 0.0 {
            out.push(F::VelocityLoopOpen);
        }
        if p.get(P::CRV_FF_ENABLE) == 0.0 && p.get(P::CRV_KP) == 0.0 && p.get(P::CRV_KI) == 0.0 {
            out.push(F::CurvatureLoopOpen);
        }
        if p.get(P::VEL_SMITH) != 0.0 {
            // With the predictor on, the loop never asks for more than the top
            // of the linear range: VEL_SPEED_MAX must be reachable inside it.
            let needed_v = p.get(P::VEL_OP_V)
                + (p.get(P::VEL_SPEED_MAX) - p.get(P::VEL_OP_SPEED)) / p.get(P::VEL_GAIN);
            let top_v = p.get(P::VEL_LIN_MAX_V);
            if needed_v > top_v + 1e-6 {
                out.push(F::TopSpeedOutsideLinearRange { needed_v, top_v });
            }
        }
        if p.get(P::STR_KP) == 0.0 && p.get(P::STR_KI) == 0.0 {
            out.push(F::SteeringNoGain);
        }
        if self.home.is_none() {
            out.push(F::NoHome);
        }
        if let Some(why) = &self.state_save_problem {
            out.push(F::StateNotSaved(why.clone()));
        }
        if self.failsafes.is_active(FsKind::Encoder) {
            out.push(F::EncoderFault);
        }
        if self.failsafes.is_active(FsKind::BatteryCritical) {
            out.push(F::BatteryCritical);
        }
        if let Some(c) = self.enforced_fence().and_then(|e| {
            let (x, y) = self.pose().pos;
            e.check((x, y), (x, y), 0.0)
        }) {
            let margin_m = self.cfg.failsafe.fence_margin_m;
            if c.room_m < 0.0 {
                out.push(F::OutsideFence {
                    boundary: c.boundary,
                    room_m: c.room_m,
                });
            } else if c.room_m < margin_m {
                out.push(F::NearFence {
                    boundary: c.boundary,
                    room_m: c.room_m,
                    margin_m,
                });
            }
        }
        if self.mode == Mode::Auto && !self.nav.has_mission() {
            out.push(F::AutoWithoutMission);
        }
        if self.mode.is_autonomous() && self.estimator_on() && !self.ekf.usable() {
            out.push(F::Estimate(self.estimate_problem()));
        }
        if let Some(t) = self.cfg.gps_type_unsupported {
            out.push(F::GpsTypeUnsupported(t));
        }
        out
    }

    /// GNSS fusion selected (`EK3_ENABLE` 1).
    pub fn estimator_on(&self) -> bool {
        self.params.get(P::EK3_ENABLE) != 0.0
    }

    /// Why the estimate is not usable, for the operator.
    fn estimate_problem(&self) -> EstimateProblem {
        let st = self.ekf.status();
        match self.last_fix {
            None => EstimateProblem::NoGnss,
            Some(f) if !f.fix_type.has_position() => EstimateProblem::No3dFix,
            _ if !st.aligned => EstimateProblem::NotAligned,
            _ => EstimateProblem::NotUsable {
                pos_sd_m: st.pos_sd_m,
            },
        }
    }

    /// A fix from the GNSS receiver (the driver or the simulator), at any
    /// time between ticks; fused at its own epoch when GNSS fusion is on.
    pub fn gnss_fix(&mut self, fix: &GnssFix) {
        self.last_fix = Some(*fix);
        self.gnss.set_fix(*fix);
        if self.estimator_on() {
            // A refusal is counted in the filter's status; a glitch simply
            // does not move the estimate.
            let resets = self.ekf.status().resets;
            let _ = self.ekf.fuse_gnss(fix);
            let st = *self.ekf.status();
            if st.resets != resets {
                self.announce(Announcement::EstimateReset {
                    moved_m: st.last_reset_m,
                });
            }
            // The latency, once measured to within 5 ms, and again when it
            // moves on by 20 ms.
            let d_ms = st.gnss_delay_s * 1000.0;
            if st.gnss_delay_sd_s < 0.005
                && self
                    .delay_announced_ms
                    .is_none_or(|a| (a - d_ms).abs() >= 20.0)
            {
                self.delay_announced_ms = Some(d_ms);
                self.announce(Announcement::GnssDelayMeasured {
                    delay_ms: d_ms,
                    assumed_ms: self.ekf.config().gnss_delay_assumed_s * 1000.0,
                });
            }
        }
    }

    /// Where the simulated rover really is (SITL only), for telemetry;
    /// nothing in the vehicle decides on it.
    pub fn set_ground_truth(&mut self, truth: crate::interfaces::GroundTruth) {
        self.truth = Some(truth);
    }

    /// The receiver's latest solution.
    pub fn gnss(&self) -> Option<&GnssFix> {
        self.last_fix.as_ref()
    }

    /// The GNSS + odometry filter.
    pub fn ekf(&self) -> &Ekf {
        &self.ekf
    }

    /// The latency the GNSS driver stamps its fixes with (s): where the
    /// filter's latency estimate starts from.
    pub fn set_gnss_stamp_delay_s(&mut self, delay_s: f64) {
        self.ekf.set_gnss_delay_assumed_s(delay_s);
    }

    /// The health of the position the vehicle navigates on.
    pub fn estimate_health(&self) -> crate::estimation::EstimateHealth {
        use crate::estimation::{EstimateHealth, PositionSource};
        if !self.estimator_on() {
            return EstimateHealth::odometry();
        }
        let st = self.ekf.status();
        EstimateHealth {
            source: PositionSource::Fused,
            aligned: st.aligned,
            usable: self.ekf.usable(),
            glitching: st.aligned && st.pos_test_ratio > 1.0,
            pos_test_ratio: st.pos_test_ratio,
            vel_test_ratio: st.vel_test_ratio,
            pos_sd_m: st.pos_sd_m,
        }
    }

    /// Where the vehicle believes it is (North, East of the origin in m,
    /// heading clockwise from North): the filter's output with GNSS fusion
    /// on (without fixes it dead-reckons the same odometry, with the scale
    /// it learned), else the odometry.
    fn local_pose(&self) -> (f64, f64, f64) {
        if self.estimator_on() {
            self.ekf.output()
        } else {
            let s = self.cascade.state();
            (s.north_m, s.east_m, s.yaw_rad)
        }
    }

    /// Horizontal distance from home (m; `None` without a home).
    pub fn home_distance_m(&self) -> Option<f64> {
        let (hn, he) = self.home_ne_m?;
        let (n, e, _) = self.local_pose();
        let (dn, de) = (n - hn, e - he);
        let d = (dn * dn + de * de).sqrt();
        d.is_finite().then_some(d)
    }

    /// Geofence state for FENCE_STATUS and SYS_STATUS.
    pub fn fence_status(&self) -> super::report::FenceStatus {
        let (breaches, last_breach_s) = self.failsafes.fence_breaches();
        super::report::FenceStatus {
            enforced: self.enforced_fence().is_some(),
            breached: self.failsafes.is_active(FsKind::Fence),
            breaches,
            last_breach_s,
        }
    }

    /// Failsafes currently active (for SYS_STATUS / system_status).
    pub fn failsafes_active(&self) -> &[FsKind] {
        self.failsafes.active()
    }

    pub fn board_healthy(&self) -> bool {
        let link_ok = self.board_link.as_ref().is_none_or(|b| b.healthy);
        match self.board.last_sample_s {
            Some(t) => link_ok && self.board.connected && self.time_s - t <= STALE_SAMPLE_S,
            None => false,
        }
    }

    /// The board link's report for this tick. On the transitions: the
    /// board lost (the board failsafe: STATUSTEXT, CRITICAL, HOLD, disarm)
    /// and back (STATUSTEXT; the vehicle stays disarmed). A loss the link
    /// recovered from between two ticks counts as a loss too. Keeps the
    /// link counters for SYS_STATUS.
    pub fn board_status(&mut self, status: BoardStatus) {
        let was_healthy = self.board_link.as_ref().is_some_and(|b| b.healthy);
        let lost = status.lost.is_some() || (was_healthy && !status.healthy);
        if lost {
            self.board_lost();
        }
        let detail = || match (&status.lost, &status.problem) {
            (Some(why), _) | (None, Some(LinkProblem::Lost(why))) => BoardFault::Lost(why.clone()),
            (None, Some(p)) => BoardFault::Problem(p.clone()),
            (None, None) => BoardFault::Unhealthy,
        };
        let events = self
            .failsafes
            .board(self.time_s, status.healthy, lost, detail);
        self.act_on_failsafes(events);
        if status.healthy && (!was_healthy || status.lost.is_some()) {
            self.announce(Announcement::BoardConnected(status.identity));
        }
        self.board.errors_comm = status.errors_comm.min(u64::from(u16::MAX)) as u16;
        self.board.drop_rate_comm =
            (status.drop_rate * 10_000.0).round().clamp(0.0, 10_000.0) as u16;
        let reverse_changed =
            self.board_link.as_ref().and_then(|b| b.can_reverse) != status.can_reverse;
        self.board_link = Some(status);
        if reverse_changed {
            self.refresh_stages();
        }
    }

    /// The receiver link's health, every tick, from the code that owns
    /// it; STATUSTEXT on its transitions.
    pub fn gnss_status(&mut self, healthy: bool, problem: Option<crate::gnss::GnssProblem>) {
        if let Some(ok) = self.gnss.set_status(healthy, problem) {
            let a = if ok {
                Announcement::GnssFix {
                    fix_type: self.gnss.latest().map_or(0, |f| f.fix_type.mavlink()),
                }
            } else {
                Announcement::GnssProblem(self.gnss.problem())
            };
            self.announce(a);
        }
    }

    /// The receiver link's state (present, healthy, corrections to send).
    pub fn gnss_inputs(&self) -> &crate::gnss::GnssInputs {
        &self.gnss
    }

    pub fn arm(&mut self, force: bool) -> Result<(), Refusal> {
        if self.armed {
            return Ok(());
        }
        if !force {
            if let Some(reason) = self.prearm_failures().into_iter().next() {
                return Err(self.refuse(RefusalReason::PreArm(reason)));
            }
        }
        self.armed = true;
        self.srtl.reset(self.pose().pos);
        self.failsafes.on_arm();
        self.state_generation += 1;
        self.cascade
            .control(Demand::Off, self.last_steer_rad, None, 0.0);
        self.announce(Announcement::Armed);
        Ok(())
    }

    pub fn disarm(&mut self, _force: bool) -> Result<(), Refusal> {
        if !self.armed {
            return Ok(());
        }
        self.armed = false;
        self.state_generation += 1;
        self.announce(Announcement::Disarmed);
        Ok(())
    }

    pub fn set_mode(&mut self, mode: Mode) -> Result<(), Refusal> {
        // Any change of mode, the operator's or a failsafe's, is the last
        // word: a pending resume is dropped.
        self.resume_after = None;
        if mode == self.mode && !mode.starts_again(&self.nav) {
            return Ok(());
        }
        if mode.is_autonomous() && self.estimator_on() && !self.ekf.usable() {
            let why = ModeBlock::Estimate(self.estimate_problem());
            return Err(self.refuse(RefusalReason::ModeChange { mode, why }));
        }
        let pose = self.pose();
        let home_xy = self.home_ne_m.map(|(n, e)| (e, n));
        let mut ctx = super::modes::EntryContext {
            time_s: self.time_s,
            pose,
            home: self.home,
            frame: &self.frame,
            nav: &mut self.nav,
            fence: super::geofence::Enforced::new(&self.cfg.failsafe, &self.fence, home_xy),
            fence_margin_m: self.cfg.failsafe.fence_margin_m,
            avoid_routes: self.cfg.avoid_routes,
            rally: &self.rally,
            rally_cfg: self.cfg.rally,
            srtl: &mut self.srtl,
        };
        let entry = match mode.enter(&mut ctx) {
            Ok(entry) => entry,
            Err(why) => return Err(self.refuse(RefusalReason::ModeChange { mode, why })),
        };
        if let Some(say) = entry.say {
            self.announce(say);
        }
        self.mode_state = entry.state;
        self.mode = mode;
        // As ArduPilot: every mode change drops a DO_CHANGE_SPEED, so the new
        // mode drives at its own default (WP_SPEED, else CRUISE_SPEED) and a
        // speed set for one task cannot carry into the next. A mission's own
        // DO_CHANGE_SPEED items still apply inside AUTO.
        self.speed_override_mps = None;
        self.state_generation += 1;
        self.announce(Announcement::ModeChanged(mode));
        Ok(())
    }

    /// Tell the operator why, and hand the refusal back.
    fn refuse(&mut self, reason: RefusalReason) -> Refusal {
        let r = Refusal::from(reason);
        self.announce(Announcement::Refused(r.clone()));
        r
    }

    // ----- open-loop experiments ----------------------------------------

    /// Start an open-loop experiment (`MAV_CMD_USER_1`): armed only; the
    /// vehicle switches to MANUAL with the autopilot driving the motor
    /// voltage, and returns to HOLD when it ends, when the measured speed
    /// exceeds `EXP_SPEED_MAX`, or stops it on any mode change or disarm.
    pub fn start_experiment(&mut self, spec: ExperimentSpec) -> Result<(), Refusal> {
        if !self.armed {
            return Err(self.refuse(RefusalReason::Experiment(ExperimentBlock::NotArmed)));
        }
        if !self.board_healthy() {
            return Err(self.refuse(RefusalReason::Experiment(ExperimentBlock::BoardUnhealthy)));
        }
        let bus = self
            .board
            .bus_voltage_v
            .filter(|v| v.is_finite() && *v > 1.0)
            .unwrap_or(self.params.get(P::BATT_NOMINAL_V));
        let max_v = bus * self.params.get(P::VEL_DUTY_MAX);
        if let Err(why) = spec.check(max_v) {
            return Err(self.refuse(RefusalReason::Experiment(ExperimentBlock::Spec(why))));
        }
        if self.mode != Mode::Manual {
            self.set_mode(Mode::Manual)?;
        }
        self.announce(Announcement::ExperimentStarted(spec));
        self.experiment = Some(Experiment::new(spec, self.time_s));
        Ok(())
    }

    /// Where a running experiment is (`None`: none running).
    pub fn experiment_phase(&self) -> Option<ExperimentPhase> {
        self.experiment.as_ref().and_then(|e| e.phase(self.time_s))
    }

    /// The experiment's demand this tick, or `None` (none running, or it just ended).
    fn experiment_demand(&mut self) -> Option<Demand> {
        let exp = self.experiment.as_mut()?;
        if self.mode != Mode::Manual || !self.armed {
            self.experiment = None;
            self.announce(Announcement::ExperimentStopped);
            return None;
        }
        let speed = self.cascade.state().speed_mps;
        let limit = self.params.get(P::EXP_SPEED_MAX);
        if speed.abs() > limit {
            self.experiment = None;
            self.announce(Announcement::ExperimentAborted {
                speed_mps: speed,
                limit_mps: limit,
            });
            let _ = self.set_mode(Mode::Hold);
            return None;
        }
        match exp.voltage(self.time_s) {
            Some(v) => Some(Demand::OpenLoop {
                voltage_v: v,
                curvature_1pm: 0.0,
            }),
            None => {
                self.experiment = None;
                self.announce(Announcement::ExperimentComplete);
                let _ = self.set_mode(Mode::Hold);
                None
            }
        }
    }

    // ----- missions and navigation targets ------------------------------

    pub fn mission(&self) -> &[MissionItem] {
        &self.nav.mission
    }

    /// Install a complete, validated mission (item 0 = home); refused if
    /// a leg crosses the enforced fence or comes closer to it than
    /// `FENCE_MARGIN`.
    pub fn set_mission(&mut self, items: Vec<MissionItem>) -> Result<(), Refusal> {
        if let Some(c) = self.mission_fence_conflict(&items) {
            return Err(self.refuse(RefusalReason::MissionFence(c)));
        }
        let pose = self.pose();
        self.nav.set_mission(items, self.time_s, &pose);
        self.mission_dirty = true;
        if self.mode == Mode::Auto && !self.nav.has_mission() {
            let _ = self.set_mode(Mode::Hold);
        }
        Ok(())
    }

    /// A failsafe has stopped an autonomous mode that goes on when it
    /// clears (FS_EKF_ACTION 3).
    pub fn resume_pending(&self) -> bool {
        self.resume_after.is_some()
    }

    /// Load a mission at start-up (not marked for saving).
    pub fn load_mission(&mut self, items: Vec<MissionItem>) {
        let pose = self.pose();
        self.nav.set_mission(items, self.time_s, &pose);
    }

    pub fn take_mission_dirty(&mut self) -> bool {
        std::mem::take(&mut self.mission_dirty)
    }

    // ----- fence and rally points ------------------------------------------

    /// The fence list as uploaded.
    pub fn fence_items(&self) -> &[MissionItem] {
        &self.fence.items
    }

    /// The uploaded fence's zones in the local frame (x East, y North).
    pub fn fence(&self) -> &Fence {
        &self.fence
    }

    /// The rally list as uploaded.
    pub fn rally_items(&self) -> &[MissionItem] {
        &self.rally_items
    }

    fn checked_fence(&self, items: Vec<MissionItem>) -> Result<Fence, FenceError> {
        if items.len() > crate::mission::fence::MAX_FENCE_ITEMS {
            return Err(FenceError {
                item: crate::mission::fence::MAX_FENCE_ITEMS,
                problem: crate::mission::fence::FenceProblem::TooMany(
                    crate::mission::fence::MAX_FENCE_ITEMS,
                ),
            });
        }
        Fence::from_items(items, &self.frame)
    }

    /// Install an uploaded fence list (empty: no fence), refused with the
    /// item that makes it unusable.
    pub fn set_fence(&mut self, items: Vec<MissionItem>) -> Result<(), Refusal> {
        match self.checked_fence(items) {
            Ok(f) => {
                self.fence = f;
                self.fence_dirty = true;
                self.refresh_avoidance();
                Ok(())
            }
            Err(error) => Err(self.refuse(RefusalReason::FenceItem {
                rally: false,
                error,
            })),
        }
    }

    /// Load the stored fence at start-up (not marked for saving); a stored
    /// list that no longer checks is reported and left out.
    pub fn load_fence(&mut self, items: Vec<MissionItem>) {
        match self.checked_fence(items) {
            Ok(f) => {
                self.fence = f;
                self.refresh_avoidance();
            }
            Err(error) => self.announce(Announcement::StoredListRefused {
                rally: false,
                error,
            }),
        }
    }

    /// Install an uploaded rally list (empty: none).
    pub fn set_rally(&mut self, items: Vec<MissionItem>) -> Result<(), Refusal> {
        let checked = if items.len() > crate::mission::fence::MAX_RALLY_POINTS {
            Err(FenceError {
                item: crate::mission::fence::MAX_RALLY_POINTS,
                problem: crate::mission::fence::FenceProblem::TooMany(
                    crate::mission::fence::MAX_RALLY_POINTS,
                ),
            })
        } else {
            crate::mission::fence::rally_points(&items)
        };
        match checked {
            Ok(points) => {
                self.rally = points;
                self.rally_items = items;
                self.rally_dirty = true;
                Ok(())
            }
            Err(error) => Err(self.refuse(RefusalReason::FenceItem { rally: true, error })),
        }
    }

    /// Load the stored rally points at start-up (not marked for saving).
    pub fn load_rally(&mut self, items: Vec<MissionItem>) {
        match crate::mission::fence::rally_points(&items) {
            Ok(points) => {
                self.rally = points;
                self.rally_items = items;
            }
            Err(error) => self.announce(Announcement::StoredListRefused { rally: true, error }),
        }
    }

    pub fn take_fence_dirty(&mut self) -> bool {
        std::mem::take(&mut self.fence_dirty)
    }

    pub fn take_rally_dirty(&mut self) -> bool {
        std::mem::take(&mut self.rally_dirty)
    }

    /// What the fence holds the rover to now (`None`: nothing enforced).
    fn enforced_fence(&self) -> Option<super::geofence::Enforced<'_>> {
        let home_xy = self.home_ne_m.map(|(n, e)| (e, n));
        super::geofence::Enforced::new(&self.cfg.failsafe, &self.fence, home_xy)
    }

    /// The fence at the position now and on the way to where the rover
    /// would stop if it braked now.
    fn fence_check(&self) -> Option<super::failsafe::FenceCheck> {
        let e = self.enforced_fence()?;
        let pose = self.pose();
        let stop_m = super::geofence::stopping_distance_m(pose.speed_mps, self.nav.config());
        let dir = pose.speed_mps.signum() * stop_m;
        let (x, y) = pose.pos;
        let ahead = (
            x + dir * pose.heading_ccw.cos(),
            y + dir * pose.heading_ccw.sin(),
        );
        e.check(pose.pos, ahead, stop_m)
    }

    /// The first leg of `items` that crosses the enforced fence or comes
    /// closer to it than `FENCE_MARGIN`.
    fn mission_fence_conflict(&self, items: &[MissionItem]) -> Option<super::refusal::LegConflict> {
        let e = self.enforced_fence()?;
        super::geofence::mission_conflict(
            items,
            &e,
            &self.frame,
            self.home,
            self.cfg.failsafe.fence_margin_m,
            self.cfg.avoid_routes,
        )
    }

    pub fn mission_current(&self) -> usize {
        self.nav.current_seq()
    }

    pub fn mission_complete(&self) -> bool {
        self.nav.mission_complete()
    }

    pub fn mission_running(&self) -> bool {
        self.mode == Mode::Auto && self.nav.auto_active()
    }

    pub fn set_mission_current(&mut self, seq: usize) -> Result<(), Refusal> {
        if seq == 0 || seq >= self.nav.mission.len() {
            return Err(self.refuse(RefusalReason::NoMissionItem { seq }));
        }
        let pose = self.pose();
        self.nav.set_current(seq, self.time_s, &pose);
        Ok(())
    }

    /// MISSION_START: AUTO from `first` (0 = from the start).
    pub fn mission_start(&mut self, first: usize) -> Result<(), Refusal> {
        if !self.nav.has_mission() {
            return Err(self.refuse(RefusalReason::MissionStartWithoutMission));
        }
        if self.mode != Mode::Auto {
            self.set_mode(Mode::Auto)?;
        }
        let pose = self.pose();
        self.nav.start_auto(self.time_s, &pose, first.max(1));
        Ok(())
    }

    pub fn drain_nav_events(&mut self) -> Vec<NavEvent> {
        std::mem::take(&mut self.nav_events)
    }

    pub fn nav_output(&self) -> &crate::navigation::follower::NavOutput {
        &self.nav.last_output
    }

    /// GUIDED position target (SET_POSITION_TARGET_*, DO_REPOSITION, MISSION_ITEM_INT current = 2).
    pub fn guided_goto(&mut self, target: GeoPoint) -> Result<(), Refusal> {
        if !target.is_valid() {
            return Err(self.refuse(RefusalReason::GuidedInvalidPosition));
        }
        if self.mode != Mode::Guided {
            return Err(self.refuse(RefusalReason::NotGuided));
        }
        let pose = self.pose();
        if let Some(e) = self.enforced_fence() {
            let margin_m = self.cfg.failsafe.fence_margin_m;
            let to = self.nav.local(&target);
            let routed = |to| {
                self.cfg.avoid_routes && super::route::plan(&e, pose.pos, to, margin_m).is_some()
            };
            if let Some((room_m, boundary)) = e
                .leg_conflict(pose.pos, to, margin_m)
                .filter(|_| !routed(to))
            {
                let c = super::refusal::LegConflict {
                    seq: None,
                    room_m,
                    margin_m,
                    boundary,
                };
                return Err(self.refuse(RefusalReason::GuidedFence(c)));
            }
        }
        self.nav.set_guided(GuidedTarget::Position(target), &pose);
        Ok(())
    }

    /// GUIDED velocity target (North, East m/s); lapses after 3 s without a refresh.
    pub fn guided_velocity(&mut self, north_mps: f64, east_mps: f64) -> Result<(), Refusal> {
        if !(north_mps.is_finite() && east_mps.is_finite()) {
            return Err(self.refuse(RefusalReason::GuidedVelocityNotANumber));
        }
        if self.mode != Mode::Guided {
            return Err(self.refuse(RefusalReason::NotGuided));
        }
        let pose = self.pose();
        let max = self.params.get(P::VEL_SPEED_MAX);
        let s = north_mps.hypot(east_mps);
        let k = if s > max { max / s } else { 1.0 };
        self.nav.set_guided(
            GuidedTarget::Velocity {
                north_mps: north_mps * k,
                east_mps: east_mps * k,
                until_s: self.time_s + GUIDED_VELOCITY_TIMEOUT_S,
            },
            &pose,
        );
        Ok(())
    }

    fn pose(&self) -> Pose {
        let (n, e, yaw) = self.local_pose();
        Pose {
            pos: (e, n),
            heading_ccw: crate::navigation::path::wrap(std::f64::consts::FRAC_PI_2 - yaw),
            speed_mps: self.cascade.state().speed_mps,
            geo: self.position(),
        }
    }

    fn cruise_speed(&self) -> f64 {
        let p = &self.params;
        self.speed_override_mps.unwrap_or_else(|| {
            if p.get(P::WP_SPEED) > 0.0 {
                p.get(P::WP_SPEED)
            } else {
                p.get(P::CRUISE_SPEED)
            }
        })
    }

    // ----- operator and navigation inputs --------------------------------

    pub fn operator_input(&mut self, throttle: f64, steering: f64) {
        let clean = |v: f64| {
            if v.is_finite() {
                v.clamp(-1.0, 1.0)
            } else {
                0.0
            }
        };
        self.operator = Some(OperatorInput {
            throttle: clean(throttle),
            steering: clean(steering),
            time_s: self.time_s,
        });
    }

    /// Operator input arrived within FS_THR_TIMEOUT.
    pub fn operator_input_fresh(&self) -> bool {
        let timeout = self.params.get(P::FS_THR_TIMEOUT);
        self.operator
            .is_some_and(|o| self.time_s - o.time_s <= timeout)
    }

    /// A heartbeat from the ground station arrived (feeds the GCS failsafe).
    pub fn gcs_heartbeat(&mut self, now_s: f64) {
        self.last_gcs_heartbeat_s = Some(now_s);
    }

    /// DO_CHANGE_SPEED: the speed the autonomous modes drive at.
    pub fn change_speed(&mut self, speed_mps: f64) -> Result<(), Refusal> {
        let max = self.params.get(P::VEL_SPEED_MAX);
        if !speed_mps.is_finite() || speed_mps < 0.0 {
            return Err(RefusalReason::InvalidSpeed { speed_mps }.into());
        }
        let v = speed_mps.min(max);
        self.speed_override_mps = Some(v);
        self.announce(Announcement::SpeedSet { speed_mps: v });
        Ok(())
    }

    pub fn set_home(&mut self, home: GeoPoint) -> Result<(), Refusal> {
        if !home.is_valid() {
            return Err(RefusalReason::InvalidHome.into());
        }
        self.home = Some(home);
        self.home_ne_m = Some(self.frame.ne_to(&home));
        self.announce(Announcement::HomeSet);
        Ok(())
    }

    /// Current position as a geographic point.
    pub fn position(&self) -> GeoPoint {
        let (n, e, _) = self.local_pose();
        self.frame.offset(n, e)
    }

    // ----- the loop ------------------------------------------------------

    /// One loop tick at time `now_s`, with the board's latest sample if a
    /// fresh one arrived. Returns what to send to the motor board.
    pub fn step(&mut self, now_s: f64, sample: Option<&SensorSample>) -> Actuation {
        self.time_s = now_s;
        let dt = match self.last_step_s {
            Some(t) if now_s > t => now_s - t,
            _ => self.params.get(P::LOOP_PERIOD),
        };
        self.last_step_s = Some(now_s);
        self.apply_params();
        if let Some(s) = sample {
            let since = self
                .board
                .last_sample_s
                .map(|t| (now_s - t).max(0.0))
                .unwrap_or(0.0);
            self.board.connected = true;
            self.board.last_sample_s = Some(now_s);
            self.board.bus_voltage_v = Some(s.bus_voltage_v);
            let radius_m = self.cfg.drive_wheel_radius_m;
            self.board.drive_mps = s
                .drive_wheel_rad_s
                .filter(|w| w.is_finite())
                .map(|w| w * radius_m);
            self.last_steer_rad = s.steer_angle_rad;
            self.cascade.sense(s, if since > 0.0 { since } else { dt });
        }
        let st = self.cascade.state();
        // The gyro's rate and the drive's speed belong to this tick only
        // with this tick's sample.
        let extra = crate::estimation::ekf::TickSensors {
            yaw_rate_rps: sample.and_then(|s| s.yaw_rate_rad_s),
            drive_speed_mps: sample.and(self.board.drive_mps),
            steer_rad: self.last_steer_rad,
        };
        self.ekf
            .predict_with(now_s, st.left_distance_m, st.right_distance_m, extra);
        if self.armed && self.mode != Mode::SmartRtl && self.srtl.record(self.pose().pos) {
            self.announce(Announcement::SmartRtlDeactivated {
                points: self.srtl.points().len(),
            });
        }
        self.check_failsafes(sample.is_some());
        let healthy = self.board_healthy() && !self.failsafes.is_active(FsKind::Encoder);
        let demand = if !self.armed || !healthy {
            if self.experiment.take().is_some() {
                self.announce(Announcement::ExperimentStopped);
            }
            Demand::Off
        } else {
            self.demand()
        };
        let out = self
            .cascade
            .control(demand, self.last_steer_rad, self.board.bus_voltage_v, dt);
        out.actuation
    }

    fn check_failsafes(&mut self, fresh_sample: bool) {
        let cfg = self.cfg.failsafe;
        let st = *self.cascade.state();
        let inputs = FsInputs {
            now_s: self.time_s,
            armed: self.armed,
            mode: self.mode,
            last_gcs_heartbeat_s: self.last_gcs_heartbeat_s,
            last_operator_s: self.operator.map(|o| o.time_s),
            fresh_sample,
            left_mps: st.left_mps,
            right_mps: st.right_mps,
            steer_rad: self.last_steer_rad,
            duty_cmd: self.cascade.last().actuation.duty,
            drive_mps: self.board.drive_mps,
            bus_voltage_v: self.board.bus_voltage_v,
            fence: self.fence_check(),
            estimate_usable: self.ekf.usable(),
        };
        let events = self.failsafes.update(&cfg, &inputs);
        self.act_on_failsafes(events);
    }

    /// Tell the operator what changed and carry out the actions.
    fn act_on_failsafes(&mut self, events: Vec<FsEvent>) {
        for e in events {
            match e {
                FsEvent::Triggered {
                    kind,
                    action,
                    reason,
                } => {
                    self.announce(Announcement::Failsafe { kind, reason });
                    self.state_generation += 1;
                    if kind == FsKind::Board {
                        // The board's watchdog has cut (or will cut) the
                        // motor; the link sends duty 0. The vehicle holds
                        // and disarms, so that it only moves again after
                        // the operator arms it with the board back.
                        if self.mode != Mode::Hold {
                            let _ = self.set_mode(Mode::Hold);
                        }
                        let _ = self.disarm(true);
                        continue;
                    }
                    if !self.armed {
                        continue;
                    }
                    match action {
                        FsAction::None => {}
                        FsAction::Rtl => {
                            if self.set_mode(Mode::Rtl).is_err() {
                                let _ = self.set_mode(Mode::Hold);
                            }
                        }
                        FsAction::Hold => {
                            let _ = self.set_mode(Mode::Hold);
                        }
                        FsAction::HoldThenResume => {
                            let stopped = self.mode;
                            if self.set_mode(Mode::Hold).is_ok() && stopped.is_autonomous() {
                                self.resume_after = Some((kind, stopped));
                            }
                        }
                        // As ArduPilot: SmartRTL, else RTL, else HOLD.
                        FsAction::SmartRtl => {
                            if self.set_mode(Mode::SmartRtl).is_err()
                                && self.set_mode(Mode::Rtl).is_err()
                            {
                                let _ = self.set_mode(Mode::Hold);
                            }
                        }
                        FsAction::SmartRtlOrHold => {
                            if self.set_mode(Mode::SmartRtl).is_err() {
                                let _ = self.set_mode(Mode::Hold);
                            }
                        }
                        FsAction::Disarm => {
                            let _ = self.disarm(true);
                        }
                    }
                }
                FsEvent::Cleared { kind } => {
                    self.announce(Announcement::FailsafeCleared(kind));
                    self.state_generation += 1;
                    if let Some((k, mode)) = self.resume_after {
                        if k == kind && self.armed && self.mode == Mode::Hold {
                            // Entered as the operator would enter it: its
                            // checks hold, the leg starts from here.
                            if self.set_mode(mode).is_ok() {
                                self.announce(Announcement::Resumed(mode));
                            }
                        }
                        if k == kind {
                            self.resume_after = None;
                        }
                    }
                }
            }
        }
    }

    /// The mode's demand on the cascade.
    fn demand(&mut self) -> Demand {
        if let Some(d) = self.experiment_demand() {
            return d;
        }
        let timeout = self.params.get(P::FS_THR_TIMEOUT);
        let operator = self.operator.filter(|o| self.time_s - o.time_s <= timeout);
        let cruise_mps = self.cruise_speed();
        let rtl_mps = if self.params.get(P::RTL_SPEED) > 0.0 {
            self.params.get(P::RTL_SPEED)
        } else {
            cruise_mps
        };
        let speeds = super::modes::Speeds {
            cruise_mps,
            rtl_mps,
            steering_max_mps: self.params.get(P::CRUISE_SPEED),
            wp_radius_m: self.params.get(P::WP_RADIUS),
            loiter_radius_m: self.cfg.loiter_radius_m,
        };
        let mut ctx = super::modes::ModeContext {
            time_s: self.time_s,
            operator,
            pose: self.pose(),
            home: self.home,
            speeds,
            cascade: self.cascade.config(),
            nav: &mut self.nav,
            state: &mut self.mode_state,
        };
        let demand = self.mode.demand(&mut ctx);
        if self.mode.is_autonomous() {
            self.after_nav();
        }
        demand
    }

    /// Carry out what navigation asked for, and tell the operator.
    fn after_nav(&mut self) {
        for v in std::mem::take(&mut self.nav.speed_events) {
            let _ = self.change_speed(v);
        }
        for h in std::mem::take(&mut self.nav.home_events) {
            let _ = self.set_home(h);
        }
        for e in std::mem::take(&mut self.nav.events) {
            match e {
                NavEvent::Reached(n) => self.announce(Announcement::WaypointReached(n)),
                NavEvent::Passed { seq, miss_m } => {
                    self.announce(Announcement::WaypointPassed { seq, miss_m })
                }
                NavEvent::Complete => self.announce(Announcement::MissionComplete),
                NavEvent::Current(_) => {}
                NavEvent::LeftCorridor { seq, breach, at } => {
                    let action = self.cfg.corridor_action;
                    self.announce(Announcement::LeftCorridor {
                        seq,
                        breach,
                        at,
                        action,
                    });
                    self.corridor_stops += 1;
                    match action {
                        CorridorAction::Report => {}
                        CorridorAction::Hold => {
                            let _ = self.set_mode(Mode::Hold);
                        }
                        CorridorAction::Rtl => {
                            if self.set_mode(Mode::Rtl).is_err() {
                                let _ = self.set_mode(Mode::Hold);
                            }
                        }
                    }
                }
            }
            self.nav_events.push(e);
        }
    }

    /// Board disconnected (the link layer noticed).
    pub fn board_lost(&mut self) {
        self.board.connected = false;
    }

    pub fn snapshot(&self) -> Snapshot {
        let s = self.cascade.state();
        let (north_m, east_m, yaw_rad) = self.local_pose();
        Snapshot {
            time_s: self.time_s,
            mode: self.mode,
            armed: self.armed,
            position: self.position(),
            north_m,
            east_m,
            yaw_rad,
            yaw_rate_ccw_rps: s.yaw_rate_ccw_rps,
            speed_mps: s.speed_mps,
            steer_rad: self.last_steer_rad,
            home: self.home,
            origin: self.frame.origin(),
            board: self.board,
            output: *self.cascade.last(),
            left_distance_m: s.left_distance_m,
            right_distance_m: s.right_distance_m,
            gnss: self.last_fix,
            truth: self.truth,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(t: f64) -> SensorSample {
        SensorSample {
            time_s: t,
            left_counts: 0,
            right_counts: 0,
            steer_angle_rad: 0.0,
            bus_voltage_v: 48.0,
            ..Default::default()
        }
    }

    #[test]
    fn refuses_to_arm_without_board() {
        let mut ap = Autopilot::new(ParamStore::new(), GeoPoint::new(0.0, 0.0, 0.0), 0.0);
        ap.step(0.0, None);
        let err = ap.arm(false).unwrap_err();
        assert!(err.to_string().starts_with("PreArm: motor board"), "{err}");
        assert!(!ap.armed());
        // Forced arming overrides.
        ap.arm(true).unwrap();
        assert!(ap.armed());
    }

    /// An autopilot in the ideal world, armed, in GUIDED.
    fn armed_in_guided() -> Autopilot {
        let mut ap = Autopilot::new(
            crate::params::World::Ideal.params(),
            GeoPoint::new(0.0, 0.0, 0.0),
            0.0,
        );
        ap.step(0.0, Some(&sample(0.0)));
        ap.arm(false).unwrap();
        ap.set_mode(Mode::Guided).unwrap();
        ap
    }

    /// FS_EKF_ACTION 3: the failsafe holds, its clearing resumes the mode
    /// it stopped; an operator's mode change in between is the last word.
    #[test]
    fn hold_then_resume_goes_on_unless_the_operator_changed_mode() {
        use crate::vehicle::failsafe::{Event, Reason};
        let lost = || Event::Triggered {
            kind: FsKind::Estimate,
            action: FsAction::HoldThenResume,
            reason: Reason::EstimateLost,
        };
        let back = || Event::Cleared {
            kind: FsKind::Estimate,
        };
        let mut ap = armed_in_guided();
        ap.act_on_failsafes(vec![lost()]);
        assert_eq!(ap.mode(), Mode::Hold);
        assert!(ap.resume_pending());
        let _ = ap.drain_announcements().count();
        ap.act_on_failsafes(vec![back()]);
        assert_eq!(ap.mode(), Mode::Guided);
        assert!(!ap.resume_pending());
        assert!(ap
            .drain_announcements()
            .any(|a| a.to_string() == "Resuming GUIDED"));
        // The operator takes MANUAL while it holds: it stays MANUAL.
        ap.act_on_failsafes(vec![lost()]);
        assert!(ap.resume_pending());
        ap.set_mode(Mode::Manual).unwrap();
        assert!(!ap.resume_pending());
        ap.act_on_failsafes(vec![back()]);
        assert_eq!(ap.mode(), Mode::Manual);
        // Disarmed while it holds: nothing resumes.
        ap.set_mode(Mode::Guided).unwrap();
        ap.act_on_failsafes(vec![lost()]);
        ap.disarm(true).unwrap();
        ap.act_on_failsafes(vec![back()]);
        assert_eq!(ap.mode(), Mode::Hold);
    }

    /// Issue 15 item 1: a speed set in GUIDED carried into AUTO.
    #[test]
    fn a_mode_change_drops_the_speed_override() {
        let mut ap = armed_in_guided();
        ap.change_speed(3.0).unwrap();
        assert_eq!(ap.speed_override_mps(), Some(3.0));
        assert_eq!(ap.cruise_speed(), 3.0);
        // Setting the mode it is already in is no change.
        ap.set_mode(Mode::Guided).unwrap();
        assert_eq!(ap.speed_override_mps(), Some(3.0));
        ap.set_mode(Mode::Hold).unwrap();
        assert_eq!(ap.speed_override_mps(), None);
        let p = ParamStore::new();
        let default = if p.get(P::WP_SPEED) > 0.0 {
            p.get(P::WP_SPEED)
        } else {
            p.get(P::CRUISE_SPEED)
        };
        assert_eq!(ap.cruise_speed(), default);
        assert!(default < 3.0);
    }

    /// Issue 15 item 8: a mission across a pole is refused in AUTO, with
    /// the reason, instead of being driven as a curve.
    #[test]
    fn auto_refuses_a_mission_across_a_pole() {
        let home = GeoPoint::new(89.8, 0.0, 0.0);
        let mut ap = Autopilot::new(crate::params::World::Ideal.params(), home, 0.0);
        ap.step(0.0, Some(&sample(0.0)));
        ap.load_mission(vec![
            MissionItem::waypoint(89.8, 0.0),
            MissionItem::waypoint(89.8, 180.0),
        ]);
        ap.arm(false).unwrap();
        let _ = ap.drain_announcements().count();
        let err = ap.set_mode(Mode::Auto).unwrap_err();
        assert_eq!(
            err.to_string(),
            "Mode change to AUTO refused: the leg to item 1 passes 0.0 km from the North pole (closer than 10 km is not driven)"
        );
        assert_ne!(ap.mode(), Mode::Auto);
        assert!(ap
            .drain_announcements()
            .any(|t| t.to_string().contains("North pole")));
        // The same mission 100 km from the pole is driven.
        let mut ok = Autopilot::new(
            crate::params::World::Ideal.params(),
            GeoPoint::new(89.0, 0.0, 0.0),
            0.0,
        );
        ok.step(0.0, Some(&sample(0.0)));
        ok.load_mission(vec![
            MissionItem::waypoint(89.0, 0.0),
            MissionItem::waypoint(89.0001, 0.0),
        ]);
        ok.arm(false).unwrap();
        ok.set_mode(Mode::Auto).unwrap();
    }

    #[test]
    fn arms_with_board_and_drives_in_manual() {
        let mut ap = Autopilot::new(ParamStore::new(), GeoPoint::new(0.0, 0.0, 0.0), 0.0);
        ap.step(0.0, Some(&sample(0.0)));
        ap.arm(false).unwrap();
        ap.operator_input(0.5, 0.25);
        let act = ap.step(0.05, Some(&sample(0.05)));
        assert_eq!(
            act,
            Actuation {
                duty: 0.5,
                steer_cmd: 0.25
            }
        );
        // Stale operator input stops the motors.
        let act = ap.step(5.0, Some(&sample(5.0)));
        assert_eq!(act.duty, 0.0);
    }

    #[test]
    fn smith_loop_needs_the_top_speed_inside_the_linear_range() {
        let mut ap = Autopilot::new(ParamStore::new(), GeoPoint::new(0.0, 0.0, 0.0), 0.0);
        ap.step(0.0, Some(&sample(0.0)));
        ap.set_param(P::VEL_SMITH as usize, 1.0).unwrap();
        // Defaults: 4 m/s needs 11 + 3/0.3 = 21 V, exactly the linear top.
        assert!(
            ap.prearm_failures().is_empty(),
            "{:?}",
            ap.prearm_failures()
        );
        ap.set_param(P::VEL_LIN_MAX_V as usize, 18.0).unwrap();
        let f = ap.prearm_failures();
        assert!(
            f.iter().any(|r| r
                .to_string()
                .contains("needs 21.0 V, above VEL_LIN_MAX_V 18.0 V")),
            "{f:?}"
        );
        ap.set_param(P::VEL_SPEED_MAX as usize, 3.0).unwrap();
        assert!(ap.prearm_failures().is_empty());
    }

    #[test]
    fn stale_board_stops_motors() {
        let mut ap = Autopilot::new(ParamStore::new(), GeoPoint::new(0.0, 0.0, 0.0), 0.0);
        ap.step(0.0, Some(&sample(0.0)));
        ap.arm(false).unwrap();
        ap.operator_input(0.5, 0.0);
        assert_eq!(ap.step(0.05, Some(&sample(0.05))).duty, 0.5);
        ap.operator_input(0.5, 0.0);
        assert_eq!(ap.step(0.7, None).duty, 0.0);
        assert!(!ap.board_healthy());
    }

    #[test]
    fn param_change_reaches_the_loop() {
        let mut ap = Autopilot::new(ParamStore::new(), GeoPoint::new(0.0, 0.0, 0.0), 0.0);
        ap.set_param(P::VEL_KP as usize, 3.0).unwrap();
        assert_eq!(ap.cascade().config().velocity.kp, 3.0);
        assert!(ap.take_params_dirty());
        assert!(ap.set_param(P::VEL_KP as usize, f64::NAN).is_err());
    }

    /// The autopilot on the simulated rover, in lockstep at the loop period.
    fn run(
        ap: &mut Autopilot,
        sim: &mut crate::sim::RoverSim,
        act: &mut Actuation,
        t: &mut f64,
        seconds: f64,
        mut each: impl FnMut(&Autopilot),
    ) {
        for _ in 0..(seconds / 0.05).round() as usize {
            let sensors = sim.step(act, 0.05);
            *t += 0.05;
            *act = ap.step(*t, Some(&sensors));
            each(ap);
        }
    }

    #[test]
    fn experiment_runs_armed_only_and_returns_to_hold() {
        use crate::vehicle::experiment::{ExperimentKind, ExperimentSpec, Phase};
        let params = crate::params::World::Ideal.params();
        let mut sim =
            crate::sim::RoverSim::new(crate::sim::SimConfig::from_params(&params)).unwrap();
        let mut ap = Autopilot::new(params, GeoPoint::new(0.0, 0.0, 0.0), 0.0);
        let (mut act, mut t) = (Actuation::default(), 0.0);
        run(&mut ap, &mut sim, &mut act, &mut t, 0.2, |_| {});
        let spec = ExperimentSpec {
            kind: ExperimentKind::Step,
            amplitude_v: 3.0,
            frequency_hz: 0.0,
            duration_s: 10.0,
            operating_v: 11.0,
            offset_v: 0.0,
            settle_s: 10.0,
        };
        let err = ap.start_experiment(spec).unwrap_err();
        assert!(err.to_string().contains("not armed"), "{err}");
        assert!(ap
            .drain_announcements()
            .any(|m| m.to_string().contains("not armed")));
        assert!(ap.experiment_phase().is_none());
        ap.arm(false).unwrap();
        ap.set_mode(Mode::Hold).unwrap();
        ap.start_experiment(spec).unwrap();
        assert_eq!(ap.mode(), Mode::Manual);
        // Settles at 11 V (1 m/s), then the +3 V step: 1.9 m/s.
        let mut seen_settle = false;
        run(&mut ap, &mut sim, &mut act, &mut t, 9.9, |ap| {
            seen_settle |= ap.experiment_phase() == Some(Phase::Settle);
        });
        assert!(seen_settle);
        assert!((act.duty * 48.0 - 11.0).abs() < 1e-9, "duty {}", act.duty);
        assert!((ap.cascade().state().speed_mps - 1.0).abs() < 0.03);
        run(&mut ap, &mut sim, &mut act, &mut t, 9.8, |_| {});
        assert_eq!(ap.experiment_phase(), Some(Phase::Excite));
        assert!((act.duty * 48.0 - 14.0).abs() < 1e-9);
        let v = ap.cascade().state().speed_mps;
        assert!((v - 1.9).abs() < 0.05, "{v}");
        // Completion: HOLD, stopping.
        run(&mut ap, &mut sim, &mut act, &mut t, 0.5, |_| {});
        assert!(ap.experiment_phase().is_none());
        assert_eq!(ap.mode(), Mode::Hold);
        assert!(ap
            .drain_announcements()
            .any(|m| m.to_string() == "Experiment complete"));
        run(&mut ap, &mut sim, &mut act, &mut t, 10.0, |_| {});
        assert!(ap.cascade().state().speed_mps.abs() < 0.1);

        // A speed limit below the step's 1.9 m/s aborts to HOLD.
        ap.set_param(P::EXP_SPEED_MAX as usize, 1.5).unwrap();
        let _ = ap.drain_announcements().count();
        ap.start_experiment(spec).unwrap();
        let mut aborted_at = None;
        run(&mut ap, &mut sim, &mut act, &mut t, 20.0, |ap| {
            if aborted_at.is_none() && ap.mode() == Mode::Hold {
                aborted_at = Some(ap.cascade().state().speed_mps);
            }
        });
        let v = aborted_at.expect("aborted");
        assert!(v > 1.5 && v < 1.6, "aborted at {v}");
        assert!(
            ap.drain_announcements()
                .any(|m| m.severity() == Severity::Critical
                    && m.to_string().contains("EXP_SPEED_MAX"))
        );
        // A mode change stops it too; an impossible one is refused.
        ap.start_experiment(spec).unwrap();
        ap.set_mode(Mode::Hold).unwrap();
        run(&mut ap, &mut sim, &mut act, &mut t, 0.1, |_| {});
        assert!(ap.experiment_phase().is_none());
        let mut bad = spec;
        bad.amplitude_v = 60.0;
        assert!(ap
            .start_experiment(bad)
            .unwrap_err()
            .to_string()
            .contains("outside"));
    }
}
