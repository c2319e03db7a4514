//! Failsafe monitors, as plain state machines fed once per tick. Each one
//! watches one thing (GCS heartbeats, encoders, stall, battery, operator
//! input, the geofence), raises an event on trigger and on recovery, and says what the
//! autopilot should do; the autopilot carries the action out and reports it.
//! The motor board's monitor is fed by the autopilot from the board link's
//! report ([`Failsafes::board`]) rather than from [`Inputs`], since the
//! link decides what a lost board is (`docs/motor-board-protocol.md` §15).

use crate::vehicle::Mode;

/// What a failsafe asks for, with ArduPilot Rover's action numbers
/// (`FS_ACTION`, `BATT_FS_*_ACT`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Action {
    None,
    Rtl,
    Hold,
    /// SmartRTL; RTL if its path is unusable, HOLD if RTL is impossible too.
    SmartRtl,
    /// SmartRTL; HOLD if its path is unusable.
    SmartRtlOrHold,
    Disarm,
    /// HOLD, and once the failsafe clears the autonomous mode it stopped
    /// goes on (unless the operator changed mode meanwhile): a rover that
    /// loses its position under trees waits for it instead of giving up.
    HoldThenResume,
}

impl Action {
    pub fn from_param(v: f64) -> Action {
        match v as i64 {
            1 => Action::Rtl,
            2 => Action::Hold,
            3 => Action::SmartRtl,
            4 => Action::SmartRtlOrHold,
            5 => Action::Disarm,
            _ => Action::None,
        }
    }
}

/// Which failsafe.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Kind {
    Gcs,
    /// A wheel encoder fault; the text says which.
    Encoder,
    Stall,
    BatteryLow,
    BatteryCritical,
    OperatorInput,
    /// About to leave the allowed area (the circle around home, the
    /// inclusion zones) or to enter an exclusion zone.
    Fence,
    /// The position estimate is no longer usable (GNSS lost too long, or
    /// its error too large) while navigating on it.
    Estimate,
    /// The motor board, healthy before, is not any more (or was lost and
    /// came back between two ticks).
    Board,
}

impl Kind {
    pub fn name(self) -> &'static str {
        match self {
            Kind::Gcs => "GCS link lost",
            Kind::Encoder => "Encoder fault",
            Kind::Stall => "Stall",
            Kind::BatteryLow => "Battery low",
            Kind::BatteryCritical => "Battery critical",
            Kind::OperatorInput => "Operator input lost",
            Kind::Fence => "Geofence breach",
            Kind::Estimate => "Position estimate lost",
            Kind::Board => "Motor board lost",
        }
    }
}

/// Why a failsafe triggered, as the monitor saw it: typed here, turned into
/// the operator's text (`Display`) only where the message is sent.
#[derive(Debug, Clone, PartialEq)]
pub enum Reason {
    /// No GCS heartbeat for the timeout (s).
    GcsSilent {
        timeout_s: f64,
    },
    Encoder(EncoderFault),
    /// Throttle (fraction) with no motion for `for_s`.
    Stalled {
        duty: f64,
        for_s: f64,
    },
    /// The driven front wheel turns (its Hall speed, m/s) while the free
    /// rear wheels stand still, for `for_s`: it spins on the ground (or
    /// both rear encoders are lost).
    WheelSpin {
        drive_mps: f64,
        for_s: f64,
    },
    BatteryBelow {
        voltage_v: f64,
        limit_v: f64,
    },
    /// No MANUAL_CONTROL / RC override for the timeout (s).
    OperatorSilent {
        timeout_s: f64,
    },
    FenceBreach {
        check: FenceCheck,
        margin_m: f64,
    },
    EstimateLost,
    /// The board link's own account of the loss.
    Board(BoardFault),
}

/// What the board link said when the board failsafe was raised.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum BoardFault {
    /// A connected board was given up.
    Lost(crate::board::link::LostReason),
    /// The link reports another problem (faults, a protocol mismatch, …).
    Problem(crate::board::link::LinkProblem),
    /// Unhealthy, with no account from the link.
    Unhealthy,
}

impl std::fmt::Display for BoardFault {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            BoardFault::Lost(why) => write!(f, "{why}"),
            BoardFault::Problem(p) => write!(f, "{p}"),
            BoardFault::Unhealthy => f.write_str("unhealthy"),
        }
    }
}

impl std::fmt::Display for Reason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Reason::GcsSilent { timeout_s } => write!(f, "no heartbeat for {timeout_s:.0} s"),
            Reason::Encoder(e) => e.fmt(f),
            Reason::Stalled { duty, for_s } => write!(
                f,
                "throttle {:.0} % but no motion for {for_s:.1} s",
                duty.abs() * 100.0
            ),
            Reason::WheelSpin { drive_mps, for_s } => write!(
                f,
                "front wheel turning at {drive_mps:.1} m/s but the rear wheels still for {for_s:.1} s: traction lost"
            ),
            Reason::BatteryBelow { voltage_v, limit_v } => {
                write!(f, "{voltage_v:.1} V below {limit_v:.1} V")
            }
            Reason::OperatorSilent { timeout_s } => {
                write!(f, "no MANUAL_CONTROL / RC override for {timeout_s:.1} s")
            }
            Reason::FenceBreach { check, margin_m } => {
                f.write_str(&check.boundary.where_text(check.room_m))?;
                if check.room_m >= 0.0 {
                    write!(
                        f,
                        ", stopping takes {:.1} m, FENCE_MARGIN {margin_m:.1} m",
                        check.stop_m
                    )?;
                }
                Ok(())
            }
            Reason::EstimateLost => f.write_str("GNSS lost or position error too large"),
            Reason::Board(why) => write!(f, "{why}"),
        }
    }
}

/// Which fence boundary a check is about.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FenceBoundary {
    /// The circle of `FENCE_RADIUS` around home; the rover is
    /// `distance_m` from home.
    HomeCircle { distance_m: f64, radius_m: f64 },
    /// An uploaded zone, by its first item in the fence list.
    Zone {
        item: usize,
        inclusion: bool,
        polygon: bool,
    },
}

impl FenceBoundary {
    /// "inclusion polygon (fence item 0)".
    pub fn zone_name(&self) -> String {
        match *self {
            FenceBoundary::HomeCircle { radius_m, .. } => {
                format!("circle around home (FENCE_RADIUS {radius_m:.1} m)")
            }
            FenceBoundary::Zone {
                item,
                inclusion,
                polygon,
            } => format!(
                "{} {} (fence item {item})",
                if inclusion { "inclusion" } else { "exclusion" },
                if polygon { "polygon" } else { "circle" }
            ),
        }
    }

    /// Where the rover is relative to the boundary, `room_m` from leaving
    /// the allowed side (negative: beyond it).
    pub fn where_text(&self, room_m: f64) -> String {
        match *self {
            FenceBoundary::HomeCircle {
                distance_m,
                radius_m,
            } => format!("{distance_m:.1} m from home, FENCE_RADIUS {radius_m:.1} m"),
            FenceBoundary::Zone { inclusion, .. } if room_m < 0.0 => format!(
                "{:.1} m {} the {}",
                -room_m,
                if inclusion { "outside" } else { "inside" },
                self.zone_name()
            ),
            FenceBoundary::Zone { .. } => {
                format!("{room_m:.1} m from the edge of the {}", self.zone_name())
            }
        }
    }
}

/// The fence as the vehicle measured it in one tick, against the boundary
/// with the least room ahead.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FenceCheck {
    /// Least room at the position now (m; negative: beyond a boundary).
    pub room_m: f64,
    /// Least room on the way to where the rover would stop if it braked
    /// now (m; 0 if that way meets a boundary).
    pub room_ahead_m: f64,
    /// The stopping distance at the current speed (m).
    pub stop_m: f64,
    pub boundary: FenceBoundary,
}

/// A failsafe changed state.
#[derive(Debug, Clone, PartialEq)]
pub enum Event {
    Triggered {
        kind: Kind,
        action: Action,
        reason: Reason,
    },
    Cleared {
        kind: Kind,
    },
}

/// FS_GCS_ENABLE, ArduPilot Rover's numbers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GcsFailsafe {
    /// 0: no failsafe on a silent ground station.
    Off,
    /// 1: the failsafe action when it falls silent.
    On,
    /// 2: as 1, but a mission in AUTO carries on.
    ContinueInAuto,
}

impl GcsFailsafe {
    /// The parameter's value (the table keeps it in 0 … 2; anything else
    /// is taken as on, the safe side).
    pub fn from_param(v: f64) -> Self {
        match v as i64 {
            0 => GcsFailsafe::Off,
            2 => GcsFailsafe::ContinueInAuto,
            _ => GcsFailsafe::On,
        }
    }
}

/// Monitor settings, from parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Config {
    /// FS_GCS_ENABLE.
    pub gcs_enable: GcsFailsafe,
    pub gcs_timeout_s: f64,
    pub action: Action,
    pub encoder_enable: bool,
    /// Fastest believable wheel speed (m/s).
    pub encoder_max_speed_mps: f64,
    pub stall_enable: bool,
    pub stall_time_s: f64,
    pub batt_low_v: f64,
    pub batt_crit_v: f64,
    pub batt_low_action: Action,
    pub batt_crit_action: Action,
    pub batt_time_s: f64,
    pub operator_timeout_s: f64,
    pub track_m: f64,
    pub wheelbase_m: f64,
    pub fence_enable: bool,
    /// ArduPilot's `FENCE_TYPE` bits: [`FENCE_CIRCLE`] and [`FENCE_POLYGON`].
    pub fence_type: u8,
    pub fence_radius_m: f64,
    /// A breach is declared when the rover would stop closer than this to
    /// a boundary (m).
    pub fence_margin_m: f64,
    pub fence_action: Action,
    /// The estimate-lost monitor is on (`EK3_ENABLE` 1, `FS_EKF_ACTION` not 0).
    pub ekf_enable: bool,
    pub ekf_action: Action,
}

/// What the encoder check found (the text goes to the operator).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum EncoderFault {
    /// A wheel speed no rover of this kind reaches (or not a number).
    ImpossibleSpeed {
        left_mps: f64,
        right_mps: f64,
    },
    LeftNotCounting,
    RightNotCounting,
    /// A left/right difference the steering angle does not explain.
    Disagree {
        left_mps: f64,
        right_mps: f64,
        steer_rad: f64,
    },
}

impl EncoderFault {
    /// Counts at once; the others must persist for `ENCODER_CONFIRM_S`.
    pub fn is_immediate(&self) -> bool {
        matches!(self, EncoderFault::ImpossibleSpeed { .. })
    }
}

impl std::fmt::Display for EncoderFault {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match *self {
            EncoderFault::ImpossibleSpeed {
                left_mps,
                right_mps,
            } => write!(
                f,
                "impossible wheel speed (left {left_mps:.1} m/s, right {right_mps:.1} m/s)"
            ),
            EncoderFault::LeftNotCounting => f.write_str("left wheel encoder not counting"),
            EncoderFault::RightNotCounting => f.write_str("right wheel encoder not counting"),
            EncoderFault::Disagree {
                left_mps,
                right_mps,
                steer_rad,
            } => write!(
                f,
                "wheels disagree (left {left_mps:.2} m/s, right {right_mps:.2} m/s at {:.0}° steering)",
                steer_rad.to_degrees()
            ),
        }
    }
}

/// `FENCE_TYPE` bit of the circle around home (ArduPilot's numbering).
pub const FENCE_CIRCLE: u8 = 2;
/// `FENCE_TYPE` bit of the uploaded inclusion and exclusion zones.
pub const FENCE_POLYGON: u8 = 4;
/// A breach clears once the rover is this much further from the boundary
/// than `FENCE_MARGIN` (m), so a rover driving along the edge does not flap.
pub const FENCE_HYSTERESIS_M: f64 = 1.0;

impl Config {
    /// The circle around home is enforced (on, with its bit, a radius).
    pub fn fence_circle(&self) -> bool {
        self.fence_enable && self.fence_type & FENCE_CIRCLE != 0 && self.fence_radius_m > 0.0
    }

    /// The uploaded zones are enforced (on, with the polygon bit).
    pub fn fence_polygon(&self) -> bool {
        self.fence_enable && self.fence_type & FENCE_POLYGON != 0
    }
}

/// What the monitors look at, each tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Inputs {
    pub now_s: f64,
    pub armed: bool,
    pub mode: Mode,
    pub last_gcs_heartbeat_s: Option<f64>,
    /// Time of the last operator input (MANUAL_CONTROL / RC override).
    pub last_operator_s: Option<f64>,
    /// A fresh encoder sample arrived this tick.
    pub fresh_sample: bool,
    pub left_mps: f64,
    pub right_mps: f64,
    pub steer_rad: f64,
    /// Duty commanded on the previous tick, in [−1, 1].
    pub duty_cmd: f64,
    /// The driven wheel's rim speed from the board's Hall sensors (m/s),
    /// when it measures it.
    pub drive_mps: Option<f64>,
    pub bus_voltage_v: Option<f64>,
    /// The fence measured this tick (`None`: nothing is enforced).
    pub fence: Option<FenceCheck>,
    /// The position estimate is usable (aligned, recent GNSS, small error).
    pub estimate_usable: bool,
}

/// How long a condition must hold before it counts.
const ENCODER_CONFIRM_S: f64 = 0.5;
/// A wheel counts as stopped below this, moving above `MOVING` (m/s).
const STOPPED_MPS: f64 = 0.02;
const MOVING_MPS: f64 = 0.3;
/// Duty above which a stall is suspected.
const STALL_DUTY: f64 = 0.15;
/// The board failsafe clears after the board has been healthy this long
/// (s), so that a loss the link recovers from at once is still seen as
/// CRITICAL in a heartbeat, and a flaky cable does not flap.
pub const BOARD_CLEAR_S: f64 = 1.0;

#[derive(Debug, Clone, Default)]
pub struct Failsafes {
    active: Vec<Kind>,
    gcs_seen: bool,
    /// Since when an encoder fault has been seen (it must persist).
    encoder_since: Option<f64>,
    stall_since: Option<f64>,
    low_since: Option<f64>,
    crit_since: Option<f64>,
    batt_ok_since: Option<f64>,
    operator_seen_armed: bool,
    fence_breaches: u16,
    fence_breach_s: Option<f64>,
    /// The board has been healthy once (before, an absent board is only a
    /// pre-arm failure).
    board_seen: bool,
    board_ok_since: Option<f64>,
}

impl Failsafes {
    pub fn new() -> Self {
        Self::default()
    }

    pub fn is_active(&self, k: Kind) -> bool {
        self.active.contains(&k)
    }

    pub fn any_active(&self) -> bool {
        !self.active.is_empty()
    }

    pub fn active(&self) -> &[Kind] {
        &self.active
    }

    /// Geofence breaches since boot, and the time of the last (FENCE_STATUS).
    pub fn fence_breaches(&self) -> (u16, Option<f64>) {
        (self.fence_breaches, self.fence_breach_s)
    }

    /// Raise or clear `k`. The reason is only made when the failsafe
    /// actually triggers (a board's carries text), so that a steady tick
    /// allocates nothing.
    fn set(
        &mut self,
        k: Kind,
        on: bool,
        action: Action,
        reason: impl FnOnce() -> Reason,
        out: &mut Vec<Event>,
    ) {
        let was = self.is_active(k);
        if on && !was {
            self.active.push(k);
            out.push(Event::Triggered {
                kind: k,
                action,
                reason: reason(),
            });
        } else if !on && was {
            self.active.retain(|x| *x != k);
            out.push(Event::Cleared { kind: k });
        }
    }

    /// Clear `k` if it is raised.
    fn clear(&mut self, k: Kind, out: &mut Vec<Event>) {
        if self.is_active(k) {
            self.active.retain(|x| *x != k);
            out.push(Event::Cleared { kind: k });
        }
    }

    /// Forget per-drive state (on arming).
    pub fn on_arm(&mut self) {
        self.operator_seen_armed = false;
        self.stall_since = None;
        self.active.retain(|k| {
            matches!(
                k,
                Kind::Encoder
                    | Kind::BatteryLow
                    | Kind::BatteryCritical
                    | Kind::Gcs
                    | Kind::Fence
                    | Kind::Board
            )
        });
    }

    /// One tick. Returns what changed.
    pub fn update(&mut self, cfg: &Config, i: &Inputs) -> Vec<Event> {
        let mut ev = Vec::new();
        self.gcs(cfg, i, &mut ev);
        self.encoders(cfg, i, &mut ev);
        self.stall(cfg, i, &mut ev);
        self.battery(cfg, i, &mut ev);
        self.operator(cfg, i, &mut ev);
        self.fence(cfg, i, &mut ev);
        self.estimate(cfg, i, &mut ev);
        ev
    }

    /// The motor board at `now_s`: `healthy` as the link reports it now,
    /// `lost` if the link lost a connected board since the last report
    /// (even if it is healthy again). Raised once the board had been
    /// healthy; cleared after [`BOARD_CLEAR_S`] healthy without a new loss.
    /// Its action is always HOLD and disarm (the autopilot carries it out).
    pub fn board(
        &mut self,
        now_s: f64,
        healthy: bool,
        lost: bool,
        detail: impl FnOnce() -> BoardFault,
    ) -> Vec<Event> {
        let mut ev = Vec::new();
        if healthy && !lost {
            self.board_seen = true;
            if self.is_active(Kind::Board) {
                let since = *self.board_ok_since.get_or_insert(now_s);
                if now_s - since >= BOARD_CLEAR_S - 1e-9 {
                    self.board_ok_since = None;
                    self.clear(Kind::Board, &mut ev);
                }
            }
        } else {
            self.board_ok_since = None;
            if self.board_seen {
                self.set(
                    Kind::Board,
                    true,
                    Action::Disarm,
                    || Reason::Board(detail()),
                    &mut ev,
                );
            }
            if healthy {
                // Lost and back between two ticks: the clearing time starts now.
                self.board_ok_since = Some(now_s);
            }
        }
        ev
    }

    /// The estimate stops being usable while the vehicle navigates on it
    /// (armed in AUTO, GUIDED or RTL). Once raised it stays until the
    /// estimate is usable again, whatever mode its action chose.
    fn estimate(&mut self, cfg: &Config, i: &Inputs, ev: &mut Vec<Event>) {
        let navigating = i.armed && i.mode.is_autonomous();
        let lost =
            cfg.ekf_enable && !i.estimate_usable && (navigating || self.is_active(Kind::Estimate));
        self.set(
            Kind::Estimate,
            lost,
            cfg.ekf_action,
            || Reason::EstimateLost,
            ev,
        );
    }

    /// The fence: a breach is declared when the way to where the rover
    /// would stop, braking now, comes within `fence_margin_m` of a boundary,
    /// so that the action (a stop, a return) starts before the line. The
    /// action is taken once, on the trigger: the operator can then take
    /// over and drive back, and a new breach counts only after the rover is
    /// clear of the boundary again (ArduPilot's manual recovery).
    fn fence(&mut self, cfg: &Config, i: &Inputs, ev: &mut Vec<Event>) {
        let Some(c) = i
            .fence
            .filter(|c| !c.room_m.is_nan() && !c.room_ahead_m.is_nan())
        else {
            self.clear(Kind::Fence, ev);
            return;
        };
        let margin = cfg.fence_margin_m.max(0.0);
        let breached = if self.is_active(Kind::Fence) {
            c.room_ahead_m < margin + FENCE_HYSTERESIS_M
        } else {
            c.room_ahead_m < margin
        };
        if breached && !self.is_active(Kind::Fence) {
            self.fence_breaches = self.fence_breaches.saturating_add(1);
            self.fence_breach_s = Some(i.now_s);
        }
        let reason = || Reason::FenceBreach {
            check: c,
            margin_m: margin,
        };
        self.set(Kind::Fence, breached, cfg.fence_action, reason, ev);
    }

    fn gcs(&mut self, cfg: &Config, i: &Inputs, ev: &mut Vec<Event>) {
        if i.last_gcs_heartbeat_s.is_some() {
            // The failsafe arms itself only once a GCS has been heard.
            self.gcs_seen = true;
        }
        let lost = cfg.gcs_enable != GcsFailsafe::Off
            && self.gcs_seen
            && i.last_gcs_heartbeat_s
                .is_some_and(|t| i.now_s - t > cfg.gcs_timeout_s);
        let action = if cfg.gcs_enable == GcsFailsafe::ContinueInAuto && i.mode == Mode::Auto {
            Action::None
        } else {
            cfg.action
        };
        let reason = || Reason::GcsSilent {
            timeout_s: cfg.gcs_timeout_s,
        };
        self.set(Kind::Gcs, lost, action, reason, ev);
    }

    fn encoders(&mut self, cfg: &Config, i: &Inputs, ev: &mut Vec<Event>) {
        if !cfg.encoder_enable {
            self.encoder_since = None;
            self.clear(Kind::Encoder, ev);
            return;
        }
        if !i.fresh_sample {
            return;
        }
        let (l, r) = (i.left_mps, i.right_mps);
        let fault = if !l.is_finite()
            || !r.is_finite()
            || l.abs() > cfg.encoder_max_speed_mps
            || r.abs() > cfg.encoder_max_speed_mps
        {
            Some(EncoderFault::ImpossibleSpeed {
                left_mps: l,
                right_mps: r,
            })
        } else if l.abs() < STOPPED_MPS && r.abs() > MOVING_MPS {
            Some(EncoderFault::LeftNotCounting)
        } else if r.abs() < STOPPED_MPS && l.abs() > MOVING_MPS {
            Some(EncoderFault::RightNotCounting)
        } else {
            // Left/right difference the steering angle does not explain:
            // V_R − V_L = ω d with ω = Vx tan δ / L (CCW positive, δ left positive).
            let vx = 0.5 * (l + r);
            let expected = vx * i.steer_rad.tan() * cfg.track_m / cfg.wheelbase_m.max(0.1);
            let diff = r - l;
            let tol = 0.3 + 0.3 * vx.abs();
            if (diff - expected).abs() > tol && vx.abs() > MOVING_MPS {
                Some(EncoderFault::Disagree {
                    left_mps: l,
                    right_mps: r,
                    steer_rad: i.steer_rad,
                })
            } else {
                None
            }
        };
        match fault {
            Some(f) => {
                let since = *self.encoder_since.get_or_insert(i.now_s);
                // An impossible speed counts at once; the others must persist.
                let confirmed = f.is_immediate() || i.now_s - since >= ENCODER_CONFIRM_S;
                if confirmed {
                    self.set(Kind::Encoder, true, Action::Hold, || Reason::Encoder(f), ev);
                }
            }
            None => {
                self.encoder_since = None;
                // Recovery needs the vehicle at rest or both wheels agreeing again;
                // it is latched while armed so a flickering fault cannot restart a drive.
                if !i.armed {
                    self.clear(Kind::Encoder, ev);
                }
            }
        }
    }

    fn stall(&mut self, cfg: &Config, i: &Inputs, ev: &mut Vec<Event>) {
        let rear_still = (0.5 * (i.left_mps + i.right_mps)).abs() < 0.05;
        // With the drive's Hall speed, a wheel spinning on the ground is
        // told from a motor blocked, and found at any throttle.
        let spinning = i.drive_mps.filter(|v| v.abs() > MOVING_MPS);
        let stalled_now = cfg.stall_enable
            && i.armed
            && rear_still
            && (i.duty_cmd.abs() > STALL_DUTY || spinning.is_some());
        if stalled_now {
            let since = *self.stall_since.get_or_insert(i.now_s);
            if i.now_s - since >= cfg.stall_time_s {
                let reason = || match spinning {
                    Some(v) => Reason::WheelSpin {
                        drive_mps: v,
                        for_s: cfg.stall_time_s,
                    },
                    None => Reason::Stalled {
                        duty: i.duty_cmd,
                        for_s: cfg.stall_time_s,
                    },
                };
                self.set(Kind::Stall, true, Action::Hold, reason, ev);
            }
        } else {
            self.stall_since = None;
            // Cleared once the vehicle is no longer being driven into the
            // obstacle (or the wheel no longer spins).
            if (i.duty_cmd.abs() <= STALL_DUTY && i.drive_mps.is_none_or(|v| v.abs() <= MOVING_MPS))
                || !i.armed
            {
                self.clear(Kind::Stall, ev);
            }
        }
    }

    fn battery(&mut self, cfg: &Config, i: &Inputs, ev: &mut Vec<Event>) {
        let Some(v) = i.bus_voltage_v else {
            return;
        };
        let below = |limit: f64| limit > 0.0 && v < limit;
        let track = |since: &mut Option<f64>, on: bool| -> bool {
            if on {
                let s = *since.get_or_insert(i.now_s);
                i.now_s - s >= cfg.batt_time_s
            } else {
                *since = None;
                false
            }
        };
        let low = track(&mut self.low_since, below(cfg.batt_low_v));
        let crit = track(&mut self.crit_since, below(cfg.batt_crit_v));
        if low {
            self.set(
                Kind::BatteryLow,
                true,
                cfg.batt_low_action,
                || Reason::BatteryBelow {
                    voltage_v: v,
                    limit_v: cfg.batt_low_v,
                },
                ev,
            );
        }
        if crit {
            self.set(
                Kind::BatteryCritical,
                true,
                cfg.batt_crit_action,
                || Reason::BatteryBelow {
                    voltage_v: v,
                    limit_v: cfg.batt_crit_v,
                },
                ev,
            );
        }
        // Recovery with hysteresis: 0.5 V above the low threshold for the same time.
        let ok = cfg.batt_low_v <= 0.0 || v > cfg.batt_low_v + 0.5;
        if ok {
            let s = *self.batt_ok_since.get_or_insert(i.now_s);
            if i.now_s - s >= cfg.batt_time_s {
                self.clear(Kind::BatteryCritical, ev);
                self.clear(Kind::BatteryLow, ev);
            }
        } else {
            self.batt_ok_since = None;
        }
    }

    fn operator(&mut self, cfg: &Config, i: &Inputs, ev: &mut Vec<Event>) {
        let manual = matches!(i.mode, Mode::Manual | Mode::Steering);
        if !i.armed || !manual {
            self.operator_seen_armed = false;
            self.clear(Kind::OperatorInput, ev);
            return;
        }
        let fresh = i
            .last_operator_s
            .is_some_and(|t| i.now_s - t <= cfg.operator_timeout_s);
        if fresh {
            self.operator_seen_armed = true;
        }
        // Only input that was there and went away counts (without any, the
        // manual modes leave the motor off anyway).
        let lost = (self.operator_seen_armed || self.is_active(Kind::OperatorInput)) && !fresh;
        let reason = || Reason::OperatorSilent {
            timeout_s: cfg.operator_timeout_s,
        };
        self.set(Kind::OperatorInput, lost, Action::Hold, reason, ev);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::board::link::{LinkProblem, LostReason};

    /// The operator's texts come from the typed reasons, unchanged.
    #[test]
    fn the_gcs_failsafe_setting_is_decoded_once() {
        assert_eq!(GcsFailsafe::from_param(0.0), GcsFailsafe::Off);
        assert_eq!(GcsFailsafe::from_param(1.0), GcsFailsafe::On);
        assert_eq!(GcsFailsafe::from_param(2.0), GcsFailsafe::ContinueInAuto);
        // Outside the table's range: on, not off.
        assert_eq!(GcsFailsafe::from_param(7.0), GcsFailsafe::On);
    }

    #[test]
    fn reasons_read_as_the_operator_saw_them() {
        let cases = [
            (Reason::GcsSilent { timeout_s: 5.0 }, "no heartbeat for 5 s"),
            (
                Reason::Stalled {
                    duty: -0.42,
                    for_s: 2.0,
                },
                "throttle 42 % but no motion for 2.0 s",
            ),
            (
                Reason::BatteryBelow {
                    voltage_v: 39.04,
                    limit_v: 40.0,
                },
                "39.0 V below 40.0 V",
            ),
            (
                Reason::OperatorSilent { timeout_s: 1.5 },
                "no MANUAL_CONTROL / RC override for 1.5 s",
            ),
            (
                Reason::FenceBreach {
                    check: circle_at(51.26, 0.0),
                    margin_m: 2.0,
                },
                "51.3 m from home, FENCE_RADIUS 50.0 m",
            ),
            (
                Reason::FenceBreach {
                    check: FenceCheck {
                        room_m: 3.04,
                        room_ahead_m: 1.5,
                        stop_m: 1.54,
                        boundary: FenceBoundary::Zone {
                            item: 4,
                            inclusion: false,
                            polygon: true,
                        },
                    },
                    margin_m: 2.0,
                },
                "3.0 m from the edge of the exclusion polygon (fence item 4), \
                 stopping takes 1.5 m, FENCE_MARGIN 2.0 m",
            ),
            (
                Reason::FenceBreach {
                    check: FenceCheck {
                        room_m: -0.5,
                        room_ahead_m: -0.5,
                        stop_m: 0.0,
                        boundary: FenceBoundary::Zone {
                            item: 0,
                            inclusion: true,
                            polygon: false,
                        },
                    },
                    margin_m: 2.0,
                },
                "0.5 m outside the inclusion circle (fence item 0)",
            ),
            (
                Reason::EstimateLost,
                "GNSS lost or position error too large",
            ),
            (
                Reason::Encoder(EncoderFault::ImpossibleSpeed {
                    left_mps: 12.34,
                    right_mps: 0.0,
                }),
                "impossible wheel speed (left 12.3 m/s, right 0.0 m/s)",
            ),
            (
                Reason::Board(BoardFault::Lost(LostReason::TelemetryStale)),
                "telemetry stale",
            ),
            (
                Reason::Board(BoardFault::Lost(LostReason::PortClosed("EIO".into()))),
                "serial port closed",
            ),
            (
                Reason::Board(BoardFault::Problem(LinkProblem::Faults(
                    crate::board::protocol::FaultFlags::WATCHDOG_TRIPPED,
                ))),
                "faults WATCHDOG_TRIPPED",
            ),
            (Reason::Board(BoardFault::Unhealthy), "unhealthy"),
        ];
        for (reason, text) in cases {
            assert_eq!(reason.to_string(), text);
        }
    }

    fn cfg() -> Config {
        Config {
            gcs_enable: GcsFailsafe::On,
            gcs_timeout_s: 5.0,
            action: Action::Rtl,
            encoder_enable: true,
            encoder_max_speed_mps: 10.0,
            stall_enable: true,
            stall_time_s: 2.0,
            batt_low_v: 40.0,
            batt_crit_v: 36.0,
            batt_low_action: Action::Rtl,
            batt_crit_action: Action::Hold,
            batt_time_s: 2.0,
            operator_timeout_s: 1.5,
            track_m: 0.7,
            wheelbase_m: 1.0,
            fence_enable: false,
            fence_type: FENCE_CIRCLE,
            fence_radius_m: 50.0,
            fence_margin_m: 2.0,
            fence_action: Action::Rtl,
            ekf_enable: false,
            ekf_action: Action::Hold,
        }
    }

    fn inputs(t: f64) -> Inputs {
        Inputs {
            now_s: t,
            armed: true,
            mode: Mode::Auto,
            last_gcs_heartbeat_s: Some(0.0),
            last_operator_s: None,
            fresh_sample: true,
            left_mps: 1.0,
            right_mps: 1.0,
            steer_rad: 0.0,
            duty_cmd: 0.3,
            drive_mps: None,
            bus_voltage_v: Some(48.0),
            fence: None,
            estimate_usable: true,
        }
    }

    /// The circle of 50 m around home, `distance_m` from home, stopping
    /// in `stop_m` heading straight out.
    fn circle_at(distance_m: f64, stop_m: f64) -> FenceCheck {
        FenceCheck {
            room_m: 50.0 - distance_m,
            room_ahead_m: 50.0 - distance_m - stop_m,
            stop_m,
            boundary: FenceBoundary::HomeCircle {
                distance_m,
                radius_m: 50.0,
            },
        }
    }

    #[test]
    fn estimate_lost_while_navigating_holds_until_usable_again() {
        let c = Config {
            ekf_enable: true,
            ..cfg()
        };
        let mut f = Failsafes::new();
        // Not navigating (MANUAL): no failsafe.
        let ev = run(&mut f, &c, 0.0, 1.0, |t| Inputs {
            mode: Mode::Manual,
            estimate_usable: false,
            ..inputs(t)
        });
        assert!(ev.is_empty(), "{ev:?}");
        let ev = run(&mut f, &c, 1.0, 2.0, |t| Inputs {
            estimate_usable: false,
            ..inputs(t)
        });
        assert!(
            matches!(
                ev.as_slice(),
                [Event::Triggered {
                    kind: Kind::Estimate,
                    action: Action::Hold,
                    ..
                }]
            ),
            "{ev:?}"
        );
        // In HOLD now (its action): still lost, stays raised.
        let ev = run(&mut f, &c, 2.0, 3.0, |t| Inputs {
            mode: Mode::Hold,
            estimate_usable: false,
            ..inputs(t)
        });
        assert!(ev.is_empty() && f.is_active(Kind::Estimate));
        let ev = run(&mut f, &c, 3.0, 3.0, |t| Inputs {
            mode: Mode::Hold,
            ..inputs(t)
        });
        assert_eq!(
            ev,
            vec![Event::Cleared {
                kind: Kind::Estimate
            }]
        );
        // Off: nothing, however lost.
        let mut g = Failsafes::new();
        let ev = run(&mut g, &cfg(), 0.0, 2.0, |t| Inputs {
            estimate_usable: false,
            ..inputs(t)
        });
        assert!(ev.is_empty());
    }

    fn run(
        f: &mut Failsafes,
        c: &Config,
        from: f64,
        to: f64,
        mut make: impl FnMut(f64) -> Inputs,
    ) -> Vec<Event> {
        let mut all = Vec::new();
        let mut t = from;
        while t <= to + 1e-9 {
            all.extend(f.update(c, &make(t)));
            t += 0.05;
        }
        all
    }

    #[test]
    fn gcs_loss_triggers_after_timeout_only_once_a_gcs_was_seen() {
        let c = cfg();
        let mut f = Failsafes::new();
        let ev = run(&mut f, &c, 0.0, 4.9, |t| Inputs {
            last_gcs_heartbeat_s: None,
            ..inputs(t)
        });
        assert!(ev.is_empty(), "never heard a GCS: {ev:?}");
        let ev = run(&mut f, &c, 0.0, 4.95, inputs);
        assert!(ev.is_empty());
        let ev = run(&mut f, &c, 5.0, 5.2, inputs);
        assert_eq!(ev.len(), 1);
        assert!(matches!(
            ev[0],
            Event::Triggered {
                kind: Kind::Gcs,
                action: Action::Rtl,
                ..
            }
        ));
        let ev = f.update(
            &c,
            &Inputs {
                last_gcs_heartbeat_s: Some(5.25),
                ..inputs(5.25)
            },
        );
        assert_eq!(ev, vec![Event::Cleared { kind: Kind::Gcs }]);
        // Option 2 continues in AUTO.
        let c2 = Config {
            gcs_enable: GcsFailsafe::ContinueInAuto,
            ..c
        };
        let mut f = Failsafes::new();
        let ev = run(&mut f, &c2, 0.0, 6.0, inputs);
        assert!(matches!(
            ev[0],
            Event::Triggered {
                kind: Kind::Gcs,
                action: Action::None,
                ..
            }
        ));
    }

    #[test]
    fn encoder_faults_are_named() {
        let c = cfg();
        let mut f = Failsafes::new();
        let ev = run(&mut f, &c, 0.0, 0.4, |t| Inputs {
            left_mps: 0.0,
            ..inputs(t)
        });
        assert!(ev.is_empty(), "must persist 0.5 s first: {ev:?}");
        let ev = run(&mut f, &c, 0.45, 0.6, |t| Inputs {
            left_mps: 0.0,
            ..inputs(t)
        });
        match &ev[..] {
            [Event::Triggered {
                kind: Kind::Encoder,
                reason,
                ..
            }] => {
                assert_eq!(reason, &Reason::Encoder(EncoderFault::LeftNotCounting));
                assert_eq!(reason.to_string(), "left wheel encoder not counting");
            }
            other => panic!("{other:?}"),
        }
        let mut f = Failsafes::new();
        let ev = f.update(
            &c,
            &Inputs {
                right_mps: 250.0,
                ..inputs(0.0)
            },
        );
        assert!(matches!(
            &ev[..],
            [Event::Triggered {
                kind: Kind::Encoder,
                reason: Reason::Encoder(EncoderFault::ImpossibleSpeed { .. }),
                ..
            }]
        ));
        // A turn explains a difference: at 20° left, 1 m/s, V_R − V_L = tan(20°)·0.7 ≈ 0.255 m/s.
        let mut f = Failsafes::new();
        let d = 20f64.to_radians();
        let ev = run(&mut f, &c, 0.0, 2.0, |t| Inputs {
            left_mps: 1.0 - 0.1274,
            right_mps: 1.0 + 0.1274,
            steer_rad: d,
            ..inputs(t)
        });
        assert!(ev.is_empty(), "{ev:?}");
        // The same difference steering right is a fault.
        let ev = run(&mut f, &c, 0.0, 2.0, |t| Inputs {
            left_mps: 1.0 - 0.3,
            right_mps: 1.0 + 0.3,
            steer_rad: -d,
            ..inputs(t)
        });
        assert!(
            matches!(
                &ev[..],
                [Event::Triggered {
                    kind: Kind::Encoder,
                    reason: Reason::Encoder(EncoderFault::Disagree { .. }),
                    ..
                }]
            ),
            "{ev:?}"
        );
    }

    #[test]
    fn stall_needs_throttle_without_motion_for_the_time() {
        let c = cfg();
        let mut f = Failsafes::new();
        let stalled = |t| Inputs {
            left_mps: 0.0,
            right_mps: 0.0,
            duty_cmd: 0.5,
            ..inputs(t)
        };
        assert!(run(&mut f, &c, 0.0, 1.9, stalled).is_empty());
        let ev = run(&mut f, &c, 1.95, 2.1, stalled);
        assert!(
            matches!(
                &ev[..],
                [Event::Triggered {
                    kind: Kind::Stall,
                    action: Action::Hold,
                    ..
                }]
            ),
            "{ev:?}"
        );
        // Throttle released: cleared.
        let ev = f.update(
            &c,
            &Inputs {
                duty_cmd: 0.0,
                left_mps: 0.0,
                right_mps: 0.0,
                ..inputs(2.2)
            },
        );
        assert_eq!(ev, vec![Event::Cleared { kind: Kind::Stall }]);
    }

    /// With the drive's Hall speed, a front wheel turning while the rear
    /// wheels stand still is a wheel spinning: caught at a throttle under
    /// the stall threshold, and told as lost traction, not a stall.
    #[test]
    fn a_spinning_front_wheel_is_lost_traction() {
        let c = cfg();
        let mut f = Failsafes::new();
        let spinning = |t| Inputs {
            left_mps: 0.0,
            right_mps: 0.0,
            duty_cmd: 0.1,
            drive_mps: Some(1.2),
            ..inputs(t)
        };
        // Without the Hall speed, 10 % throttle is no stall.
        let no_hall = |t| Inputs {
            drive_mps: None,
            ..spinning(t)
        };
        assert!(run(&mut Failsafes::new(), &c, 0.0, 3.0, no_hall).is_empty());
        assert!(run(&mut f, &c, 0.0, 1.9, spinning).is_empty());
        let ev = run(&mut f, &c, 1.95, 2.1, spinning);
        match &ev[..] {
            [Event::Triggered {
                kind: Kind::Stall,
                action: Action::Hold,
                reason,
            }] => {
                let text = reason.to_string();
                assert!(text.contains("front wheel turning at 1.2 m/s"), "{text}");
                assert!(text.contains("traction lost"), "{text}");
            }
            other => panic!("{other:?}"),
        }
        // The wheel stops spinning and the throttle is low: cleared.
        let ev = f.update(
            &c,
            &Inputs {
                drive_mps: Some(0.0),
                ..spinning(2.2)
            },
        );
        assert_eq!(ev, vec![Event::Cleared { kind: Kind::Stall }]);
    }

    #[test]
    fn battery_has_two_thresholds_with_their_actions() {
        let c = cfg();
        let mut f = Failsafes::new();
        let ev = run(&mut f, &c, 0.0, 2.1, |t| Inputs {
            bus_voltage_v: Some(38.0),
            ..inputs(t)
        });
        assert!(
            matches!(
                &ev[..],
                [Event::Triggered {
                    kind: Kind::BatteryLow,
                    action: Action::Rtl,
                    ..
                }]
            ),
            "{ev:?}"
        );
        let ev = run(&mut f, &c, 2.15, 4.5, |t| Inputs {
            bus_voltage_v: Some(35.0),
            ..inputs(t)
        });
        assert!(
            matches!(
                &ev[..],
                [Event::Triggered {
                    kind: Kind::BatteryCritical,
                    action: Action::Hold,
                    ..
                }]
            ),
            "{ev:?}"
        );
        // A short dip does not count.
        let mut f = Failsafes::new();
        assert!(run(&mut f, &c, 0.0, 1.0, |t| Inputs {
            bus_voltage_v: Some(30.0),
            ..inputs(t)
        })
        .is_empty());
    }

    #[test]
    fn operator_input_loss_in_manual_modes() {
        let c = cfg();
        let mut f = Failsafes::new();
        let manual = |t: f64, last: Option<f64>| Inputs {
            mode: Mode::Manual,
            last_operator_s: last,
            last_gcs_heartbeat_s: Some(t),
            ..inputs(t)
        };
        // Never any input: nothing (the motor is off anyway).
        assert!(run(&mut f, &c, 0.0, 5.0, |t| manual(t, None)).is_empty());
        assert!(run(&mut f, &c, 5.0, 6.0, |t| manual(t, Some(t))).is_empty());
        let ev = run(&mut f, &c, 6.05, 7.6, |t| manual(t, Some(6.0)));
        assert!(
            matches!(
                &ev[..],
                [Event::Triggered {
                    kind: Kind::OperatorInput,
                    action: Action::Hold,
                    ..
                }]
            ),
            "{ev:?}"
        );
        // Not in AUTO.
        let mut f = Failsafes::new();
        assert!(run(&mut f, &c, 0.0, 5.0, |t| Inputs {
            last_operator_s: Some(0.0),
            last_gcs_heartbeat_s: Some(t),
            ..inputs(t)
        })
        .is_empty());
    }

    #[test]
    fn fence_breach_triggers_before_the_line_once_and_clears_back_inside() {
        let c = Config {
            fence_enable: true,
            ..cfg()
        };
        let mut f = Failsafes::new();
        // Driving out at 1 m/s from 40 m, stopping taking 1.5 m: the breach
        // comes when the stop would end within FENCE_MARGIN (2 m) of the
        // 50 m line, at 46.5 m.
        let ev = run(&mut f, &c, 0.0, 20.0, |t| Inputs {
            fence: Some(circle_at(40.0 + t, 1.5)),
            ..inputs(t)
        });
        let trig: Vec<_> = ev
            .iter()
            .filter(|e| {
                matches!(
                    e,
                    Event::Triggered {
                        kind: Kind::Fence,
                        ..
                    }
                )
            })
            .collect();
        assert_eq!(trig.len(), 1, "{ev:?}");
        match trig[0] {
            Event::Triggered { action, reason, .. } => {
                assert_eq!(*action, Action::Rtl);
                assert!(
                    reason.to_string().contains("FENCE_RADIUS 50.0 m"),
                    "{reason}"
                );
                assert!(
                    reason.to_string().contains("stopping takes 1.5 m"),
                    "{reason}"
                );
            }
            _ => unreachable!(),
        }
        let (n, at) = f.fence_breaches();
        assert_eq!(n, 1);
        assert!(at.is_some_and(|t| (6.5..6.7).contains(&t)), "{at:?}");
        // Back at 47.5 m, stopped: within margin and hysteresis, still breached.
        let ev = run(&mut f, &c, 20.0, 21.0, |t| Inputs {
            fence: Some(circle_at(47.5, 0.0)),
            ..inputs(t)
        });
        assert!(ev.is_empty() && f.is_active(Kind::Fence), "{ev:?}");
        let ev = run(&mut f, &c, 21.0, 22.0, |t| Inputs {
            fence: Some(circle_at(46.5, 0.0)),
            ..inputs(t)
        });
        assert_eq!(ev, vec![Event::Cleared { kind: Kind::Fence }]);
        // A second excursion is a second breach.
        run(&mut f, &c, 22.0, 23.0, |t| Inputs {
            fence: Some(circle_at(60.0, 0.0)),
            ..inputs(t)
        });
        assert_eq!(f.fence_breaches().0, 2);
        // Nothing measured (off, nothing enforced, no home): nothing.
        let mut g = Failsafes::new();
        let ev = run(&mut g, &c, 0.0, 2.0, |t| Inputs {
            fence: None,
            ..inputs(t)
        });
        assert!(ev.is_empty(), "{ev:?}");
        // Parked 1 m from an exclusion zone: a breach at once (within the
        // margin), never for a rover 3 m away driving along it.
        let along = FenceCheck {
            room_m: 3.0,
            room_ahead_m: 3.0,
            stop_m: 2.0,
            boundary: FenceBoundary::Zone {
                item: 4,
                inclusion: false,
                polygon: true,
            },
        };
        let mut g = Failsafes::new();
        assert!(run(&mut g, &c, 0.0, 2.0, |t| Inputs {
            fence: Some(along),
            ..inputs(t)
        })
        .is_empty());
        let near = FenceCheck {
            room_m: 1.0,
            room_ahead_m: 1.0,
            ..along
        };
        let ev = run(&mut g, &c, 2.0, 2.1, |t| Inputs {
            fence: Some(near),
            ..inputs(t)
        });
        assert!(g.is_active(Kind::Fence), "{ev:?}");
    }

    #[test]
    fn board_loss_is_raised_once_seen_and_clears_after_a_healthy_second() {
        let mut f = Failsafes::new();
        // Never healthy yet (booting): no failsafe, only the pre-arm check.
        assert!(f
            .board(0.0, false, false, || BoardFault::Unhealthy)
            .is_empty());
        assert!(f
            .board(0.05, true, false, || BoardFault::Unhealthy)
            .is_empty());
        let ev = f.board(0.1, false, true, || {
            BoardFault::Lost(LostReason::TelemetryStale)
        });
        assert!(
            matches!(&ev[..], [Event::Triggered { kind: Kind::Board, reason: Reason::Board(why), .. }] if why.to_string() == "telemetry stale"),
            "{ev:?}"
        );
        assert!(f
            .board(0.15, false, false, || BoardFault::Unhealthy)
            .is_empty());
        // Healthy again: cleared only after BOARD_CLEAR_S.
        let mut t = 0.2;
        let mut cleared_at = None;
        while t < 3.0 {
            if !f.board(t, true, false, || BoardFault::Unhealthy).is_empty() {
                cleared_at.get_or_insert(t);
            }
            t += 0.05;
        }
        let at = cleared_at.expect("cleared");
        assert!((at - 0.2 - BOARD_CLEAR_S).abs() < 0.06, "{at}");
        // Lost and back between two ticks: raised, and the clock starts again.
        let ev = f.board(3.0, true, true, || {
            BoardFault::Lost(LostReason::BoardRestarted)
        });
        assert!(
            matches!(
                &ev[..],
                [Event::Triggered {
                    kind: Kind::Board,
                    ..
                }]
            ),
            "{ev:?}"
        );
        assert!(f
            .board(3.5, true, false, || BoardFault::Unhealthy)
            .is_empty());
        assert!(f.is_active(Kind::Board));
        assert_eq!(
            f.board(4.0, true, false, || BoardFault::Unhealthy),
            vec![Event::Cleared { kind: Kind::Board }]
        );
    }
}
