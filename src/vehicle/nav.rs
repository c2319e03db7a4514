//! The autonomous modes' navigation: AUTO runs the mission through the
//! sequencer, RTL drives home, GUIDED drives to ground-station targets; all
//! three feed the path follower, whose speed and curvature references go to
//! the control cascade.

use crate::mission::{MissionItem, NavTarget, Sequencer, SequencerEvent};
use crate::navigation::corridor::{CorridorBreach, CorridorConfig, CorridorGuard};
use crate::navigation::follower::{Follower, FollowerConfig, Leg, NavOutput};
use crate::navigation::geo::{GeoPoint, LocalFrame};
use crate::navigation::path::Vec2;

/// What GUIDED was told to do.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum GuidedTarget {
    Position(GeoPoint),
    /// Velocity North/East (m/s), valid until `until_s`.
    Velocity {
        north_mps: f64,
        east_mps: f64,
        until_s: f64,
    },
}

/// How long a GUIDED velocity target lasts without a refresh (s).
pub const GUIDED_VELOCITY_TIMEOUT_S: f64 = 3.0;

/// Things the ground station should hear about.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum NavEvent {
    Current(usize),
    Reached(usize),
    /// The waypoint was counted as reached on crossing the line through it
    /// (perpendicular to the leg) outside its acceptance radius, this far
    /// from it (m). Comes just before its `Reached`.
    Passed {
        seq: usize,
        miss_m: f64,
    },
    Complete,
    /// AUTO left the mission corridor on the leg to item `seq`, at `at`.
    LeftCorridor {
        seq: usize,
        breach: CorridorBreach,
        at: GeoPoint,
    },
}

/// The rover's pose as navigation needs it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    /// Local position: x East, y North (m).
    pub pos: Vec2,
    /// Heading counter-clockwise from East (rad).
    pub heading_ccw: f64,
    pub speed_mps: f64,
    pub geo: GeoPoint,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Active {
    None,
    Auto,
    Rtl,
    Guided,
}

pub struct Navigator {
    pub mission: Vec<MissionItem>,
    pub seq: Sequencer,
    follower: Follower,
    frame: LocalFrame,
    active: Active,
    /// The target the follower is on (seq for AUTO), to notice changes.
    leg_key: Option<(usize, i64, i64)>,
    last_point: Option<Vec2>,
    pub guided: Option<GuidedTarget>,
    pub last_output: NavOutput,
    pub events: Vec<NavEvent>,
    /// A DO_CHANGE_SPEED from the mission.
    pub speed_events: Vec<f64>,
    pub home_events: Vec<GeoPoint>,
    mission_complete: bool,
    corridor: CorridorGuard,
    /// Where RTL drives (a rally point), chosen when it starts.
    rtl_target: Option<GeoPoint>,
    /// The zones to route around and the margin to keep (`OA_TYPE` 2 with
    /// a fence enforced).
    avoid: Option<(crate::mission::fence::Fence, f64)>,
    /// The route of the current leg (its key), when it goes round a zone.
    route: Option<Route>,
}

/// The points a leg is driven through to go round the zones.
#[derive(Debug, Clone, PartialEq)]
struct Route {
    key: (usize, i64, i64),
    /// Corners before the leg's own target.
    via: Vec<Vec2>,
    next: usize,
}

impl Navigator {
    pub fn new(origin: GeoPoint, cfg: FollowerConfig) -> Self {
        Navigator {
            mission: Vec::new(),
            seq: Sequencer::new(),
            follower: Follower::new(cfg),
            frame: LocalFrame::new(origin),
            active: Active::None,
            leg_key: None,
            last_point: None,
            guided: None,
            last_output: NavOutput::default(),
            events: Vec::new(),
            speed_events: Vec::new(),
            home_events: Vec::new(),
            mission_complete: false,
            corridor: CorridorGuard::new(CorridorConfig::off()),
            rtl_target: None,
            avoid: None,
            route: None,
        }
    }

    /// Route legs around `fence`'s zones keeping `margin_m` (`None`: drive
    /// legs straight). A change replans the current leg at the next step.
    pub fn set_avoidance(&mut self, avoid: Option<(crate::mission::fence::Fence, f64)>) {
        if avoid != self.avoid {
            self.avoid = avoid;
            self.route = None;
            self.leg_key = None;
        }
    }

    /// The next point of the current leg's route round the zones, if it
    /// goes round one (for NAV_CONTROLLER_OUTPUT and figures).
    pub fn route_next(&self) -> Option<Vec2> {
        self.route.as_ref().and_then(|r| r.via.get(r.next).copied())
    }

    /// The leg to drive instead of `from → to` (key `key`) while its route
    /// goes round a zone: planned when the leg is new, then one corner
    /// after the other; `None` once the corners are passed (or there are
    /// none).
    fn route_leg(
        &mut self,
        key: (usize, i64, i64),
        from: Vec2,
        to: Vec2,
        speed: f64,
        wp_radius: f64,
    ) -> Option<(Leg, (usize, i64, i64))> {
        let (fence, margin) = self.avoid.as_ref()?;
        if self.route.as_ref().map(|r| r.key) != Some(key) {
            let e = super::geofence::Enforced::zones_only(fence);
            // Corners a stopping distance further out, so that aiming at
            // one never looks like a coming breach; as close as the margin
            // where there is no room for that.
            let stop_m = super::geofence::stopping_distance_m(speed, self.follower.config());
            // Its corners checked as the follower will turn them; where the
            // turns cannot be made to fit, the straight legs alone (the
            // breach check still stops the rover before a boundary).
            let follower = &self.follower;
            let turn = |a: Vec2, at: Vec2, b: Vec2| follower.corner_at(a, at, b, speed, wp_radius);
            let clear_m = margin + stop_m;
            let mut via = super::route::plan_driven(&e, from, to, *margin, clear_m, &turn)
                .or_else(|| super::route::plan(&e, from, to, *margin))
                .unwrap_or_default();
            via.pop(); // the leg's own target
            self.route = Some(Route { key, via, next: 0 });
        }
        let r = self.route.as_ref()?;
        let corner = *r.via.get(r.next)?;
        let start = if r.next == 0 { from } else { r.via[r.next - 1] };
        let after = r.via.get(r.next + 1).copied().unwrap_or(to);
        let leg = Leg {
            from: start,
            to: corner,
            next: Some(after),
            radius_m: wp_radius,
            stop: false,
        };
        let vkey = (
            key.0 ^ (0x5a5a << 16) ^ r.next,
            (corner.0 * 1000.0) as i64,
            (corner.1 * 1000.0) as i64,
        );
        Some((leg, vkey))
    }

    /// Drive the current corner of a routed leg; the corner's leg key
    /// while there is one.
    fn follow_route(
        &mut self,
        key: (usize, i64, i64),
        from: Vec2,
        to: Vec2,
        pose: &Pose,
        speed: f64,
        wp_radius: f64,
        out: &mut NavOutput,
    ) -> Option<(usize, i64, i64)> {
        let (leg, vkey) = self.route_leg(key, from, to, speed, wp_radius)?;
        let corner = leg.to;
        *out = self.follow(vkey, leg, pose, speed);
        if out.reached {
            if let Some(r) = self.route.as_mut() {
                r.next += 1;
            }
            self.last_point = Some(corner);
        }
        // The rover is not at the leg's target: nothing is "reached" yet.
        out.reached = false;
        Some(vkey)
    }

    pub fn set_config(&mut self, cfg: FollowerConfig) {
        self.follower.set_config(cfg);
    }

    pub fn set_corridor_config(&mut self, cfg: CorridorConfig) {
        self.corridor.set_config(cfg);
    }

    pub fn corridor_config(&self) -> &CorridorConfig {
        self.corridor.config()
    }

    /// The path the follower is on (local x East, y North), for figures
    /// against the truth.
    pub fn path(&self) -> &[crate::navigation::path::Segment] {
        self.follower.segments()
    }

    /// The path follower's configuration in use.
    pub fn config(&self) -> &FollowerConfig {
        self.follower.config()
    }

    /// Local x East, y North of a geographic point.
    pub fn local(&self, p: &GeoPoint) -> Vec2 {
        let (n, e) = self.frame.ne_to(p);
        (e, n)
    }

    /// A mission has at least one item after home.
    pub fn has_mission(&self) -> bool {
        self.mission.len() > 1
    }

    pub fn mission_complete(&self) -> bool {
        self.mission_complete
    }

    /// Whether AUTO is currently executing the mission.
    pub fn auto_active(&self) -> bool {
        self.active == Active::Auto && !self.mission_complete
    }

    pub fn current_seq(&self) -> usize {
        self.seq.current()
    }

    /// Replace the mission (already validated). If AUTO is running it restarts at item 1.
    pub fn set_mission(&mut self, items: Vec<MissionItem>, now_s: f64, pose: &Pose) {
        self.mission = items;
        self.mission_complete = false;
        self.seq = Sequencer::new();
        self.leg_key = None;
        if self.active == Active::Auto {
            self.start_auto(now_s, pose, 1);
        }
    }

    pub fn stop(&mut self) {
        self.active = Active::None;
        self.follower.clear();
        self.leg_key = None;
        self.corridor.reset();
    }

    /// Stop following, the next leg starting where the rover is (LOITER).
    pub fn restart_from(&mut self, pose: &Pose) {
        self.stop();
        self.last_point = Some(pose.pos);
    }

    pub fn start_auto(&mut self, now_s: f64, pose: &Pose, from: usize) {
        self.active = Active::Auto;
        self.mission_complete = false;
        self.leg_key = None;
        self.corridor.reset();
        self.last_point = Some(pose.pos);
        let from = if from == 0 {
            self.seq.current().max(1)
        } else {
            from
        };
        let ev = self.seq.start(
            &self.mission,
            from,
            now_s,
            (pose.geo.lat_deg, pose.geo.lon_deg),
        );
        self.take_seq_events(ev, pose);
    }

    /// RTL to `target` (`None`: home, as the caller passes it each step).
    pub fn start_rtl(&mut self, pose: &Pose, target: Option<GeoPoint>) {
        self.rtl_target = target;
        self.active = Active::Rtl;
        self.leg_key = None;
        self.last_point = Some(pose.pos);
    }

    pub fn start_guided(&mut self, pose: &Pose) {
        self.active = Active::Guided;
        self.leg_key = None;
        self.last_point = Some(pose.pos);
        self.guided = None;
    }

    /// MISSION_SET_CURRENT: run from `seq` (AUTO) or point there for later.
    pub fn set_current(&mut self, seq: usize, now_s: f64, pose: &Pose) {
        if self.active == Active::Auto {
            self.start_auto(now_s, pose, seq.max(1));
        } else {
            self.seq.set_current_idle(seq.max(1));
            self.mission_complete = false;
            self.events.push(NavEvent::Current(seq.max(1)));
        }
    }

    pub fn set_guided(&mut self, target: GuidedTarget, pose: &Pose) {
        self.guided = Some(target);
        self.leg_key = None;
        self.last_point = Some(pose.pos);
    }

    fn take_seq_events(&mut self, ev: Vec<SequencerEvent>, pose: &Pose) {
        for e in ev {
            match e {
                SequencerEvent::Current(n) => self.events.push(NavEvent::Current(n)),
                SequencerEvent::Reached(n) => {
                    self.events.push(NavEvent::Reached(n));
                    // The next leg starts from the waypoint just reached.
                    if let Some(it) = self.mission.get(n) {
                        if it.kind().is_some_and(|c| c.has_position()) && !(it.x == 0 && it.y == 0)
                        {
                            self.last_point =
                                Some(self.local(&GeoPoint::new(it.lat_deg(), it.lon_deg(), 0.0)));
                        } else {
                            self.last_point = Some(pose.pos);
                        }
                    }
                }
                SequencerEvent::Complete => {
                    self.mission_complete = true;
                    self.events.push(NavEvent::Complete);
                }
                SequencerEvent::ChangeSpeed(v) => self.speed_events.push(v),
                SequencerEvent::SetHome {
                    use_current,
                    lat_deg,
                    lon_deg,
                    alt_m,
                } => self.home_events.push(if use_current {
                    pose.geo
                } else {
                    GeoPoint::new(lat_deg, lon_deg, alt_m)
                }),
            }
        }
    }

    /// RTL and GUIDED: a straight leg from where we are (or the last point)
    /// to `target`, stopping on it. `tag` keeps the two modes' legs apart.
    fn drive_to_and_stop(
        &mut self,
        tag: usize,
        target: &GeoPoint,
        pose: &Pose,
        speed: f64,
        wp_radius: f64,
    ) -> NavOutput {
        let to = self.local(target);
        let from = leg_start(self.last_point, to, pose);
        let key = (tag, (to.0 * 1000.0) as i64, (to.1 * 1000.0) as i64);
        let mut out = NavOutput::default();
        if self
            .follow_route(key, from, to, pose, speed, wp_radius, &mut out)
            .is_some()
        {
            return out;
        }
        let from = leg_start(self.last_point, to, pose);
        let leg = Leg {
            from,
            to,
            next: None,
            radius_m: wp_radius,
            stop: true,
        };
        self.follow(key, leg, pose, speed)
    }

    /// SmartRTL (and routes): through the points of `path` in turn
    /// (local x East, y North), turning onto each next leg as at a
    /// waypoint, stopping on the last; `next` is the point driven to.
    pub fn follow_path(
        &mut self,
        path: &[Vec2],
        next: &mut usize,
        pose: &Pose,
        speed: f64,
        wp_radius: f64,
    ) -> NavOutput {
        let Some(&to) = path.get(*next) else {
            let out = self.stop_output();
            self.last_output = out;
            return out;
        };
        let last = *next + 1 == path.len();
        let from = if *next == 0 {
            leg_start(self.last_point, to, pose)
        } else {
            path[*next - 1]
        };
        let leg = Leg {
            from,
            to,
            next: path.get(*next + 1).copied(),
            radius_m: wp_radius,
            stop: last,
        };
        let key = (
            usize::MAX - 3 - *next,
            (to.0 * 1000.0) as i64,
            (to.1 * 1000.0) as i64,
        );
        let out = self.follow(key, leg, pose, speed);
        if out.reached && !last {
            *next += 1;
        }
        self.last_output = out;
        out
    }

    /// LOITER: a straight leg to `target`, stopping on it (the last output
    /// is kept for NAV_CONTROLLER_OUTPUT).
    pub fn drive_to(
        &mut self,
        target: &GeoPoint,
        pose: &Pose,
        speed: f64,
        wp_radius: f64,
    ) -> NavOutput {
        let out = self.drive_to_and_stop(usize::MAX - 2, target, pose, speed, wp_radius);
        self.last_output = out;
        out
    }

    fn follow(&mut self, key: (usize, i64, i64), leg: Leg, pose: &Pose, cruise: f64) -> NavOutput {
        if self.leg_key != Some(key) {
            self.follower.set_leg(leg, cruise);
            self.leg_key = Some(key);
        }
        self.follower
            .update(pose.pos, pose.heading_ccw, pose.speed_mps, cruise)
    }

    fn stop_output(&mut self) -> NavOutput {
        NavOutput {
            speed_mps: 0.0,
            curvature_1pm: 0.0,
            settled: true,
            ..Default::default()
        }
    }

    /// One navigation step; returns (speed, curvature) references.
    pub fn update(
        &mut self,
        now_s: f64,
        pose: &Pose,
        home: Option<GeoPoint>,
        cruise: f64,
        rtl_speed: f64,
        wp_radius: f64,
    ) -> (f64, f64) {
        let out = match self.active {
            Active::None => NavOutput::default(),
            Active::Rtl => match self.rtl_target.or(home) {
                Some(h) => self.drive_to_and_stop(usize::MAX, &h, pose, rtl_speed, wp_radius),
                None => self.stop_output(),
            },
            Active::Guided => match self.guided {
                Some(GuidedTarget::Position(p)) => {
                    self.drive_to_and_stop(usize::MAX - 1, &p, pose, cruise, wp_radius)
                }
                Some(GuidedTarget::Velocity {
                    north_mps,
                    east_mps,
                    until_s,
                }) if now_s <= until_s => {
                    let speed = north_mps.hypot(east_mps);
                    let want = north_mps.atan2(east_mps);
                    let err = crate::navigation::path::wrap(want - pose.heading_ccw);
                    let k = (2.0 * err / 1.5_f64.max(speed)).clamp(-10.0, 10.0);
                    NavOutput {
                        speed_mps: speed,
                        curvature_1pm: k,
                        ..Default::default()
                    }
                }
                _ => self.stop_output(),
            },
            Active::Auto => self.auto_step(now_s, pose, home, cruise, wp_radius),
        };
        self.last_output = out;
        (out.speed_mps, out.curvature_1pm)
    }

    fn auto_step(
        &mut self,
        now_s: f64,
        pose: &Pose,
        home: Option<GeoPoint>,
        cruise: f64,
        wp_radius: f64,
    ) -> NavOutput {
        let here = (pose.geo.lat_deg, pose.geo.lon_deg);
        let target = self.seq.target(&self.mission);
        if self.mission_complete || matches!(target, Some(NavTarget::Hold { .. }) | None) {
            // Come to rest on the point just reached, if the last leg was a stop.
            let out = match self.follower.leg() {
                Some(leg) if leg.stop => {
                    let mut o =
                        self.follower
                            .update(pose.pos, pose.heading_ccw, pose.speed_mps, cruise);
                    o.reached = false;
                    o
                }
                _ => self.stop_output(),
            };
            if !self.mission_complete {
                let ev = self
                    .seq
                    .update(&self.mission, now_s, out.dist_to_wp_m, here);
                self.take_seq_events(ev, pose);
            }
            return out;
        }
        let dist = self.last_output.dist_to_wp_m;
        let out = match target {
            None | Some(NavTarget::Hold { .. }) => self.stop_output(),
            Some(t @ NavTarget::Goto { .. }) | Some(t @ NavTarget::Home { .. }) => {
                let (seq, to_geo, radius, stop) = match t {
                    NavTarget::Goto {
                        seq,
                        lat_deg,
                        lon_deg,
                        radius_m,
                        stop,
                    } => (
                        seq,
                        Some(GeoPoint::new(lat_deg, lon_deg, 0.0)),
                        radius_m.unwrap_or(wp_radius),
                        stop,
                    ),
                    NavTarget::Home { seq } => (seq, home, wp_radius, true),
                    NavTarget::Hold { seq } => (seq, None, wp_radius, true),
                };
                let Some(to_geo) = to_geo else {
                    return self.stop_output();
                };
                let to = self.local(&to_geo);
                let next = if stop {
                    None
                } else {
                    self.seq.peek_next(&self.mission).and_then(|n| {
                        let it = self.mission[n];
                        if it.x == 0 && it.y == 0 {
                            None
                        } else {
                            Some(self.local(&GeoPoint::new(it.lat_deg(), it.lon_deg(), 0.0)))
                        }
                    })
                };
                let from = leg_start(self.last_point, to, pose);
                let key = (seq, (to.0 * 1000.0) as i64, (to.1 * 1000.0) as i64);
                let mut routed = NavOutput::default();
                if let Some(corner_key) =
                    self.follow_route(key, from, to, pose, cruise, radius, &mut routed)
                {
                    // A routed leg is watched like any other: off the
                    // corner's line, or no progress towards the corner.
                    if let Some(breach) = self.corridor.update(
                        now_s,
                        corner_key,
                        routed.path_dev_m,
                        routed.dist_to_wp_m,
                    ) {
                        self.events.push(NavEvent::LeftCorridor {
                            seq,
                            breach,
                            at: pose.geo,
                        });
                    }
                    return routed;
                }
                let from = leg_start(self.last_point, to, pose);
                let out = self.follow(
                    key,
                    Leg {
                        from,
                        to,
                        next,
                        radius_m: radius,
                        stop,
                    },
                    pose,
                    cruise,
                );
                if let Some(breach) =
                    self.corridor
                        .update(now_s, key, out.path_dev_m, out.dist_to_wp_m)
                {
                    self.events.push(NavEvent::LeftCorridor {
                        seq,
                        breach,
                        at: pose.geo,
                    });
                }
                if out.reached && (!stop || out.settled || out.dist_to_wp_m <= radius) {
                    if out.dist_to_wp_m > radius {
                        self.events.push(NavEvent::Passed {
                            seq,
                            miss_m: out.closest_m.min(out.dist_to_wp_m),
                        });
                    }
                    let ev = self.seq.arrived(&self.mission, now_s, here);
                    self.take_seq_events(ev, pose);
                }
                out
            }
        };
        let ev = self.seq.update(&self.mission, now_s, dist, here);
        self.take_seq_events(ev, pose);
        out
    }
}

/// Where a leg to `to` starts: the last point (the waypoint just reached),
/// or where the rover is when that is the target itself (a waypoint on
/// the previous one, or on home at the start): a leg of no length has no
/// direction, so no line through the waypoint to cross.
fn leg_start(last_point: Option<Vec2>, to: Vec2, pose: &Pose) -> Vec2 {
    match last_point {
        Some(p) if (p.0 - to.0).hypot(p.1 - to.1) > 0.05 => p,
        _ => pose.pos,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    fn cfg() -> FollowerConfig {
        crate::navigation::follower::test_config()
    }

    /// Issue 15 item 1: a waypoint passed 3 m to the side counts as reached
    /// on crossing the line through it, and the miss is reported.
    #[test]
    fn a_waypoint_passed_outside_its_radius_is_reached_and_reported() {
        let origin = GeoPoint::new(22.319, 87.3091, 0.0);
        let at = |n: f64, e: f64| {
            let g = origin.offset(n, e);
            MissionItem::waypoint(g.lat_deg, g.lon_deg)
        };
        let items = vec![at(0.0, 0.0), at(20.0, 0.0), at(20.0, 20.0)];
        let mut nav = Navigator::new(origin, cfg());
        let pose = |n: f64, e: f64| Pose {
            pos: (e, n),
            heading_ccw: FRAC_PI_2,
            speed_mps: 2.0,
            geo: origin.offset(n, e),
        };
        nav.set_mission(items, 0.0, &pose(0.0, 0.0));
        nav.start_auto(0.0, &pose(0.0, 0.0), 1);
        nav.events.clear();
        // Drive North 3 m East of the leg, in 0.5 m steps, up to 20.5 m.
        for k in 0..=41 {
            let n = k as f64 * 0.5;
            nav.update(k as f64 * 0.25, &pose(n, 3.0), None, 2.0, 2.0, 1.0);
        }
        let passed: Vec<_> = nav
            .events
            .iter()
            .filter_map(|e| match e {
                NavEvent::Passed { seq, miss_m } => Some((*seq, *miss_m)),
                _ => None,
            })
            .collect();
        assert_eq!(passed.len(), 1, "{:?}", nav.events);
        assert_eq!(passed[0].0, 1);
        // Crossed the line at 20 m North, 3 m beside the waypoint.
        assert!((passed[0].1 - 3.0).abs() < 0.01, "{passed:?}");
        assert!(nav.events.contains(&NavEvent::Reached(1)));
        assert_eq!(nav.current_seq(), 2);
    }
}
