//! The path follower: tracks the straight leg from the previous waypoint to
//! the next, with circular fillets at corners the rover can drive at speed,
//! and outputs a curvature reference for the curvature loop and a speed
//! reference for the velocity loop.
//!
//! Why not plain pure pursuit: pure pursuit aims at a point on the path and
//! so cuts corners by a look-ahead-dependent amount and leaves a lateral
//! transient after every corner. Here the corner is planned as an arc of
//! known radius (chosen so it passes within the acceptance radius and is
//! drivable under the lateral-acceleration and steering limits); the path's
//! own curvature is fed forward (previewed by the steering lag), and a
//! second-order law corrects lateral and heading errors:
//! `κ = κ_path − k_h · wrap(θ_err − θ_approach(e))`, with the approach angle
//! `θ_approach = −60° · (2/π) · atan(k_y e)` so that far from the path the
//! rover heads for it at a bounded angle instead of circling. For small
//! errors this is `e'' + 2ζω e' + ω² e = 0` in distance travelled, with the
//! spatial frequency set from the look-ahead distance.

use super::path::{corner, norm, wrap, Corner, Segment, Vec2};
use std::f64::consts::PI;

/// How late the speed loop follows a braking demand (s): the plant's dead
/// time (0.3 s identified, up to 0.4 s on other rovers and grounds) and the
/// loop's rise, slower with a weaker motor. At 0.45 s (the identified
/// plant's own) a rover with 25 % less gain came to rest 0.8 m past the
/// mission's last waypoint; planning the stop this much earlier costs
/// nothing at the end, where the approach slows down in proportion.
pub const STOP_LAG_S: f64 = 0.8;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FollowerConfig {
    /// Minimum look-ahead distance (m): sets the correction's spatial bandwidth.
    pub lookahead_min_m: f64,
    /// Look-ahead grows by speed × this (s).
    pub look_time_s: f64,
    /// Lateral acceleration limit (m/s²).
    pub max_lat_accel_mps2: f64,
    /// Largest curvature the steering allows (1/m).
    pub max_curvature_1pm: f64,
    /// Speed falls by 1 m/s per this many metres before a stop or slow corner
    /// (the distance-domain slope of coasting: a rover without brakes slows
    /// as `dv/dx = −1/τ`).
    pub stop_time_s: f64,
    /// Deceleration a stop may plan with when the rover can brake (m/s²;
    /// 0: it coasts): the speed before a stop falls as `√(2 a d)` instead of
    /// the coasting slope, which took 5.6 s from 2 m/s onto the last
    /// waypoint of a mission even on a board that can brake.
    pub stop_decel_mps2: f64,
    /// Curvature feed-forward preview (s): compensates the steering lag.
    pub preview_s: f64,
    /// Default acceptance radius (m).
    pub wp_radius_m: f64,
    /// Speed for a corner too sharp for an inside fillet within the
    /// acceptance radius (m/s): the rover slows to this before the corner,
    /// drives through it and turns near the steering limit onto the next
    /// leg (the steering has to swing from lock to lock there, and the
    /// distance it travels meanwhile is the error it makes).
    pub turn_speed_mps: f64,
    /// Use the pure-pursuit baseline instead (no fillets, no feed-forward),
    /// kept so that the choice can be measured (`NAV_ALGO` = 1).
    pub pure_pursuit: bool,
}

/// One navigation step's output.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct NavOutput {
    pub speed_mps: f64,
    pub curvature_1pm: f64,
    /// Cross-track error, positive left of the path (m).
    pub xtrack_m: f64,
    pub dist_to_wp_m: f64,
    /// Bearing to the waypoint, clockwise from North (deg).
    pub target_bearing_deg: f64,
    /// Heading the follower currently wants, clockwise from North (deg).
    pub nav_bearing_deg: f64,
    /// The waypoint was reached (acceptance radius) or passed (its finish
    /// line crossed, the planned turn driven to its end, or the waypoint
    /// behind the rover or inside the circle it cannot turn inside).
    pub reached: bool,
    /// Closest the rover came to the waypoint while on this leg, or comes
    /// driving on as it heads (m): how far it passed, when it did not
    /// reach it.
    pub closest_m: f64,
    /// Distance from the rover to the path it follows (m).
    pub path_dev_m: f64,
    /// The rover has come to rest at a stop target.
    pub settled: bool,
}

/// A leg to follow: from `from` to `to` (local x East, y North), maybe
/// turning smoothly onto `to → next`.
#[derive(Debug, Clone, PartialEq)]
pub struct Leg {
    pub from: Vec2,
    pub to: Vec2,
    pub next: Option<Vec2>,
    pub radius_m: f64,
    pub stop: bool,
}

#[derive(Debug, Clone)]
pub struct Follower {
    cfg: FollowerConfig,
    leg: Option<Leg>,
    segments: Vec<Segment>,
    /// Speed limit of each segment (m/s; infinite on the legs' lines).
    limits: Vec<f64>,
    seg_idx: usize,
    /// Whether the path ends in a corner towards `leg.next`, whose unfinished
    /// part the next leg takes over.
    has_corner: bool,
    reached_once: bool,
    /// Closest approach to the waypoint on this leg so far (m).
    closest_m: f64,
}

impl Follower {
    pub fn new(cfg: FollowerConfig) -> Self {
        Follower {
            cfg,
            leg: None,
            segments: Vec::new(),
            limits: Vec::new(),
            seg_idx: 0,
            has_corner: false,
            reached_once: false,
            closest_m: f64::INFINITY,
        }
    }

    /// The path being followed (this leg's, with the unfinished part of the
    /// previous leg's turn at its front).
    pub fn segments(&self) -> &[Segment] {
        &self.segments
    }

    /// The configuration it runs with.
    pub fn config(&self) -> &FollowerConfig {
        &self.cfg
    }

    pub fn set_config(&mut self, cfg: FollowerConfig) {
        self.cfg = cfg;
    }

    pub fn leg(&self) -> Option<&Leg> {
        self.leg.as_ref()
    }

    pub fn clear(&mut self) {
        self.leg = None;
        self.segments.clear();
        self.limits.clear();
        self.has_corner = false;
    }

    /// Fillet radius preferred at cruise speed `v`.
    fn preferred_radius(&self, v: f64) -> f64 {
        let geometric = 1.15 / self.cfg.max_curvature_1pm.max(1e-3);
        let lateral = v * v / self.cfg.max_lat_accel_mps2.max(0.1);
        geometric.max(lateral)
    }

    /// The radius corners are driven at when the rover slows for them: the
    /// steering limit's with 15 % kept for the feedback.
    fn turn_radius(&self) -> f64 {
        1.15 / self.cfg.max_curvature_1pm.max(1e-3)
    }

    /// How the rover will drive the corner at `at` between `from → at` and
    /// `at → next` at `cruise_mps` with acceptance radius `radius_m` (the
    /// pieces after the incoming line; `None`: driven straight through). Route
    /// planning checks a route's corners as they will be driven.
    pub fn corner_at(
        &self,
        from: Vec2,
        at: Vec2,
        next: Vec2,
        cruise_mps: f64,
        radius_m: f64,
    ) -> Option<Corner> {
        let l_in = norm((at.0 - from.0, at.1 - from.1));
        let l_out = norm((next.0 - at.0, next.1 - at.1));
        corner(
            from,
            at,
            next,
            self.preferred_radius(cruise_mps),
            self.turn_radius(),
            0.9 * radius_m,
            0.15 * l_in.min(l_out),
        )
    }

    /// Start following a new leg. If the previous leg ended in a corner
    /// towards this one, the part of it not yet driven is kept at the front
    /// of the path.
    pub fn set_leg(&mut self, leg: Leg, cruise_mps: f64) {
        let carry_from = match &self.leg {
            Some(old) if self.has_corner && old.to == leg.from && old.next == Some(leg.to) => {
                Some(self.seg_idx.min(self.segments.len()))
            }
            _ => None,
        };
        // The path is rebuilt in place: no allocation once the vectors have grown.
        let mut segs = std::mem::take(&mut self.segments);
        let mut limits = std::mem::take(&mut self.limits);
        match carry_from {
            Some(k) => {
                segs.drain(..k);
                limits.drain(..k);
            }
            None => {
                segs.clear();
                limits.clear();
            }
        }
        let start = segs.last().map_or(leg.from, |s| s.end());
        let mut end = leg.to;
        let mut turn = None;
        if let (Some(next), false, false) = (leg.next, leg.stop, self.cfg.pure_pursuit) {
            let l_in = norm((leg.to.0 - leg.from.0, leg.to.1 - leg.from.1));
            // A leg shorter than the acceptance radius is reached where it
            // starts: its direction means nothing (a waypoint on the point
            // the rover starts from), and a turn planned from it would be a
            // loop.
            turn = if l_in <= leg.radius_m {
                None
            } else {
                self.corner_at(leg.from, leg.to, next, cruise_mps, leg.radius_m)
            };
            if let Some(c) = &turn {
                end = c.entry;
            }
        }
        if norm((end.0 - start.0, end.1 - start.1)) > 1e-6 {
            segs.push(Segment::Line { a: start, b: end });
            limits.push(f64::INFINITY);
        }
        let a_lat = self.cfg.max_lat_accel_mps2.max(0.1);
        if let Some(c) = &turn {
            for p in c.pieces.as_slice() {
                let mut lim = match p {
                    Segment::Arc { radius, .. } => (a_lat * radius).sqrt(),
                    Segment::Line { .. } => f64::INFINITY,
                };
                if !c.fillet {
                    lim = lim.min(self.cfg.turn_speed_mps.max(0.1));
                }
                segs.push(*p);
                limits.push(lim);
            }
        }
        if segs.is_empty() {
            segs.push(Segment::Line {
                a: leg.from,
                b: leg.to,
            });
            limits.push(f64::INFINITY);
        }
        self.segments = segs;
        self.limits = limits;
        self.seg_idx = 0;
        self.has_corner = turn.is_some();
        self.leg = Some(leg);
        self.reached_once = false;
        self.closest_m = f64::INFINITY;
    }

    /// Remaining path length from the projection on segment `i` at `along`.
    fn remaining(&self, i: usize, along: f64) -> f64 {
        let mut r = self.segments[i].length() - along;
        for s in &self.segments[i + 1..] {
            r += s.length();
        }
        r
    }

    /// One step: position (x East, y North), heading (CCW from East), speed.
    pub fn update(
        &mut self,
        pos: Vec2,
        heading_ccw: f64,
        speed_mps: f64,
        cruise_mps: f64,
    ) -> NavOutput {
        let Some(leg) = self.leg.clone() else {
            return NavOutput::default();
        };
        // Advance through segments whose end we have passed; the projection
        // onto the segment the rover stays on is the one used below.
        let mut seg = self.segments[self.seg_idx];
        let mut proj = seg.project(pos);
        while self.seg_idx + 1 < self.segments.len() && proj.along_raw_m >= seg.length() - 1e-9 {
            self.seg_idx += 1;
            seg = self.segments[self.seg_idx];
            proj = seg.project(pos);
        }
        let v_abs = speed_mps.abs();
        let ld = self.cfg.lookahead_min_m.max(v_abs * self.cfg.look_time_s);

        // Curvature feed-forward, previewed along the path.
        let preview = proj.along_m + v_abs * self.cfg.preview_s;
        let mut k_ff = seg.curvature();
        if preview > seg.length() {
            if let Some(nxt) = self.segments.get(self.seg_idx + 1) {
                k_ff = nxt.curvature();
            }
        }
        let to_wp = (leg.to.0 - pos.0, leg.to.1 - pos.1);
        let dist_wp = norm(to_wp);
        self.closest_m = self.closest_m.min(dist_wp);
        let beyond_end = self.seg_idx + 1 == self.segments.len() && proj.along_raw_m > seg.length();
        let path_dev_m = if beyond_end {
            // Past the end the path goes on along its last heading, not
            // round the last arc's circle (a rover following the circle's
            // radial error from far away drives off at the approach angle).
            let end = seg.end();
            let tangent = end_heading(&seg);
            let line = Segment::Line {
                a: end,
                b: (end.0 + tangent.cos(), end.1 + tangent.sin()),
            };
            proj = line.project(pos);
            k_ff = 0.0;
            proj.distance_m
        } else {
            proj.distance_m
        };
        // Past the end of a stop leg: steer by the leg's heading only.
        let e = if beyond_end && leg.stop {
            0.0
        } else {
            proj.left_m
        };
        let k_h = 2.0 / ld;
        let zeta = 0.8;
        let c = k_h / (4.0 * zeta * zeta);
        let chi_inf = PI / 3.0;
        let k_y = c * PI / (2.0 * chi_inf);
        let approach = -chi_inf * (2.0 / PI) * (k_y * e).atan();
        let theta_err = wrap(heading_ccw - proj.heading_rad);
        let mut kappa = k_ff - k_h * wrap(theta_err - approach);
        // Facing away from the path: turn hard towards it.
        if wrap(theta_err - approach).abs() > PI / 2.0 {
            kappa = -wrap(theta_err - approach).signum() * self.cfg.max_curvature_1pm;
        }
        if self.cfg.pure_pursuit {
            // Baseline: steer onto the circle through the point L_d ahead on
            // the leg, κ = 2 sin α / L_d (Coulter), α the bearing of that point
            // relative to the heading.
            let ahead = (proj.along_m + ld).min(seg.length() + ld);
            let (hx, hy) = (proj.heading_rad.cos(), proj.heading_rad.sin());
            let start = seg.point_at(0.0);
            let target = (start.0 + hx * ahead, start.1 + hy * ahead);
            let alpha = wrap((target.1 - pos.1).atan2(target.0 - pos.0) - heading_ccw);
            kappa = 2.0 * alpha.sin() / ld;
        }
        let kappa = kappa.clamp(-self.cfg.max_curvature_1pm, self.cfg.max_curvature_1pm);

        // Speed plan.
        let tau = self.cfg.stop_time_s.max(0.1);
        let mut v = cruise_mps.max(0.0);
        let mut dist_ahead = seg.length() - proj.along_m;
        for (k, s) in self.segments.iter().enumerate().skip(self.seg_idx) {
            let limit = self.limits.get(k).copied().unwrap_or(f64::INFINITY);
            if limit.is_finite() {
                let d = if k == self.seg_idx { 0.0 } else { dist_ahead };
                v = v.min(limit + d / tau);
            }
            if k > self.seg_idx {
                dist_ahead += s.length();
            }
        }
        // A point the rover cannot turn onto at this speed. The turning
        // circle of radius R tangent to the heading holds every point at a
        // distance below 2 R sin|α| (α the point's bearing off the heading):
        // such a point is orbited, never reached. Slow so that R = v²/a_lat
        // fits, but not below the speed at which the steering limit sets the
        // radius (slower would not turn tighter; the point is then passed).
        if let Segment::Line { b, .. } = seg {
            let to_end = (b.0 - pos.0, b.1 - pos.1);
            let d = norm(to_end);
            // sin of the end's bearing off the heading: the cross product of
            // the heading's unit vector with the direction to the end.
            let (sh, ch) = heading_ccw.sin_cos();
            let sin_alpha = if d > 0.0 {
                ((ch * to_end.1 - sh * to_end.0) / d).abs()
            } else {
                0.0
            };
            if d > 1e-3 && sin_alpha > 1e-3 {
                let a = self.cfg.max_lat_accel_mps2.max(0.1);
                let v_fit = (a * d / (2.0 * sin_alpha)).sqrt();
                let v_floor = (a / self.cfg.max_curvature_1pm.max(1e-3)).sqrt();
                v = v.min(v_fit.max(v_floor));
            }
        }
        let remaining = if beyond_end {
            0.0
        } else {
            self.remaining(self.seg_idx, proj.along_m)
        };
        let mut settled = false;
        if leg.stop {
            // Aim to stop on the point: speed proportional to the distance left.
            let d_stop = if beyond_end {
                0.0
            } else {
                remaining.min(dist_wp.max(remaining * 0.0))
            };
            let v_stop = if self.cfg.stop_decel_mps2 > 0.0 {
                // The speed loop answers a braking demand after its dead
                // time and lag: plan the stop that much earlier. The speed from which the rover stops on the point, lag
                // included (`v² = 2 a (d − v lag)`), and the same from the
                // speed it has now if that is faster (it is behind the
                // plan). Not from the speed it has if that is slower: the
                // demand would jump up whenever the rover slowed early, and
                // it then rolled onto the point at speed.
                let (a, lag) = (self.cfg.stop_decel_mps2, STOP_LAG_S);
                let d_planned = (d_stop - v_abs * lag).max(0.0);
                let v_now = (2.0 * a * d_planned).sqrt();
                let v_fix = -a * lag + (a * a * lag * lag + 2.0 * a * d_stop).sqrt();
                v_now.min(v_fix)
            } else {
                d_stop / tau
            };
            v = v.min(v_stop);
            if d_stop < 0.05 {
                v = 0.0;
                settled = v_abs < 0.05;
            }
        }
        // Reached: inside the acceptance radius, or past the perpendicular line through the waypoint.
        let leg_vec = (leg.to.0 - leg.from.0, leg.to.1 - leg.from.1);
        let leg_len = norm(leg_vec);
        let crossed = leg_len > 1e-6 && {
            let rel = (pos.0 - leg.from.0, pos.1 - leg.from.1);
            (rel.0 * leg_vec.0 + rel.1 * leg_vec.1) / leg_len >= leg_len
        };
        // Through the whole planned turn: a fillet ends on the outgoing leg
        // level with the waypoint, so its line is crossed or not by a hair
        // of lateral error, and past the end there is nothing left to
        // follow.
        let turned = self.has_corner && beyond_end;
        // A waypoint inside the circle the rover turns on at full steering
        // cannot be reached from here: chasing it is an orbit. (A 2 R sin|α|
        // chord holds every point the rover can still drive over.)
        let r_min = 1.0 / self.cfg.max_curvature_1pm.max(1e-3);
        let (sh, ch) = heading_ccw.sin_cos();
        let sin_alpha = if dist_wp > 1e-9 {
            ((ch * to_wp.1 - sh * to_wp.0) / dist_wp).abs()
        } else {
            0.0
        };
        let behind = ch * to_wp.0 + sh * to_wp.1 < 0.0;
        // How close the rover passes if it drives on as it heads: the
        // waypoint's distance from the heading line while it is ahead.
        let passing_m = if behind { dist_wp } else { dist_wp * sin_alpha };
        let unreachable = {
            // With a planned turn, its own finish says when the waypoint is
            // passed; without one, the turning circle does.
            (!self.has_corner && dist_wp < 2.0 * r_min * sin_alpha)
                || (behind && dist_wp < 2.0 * r_min)
        };
        let passed = crossed || turned || (!leg.stop && unreachable);
        let reached = dist_wp <= leg.radius_m || passed;
        self.reached_once |= reached;
        let bearing = |dx: f64, dy: f64| (dx.atan2(dy).to_degrees()).rem_euclid(360.0);
        let want = proj.heading_rad + approach;
        NavOutput {
            speed_mps: v,
            curvature_1pm: kappa,
            xtrack_m: proj.left_m,
            dist_to_wp_m: dist_wp,
            target_bearing_deg: bearing(to_wp.0, to_wp.1),
            // The compass bearing of the direction `want` (CCW from East).
            nav_bearing_deg: (90.0 - want.to_degrees()).rem_euclid(360.0),
            reached,
            settled,
            closest_m: self.closest_m.min(passing_m),
            path_dev_m,
        }
    }
}

/// Heading at the end of a segment (rad, CCW from East).
fn end_heading(s: &Segment) -> f64 {
    s.project(s.end()).heading_rad
}

/// The follower at the default parameters, for tests here and in the
/// navigator's.
#[cfg(test)]
pub(crate) fn test_config() -> FollowerConfig {
    FollowerConfig {
        lookahead_min_m: 1.5,
        look_time_s: 0.6,
        max_lat_accel_mps2: 2.94,
        max_curvature_1pm: 0.577,
        stop_time_s: 2.5,
        stop_decel_mps2: 0.0,
        preview_s: 0.3,
        wp_radius_m: 1.0,
        turn_speed_mps: 1.0,
        pure_pursuit: false,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg() -> FollowerConfig {
        test_config()
    }

    /// Kinematic unicycle driven by the follower (perfect loops).
    fn drive(f: &mut Follower, mut p: Vec2, mut h: f64, steps: usize) -> (Vec2, f64, Vec<f64>) {
        let dt = 0.05;
        let mut xs = Vec::new();
        for _ in 0..steps {
            let out = f.update(p, h, 2.0, 2.0);
            xs.push(out.xtrack_m);
            p = (p.0 + 2.0 * h.cos() * dt, p.1 + 2.0 * h.sin() * dt);
            h = wrap(h + 2.0 * out.curvature_1pm * dt);
        }
        (p, h, xs)
    }

    /// A unicycle at 2 m/s driven by the follower on a leg that turns onto
    /// `next`, its believed position shifted by `step` once it is `at_m`
    /// from the waypoint (a reset onto the fix, the end of an outage):
    /// the steps until the leg is done, or `None` within 60 s.
    fn steps_to_finish(next: Vec2, step: Vec2, at_m: f64) -> Option<usize> {
        let mut f = Follower::new(cfg());
        f.set_leg(
            Leg {
                from: (0.0, 0.0),
                to: (20.0, 0.0),
                next: Some(next),
                radius_m: 1.0,
                stop: false,
            },
            2.0,
        );
        let (mut p, mut h) = ((0.0, 0.0), 0.0f64);
        let mut shifted = false;
        for k in 0..1200 {
            let out = f.update(p, h, 2.0, 2.0);
            if out.reached {
                return Some(k);
            }
            if !shifted && out.dist_to_wp_m < at_m {
                p = (p.0 + step.0, p.1 + step.1);
                shifted = true;
            }
            p = (p.0 + 2.0 * h.cos() * 0.05, p.1 + 2.0 * h.sin() * 0.05);
            h = wrap(h + 2.0 * out.curvature_1pm * 0.05);
        }
        None
    }

    /// Position steps of several metres near the waypoint, in every
    /// direction, before corners of every kind: the waypoint is always
    /// reached or passed, within seconds, never orbited.
    #[test]
    fn a_position_step_near_the_waypoint_never_makes_an_orbit() {
        let nexts = [
            (20.0, 20.0),
            (40.0, 0.0),
            (5.0, 10.0),
            (0.0, 1.0),
            (20.0, -20.0),
        ];
        for next in nexts {
            for k in 0..8 {
                let a = k as f64 * std::f64::consts::FRAC_PI_4;
                for size in [2.0, 5.0] {
                    for at_m in [1.5, 4.0] {
                        let step = (size * a.cos(), size * a.sin());
                        let n = steps_to_finish(next, step, at_m);
                        assert!(
                            n.is_some_and(|n| n < 400),
                            "next {next:?} step {step:?} at {at_m} m: {n:?} steps"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn converges_onto_a_straight_leg() {
        let mut f = Follower::new(cfg());
        f.set_leg(
            Leg {
                from: (0.0, 0.0),
                to: (100.0, 0.0),
                next: None,
                radius_m: 1.0,
                stop: false,
            },
            2.0,
        );
        let (_, _, xs) = drive(&mut f, (0.0, 3.0), 0.0, 400);
        assert!(xs[0] > 2.9);
        assert!(xs.last().unwrap().abs() < 0.01, "{}", xs.last().unwrap());
        // Never overshoots far to the other side.
        assert!(xs.iter().cloned().fold(f64::INFINITY, f64::min) > -0.3);
    }

    #[test]
    fn far_and_backwards_start_still_converges() {
        let mut f = Follower::new(cfg());
        f.set_leg(
            Leg {
                from: (0.0, 0.0),
                to: (200.0, 0.0),
                next: None,
                radius_m: 1.0,
                stop: false,
            },
            2.0,
        );
        let (_, h, xs) = drive(&mut f, (0.0, 30.0), PI, 2000);
        assert!(xs.last().unwrap().abs() < 0.05, "{}", xs.last().unwrap());
        assert!(wrap(h).abs() < 0.05);
    }

    #[test]
    fn corner_fillet_and_stop_speed() {
        let mut f = Follower::new(cfg());
        f.set_leg(
            Leg {
                from: (0.0, 0.0),
                to: (20.0, 0.0),
                next: Some((20.0, 20.0)),
                radius_m: 1.0,
                stop: false,
            },
            2.0,
        );
        assert_eq!(f.segments.len(), 2);
        let out = f.update((5.0, 0.0), 0.0, 2.0, 2.0);
        assert_eq!(out.speed_mps, 2.0);
        assert!(!out.reached);
        let out = f.update((19.5, 0.3), 0.0, 2.0, 2.0);
        assert!(out.reached);
        let mut f = Follower::new(cfg());
        f.set_leg(
            Leg {
                from: (0.0, 0.0),
                to: (20.0, 0.0),
                next: None,
                radius_m: 1.0,
                stop: true,
            },
            2.0,
        );
        // 5 m before the stop: at most 5/2.5 = 2 m/s; 1 m before: 0.4 m/s.
        assert!((f.update((19.0, 0.0), 0.0, 1.0, 2.0).speed_mps - 0.4).abs() < 1e-9);
    }

    /// A rover that can brake stops along `√(2 a d)`, d shortened by the
    /// speed loop's lag (0.8 s × speed): 1 m before the stop at 1 m/s with
    /// a = 1.5 m/s², √(3 × 0.2) = 0.77 m/s instead of the coasting 0.4 m/s.
    #[test]
    fn a_braking_rover_stops_at_constant_deceleration() {
        let mut f = Follower::new(FollowerConfig {
            stop_decel_mps2: 1.5,
            ..cfg()
        });
        f.set_leg(
            Leg {
                from: (0.0, 0.0),
                to: (20.0, 0.0),
                next: None,
                radius_m: 1.0,
                stop: true,
            },
            2.0,
        );
        // Faster than the plan: from the speed it has.
        let v = f.update((19.0, 0.0), 0.0, 1.0, 2.0).speed_mps;
        assert!((v - (3.0f64 * 0.2).sqrt()).abs() < 1e-9, "{v}");
        // Slower than the plan: no more than the speed from which it stops
        // on the point, −a·lag + √((a·lag)² + 2 a d) = 0.907 m/s, however
        // slow it rolls (not √(2 a (d − v lag)) = 1.59 m/s at 0.2 m/s).
        let v = f.update((19.0, 0.0), 0.0, 0.2, 2.0).speed_mps;
        assert!((v - (-1.2 + (1.44f64 + 3.0).sqrt())).abs() < 1e-9, "{v}");
        assert_eq!(f.update((12.0, 0.0), 0.0, 2.0, 2.0).speed_mps, 2.0);
    }

    /// Issue 15 item 2: before a corner too sharp for a fillet the speed
    /// falls to NAV_TURN_SPEED at 1 m/s per NAV_STOP_TIME metres, and the
    /// turn is planned from the incoming line onto the next leg.
    #[test]
    fn slows_for_a_sharp_corner() {
        let mut f = Follower::new(cfg());
        let h = 150f64.to_radians();
        f.set_leg(
            Leg {
                from: (0.0, 0.0),
                to: (20.0, 0.0),
                next: Some((20.0 + 20.0 * h.cos(), 20.0 * h.sin())),
                radius_m: 1.0,
                stop: false,
            },
            3.0,
        );
        // Line, then the turn's pieces.
        assert!(f.segments.len() >= 3, "{:?}", f.segments);
        let Segment::Line { b: entry, .. } = f.segments[0] else {
            panic!("{:?}", f.segments[0]);
        };
        assert!(
            entry.1 == 0.0 && (17.0..=20.0).contains(&entry.0),
            "{entry:?}"
        );
        // 2.5 m before the turn: 1 + 2.5/2.5 = 2 m/s; 10 m before: cruise.
        let v = f.update((entry.0 - 2.5, 0.0), 0.0, 3.0, 3.0).speed_mps;
        assert!((v - 2.0).abs() < 1e-9, "{v}");
        assert_eq!(
            f.update((entry.0 - 10.0, 0.0), 0.0, 3.0, 3.0).speed_mps,
            3.0
        );
        // The 90° corner keeps its fillet at the lateral-acceleration speed.
        let mut f = Follower::new(cfg());
        f.set_leg(
            Leg {
                from: (0.0, 0.0),
                to: (20.0, 0.0),
                next: Some((20.0, 20.0)),
                radius_m: 1.0,
                stop: false,
            },
            3.0,
        );
        assert_eq!(f.segments.len(), 2);
    }

    /// Issue 15 item 1: a point too close to the side for the turning
    /// circle at speed was orbited at full speed.
    #[test]
    fn slows_for_a_point_inside_the_turning_circle() {
        let leg_to = |to: Vec2| Leg {
            from: (0.0, 0.0),
            to,
            next: None,
            radius_m: 1.0,
            stop: false,
        };
        let mut f = Follower::new(cfg());
        // 2 m away, 30° off the heading: v = sqrt(2.94·2/(2·0.5)) = 2.4249 m/s.
        let p = (
            2.0 * 30f64.to_radians().cos(),
            2.0 * 30f64.to_radians().sin(),
        );
        f.set_leg(leg_to(p), 3.0);
        let v = f.update((0.0, 0.0), 0.0, 3.0, 3.0).speed_mps;
        assert!((v - (2.94f64 * 2.0).sqrt()).abs() < 1e-9, "{v}");
        // 3 m abeam: sqrt(2.94·3/2) = 2.10 m/s is below the speed at which the
        // steering limit sets the radius, sqrt(2.94/0.577) = 2.2573 m/s.
        f.set_leg(leg_to((0.0, 3.0)), 3.0);
        let v = f.update((0.0, 0.0), 0.0, 3.0, 3.0).speed_mps;
        assert!((v - (2.94f64 / 0.577).sqrt()).abs() < 1e-9, "{v}");
        // 10 m abeam fits at 3 m/s (needs 3.83 m/s to be a problem).
        f.set_leg(leg_to((0.0, 10.0)), 3.0);
        assert_eq!(f.update((0.0, 0.0), 0.0, 3.0, 3.0).speed_mps, 3.0);
        // Straight ahead: no limit.
        f.set_leg(leg_to((5.0, 0.0)), 3.0);
        assert_eq!(f.update((0.0, 0.0), 0.0, 3.0, 3.0).speed_mps, 3.0);
    }
}
